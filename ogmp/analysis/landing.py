"""What a robot's legs can stop, and what a take-off gave it.

The drop test behind ``TaskConfig.landing_pose``: the robot is dropped upright onto flat ground at a
vertical speed, its PD targets held at one leg pose (the force profile's upright pose ``extension`` m over
standing: :meth:`~ogmp.envs.TaskCore.stance_joints`), and the lowest base height that follows is read. A
dive lands at 4-6 m/s; the paper's test env calls a base under 0.3 m a fall.

A flip's spin is its whole body's angular momentum, not its trunk's angular velocity (in flight the legs'
motion moves the trunk's rate, not the momentum): :func:`body_angular_momentum` reads it from MuJoCo,
:func:`reference_angular_momentum` is the SRB reference's own (its Pinocchio-derived inertia).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ogmp.envs.core import TaskCore
from ogmp.oracles import Reference

__all__ = ["body_angular_momentum", "drop_lowest_base", "reference_angular_momentum", "upright_leg_pose"]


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


def body_angular_momentum(core: TaskCore, world: int) -> np.ndarray:
    """World ``world``'s whole-body angular momentum ``(3,)`` [N·m·s] about its centre of mass, world
    frame, at the current state (``mujoco.mj_subtreeVel`` over the floating base's subtree)."""
    model, data = core.sim.models[world], core.sim.data(world)
    mujoco.mj_subtreeVel(model, data)
    return np.array(data.subtree_angmom[int(model.jnt_bodyid[0])], dtype=float)


def reference_angular_momentum(ref: Reference, core: TaskCore, sample: int) -> np.ndarray:
    """The SRB angular momentum ``(3,)`` [N·m·s] (world frame) of ``ref`` at ``sample``: its angular
    velocity through the robot's single-rigid-body inertia (:meth:`SRBModel.from_robot`), turned to the
    sample's orientation."""
    if not 0 <= sample <= ref.horizon:
        raise ValueError(f"sample: expected an int in [0, {ref.horizon}], got {sample!r}")
    return core.reference_angular_momentum(ref)[sample]
