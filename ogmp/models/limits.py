"""What a robot's body occupies and what its legs can push, derived from its file (as the SRB inertia is).

* :func:`body_envelope`: the collision geometry of the non-foot bodies at the nominal pose (Pinocchio's
  geometry model of the URDF/MJCF), as the corners of each geometry's bounding box in the base frame,
  their bounding box and sphere. A plan whose base pose puts any of those points below the terrain asks
  the robot's body to pass through it.
* :func:`joint_torque_limits` and :func:`foot_force_bounds`: the actuators' torque limits (MJCF
  actuator force ranges through their gears; URDF effort limits), and the vertical force each foot can
  press on the ground at a configuration before some joint of its leg saturates, through the foot's
  Jacobian (``τ = Jᵀ f``).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ogmp.models.robot import RobotModel

Array = NDArray[np.float64]

__all__ = ["BodyEnvelope", "body_envelope", "foot_force_bounds", "joint_torque_limits"]


@dataclass(frozen=True)
class BodyEnvelope:
    """The non-foot bodies around the base at the nominal pose, base frame [m].

    ``points (k, 3)``: points on every non-foot collision geometry's bounding box (its corners, edge
    midpoints and face centres: 26 per geometry, so that a terrain edge cannot pass between two
    corners unseen; ``names`` the geometries); ``lower``, ``upper`` (3,): their bounding box;
    ``radius``: the largest distance of a point from the base origin."""

    points: Array
    names: tuple[str, ...]
    lower: Array
    upper: Array
    radius: float

    def world_points(self, position: ArrayLike, rotation: ArrayLike) -> Array:
        """The envelope points in the world ``(..., k, 3)`` for base positions ``(..., 3)`` and rotation
        matrices ``(..., 3, 3)`` (body to world)."""
        p = np.asarray(position, dtype=float)
        R = np.asarray(rotation, dtype=float)
        return p[..., None, :] + np.einsum("...ij,kj->...ki", R, self.points)


def _geometry(robot: RobotModel) -> tuple[Any, Any]:
    path = pathlib.Path(robot.source)
    if path.suffix.lower() == ".urdf":
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        geometry = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=[str(path.parent)])
    elif path.suffix.lower() == ".xml":
        model = pin.buildModelFromMJCF(str(path))
        geometry = pin.buildGeomFromMJCF(model, str(path), pin.GeometryType.COLLISION)
    else:
        raise ValueError(f"robot.source: expected a .urdf or .xml file, got {str(path)!r}")
    return model, geometry


_ENVELOPES: dict[tuple, BodyEnvelope] = {}


def body_envelope(robot: RobotModel, q: ArrayLike | None = None) -> BodyEnvelope:
    """The non-foot bodies' envelope of ``robot`` at ``q`` (Pinocchio order; default its nominal pose).

    Geometries attached to the world (a floor) and to the joints that carry the foot frames are left out.
    Derived once per robot file (and its modification time), foot frames and pose, then shared (the
    envelope is immutable).
    """
    q = np.asarray(robot.nominal_q if q is None else q, dtype=float)
    key = (robot.source, pathlib.Path(robot.source).stat().st_mtime_ns, robot.foot_names, q.tobytes())
    if key not in _ENVELOPES:
        _ENVELOPES[key] = _derive_envelope(robot, q)
    return _ENVELOPES[key]


def _derive_envelope(robot: RobotModel, q: Array) -> BodyEnvelope:
    model, geometry = _geometry(robot)
    if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q: expected {model.nq} finite values (Pinocchio order), got shape {q.shape}")
    data = model.createData()
    geometry_data = pin.GeometryData(geometry)
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geometry, geometry_data, q)
    base = data.oMi[1]
    R_base, p_base = np.array(base.rotation), np.array(base.translation)
    foot_joints = {model.frames[model.getFrameId(name)].parentJoint for name in robot.foot_names}
    grid = [0.0, 0.5, 1.0]
    corners = np.array([[i, j, k] for i in grid for j in grid for k in grid if 0.5 not in (i, j, k) or
                        (i, j, k).count(0.5) < 3], dtype=float)  # fmt: skip
    points, names = [], []
    for index, obj in enumerate(geometry.geometryObjects):
        if obj.parentJoint == 0 or obj.parentJoint in foot_joints:
            continue
        shape = obj.geometry
        shape.computeLocalAABB()
        lo, hi = np.array(shape.aabb_local.min_), np.array(shape.aabb_local.max_)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            continue  # an unbounded shape (a plane) is no body
        placement = geometry_data.oMg[index]
        local = lo + corners * (hi - lo)  # (26, 3) in the geometry frame
        world = local @ np.array(placement.rotation).T + np.array(placement.translation)
        points.append((world - p_base) @ R_base)  # base frame
        names.append(obj.name)
    if not points:
        raise ValueError(f"robot: {robot.name!r} has no non-foot collision geometry in {robot.source!r}")
    pts = np.concatenate(points)
    pts.flags.writeable = False
    lower, upper = pts.min(axis=0), pts.max(axis=0)
    lower.flags.writeable = upper.flags.writeable = False
    return BodyEnvelope(
        points=pts,
        names=tuple(names),
        lower=lower,
        upper=upper,
        radius=float(np.linalg.norm(pts, axis=1).max()),
    )


def joint_torque_limits(robot: RobotModel) -> Array:
    """The torque limit [N·m] of every actuated joint ``(nv − 6,)``, Pinocchio joint order: an MJCF's
    actuator force ranges times their gears (read by MuJoCo), a URDF's effort limits; ``inf`` where the
    file gives none."""
    path = pathlib.Path(robot.source)
    model, _ = _geometry(robot)
    limits = np.array(model.effortLimit[6:], dtype=float)
    if path.suffix.lower() == ".xml":
        import mujoco

        mj = mujoco.MjModel.from_xml_path(str(path))
        limits = np.full(model.nv - 6, np.inf)
        for a in range(mj.nu):
            if mj.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or not mj.actuator_forcelimited[a]:
                continue
            joint = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, int(mj.actuator_trnid[a, 0]))
            if not model.existJointName(joint):
                continue
            v = model.joints[model.getJointId(joint)].idx_v - 6
            torque = float(np.abs(mj.actuator_forcerange[a]).max() * abs(mj.actuator_gear[a, 0]))
            limits[v] = min(limits[v], torque) if np.isfinite(limits[v]) else torque
    return limits


def foot_force_bounds(robot: RobotModel, q: ArrayLike | None = None) -> Array:
    """The largest vertical force [N] each foot ``(n_feet,)`` can press on the ground at ``q`` (default the
    nominal pose) before a joint of its leg reaches its torque limit (``τ_j = J_z,j f_z``, the foot
    frame's Jacobian in world-aligned axes)."""
    model, _ = _geometry(robot)
    q = np.asarray(robot.nominal_q if q is None else q, dtype=float)
    data = model.createData()
    limits = joint_torque_limits(robot)
    bounds = []
    for name in robot.foot_names:
        J = pin.computeFrameJacobian(model, data, q, model.getFrameId(name), pin.LOCAL_WORLD_ALIGNED)
        jz = np.abs(np.array(J)[2, 6:])
        acting = jz > 1e-9
        bounds.append(float(np.min(limits[acting] / jz[acting])) if acting.any() else float("inf"))
    return np.array(bounds)
