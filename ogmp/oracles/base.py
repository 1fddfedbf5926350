"""The oracle interface: a base state in, a :class:`Reference` out.

Every backend (``LinearOracle``, ``LQROracle``, ``PreviewOracle``, ``MPCOracle``, or a user's class)
derives from :class:`Oracle` and implements :meth:`Oracle._solve` on a validated
:class:`~ogmp.oracles.plan.ModePlan`; input checking, planning and packaging are shared here.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.models.robot import RobotModel, load_biped
from ogmp.models.srb import SRBModel
from ogmp.oracles import kernels
from ogmp.oracles.modes import ModeCommand, validate_params
from ogmp.oracles.plan import ModePlan, ModeTiming, build_plan
from ogmp.oracles.terrain import Terrain
from ogmp.rotations import quat_normalize, quat_rotate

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


class OracleWarning(RuntimeWarning):
    """An oracle degraded gracefully (a solver failed, a fallback was used)."""


@dataclass(frozen=True)
class BaseState:
    """Floating-base state of the robot, world frame.

    ``position (3,)`` base origin [m]; ``quaternion (4,)`` (w, x, y, z) body to world;
    ``linear_velocity (3,)`` of the base origin [m/s]; ``angular_velocity (3,)`` [rad/s], world axes.
    As a flat array: ``[position, quaternion, linear_velocity, angular_velocity]`` (13,).
    """

    position: Array
    quaternion: Array
    linear_velocity: Array
    angular_velocity: Array

    FIELDS: ClassVar[tuple[tuple[str, int], ...]] = (
        ("position", 3),
        ("quaternion", 4),
        ("linear_velocity", 3),
        ("angular_velocity", 3),
    )

    @classmethod
    def coerce(cls, state: BaseState | ArrayLike, name: str = "state") -> BaseState:
        """Validate a ``BaseState`` or flat ``(13,)`` array; ``ValueError`` names the bad field and value."""
        if isinstance(state, BaseState):
            parts = [np.asarray(getattr(state, f), dtype=float) for f, _ in cls.FIELDS]
        else:
            try:
                flat = np.asarray(state, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{name}: expected a BaseState or an array of shape (13,), got {state!r}") from None
            if flat.shape != (13,):
                raise ValueError(
                    f"{name}: expected shape (13,) = [position 3, quaternion 4 (w,x,y,z), linear_velocity 3, "
                    f"angular_velocity 3], got shape {flat.shape}"
                )
            w, x, y, z = flat[3:7].tolist()
            norm2 = w * w + x * x + y * y + z * z  # Python floats: overflow gives inf, no warning
            if 1e-18 < norm2 < 1e300 and np.isfinite(flat).all():  # fast path
                return cls(flat[0:3], flat[3:7] / math.sqrt(norm2), flat[7:10], flat[10:13])
            parts = [flat[0:3], flat[3:7], flat[7:10], flat[10:13]]
        for (fname, size), value in zip(cls.FIELDS, parts, strict=True):
            if value.shape != (size,):
                raise ValueError(f"{name}.{fname}: expected shape ({size},), got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name}.{fname}: must be finite, got {value.tolist()}")
        if np.abs(parts[1]).max() < 1e-9:
            raise ValueError(f"{name}.quaternion: zero-norm quaternion {parts[1].tolist()}")
        return cls(parts[0], quat_normalize(parts[1]), parts[2], parts[3])

    @classmethod
    def from_mujoco(cls, qpos: ArrayLike, qvel: ArrayLike) -> BaseState:
        """From MuJoCo free-joint coordinates (``qvel[3:6]`` is the body-frame angular velocity)."""
        qpos = np.asarray(qpos, dtype=float)
        qvel = np.asarray(qvel, dtype=float)
        quat = quat_normalize(qpos[3:7])
        return cls.coerce(cls(qpos[:3], quat, qvel[:3], quat_rotate(quat, qvel[3:6])))

    def as_array(self) -> Array:
        return np.concatenate([self.position, self.quaternion, self.linear_velocity, self.angular_velocity])


@dataclass
class Reference:
    """A reference trajectory: ``n + 1`` samples at the control period ``dt``, sample 0 = the query state.

    Arrays (world frame unless stated):

    ==================  ======================  ==================================================
    field               shape                   meaning
    ==================  ======================  ==================================================
    ``t``               (n+1,)                  time since the query [s], ``t[k] = k dt``
    ``position``        (n+1, 3)                base origin [m]
    ``quaternion``      (n+1, 4)                base orientation (w, x, y, z)
    ``linear_velocity`` (n+1, 3)                base origin velocity [m/s]
    ``angular_velocity``(n+1, 3)                [rad/s]
    ``com_position``    (n+1, 3)                SRB centre of mass [m]
    ``com_velocity``    (n+1, 3)                [m/s]
    ``rotation_vector`` (n+1, 3)                rotation since sample 0, unwrapped (can exceed π) [rad]
    ``contact``         (n+1, n_feet) bool      planned contact of each foot at ``t[k]``
    ``foot_positions``  (n+1, n_feet, 3)        planned foot points [m]
    ``phase``           (n+1,)                  mode phase in [0, 1] (the clock)
    ``foot_forces``     (n, n_feet, 3) or None  planned forces [N] held over ``[t[k], t[k+1])``
    ``foot_moments``    (n, n_feet, 3) or None  planned foot moments τ_i [N·m] (not the auxiliary τ̄)
    ==================  ======================  ==================================================

    ``mode`` is the executed :class:`~ogmp.oracles.modes.ModeCommand`, ``oracle`` the backend name and
    ``info`` backend diagnostics (solver status, iterations, query time).
    """

    t: Array
    dt: float
    position: Array
    quaternion: Array
    linear_velocity: Array
    angular_velocity: Array
    com_position: Array
    com_velocity: Array
    rotation_vector: Array
    contact: NDArray[np.bool_]
    foot_positions: Array
    phase: Array
    mode: ModeCommand
    oracle: str
    foot_forces: Array | None = None
    foot_moments: Array | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def horizon(self) -> int:
        """Number of control steps ``n``."""
        return len(self.t) - 1

    def __len__(self) -> int:
        return len(self.t)

    def states(self) -> Array:
        """Flat base states ``(n+1, 13)`` as :meth:`BaseState.as_array` orders them."""
        return np.concatenate([self.position, self.quaternion, self.linear_velocity, self.angular_velocity], axis=1)

    def state(self, k: int) -> BaseState:
        return BaseState(self.position[k], self.quaternion[k], self.linear_velocity[k], self.angular_velocity[k])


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
    ) -> Reference:
        """Reference for ``mode`` with ``params`` from ``state`` over ``horizon`` control steps.

        Raises ``ValueError`` (naming field and value) for a NaN, wrong-shape or implausible state
        (:data:`QUERY_LIMITS`), an unknown mode, bad parameters, out-of-domain parameters when
        ``strict``, a terrain without finite heights, and a backend whose reference is not finite.
        """
        start = time.perf_counter()
        ref = self._solve(self.plan(state, mode, params, terrain, horizon=horizon))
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
    ) -> list[Reference]:
        """References for many start states ``(B, 13)`` with one mode and parameter set.

        The default answers one state after another; a backend that can solve many plans at once
        overrides :meth:`_solve_many`.
        """
        states = np.asarray(states, dtype=float)
        if states.ndim != 2 or states.shape[1] != 13:
            raise ValueError(f"states: expected shape (B, 13), got {states.shape}")
        start = time.perf_counter()
        plans = [self.plan(s, mode, params, terrain, horizon=horizon) for s in states]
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
    ) -> ModePlan:
        """The validated :class:`~ogmp.oracles.plan.ModePlan` a query solves: the Ξ_li demand (with
        this backend's look-ahead), the contact schedule and the frozen orientation."""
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
        )

    @abstractmethod
    def _solve(self, plan: ModePlan) -> Reference:
        """Turn a plan (demand, contact schedule, frozen orientation) into a reference."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(robot={self.robot.name!r}, dt={self.dt}, horizon={self.horizon})"
