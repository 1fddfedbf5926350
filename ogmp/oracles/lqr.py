"""Ξ_lqr: infinite-horizon LQR tracking of Ξ_li on the SRB model (paper Sec. III-B.1).

In contact ``u_k = ū − K (x_k − x_ref,k)`` on the total wrench ``u = [F, τ̄']`` (gravity compensation
``ū`` as feed-forward, gains from a checked DARE on the 12-state phase-frame model); in flight
``u = 0`` and the body is ballistic. LQR reacts only to the current error: it has no look-ahead, so
it lags every change of the demand (compare :class:`~ogmp.oracles.PreviewOracle`).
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
    _as_weight,
    dare,
    srb_reference,
)

__all__ = ["LQROracle"]

#: default state weights over [θ' (3), p (3), ω' (3), v (3)]
DEFAULT_LQR_Q = (200.0, 200.0, 200.0, 1000.0, 1000.0, 2000.0, 2.0, 2.0, 2.0, 20.0, 20.0, 20.0)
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
    """

    name = "lqr"

    def __init__(
        self,
        robot: RobotModel | None = None,
        *,
        Q: Sequence[float] = DEFAULT_LQR_Q,
        R: Sequence[float] = DEFAULT_LQR_R,
        **kwargs: Any,
    ) -> None:
        super().__init__(robot, **kwargs)
        self.Q = _as_weight("Q", Q, 12)
        self.R = _as_weight("R", R, 6, positive=True)
        self.model = self.srb.discretize(self.dt, n_feet=1)
        self.u_bar = self.srb.gravity_compensation(1)
        self.gains = dare(self.model.A, self.model.B, np.diag(self.Q), np.diag(self.R), name="LQR DARE")

    def _solve(self, plan: ModePlan) -> Reference:
        m = self.model
        X, U = kernels.lqr_rollout(
            plan.pose, plan.rates, plan.R_bar, plan.com0, plan.com_velocity0, plan.angular_velocity0,
            plan.contact, plan.n,
            m.A, m.B, m.d, self.gains.K, self.u_bar,
        )  # fmt: skip
        return srb_reference(plan, self.name, X, U, info={"dare_residual": self.gains.residual})
