"""Shared machinery of the SRB backends: the phase-frame LTI model, weights, the checked DARE,
and turning an LTI trajectory back into world-frame references with per-foot wrenches.

Phase frame
-----------
Rotational coordinates are expressed in the axes of the frozen orientation ``R̄`` of the plan:
``θ' = R̄ᵀ θ``, ``ω' = R̄ᵀ ω``, ``τ̄' = R̄ᵀ τ̄``. There the inertia is the body inertia, so the
discrete model, the DARE and every gain are computed once per robot and reused for every query,
every orientation and every flip angle. Rotation weights are per body axis (roll, pitch, yaw).
"""

from __future__ import annotations

import warnings
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_discrete_are

from ogmp.oracles import kernels
from ogmp.oracles.plan import ModePlan

if TYPE_CHECKING:
    from ogmp.oracles.base import Reference

Array = NDArray[np.float64]

__all__ = [
    "LAWS",
    "ScheduleLaw",
    "dare",
    "midpoints",
    "phase_frame_demand",
    "srb_reference",
    "to_world_trajectory",
]

#: the control laws of the linear backends: "schedule" (time-varying over the plan's contact schedule,
#: no input in flight) and "lti" (the paper's: one DARE, the law as if every step could steer)
LAWS: tuple[str, ...] = ("schedule", "lti")


def _as_weight(name: str, value: ArrayLike, size: int, *, positive: bool = False) -> Array:
    """``size`` diagonal weights (a scalar broadcasts); ``ValueError`` naming ``name`` otherwise."""
    w = np.asarray(value, dtype=float)
    if w.shape == ():
        w = np.full(size, float(w))
    if w.shape != (size,):
        raise ValueError(f"{name}: expected {size} diagonal weights, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"{name}: weights must be finite and non-negative, got {w.tolist()}")
    if positive and np.any(w <= 0):
        raise ValueError(f"{name}: input weights must be positive, got {w.tolist()}")
    return w


@dataclass(frozen=True)
class DareSolution:
    """``P`` the stabilising solution, ``K = (R + BᵀPB)⁻¹ BᵀPA``, ``residual`` relative to ``‖P‖``."""

    P: Array
    K: Array
    residual: float
    spectral_radius: float


def dare(A: Array, B: Array, Q: Array, R: Array, *, name: str = "DARE", tol: float = 1e-8) -> DareSolution:
    """Solve ``P = AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA + Q`` and check it.

    The solution is accepted after checking its residual (relative to ``‖P‖``) and that the closed
    loop ``A − BK`` is stable; a residual above ``tol`` warns, an unstable loop raises ``ValueError``.
    Never a fixed iteration count.
    """
    try:
        P = solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            f"{name}: no stabilising solution for these weights (is the system stabilisable and "
            f"the state weight detectable?): {exc}"
        ) from exc
    S = R + B.T @ P @ B
    K = np.linalg.solve(S, B.T @ P @ A)
    res = A.T @ P @ A - P - A.T @ P @ B @ K + Q
    residual = float(np.linalg.norm(res) / max(np.linalg.norm(P), 1e-300))
    rho = float(np.max(np.abs(np.linalg.eigvals(A - B @ K))))
    if residual > tol:
        warnings.warn(f"{name}: Riccati residual {residual:.2e} exceeds {tol:.0e}", RuntimeWarning, stacklevel=2)
    if rho >= 1.0:
        raise ValueError(f"{name}: closed loop not stable (spectral radius {rho:.6f})")
    return DareSolution(P=P, K=K, residual=residual, spectral_radius=rho)


def phase_frame_demand(plan: ModePlan) -> Array:
    """The demand as phase-frame LTI states ``(m, 12)`` = ``[θ', p, ω', v]``."""
    Rt = plan.R_bar.T
    X = np.empty((len(plan.t), 12))
    X[:, 0:3] = plan.rotation_vector @ Rt.T
    X[:, 3:6] = plan.com
    X[:, 6:9] = plan.angular_velocity @ Rt.T
    X[:, 9:12] = plan.com_velocity
    return X


def start_state(plan: ModePlan) -> Array:
    """The query state as a phase-frame LTI state (12,) (θ' = 0: rotations are relative to it)."""
    x0 = np.zeros(12)
    x0[3:6] = plan.com0
    x0[6:9] = plan.R_bar.T @ plan.angular_velocity0
    x0[9:12] = plan.com_velocity0
    return x0


def to_world_trajectory(plan: ModePlan, X: Array) -> tuple[Array, Array, Array, Array]:
    """Phase-frame states ``(n+1, 12)`` → world ``com, com_velocity, rotation_vector, angular_velocity``."""
    R = plan.R_bar
    return X[:, 3:6], X[:, 9:12], X[:, 0:3] @ R.T, X[:, 6:9] @ R.T


def srb_reference(plan: ModePlan, oracle: str, X: Array, U: Array, info: Mapping[str, Any] | None) -> Reference:
    """The :class:`~ogmp.oracles.base.Reference` of phase-frame states ``X (n+1, 12)`` and total
    wrenches ``U (n, 6)`` = ``[F world, τ̄' phase frame]``.

    The total wrench is shared equally by the feet in contact at each interval (zero for the others);
    the foot moment is ``τ_i = τ̄_i − r_i × f_i`` with ``r_i`` from the CoM at the interval's midpoint to
    the planned foot point, so that held constant over the interval while the CoM moves, the foot
    wrench gives the planned mean moment about the CoM (:func:`ogmp.oracles.kernels.srb_trajectory`).
    """
    arrays = kernels.srb_trajectory(
        np.ascontiguousarray(X), np.ascontiguousarray(U), plan.R_bar, plan.quaternion0, plan.com_offset_base,
        plan.contact, plan.foot_positions,
    )  # fmt: skip
    return plan.package(oracle, *arrays, info=info)


def midpoints(x: Array) -> Array:
    """Interval midpoints ``(n, ...)`` of samples ``(n+1, ...)``."""
    return 0.5 * (x[1:] + x[:-1])


class ScheduleLaw:
    """The time-varying Riccati law over a plan's contact schedule (:func:`ogmp.oracles.kernels.schedule_gains`),
    for the phase-frame model ``A, B, d`` with state weights ``Q (12,)`` and input weights ``R (6,)`` about
    the gravity compensation ``ū``. The gains depend only on the schedule; they are cached per schedule.

    ``look_ahead=True``: the finite-horizon optimum over the whole demand (the preview); ``False``: the
    error to the current demand sample about the demand's own wrench (the LQR: a time-varying LQR about
    the demand, whose feed-forward is the least-squares wrench that moves the SRB from each demand
    sample to the next)."""

    def __init__(self, A: Array, B: Array, d: Array, Q: Array, R: Array, u_bar: Array, *, look_ahead: bool,
                 cache_size: int = 64) -> None:  # fmt: skip
        self.A, self.B, self.d = A, B, d
        self.Q, self.R = np.diag(Q), np.diag(R)
        self.u_bar = np.asarray(u_bar, dtype=float)
        self.look_ahead = bool(look_ahead)
        self._B_pinv = np.linalg.pinv(B)
        self._no_ff = np.zeros((0, B.shape[1]))
        self._cache: OrderedDict[bytes, tuple[Array, Array, Array]] = OrderedDict()
        self._cache_size = cache_size

    def gains(self, stance: NDArray[np.bool_]) -> tuple[Array, Array, Array]:
        key = stance.tobytes()
        cached = self._cache.get(key)
        if cached is None:
            cached = kernels.schedule_gains(self.A, self.B, self.Q, self.R, stance)
            self._cache[key] = cached
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return cached

    def rollout(self, plan: ModePlan) -> tuple[Array, Array]:
        """Phase-frame states ``(n+1, 12)`` and total wrenches ``(n, 6)`` of the law on ``plan``."""
        X_ref = phase_frame_demand(plan)
        stance = np.ascontiguousarray(plan.contact[: len(X_ref) - 1].any(axis=1))
        P, K, S_inv = self.gains(stance)
        if self.look_ahead:
            u_ff = self._no_ff
        else:  # the demand's own wrench: least squares of x_ref,k+1 = A x_ref,k + B u + d (ū in flight)
            u_ff = (X_ref[1 : len(stance) + 1] - X_ref[: len(stance)] @ self.A.T - self.d) @ self._B_pinv.T
            u_ff[~stance] = self.u_bar
        return kernels.schedule_rollout(
            np.ascontiguousarray(X_ref), start_state(plan), stance, plan.n, self.A, self.B, self.d, self.Q,
            self.R, self.u_bar, P, K, S_inv, self.look_ahead, np.ascontiguousarray(u_ff),
        )  # fmt: skip
