"""What a robot's legs can stop: the drop test behind ``TaskConfig.landing_pose``.

The robot is dropped upright onto flat ground at a vertical speed, its PD targets held at one leg pose
(the force profile's upright pose ``extension`` m over standing: :meth:`~ogmp.envs.TaskCore.stance_joints`),
and the lowest base height that follows is read. A dive lands at 4-6 m/s; the paper's test env calls a
base under 0.3 m a fall.
"""

from __future__ import annotations

import math

import numpy as np

from ogmp.envs.core import TaskCore

__all__ = ["drop_lowest_base", "upright_leg_pose"]


def upright_leg_pose(core: TaskCore, extension: float) -> np.ndarray:
    """Joint positions ``(nu,)`` [rad] of the force profile's upright pose ``extension`` [m] over standing
    (clamped to the tabulated range; its largest offset is the straightest leg)."""
    if not math.isfinite(extension):
        raise ValueError(f"extension: must be a finite offset [m], got {extension!r}")
    return core.stance_joints(float(extension))


def drop_lowest_base(core: TaskCore, joints: np.ndarray, speed: float, steps: int = 25, world: int = 0) -> float:
    """Drop ``world`` of ``core`` upright, 2 m behind the origin (over the ground of the dive's scene or
    a flat track), its soles 5 mm over the ground, at ``speed`` [m/s] down, the PD targets held at
    ``joints (nu,)``; the lowest base height [m] over ``steps`` control steps."""
    joints = np.asarray(joints, dtype=float)
    if joints.shape != (core.sim.nu,) or not np.all(np.isfinite(joints)):
        raise ValueError(f"joints: expected {core.sim.nu} finite joint targets, got shape {joints.shape}")
    if not (math.isfinite(speed) and speed >= 0):
        raise ValueError(f"speed: must be a non-negative speed [m/s], got {speed!r}")
    qpos = core.nominal_q.copy()
    qpos[:7] = [-2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    qpos[7:] = joints
    core.sim.reset(world, qpos=qpos, qvel=np.zeros(core.sim.nv))
    data = core.sim.data(world)
    soles = min(data.site_xpos[data.model.site(name).id][2] for name in core.robot.foot_names)
    qpos[2] = -soles + 0.005
    qvel = np.zeros(core.sim.nv)
    qvel[2] = -speed
    core.sim.reset(world, qpos=qpos, qvel=qvel)
    targets = np.tile(joints, (core.n_worlds, 1))
    lowest = math.inf
    for _ in range(steps):
        core.sim.step(targets)
        lowest = min(lowest, float(core.sim.state[world, core.sim.qpos_columns][2]))
    return lowest
