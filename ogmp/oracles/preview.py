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

Inside a contact phase the closed loop is LTI, so a whole phase is computed without a Python loop per
step: the feed-forward of every step is one matrix product over a sliding window of the demand, and
the state recursion is a parallel prefix scan (``⌈log₂ L⌉`` batched products with precomputed powers
of ``Ã_c``). The whole horizon is then affine in the start state and the demand; for a contact
pattern that recurs, that lifted map is computed once (by propagating a basis as one batch) and a
query becomes one matrix product. :meth:`PreviewOracle.solve_stepwise` is the same law written as a
per-step loop, kept as the benchmark baseline and as a test oracle for the fast paths.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.models.robot import RobotModel
from ogmp.oracles.base import Oracle, Reference
from ogmp.oracles.plan import ModePlan
from ogmp.oracles.srb_common import (
    _as_weight,
    dare,
    phase_frame_demand,
    split_wrench,
    start_state,
    to_world_trajectory,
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
    lifted_cache_size : int
        Contact patterns (horizon, phases) whose lifted map ``(x0, demand) → trajectory`` is kept;
        a pattern seen twice gets one, and its queries are then a single matrix product.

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
        lifted_cache_size: int = 32,
        **kwargs: Any,
    ) -> None:
        super().__init__(robot, **kwargs)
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
        # flattened for the sliding-window product: FF = window (L, N_L·NY) @ G_flat (N_L·NY, 6)
        self._G_flat = self.preview_gains.transpose(0, 2, 1).reshape(-1, 6)
        self._powers = self._A_powers = self._drift = np.zeros((0,))
        self._grow(64)
        self._windows: dict[int, NDArray[np.int64]] = {}
        self._u_bar_drift = self.B @ self.u_bar + self.d
        self.lifted_cache_size = lifted_cache_size
        self._lifted: OrderedDict[Any, tuple[Array, Array, Array]] = OrderedDict()
        self._seen: dict[Any, int] = {}

    @property
    def R_mat(self) -> Array:
        return np.diag(self.R)

    @property
    def preview_length(self) -> int:
        """``N_L``: control steps of look-ahead after truncation."""
        return self.lookahead_steps

    # ----------------------------------------------------------------- powers
    def _grow(self, L: int) -> None:
        """Extend the cached powers of Ã_c and A (and the flight drift) to at least ``L``."""
        size = max(2 * len(self._powers), L + 1)
        powers, A_powers, drift = [np.eye(NY + NX)], [np.eye(NX)], [np.zeros(NX)]
        for _ in range(size - 1):
            powers.append(self.A_cl @ powers[-1])
            A_powers.append(self.A @ A_powers[-1])
            drift.append(self.A @ drift[-1] + self.d)
        self._powers, self._A_powers, self._drift = np.array(powers), np.array(A_powers), np.array(drift)

    def _closed_loop_powers(self, L: int) -> Array:
        if len(self._powers) <= L:
            self._grow(L)
        return self._powers

    def _flight_powers(self, L: int) -> tuple[Array, Array]:
        if len(self._A_powers) <= L:
            self._grow(L)
        return self._A_powers, self._drift

    def _window_index(self, n: int) -> NDArray[np.int64]:
        """``(n, N_L)`` indices ``k + j`` for ``j = 1..N_L``: the previewed samples of step ``k``."""
        index = self._windows.get(n)
        if index is None:
            index = np.arange(n)[:, None] + np.arange(1, self.lookahead_steps + 1)[None, :]
            self._windows[n] = index
        return index

    # ------------------------------------------------------------------ solve
    def _solve(self, plan: ModePlan) -> Reference:
        r = phase_frame_demand(plan)[:, :NY]
        x0 = start_state(plan)
        n, m = plan.n, len(r)
        segments = plan.segments()
        key = (n, m, tuple(segments))
        lifted = self._lifted.get(key)
        if lifted is None:
            seen = self._seen.get(key, 0) + 1
            self._seen[key] = seen
            if seen >= 2:  # a recurring contact pattern: precompute its lifted map
                lifted = self._lift(n, m, segments)
                self._lifted[key] = lifted
                if len(self._lifted) > self.lifted_cache_size:
                    self._lifted.popitem(last=False)
        else:
            self._lifted.move_to_end(key)
        if lifted is None:
            x, U = self._propagate(x0[None], r[None], segments, n)
            return self._reference(plan, x[0], U[0])
        offset, gain_x0, gain_r = lifted
        y = offset + x0 @ gain_x0 + r.ravel() @ gain_r
        n_x = (n + 1) * NX
        return self._reference(plan, y[:n_x].reshape(n + 1, NX), y[n_x:].reshape(n, 6))

    def _solve_many(self, plans: list[ModePlan]) -> list[Reference]:
        """Plans sharing a contact pattern go through one batched propagation."""
        groups: dict[Any, list[int]] = {}
        for i, plan in enumerate(plans):
            groups.setdefault((plan.n, len(plan.t), tuple(plan.segments())), []).append(i)
        refs: list[Reference | None] = [None] * len(plans)
        for (n, _, segments), members in groups.items():
            r = np.stack([phase_frame_demand(plans[i])[:, :NY] for i in members])
            x0 = np.stack([start_state(plans[i]) for i in members])
            x, U = self._propagate(x0, r, list(segments), n)
            for j, i in enumerate(members):
                refs[i] = self._reference(plans[i], x[j], U[j])
        return refs  # type: ignore[return-value]

    def _lift(self, n: int, m: int, segments: list[tuple[int, int, bool]]) -> tuple[Array, Array, Array]:
        """The affine map ``(x0, r) → (x, U)`` of a contact pattern, by propagating a basis at once."""
        B = 1 + NX + m * NY
        x0 = np.zeros((B, NX))
        r = np.zeros((B, m * NY))
        x0[1 : 1 + NX] = np.eye(NX)
        r[1 + NX :] = np.eye(m * NY)
        x, U = self._propagate(x0, r.reshape(B, m, NY), segments, n)
        Y = np.concatenate([x.reshape(B, -1), U.reshape(B, -1)], axis=1)
        offset = Y[0]
        gains = Y[1:] - offset
        return offset, gains[:NX].copy(), gains[NX:].copy()

    def _propagate(self, x0: Array, r: Array, segments: list[tuple[int, int, bool]], n: int) -> tuple[Array, Array]:
        """The preview law over the contact segments for a batch: ``x0 (B, 12)``, demand outputs
        ``r (B, m, 6)`` → states ``(B, n+1, 12)`` and total wrenches ``(B, n, 6)``."""
        B = x0.shape[0]
        dr = np.zeros_like(r)
        dr[:, 1:] = r[:, 1:] - r[:, :-1]
        x = np.empty((B, n + 1, NX))
        U = np.zeros((B, n, 6))
        x[:, 0] = x0
        window = self._window_index(n)  # window[k] = k+1 .. k+NL
        for k0, k1, stance in segments:
            L = k1 - k0
            xk = x[:, k0]
            if not stance:
                Ap, drift = self._flight_powers(L)
                x[:, k0 + 1 : k1 + 1] = np.einsum("lij,bj->bli", Ap[1 : L + 1], xk) + drift[1 : L + 1]
                continue
            # the phase starts from the gravity-compensating input: x_{k0-1} as if ū had acted
            x_prev = (xk - self._u_bar_drift) @ self.A_inv.T
            X0 = np.concatenate([xk[:, :NY] - r[:, k0], xk - x_prev], axis=1)  # (B, 18)
            FF = dr[:, window[k0:k1]].reshape(B, L, -1) @ self._G_flat  # (B, L, 6): Σ_j G_j Δr_{k+j}
            w = FF @ self.B_aug.T - dr[:, k0 + 1 : k1 + 1] @ self.I_aug.T  # (B, L, 18)
            # parallel prefix scan: S_i = Σ_{l<i} Ã_c^{i-1-l} w_l for i = 1..L
            powers = self._closed_loop_powers(L)
            S = w.copy()
            shift = 1
            while shift < L:
                S[:, shift:] = S[:, shift:] + S[:, :-shift] @ powers[shift].T
                shift *= 2
            X = np.empty((B, L + 1, NY + NX))
            X[:, 0] = X0
            X[:, 1:] = np.einsum("lij,bj->bli", powers[1 : L + 1], X0) + S
            dU = FF - X[:, :L] @ self.K.T
            U[:, k0:k1] = self.u_bar + np.cumsum(dU, axis=1)
            x[:, k0 + 1 : k1 + 1] = xk[:, None, :] + np.cumsum(X[:, 1:, NY:], axis=1)
        return x, U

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
        com, vel, rotvec, omega = to_world_trajectory(plan, x)
        forces, moments = split_wrench(plan, U, com)
        return plan.make_reference(
            self.name,
            com,
            vel,
            rotvec,
            omega,
            forces,
            moments,
            info={"dare_residual": self.gains.residual, "preview_length": self.lookahead_steps},
        )
