"""Ξ_lqr: LQR tracking of Ξ_li on the SRB model (paper Sec. III-B.1).

In contact ``u_k = ū − K_k (x_k − x_ref,k)`` on the total wrench ``u = [F, τ̄']`` (gravity compensation
``ū`` as feed-forward); in flight ``u = 0`` and the body is ballistic. The gains ``K_k`` come from a
time-varying Riccati recursion over the plan's contact schedule (``law="schedule"``, the default: the
gains before a take-off weigh the flight the body cannot steer) or, as in the paper, from one checked
DARE on the 12-state phase-frame model (``law="lti"``). LQR reacts only to the current error: it has no
look-ahead on the demand, so it lags every change of it (compare :class:`~ogmp.oracles.PreviewOracle`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ogmp.models.robot import RobotModel
from ogmp.oracles import kernels
from ogmp.oracles.base import Oracle, Reference
from ogmp.oracles.plan import ModePlan
from ogmp.oracles.srb_common import (
    LAWS,
    ScheduleLaw,
    _as_weight,
    dare,
    srb_reference,
)

__all__ = ["LQROracle"]

#: default state weights over [θ' (3), p (3), ω' (3), v (3)]; position and velocity four times the MPC's:
#: with no look-ahead the law lags the hops' landings, and at the MPC's weights it sank 3–4 cm below
#: standing after them (0.97 % of parkour samples with a body in contact over 50 tracks, 0.40 % now)
DEFAULT_LQR_Q = (200.0, 200.0, 200.0, 4000.0, 4000.0, 8000.0, 2.0, 2.0, 2.0, 80.0, 80.0, 80.0)
#: default input weights over [F (3) N, τ̄' (3) N·m]
DEFAULT_LQR_R = (1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2)


class LQROracle(Oracle):
    """Ξ_lqr: LQR tracking of Ξ_li through the contact schedule.

    Parameters
    ----------
    robot, dt, horizon, strict, timing
        See :class:`~ogmp.oracles.base.Oracle`.
    Q : 12 weights over ``[θ' (rad), p (m), ω' (rad/s), v (m/s)]`` (rotations per body axis).
    R : 6 weights over the total wrench ``[F (N), τ̄' (N·m)]``.
    law : ``"schedule"`` (default): gains from a time-varying Riccati recursion over the plan's contact
        schedule with no input in flight, so that the stance before a take-off delivers what the
        uncontrollable flight needs; ``"lti"``: the paper's constant gain of one DARE.
    """

    name = "lqr"

    def __init__(
        self,
        robot: RobotModel | None = None,
        *,
        Q: Sequence[float] = DEFAULT_LQR_Q,
        R: Sequence[float] = DEFAULT_LQR_R,
        law: str = "schedule",
        **kwargs: Any,
    ) -> None:
        super().__init__(robot, **kwargs)
        if law not in LAWS:
            raise ValueError(f"law: expected one of {list(LAWS)}, got {law!r}")
        self.law = law
        self.Q = _as_weight("Q", Q, 12)
        self.R = _as_weight("R", R, 6, positive=True)
        self.model = self.srb.discretize(self.dt, n_feet=1)
        self.u_bar = self.srb.gravity_compensation(1)
        self.gains = dare(self.model.A, self.model.B, np.diag(self.Q), np.diag(self.R), name="LQR DARE")
        m = self.model
        self.schedule_law = ScheduleLaw(m.A, m.B, m.d, self.Q, self.R, self.u_bar, look_ahead=False)

    def _solve(self, plan: ModePlan) -> Reference:
        if self.law == "schedule":
            X, U = self.schedule_law.rollout(plan)
            return srb_reference(plan, self.name, X, U, info={"law": "schedule"})
        m = self.model
        X, U = kernels.lqr_rollout(
            plan.pose, plan.rates, plan.R_bar, plan.com0, plan.com_velocity0, plan.angular_velocity0,
            plan.contact, plan.n,
            m.A, m.B, m.d, self.gains.K, self.u_bar,
        )  # fmt: skip
        return srb_reference(plan, self.name, X, U, info={"dare_residual": self.gains.residual})
