"""Ξ_li: linear interpolation of the base state to the mode's goal (paper Sec. III-B.1).

The demand of :func:`~ogmp.oracles.plan.build_plan` itself, returned as the reference. It ignores
inertia and gravity (its flights are straight lines), so it carries no wrenches and has the largest ε.
"""

from __future__ import annotations

from ogmp.oracles.base import Oracle, Reference
from ogmp.oracles.plan import ModePlan

__all__ = ["LinearOracle"]


class LinearOracle(Oracle):
    """Ξ_li: piecewise-linear interpolation of position, height and rotation; velocities by differences.

    >>> from ogmp.oracles import LinearOracle
    >>> ref = LinearOracle().query(state, "pace", {"v": 1.0})   # doctest: +SKIP
    """

    name = "li"

    def _solve(self, plan: ModePlan) -> Reference:
        n1 = plan.n + 1
        return plan.make_reference(
            self.name,
            plan.com[:n1].copy(),
            plan.com_velocity[:n1].copy(),
            plan.rotation_vector[:n1].copy(),
            plan.angular_velocity[:n1].copy(),
        )
