"""What oracles take and give: :class:`BaseState` (a floating-base state) and :class:`Reference` (a
reference trajectory), and the :class:`OracleWarning` of a graceful degradation."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.oracles.modes import ModeCommand
from ogmp.rotations import quat_normalize, quat_rotate

Array = NDArray[np.float64]

__all__ = ["BaseState", "OracleWarning", "Reference"]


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

    def takeoff_sample(self) -> int | None:
        """The first sample with no foot in planned contact (a flip's or hop's first flight sample), or
        ``None`` if the reference never leaves the ground."""
        airborne = np.flatnonzero(~self.contact.any(axis=1))
        return int(airborne[0]) if len(airborne) else None

    def touchdown_sample(self) -> int | None:
        """The sample after the reference's last flight sample (a flip's first landing-contact sample), or
        ``None`` if it never flies or ends in flight."""
        airborne = np.flatnonzero(~self.contact.any(axis=1))
        if not len(airborne) or airborne[-1] == len(self.t) - 1:
            return None
        return int(airborne[-1]) + 1

    def states(self) -> Array:
        """Flat base states ``(n+1, 13)`` as :meth:`BaseState.as_array` orders them."""
        return np.concatenate([self.position, self.quaternion, self.linear_velocity, self.angular_velocity], axis=1)

    def state(self, k: int) -> BaseState:
        return BaseState(self.position[k], self.quaternion[k], self.linear_velocity[k], self.angular_velocity[k])
