"""Ξ_prev: Katayama's analytic preview control tracking Ξ_li on the SRB model (paper Sec. III-B.1).

Preview servo (Katayama et al. 1985; Kajita et al. 2003 for walking). With the phase-frame SRB
``x⁺ = A x + B u + d``, outputs ``y = C x = [θ', p]`` and the demand ``r``, the augmented error system
on ``X_k = [e_k, Δx_k]`` (``e = y − r``, ``Δx_k = x_k − x_{k−1}``, ``Δu_k = u_k − u_{k−1}``) is::

    X_{k+1} = Ã X_k + B̃ Δu_k − Ĩ Δr_{k+1},   Ã = [[I, CA], [0, A]],  B̃ = [CB; B],  Ĩ = [I; 0]

Minimising ``Σ eᵀQ_e e + Δxᵀ Q_x Δx + Δuᵀ R Δu`` with the demand known ``N_L`` steps ahead gives::

    Δu_k = −K̃ X_k + Σ_{j=1..N_L} G_j Δr_{k+j},    G_j = (R + B̃ᵀPB̃)⁻¹ B̃ᵀ (Ã_cᵀ)^{j−1} P Ĩ

with ``P`` from one DARE (residual checked) and ``Ã_c = Ã − B̃K̃``. The preview gains decay
geometrically; ``N_L`` is where ``‖G_j‖ < preview_tol · ‖G_1‖``. Gravity cancels in the incremental
form; each contact phase starts from the gravity-compensating input. In flight ``u = 0``.

A query runs the law step by step in a compiled kernel (:func:`ogmp.oracles.kernels.preview_rollout`);
:meth:`PreviewOracle.solve_stepwise` is the same law written as a plain per-step NumPy loop, kept as
the benchmark baseline and as an independent implementation for the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.models.robot import RobotModel
from ogmp.oracles import kernels
from ogmp.oracles.base import Oracle, Reference
from ogmp.oracles.plan import ModePlan
from ogmp.oracles.srb_common import (
    LAWS,
    ScheduleLaw,
    _as_weight,
    dare,
    phase_frame_demand,
    srb_reference,
    start_state,
)

Array = NDArray[np.float64]

__all__ = ["PreviewOracle"]

#: default output-error weights over [θ' (3) rad, p (3) m]
DEFAULT_QE = (300.0, 300.0, 300.0, 1000.0, 1000.0, 3000.0)
#: default weights on the state increments Δx over [θ', p, ω', v]
DEFAULT_QX = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
#: default weights on the input increments Δu over [F (3) N, τ̄' (3) N·m]
DEFAULT_R = (1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3)

NY = 6  # outputs [θ', p]
NX = 12


class PreviewOracle(Oracle):
    """Ξ_prev: analytic preview control (Katayama 1985) tracking Ξ_li.

    Parameters
    ----------
    robot, dt, horizon, strict, timing
        See :class:`~ogmp.oracles.base.Oracle`.
    Qe : 6 weights on the output error ``[θ' (rad), p (m)]``.
    Qx : 12 weights on the state increments ``Δx``.
    R : 6 weights on the input increments ``Δu = [ΔF (N), Δτ̄' (N·m)]``.
    preview_tol : float
        Truncate the preview where ``‖G_j‖ / ‖G_1‖`` falls below it.
    max_preview : int
        Upper bound on the preview length ``N_L`` [control steps].
    law : ``"schedule"`` (default): the finite-horizon optimal tracking of the whole previewed demand over
        the plan's contact schedule (a time-varying Riccati recursion with no input in flight, weights
        ``Qe`` on ``[θ', p]``, ``Qx[6:]`` on ``[ω', v]`` and ``R`` on the wrench about gravity
        compensation), so that the stance before a take-off delivers the momentum the flight needs;
        ``"lti"``: the paper's analytic LTI preview law (Katayama), which steers as if every step could.

    Examples
    --------
    >>> from ogmp.oracles import PreviewOracle
    >>> oracle = PreviewOracle()                       # the packaged biped, dt = 0.03 s, 30 steps
    >>> ref = oracle.query(state, "flip", {"direction": "back", "h": 1.5})   # doctest: +SKIP
    """

    name = "prev"

    def __init__(
        self,
        robot: RobotModel | None = None,
        *,
        Qe: Sequence[float] = DEFAULT_QE,
        Qx: Sequence[float] = DEFAULT_QX,
        R: Sequence[float] = DEFAULT_R,
        preview_tol: float = 1e-3,
        max_preview: int = 200,
        law: str = "schedule",
        **kwargs: Any,
    ) -> None:
        super().__init__(robot, **kwargs)
        if law not in LAWS:
            raise ValueError(f"law: expected one of {list(LAWS)}, got {law!r}")
        self.law = law
        self.Qe = _as_weight("Qe", Qe, NY)
        self.Qx = _as_weight("Qx", Qx, NX)
        self.R = _as_weight("R", R, 6, positive=True)
        if not (0 < preview_tol < 1):
            raise ValueError(f"preview_tol: must lie in (0, 1), got {preview_tol!r}")
        if not (isinstance(max_preview, int) and max_preview >= 1):
            raise ValueError(f"max_preview: must be a positive integer, got {max_preview!r}")
        model = self.srb.discretize(self.dt, n_feet=1)
        self.A, self.B, self.d = model.A, model.B, model.d
        self.A_inv = np.linalg.inv(self.A)
        self.u_bar = self.srb.gravity_compensation(1)
        C = np.zeros((NY, NX))
        C[:, :NY] = np.eye(NY)
        self.C = C
        At = np.zeros((NY + NX, NY + NX))
        At[:NY, :NY] = np.eye(NY)
        At[:NY, NY:] = C @ self.A
        At[NY:, NY:] = self.A
        Bt = np.vstack([C @ self.B, self.B])
        It = np.vstack([np.eye(NY), np.zeros((NX, NY))])
        self.A_aug, self.B_aug, self.I_aug = At, Bt, It
        self.gains = dare(At, Bt, np.diag(np.concatenate([self.Qe, self.Qx])), np.diag(self.R), name="preview DARE")
        P = self.gains.P
        self.K = self.gains.K  # (6, 18): Δu = −K X + ...
        self.A_cl = At - Bt @ self.K
        S_inv_Bt = np.linalg.solve(self.R_mat + Bt.T @ P @ Bt, Bt.T)  # (6, 18)
        G = []
        M = P @ It  # (18, 6): (Ã_cᵀ)^{j−1} P Ĩ
        for _ in range(max_preview):
            G.append(S_inv_Bt @ M)
            if np.linalg.norm(G[-1]) < preview_tol * np.linalg.norm(G[0]):
                break
            M = self.A_cl.T @ M
        self.preview_gains = np.array(G)  # (N_L, 6 inputs, 6 outputs)
        self.lookahead_steps = len(G)
        weights = np.concatenate([self.Qe, self.Qx[6:]])
        self.schedule_law = ScheduleLaw(self.A, self.B, self.d, weights, self.R, self.u_bar, look_ahead=True)

    @property
    def R_mat(self) -> Array:
        return np.diag(self.R)

    @property
    def preview_length(self) -> int:
        """``N_L``: control steps of look-ahead after truncation."""
        return self.lookahead_steps

    # ------------------------------------------------------------------ solve
    def _solve(self, plan: ModePlan) -> Reference:
        if self.law == "schedule":
            x, U = self.schedule_law.rollout(plan)
            return srb_reference(plan, self.name, x, U, {"law": "schedule", "preview_length": self.lookahead_steps})
        x, U = kernels.preview_rollout(
            plan.pose, plan.R_bar, plan.com0, plan.com_velocity0, plan.angular_velocity0,
            plan.contact, plan.n, self.A, self.B, self.d, self.A_inv, self.K,
            self.preview_gains, self.u_bar,
        )  # fmt: skip
        return self._reference(plan, x, U)

    def solve_stepwise(self, plan: ModePlan) -> Reference:
        """The same preview law as a plain per-step loop (the benchmark baseline)."""
        X_ref = phase_frame_demand(plan)
        r = X_ref[:, :NY]
        n, NL = plan.n, self.lookahead_steps
        x = np.empty((n + 1, NX))
        U = np.zeros((n, 6))
        x[0] = start_state(plan)
        stance = plan.contact[:n].any(axis=1)
        u_prev = self.u_bar
        x_prev = x[0]
        for k in range(n):
            if not stance[k]:
                x[k + 1] = self.A @ x[k] + self.d
                continue
            if k == 0 or not stance[k - 1]:  # a contact phase begins: start from ū
                u_prev = self.u_bar
                x_prev = self.A_inv @ (x[k] - self.B @ self.u_bar - self.d)
            X = np.concatenate([x[k, :NY] - r[k], x[k] - x_prev])
            du = -self.K @ X
            for j in range(1, NL + 1):
                du = du + self.preview_gains[j - 1] @ (r[k + j] - r[k + j - 1])
            U[k] = u_prev + du
            x[k + 1] = self.A @ x[k] + self.B @ U[k] + self.d
            u_prev, x_prev = U[k], x[k]
        return self._reference(plan, x, U)

    def _reference(self, plan: ModePlan, x: Array, U: Array) -> Reference:
        info = {"dare_residual": self.gains.residual, "preview_length": self.lookahead_steps}
        return srb_reference(plan, self.name, x, U, info)
