"""Kinematic replay of a reference in its task's scene: which non-foot bodies would touch the terrain.

The base is put at each reference sample's pose (position and orientation), the joints at the robot's
nominal pose (or a given one), and MuJoCo's contact sensors of the scene (one per non-foot body, against
the terrain) are read. A reference whose samples put the body inside the platform, a block or the ground
asks the robot for the impossible; counting those samples, in flight above all, measures it.

>>> report = replay_reference(ref, "dive", Platform(1.4, "back"))      # doctest: +SKIP
>>> report.flight_contacts, report.flight_samples                      # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.envs.scene import Scene
from ogmp.oracles import Reference, Track, select_mode
from ogmp.tasks import get_task

__all__ = ["ReplayReport", "replay_reference", "replay_track_queries"]


@dataclass
class ReplayReport:
    """Per reference sample ``(n+1,)``: ``contact`` (a non-foot body touches the terrain), ``flight`` (the
    reference plans no foot in contact), ``bodies`` (the touching bodies' names)."""

    contact: NDArray[np.bool_]
    flight: NDArray[np.bool_]
    bodies: list[tuple[str, ...]]

    @property
    def contacts(self) -> int:
        """Samples with a non-foot body in contact with the terrain."""
        return int(self.contact.sum())

    @property
    def flight_samples(self) -> int:
        return int(self.flight.sum())

    @property
    def flight_contacts(self) -> int:
        """Flight samples with a non-foot body in contact with the terrain."""
        return int((self.contact & self.flight).sum())


def replay_reference(
    reference: Reference,
    task: str,
    variant: Any,
    *,
    config: TaskConfig | None = None,
    joints: ArrayLike | None = None,
) -> ReplayReport:
    """Replay ``reference`` kinematically in the scene of ``task``'s ``variant`` (a track, a platform).

    ``joints`` [rad] poses the legs: ``(nu,)`` at every sample or ``(n+1, nu)`` per sample (e.g. a policy
    env's reference leg pose, :meth:`TaskCore.reference_joints`); default the nominal pose. ``config`` gives
    the scene's settings (default the task's training configuration)."""
    spec = get_task(task)
    config = config if config is not None else TaskConfig.for_task(task)
    scene = Scene(max_boxes=spec.max_boxes, timestep=config.timestep)
    model = scene.model()
    scene.set_terrain(model, *spec.scene_boxes(variant, config))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nominal").id)
    qpos = data.qpos.copy()
    n1, nj = len(reference.t), model.nq - 7
    poses = np.broadcast_to(qpos[7:], (n1, nj))
    if joints is not None:
        pose = np.asarray(joints, dtype=float)
        if pose.shape not in ((nj,), (n1, nj)) or not np.isfinite(pose).all():
            raise ValueError(
                f"joints: expected {nj} finite joint angles [rad], or {n1} rows of them (one per sample), "
                f"got shape {pose.shape}"
            )
        poses = np.broadcast_to(pose, (n1, nj))
    touch = scene.touch_sensor_slice
    contact, bodies = [], []
    for k in range(n1):
        data.qpos[:] = qpos
        data.qpos[7:] = poses[k]
        data.qpos[0:3] = reference.position[k]
        data.qpos[3:7] = reference.quaternion[k]
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        found = data.sensordata[touch] > 0
        contact.append(bool(found.any()))
        bodies.append(tuple(name for name, hit in zip(scene.touch_bodies, found, strict=True) if hit))
    flight = ~np.asarray(reference.contact, dtype=bool).any(axis=1)
    return ReplayReport(np.array(contact), flight, bodies)


def replay_track_queries(
    oracle: Any, tracks: int, *, seed: int = 0, length: float = 3.0, queries: int = 12, leg_pose: str = "nominal"
) -> dict[str, tuple[int, int, int, int]]:
    """Chain ``oracle``'s queries along ``tracks`` seeded random parkour tracks (``length`` m; each query
    from the previous reference's end state, the mode from :func:`ogmp.oracles.select_mode`, at most
    ``queries`` per track) and replay every reference in the parkour scene, the legs at the nominal pose
    (``leg_pose`` "nominal") or at the leg pose a policy env with ``action_offset`` "reference" gives the
    reference (``leg_pose`` "reference": :meth:`TaskCore.reference_joints`, the stance legs bent to the
    planned CoM height). Per mode: (samples with a non-foot body in contact, samples, flight samples in
    contact, flight samples)."""
    if leg_pose not in ("nominal", "reference"):
        raise ValueError(f"leg_pose: expected 'nominal' or 'reference', got {leg_pose!r}")
    core = None
    if leg_pose == "reference":
        core = TaskCore(TaskConfig(task="parkour", action_offset="reference"), 1)
    rng = np.random.default_rng(seed)
    counts: dict[str, list[int]] = {}
    com_x = float(oracle.robot.com_offset_base[0])
    for _ in range(tracks):
        track = Track.random(rng, length)
        state = get_task("parkour").start_state(oracle.robot, "pace", {})
        for _ in range(queries):
            mode, params = select_mode(track, state[0] + com_x)
            ref = oracle.query(state, mode, params, terrain=track)
            joints = None if core is None else core.reference_joints(ref, 0)
            report = replay_reference(ref, "parkour", track, joints=joints)
            c = counts.setdefault(mode, [0, 0, 0, 0])
            c[0] += report.contacts
            c[1] += len(report.contact)
            c[2] += report.flight_contacts
            c[3] += report.flight_samples
            state = ref.states()[-1]
            if state[0] > track.edges[-1]:
                break
    return {mode: (c[0], c[1], c[2], c[3]) for mode, c in counts.items()}
