"""Is the simulation converged for a robot? The standing check.

A robot held at its nominal pose by its joint servos should stand still on flat ground. At too large a
physics step for its lightest joints (the packaged biped's ankle has 0.4 g·m² of effective inertia
without armature) the servos chatter instead: the robot rocks and walks. :func:`standing_still` runs the
plain MuJoCo model (no task, no oracle) at a given step, so that the envs' step can be compared with a
converged one (the paper's 0.5 ms)::

    >>> at_env_step = standing_still()                       # doctest: +SKIP
    >>> converged = standing_still(timestep=0.0005)          # doctest: +SKIP
    >>> at_env_step.pitch_range_deg, converged.pitch_range_deg   # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import math
import os

import mujoco
import numpy as np

from ogmp.envs import Scene, TaskConfig

__all__ = ["Standing", "standing_still"]


@dataclasses.dataclass(frozen=True)
class Standing:
    """What the robot did standing: ``base_position (3,)`` [m, world] at the end; the trunk's pitch over
    the last second, its range (max − min) and mean [deg]; the ``timestep`` [s] it ran at."""

    base_position: np.ndarray
    pitch_range_deg: float
    pitch_mean_deg: float
    timestep: float


def standing_still(
    robot_file: str | os.PathLike | None = None,
    *,
    timestep: float | None = None,
    kp: float | None = None,
    kv: float | None = None,
    seconds: float = 3.0,
) -> Standing:
    """Stand the robot of ``robot_file`` (default: the packaged biped) at its ``nominal`` keyframe on flat
    ground for ``seconds`` [s] of MuJoCo at ``timestep`` [s], its position servos at gains ``kp``
    [N·m/rad] and ``kv`` [N·m·s/rad] holding the keyframe's joint pose (``None``: the envs' defaults,
    :class:`~ogmp.envs.TaskConfig`'s)."""
    envs = TaskConfig.dive()
    timestep = envs.timestep if timestep is None else timestep
    kp = envs.kp if kp is None else kp
    kv = envs.kv if kv is None else kv
    for name, value in (("timestep", timestep), ("kp", kp), ("seconds", seconds)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be a positive finite number, got {value!r}")
    if not (isinstance(kv, int | float) and math.isfinite(kv) and kv >= 0):
        raise ValueError(f"kv: must be a non-negative finite number, got {kv!r}")
    if seconds < 1.0 + timestep:
        raise ValueError(f"seconds: must exceed the last second that is measured, got {seconds!r}")
    scene = Scene(max_boxes=1, timestep=timestep, robot_file=robot_file)
    scene.set_servo_gains(kp, kv)
    model = scene.model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nominal").id)
    data.ctrl[:] = data.qpos[7:]
    steps = round(seconds / timestep)
    last = steps - round(1.0 / timestep)
    base = int(model.jnt_bodyid[0])
    pitch = []
    for k in range(steps):
        mujoco.mj_step(model, data)
        if k >= last:
            rotation = data.xmat[base].reshape(3, 3)
            pitch.append(math.degrees(math.atan2(rotation[0, 2], rotation[2, 2])))
    pitch_deg = np.array(pitch)
    return Standing(
        base_position=data.qpos[:3].copy(),
        pitch_range_deg=float(np.ptp(pitch_deg)),
        pitch_mean_deg=float(pitch_deg.mean()),
        timestep=float(timestep),
    )
