"""The oracle interface: a base state in, a :class:`Reference` out.

Every backend (``LinearOracle``, ``LQROracle``, ``PreviewOracle``, ``MPCOracle``, or a user's class)
derives from :class:`Oracle` and implements :meth:`Oracle._solve` on a validated
:class:`~ogmp.oracles.plan.ModePlan`; input checking, planning and packaging are shared here.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.models.robot import RobotModel, load_biped
from ogmp.models.srb import SRBModel
from ogmp.oracles import kernels
from ogmp.oracles.modes import validate_params
from ogmp.oracles.plan import ModePlan, ModeTiming, build_plan
from ogmp.oracles.reference import BaseState, OracleWarning, Reference
from ogmp.oracles.terrain import Terrain

Array = NDArray[np.float64]

__all__ = ["QUERY_LIMITS", "BaseState", "Oracle", "OracleWarning", "Reference"]

#: the largest magnitudes of a query state an oracle plans from (beyond them the SRB plans lose all
#: precision, or overflow): |position| [m], |linear_velocity| [m/s], |angular_velocity| [rad/s]
QUERY_LIMITS: dict[str, float] = {"position": 1e4, "linear_velocity": 100.0, "angular_velocity": 200.0}
#: the same per entry of a flat state (13,) (the quaternion is unbounded: it is normalised)
_LIMIT_VECTOR = np.repeat([QUERY_LIMITS["position"], np.inf, QUERY_LIMITS["linear_velocity"],
                           QUERY_LIMITS["angular_velocity"]], [3, 4, 3, 3])  # fmt: skip
#: the longest horizon a query may ask for [control steps]
MAX_HORIZON = 10_000
_NO_WRENCH = np.zeros((0, 0, 0))
#: the reference arrays that must be finite
_REFERENCE_ARRAYS = (
    "t", "position", "quaternion", "linear_velocity", "angular_velocity", "com_position", "com_velocity",
    "rotation_vector", "foot_positions", "phase", "foot_forces", "foot_moments",
)  # fmt: skip


class Oracle(ABC):
    """A receding-horizon oracle Ξ(x_t, ψ) (paper Eq. 1).

    Parameters
    ----------
    robot : RobotModel, optional
        The robot; default the packaged biped. Mass, inertia and foot geometry all come from it.
    dt : float
        Control period [s]; references are sampled at it (default 0.03 s).
    horizon : int
        Default number of control steps per query (default 30, paper Δt = 30 dt). The flip mode's
        natural length is used instead when a query passes ``horizon=None`` for a flip.
    strict : bool
        Reject parameters outside the training domains.
    timing : ModeTiming, optional
        Contact-schedule and interpolation constants of the modes.
    """

    name: ClassVar[str] = "oracle"
    #: extra samples of the demand planned past the horizon (preview look-ahead)
    lookahead_steps: int = 0

    def __init__(
        self,
        robot: RobotModel | None = None,
        *,
        dt: float = 0.03,
        horizon: int = 30,
        strict: bool = False,
        timing: ModeTiming | None = None,
    ) -> None:
        if not (isinstance(dt, int | float) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a positive number of seconds, got {dt!r}")
        if not (isinstance(horizon, int | np.integer) and horizon >= 1):
            raise ValueError(f"horizon: must be a positive integer number of control steps, got {horizon!r}")
        self.robot = robot if robot is not None else load_biped()
        self.srb = SRBModel.from_robot(self.robot)
        self.dt = float(dt)
        self.horizon = int(horizon)
        self.strict = bool(strict)
        self.timing = timing if timing is not None else ModeTiming()

    def query(
        self,
        state: BaseState | ArrayLike,
        mode: str,
        params: Mapping[str, object] | None = None,
        terrain: Terrain | None = None,
        *,
        horizon: int | None = None,
        feet_down: bool = False,
    ) -> Reference:
        """Reference for ``mode`` with ``params`` from ``state`` over ``horizon`` control steps.

        ``feet_down``: the caller knows the feet touch the ground at ``state`` (a simulator's contacts), so
        the plan starts in stance however high the CoM is; otherwise a CoM more than
        ``timing.airborne_clearance`` above its standing height makes the state airborne (a robot landed
        on straight legs stands that high).

        Raises ``ValueError`` (naming field and value) for a NaN, wrong-shape or implausible state
        (:data:`QUERY_LIMITS`), an unknown mode, bad parameters, out-of-domain parameters when
        ``strict``, a terrain without finite heights, and a backend whose reference is not finite.
        """
        start = time.perf_counter()
        ref = self._solve(self.plan(state, mode, params, terrain, horizon=horizon, feet_down=feet_down))
        self._check_finite(ref, mode)
        ref.info["query_seconds"] = time.perf_counter() - start
        return ref

    def _check_finite(self, ref: Reference, mode: str) -> None:
        """``ValueError`` naming the backend and the array if its reference holds a NaN or an infinity."""
        r = ref
        forces, moments = r.foot_forces, r.foot_moments
        try:  # one compiled pass (the common case: float arrays of the documented shapes)
            if kernels.all_finite(
                r.t, r.position, r.quaternion, r.linear_velocity, r.angular_velocity, r.com_position,
                r.com_velocity, r.rotation_vector, r.foot_positions, r.phase,
                _NO_WRENCH if forces is None else forces, _NO_WRENCH if moments is None else moments,
            ):  # fmt: skip
                return
        except Exception:  # a user's backend with other types: the general check below names the array
            pass
        for name in _REFERENCE_ARRAYS:
            value = getattr(ref, name, None)
            if value is not None and not np.all(np.isfinite(value)):
                label = self.name if self.name != Oracle.name else type(self).__name__
                raise ValueError(
                    f"oracle {label!r}: reference.{name} is not finite for mode {mode!r} "
                    "(the query state or parameters are beyond what the backend can plan)"
                )

    def query_batch(
        self,
        states: ArrayLike,
        mode: str,
        params: Mapping[str, object] | None = None,
        terrain: Terrain | None = None,
        *,
        horizon: int | None = None,
        feet_down: bool = False,
    ) -> list[Reference]:
        """References for many start states ``(B, 13)`` with one mode and parameter set (``feet_down``:
        as :meth:`query`, for every state).

        The default answers one state after another; a backend that can solve many plans at once
        overrides :meth:`_solve_many`.
        """
        states = np.asarray(states, dtype=float)
        if states.ndim != 2 or states.shape[1] != 13:
            raise ValueError(f"states: expected shape (B, 13), got {states.shape}")
        start = time.perf_counter()
        plans = [self.plan(s, mode, params, terrain, horizon=horizon, feet_down=feet_down) for s in states]
        refs = self._solve_many(plans)
        for ref in refs:
            self._check_finite(ref, mode)
        per_query = (time.perf_counter() - start) / max(len(plans), 1)
        for ref in refs:
            ref.info["query_seconds"] = per_query
        return refs

    def _solve_many(self, plans: list[ModePlan]) -> list[Reference]:
        return [self._solve(plan) for plan in plans]

    def plan(
        self,
        state: BaseState | ArrayLike,
        mode: str,
        params: Mapping[str, object] | None = None,
        terrain: Terrain | None = None,
        *,
        horizon: int | None = None,
        feet_down: bool = False,
    ) -> ModePlan:
        """The validated :class:`~ogmp.oracles.plan.ModePlan` a query solves: the Ξ_li demand (with
        this backend's look-ahead), the contact schedule and the frozen orientation (``feet_down``: as
        :meth:`query`)."""
        base = BaseState.coerce(state)
        flat = state if type(state) is np.ndarray and state.dtype == np.float64 else base.as_array()
        if (np.abs(flat) > _LIMIT_VECTOR).any():
            for fname, limit in QUERY_LIMITS.items():
                value = getattr(base, fname)
                if np.abs(value).max() > limit:
                    raise ValueError(
                        f"state.{fname}: {value.tolist()} exceeds the oracles' limit of {limit:g} per axis"
                    )
        clean = validate_params(mode, params, strict=self.strict)
        if horizon is not None and not (
            isinstance(horizon, int | np.integer) and not isinstance(horizon, bool) and 1 <= horizon <= MAX_HORIZON
        ):
            raise ValueError(
                f"horizon: must be a positive integer number of control steps (at most {MAX_HORIZON}), got {horizon!r}"
            )
        if terrain is not None and not callable(getattr(terrain, "height_at", None)):
            raise ValueError(f"terrain: must provide height_at(x), got {type(terrain).__name__}")
        return build_plan(
            self.robot,
            base,
            mode,
            clean,
            terrain,
            dt=self.dt,
            default_horizon=self.horizon,
            horizon=horizon,
            timing=self.timing,
            extra_steps=self.lookahead_steps,
            feet_down=bool(feet_down),
        )

    @abstractmethod
    def _solve(self, plan: ModePlan) -> Reference:
        """Turn a plan (demand, contact schedule, frozen orientation) into a reference."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(robot={self.robot.name!r}, dt={self.dt}, horizon={self.horizon})"
