"""Scenes: the biped on parkour tracks and dive platforms, as MuJoCo models of one size signature.

Every scene has the same geoms: the robot, a ground plane and ``max_boxes`` static terrain boxes.
A terrain only moves and resizes boxes (unused ones are parked far below the ground), so the models of
many worlds with different tracks or platforms share one size signature, as batched stepping
(:mod:`mujoco.rollout`) requires, and a new episode's terrain needs no recompilation.

* Parkour (:func:`track_boxes`): the ground plane lies at the pit depth; every flat or block element of
  the :class:`~ogmp.oracles.Track` is a box whose top is the element's height, a gap is the absence of
  a box. Flat run-outs extend the track before its start and after its end.
* Dive (:func:`platform_boxes`): the ground plane at 0 and one box, the platform, whose top is at the
  platform height and whose edge lies a given distance ahead of the start in the flip direction.

The terrain's surface equals :meth:`Track.height_at` (checked by ray casts in the tests).
"""

from __future__ import annotations

import copy
import os
import pathlib

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.models.robot import biped_mjcf_path
from ogmp.tasks.geometry import platform_boxes, track_boxes

Array = NDArray[np.float64]

__all__ = ["PARKED", "Scene", "platform_boxes", "track_boxes"]

#: centre height [m] of an unused terrain box
PARKED = -20.0


class Scene:
    """The biped with a ground plane and ``max_boxes`` terrain boxes.

    Parameters
    ----------
    max_boxes : int
        Terrain boxes available to a terrain (a 10 m track needs about 30).
    timestep : float
        Physics step [s].
    foot_geoms : tuple of str
        The robot's foot geoms; every other robot body gets a contact sensor for the terrain
        (``touch_<body>``, :attr:`touch_sensor_slice` of the sensor data), and the robot one sensor of
        its whole-body angular momentum about its centre of mass (:attr:`angular_momentum_slice`).
    robot_file : str or path, optional
        The robot's MJCF (default: the packaged biped); it must have the packaged biped's actuators,
        ``nominal`` keyframe and foot geoms.
    """

    def __init__(
        self,
        max_boxes: int = 48,
        timestep: float = 0.002,
        foot_geoms: tuple[str, ...] = ("L_foot", "R_foot"),
        robot_file: str | os.PathLike | None = None,
    ) -> None:
        if not (isinstance(max_boxes, int) and max_boxes >= 1):
            raise ValueError(f"max_boxes: must be a positive integer, got {max_boxes!r}")
        if not (np.isfinite(timestep) and timestep > 0):
            raise ValueError(f"timestep: must be a positive number of seconds, got {timestep!r}")
        path = biped_mjcf_path() if robot_file is None else pathlib.Path(robot_file)
        if not path.is_file():
            raise ValueError(f"robot_file: no MJCF file at {str(path)!r}")
        spec = mujoco.MjSpec.from_file(str(path))
        spec.option.timestep = timestep
        # the terrain boxes move after compilation, so the world body's precomputed bounding-volume
        # hierarchy would cull their contacts: collide with broad phase and narrow phase only
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE
        for i in range(max_boxes):
            box = spec.worldbody.add_geom()
            box.name = f"terrain_{i}"
            box.type = mujoco.mjtGeom.mjGEOM_BOX
            box.size = [0.5, 0.5, 0.5]
            box.pos = [0.0, 0.0, PARKED]
            box.contype = 1
            box.conaffinity = 1
            box.rgba = [0.62, 0.6, 0.55, 1.0]
        # contact sensors: one per robot body with collision geoms other than the feet, counting its
        # contacts with the terrain (every terrain geom belongs to the world body)
        touch_bodies = [
            body.name
            for body in spec.bodies
            if body.name != "world" and body.geoms and not any(g.name in foot_geoms for g in body.geoms)
        ]
        first_sensor = len(spec.sensors)
        for name in touch_bodies:
            spec.add_sensor(
                name=f"touch_{name}",
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                objname=name,
                reftype=mujoco.mjtObj.mjOBJ_BODY,
                refname="world",
                intprm=[1, 1, 1],  # data "found" (the number of contacts), reduce "mindist", num 1
            )
        # the whole body's angular momentum about its centre of mass (world frame): MuJoCo's subtree
        # angular momentum of the body that carries the free joint
        roots = [j.parent.name for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
        if len(roots) != 1:
            raise ValueError(f"robot_file: expected one free joint (the floating base), found {len(roots)}")
        spec.add_sensor(
            name="whole_body_angmom",
            type=mujoco.mjtSensor.mjSENS_SUBTREEANGMOM,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=roots[0],
        )
        self.template = spec.compile()
        self.touch_bodies = tuple(touch_bodies)
        adr = self.template.sensor_adr[first_sensor : first_sensor + len(touch_bodies)]
        if len(adr) and not np.array_equal(adr, adr[0] + np.arange(len(adr))):  # pragma: no cover
            raise RuntimeError("touch sensors are not contiguous in sensordata")
        #: the touch sensors' slice of ``sensordata``
        self.touch_sensor_slice = slice(int(adr[0]), int(adr[0]) + len(adr)) if len(adr) else slice(0, 0)
        momentum = int(self.template.sensor_adr[first_sensor + len(touch_bodies)])
        #: the whole-body angular momentum sensor's slice of ``sensordata`` (3 values [N·m·s], world frame)
        self.angular_momentum_slice = slice(momentum, momentum + 3)
        # the parked boxes would inflate the model's extent, which sets the renderer's clipping planes:
        # keep the robot's scale (near plane 3 cm, far plane 150 m)
        self.template.stat.extent = 3.0
        self.max_boxes = max_boxes
        self.floor_id = mujoco.mj_name2id(self.template, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        #: the ids of the robot's foot geoms (those of ``foot_geoms`` the robot has)
        self.foot_geom_ids = frozenset(
            i for name in foot_geoms if (i := mujoco.mj_name2id(self.template, mujoco.mjtObj.mjOBJ_GEOM, name)) >= 0
        )
        self.box_ids = np.array(
            [mujoco.mj_name2id(self.template, mujoco.mjtObj.mjOBJ_GEOM, f"terrain_{i}") for i in range(max_boxes)]
        )
        # terrain geoms move between episodes: their pose must be read from geom_pos, not assumed to
        # coincide with the world frame (MuJoCo's "same frame" shortcut)
        self.template.geom_sameframe[self.box_ids] = 0
        self.template.geom_sameframe[self.floor_id] = 0
        self._parked_pos = np.zeros((max_boxes, 3))
        self._parked_pos[:, 2] = PARKED
        self._parked_size = np.full((max_boxes, 3), 0.5)
        self._parked_aabb = np.zeros((max_boxes, 6))

    def model(self) -> mujoco.MjModel:
        """A fresh copy of the scene's model (every box parked, the ground plane at 0)."""
        return copy.deepcopy(self.template)

    def set_servo_gains(self, kp: float, kv: float) -> None:
        """Make every actuator of the template (and of the models copied from it afterwards) a position servo
        ``kp (q_target − q) − kv q̇`` [N·m], gains ``kp`` [N·m/rad] and ``kv`` [N·m·s/rad]."""
        self.template.actuator_gainprm[:, 0] = kp
        self.template.actuator_biasprm[:, 1] = -kp
        self.template.actuator_biasprm[:, 2] = -kv

    def set_terrain(self, model: mujoco.MjModel, boxes: ArrayLike, ground: float = 0.0) -> None:
        """Place ``boxes (k, 6)`` = ``[cx, cy, cz, hx, hy, hz]`` (centre and half-sizes, m) in ``model``
        and the ground plane at height ``ground``; the remaining boxes are parked."""
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 6)
        if len(boxes) > self.max_boxes:
            raise ValueError(f"boxes: {len(boxes)} terrain boxes exceed max_boxes={self.max_boxes}")
        if not np.isfinite(boxes).all() or (boxes[:, 3:] <= 0).any():
            raise ValueError("boxes: centres must be finite and half-sizes positive")
        k = len(boxes)
        pos, size = self._parked_pos.copy(), self._parked_size.copy()
        pos[:k] = boxes[:, :3]
        size[:k] = boxes[:, 3:]
        model.geom_pos[self.box_ids] = pos
        model.geom_size[self.box_ids] = size
        model.geom_rbound[self.box_ids] = np.sqrt((size * size).sum(axis=1))
        aabb = self._parked_aabb.copy()
        aabb[:, 3:] = size
        model.geom_aabb[self.box_ids] = aabb
        model.geom_pos[self.floor_id, 2] = ground
