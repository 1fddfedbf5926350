"""What a robot's body occupies and what its legs can push, derived from its file (as the SRB inertia is).

* :func:`body_envelope`: the collision geometry of the non-foot bodies at the nominal pose (Pinocchio's
  geometry model of the URDF/MJCF), as the corners of each geometry's bounding box in the base frame,
  their bounding box and sphere. A plan whose base pose puts any of those points below the terrain asks
  the robot's body to pass through it.
* :func:`joint_torque_limits` and :func:`foot_force_bounds`: the actuators' torque limits (MJCF
  actuator force ranges through their gears; URDF effort limits), and the vertical force each foot can
  press on the ground at a configuration before some joint of its leg saturates, through the foot's
  Jacobian (``τ = Jᵀ f``).
* :func:`force_profile` and :func:`landing_limit`: that bound over the legs' extension, and the fastest
  vertical touchdown (the highest drop) the legs can stop within their stroke without saturating.
* :func:`com_offset`: the CoM relative to the base at any configuration (the envelope of a bent-leg pose is
  taken from its own CoM).
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ogmp.models.robot import RobotModel

Array = NDArray[np.float64]

__all__ = [
    "BodyEnvelope",
    "ForceProfile",
    "body_envelope",
    "com_offset",
    "foot_force_bounds",
    "force_profile",
    "joint_torque_limits",
    "landing_limit",
    "leg_configuration",
]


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


def com_offset(robot: RobotModel, q: ArrayLike) -> Array:
    """The CoM minus the base origin (3,) [m], base-frame axes, at configuration ``q`` (Pinocchio order)."""
    model, _ = _geometry(robot)
    data = model.createData()
    q = np.asarray(q, dtype=float)
    if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
        raise ValueError(f"q: expected {model.nq} finite values (Pinocchio order), got shape {q.shape}")
    com = np.array(pin.centerOfMass(model, data, q))
    pin.framesForwardKinematics(model, data, q)
    base = data.oMi[1]
    return np.array(base.rotation).T @ (com - np.array(base.translation))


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


@dataclass(frozen=True)
class ForceProfile:
    """The vertical force bound of each foot over the leg's extension: ``offsets (m,)`` [m] the base's
    height above its nominal standing height (feet under their nominal points, the trunk level),
    ``bounds (m, n_feet)`` [N] the largest vertical force each foot can press there (the legs by inverse
    kinematics, then :func:`foot_force_bounds`), ``configurations (m, nq)`` those leg poses (Pinocchio
    order). Offsets run from the deepest crouch asked for up to the straightest leg the inverse kinematics
    reaches; beyond them the profile holds its end values."""

    offsets: Array
    bounds: Array
    configurations: Array

    def at(self, offset: ArrayLike) -> Array:
        """The bounds ``(..., n_feet)`` [N] at base offsets ``(...)`` [m] (linear between the tabulated ones)."""
        x = np.asarray(offset, dtype=float)
        return np.stack([np.interp(x, self.offsets, b) for b in self.bounds.T], axis=-1)

    def per_foot(self, offsets: ArrayLike) -> Array:
        """Each foot's bound [N] at its own leg's offset: ``offsets (..., n_feet)`` [m] → ``(..., n_feet)``."""
        x = np.asarray(offsets, dtype=float)
        return np.stack([np.interp(x[..., i], self.offsets, b) for i, b in enumerate(self.bounds.T)], axis=-1)


_PROFILES: dict[tuple, ForceProfile] = {}


def leg_configuration(robot: RobotModel, offset: float, *, q0: ArrayLike | None = None, tol: float = 1e-6
                      ) -> tuple[Array, float]:  # fmt: skip
    """The joint configuration (Pinocchio order) that raises the base by ``offset`` [m] above its nominal
    standing height with each foot frame at its nominal place and orientation (damped least squares on the
    feet's 6-D errors over the leg joints, from ``q0``, default the nominal pose). Returns it and the largest
    remaining foot position error [m] (large where the legs cannot reach)."""
    model, _ = _geometry(robot)
    data = model.createData()
    q_nom = np.asarray(robot.nominal_q, dtype=float)
    pin.framesForwardKinematics(model, data, q_nom)
    ids = [model.getFrameId(name) for name in robot.foot_names]
    targets = []
    for fid in ids:
        placement = data.oMf[fid].copy()
        placement.translation = placement.translation - np.array([0.0, 0.0, offset])
        targets.append(placement)
    q = (q_nom if q0 is None else np.asarray(q0, dtype=float)).copy()
    q[2] = q_nom[2]  # the base stays put; the feet move down in its frame
    error = np.inf
    for _ in range(100):
        pin.framesForwardKinematics(model, data, q)
        rows, jac = [], []
        for fid, target in zip(ids, targets, strict=True):
            err = pin.log6(data.oMf[fid].actInv(target)).vector
            rows.append(err)
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            jac.append(J[:, 6:])
        e = np.concatenate(rows)
        error = max(float(np.abs(r[:3]).max()) for r in rows)
        if error < tol:
            break
        J = np.vstack(jac)
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(len(e)), e)
        v = np.zeros(model.nv)
        v[6:] = dq
        q = pin.integrate(model, q, v)
        q = np.clip(q, model.lowerPositionLimit, model.upperPositionLimit) if np.isfinite(
            model.lowerPositionLimit[7:]).all() else q  # fmt: skip
    return q, error


def force_profile(robot: RobotModel, lowest: float = -0.2, step: float = 0.01, reach_tol: float = 2e-3) -> ForceProfile:
    """The :class:`ForceProfile` of ``robot`` from ``lowest`` [m] below standing up to the straightest leg
    reached within ``reach_tol`` [m] (derived once per robot file, foot frames and nominal pose)."""
    key = (robot.source, pathlib.Path(robot.source).stat().st_mtime_ns, robot.foot_names,
           np.asarray(robot.nominal_q).tobytes(), lowest, step)  # fmt: skip
    if key in _PROFILES:
        return _PROFILES[key]
    offsets, bounds, configurations = [], [], []
    for direction in (-1.0, 1.0):  # from standing down to the crouch, then up to the straight leg
        q = None
        for i in range(0 if direction < 0 else 1, 200):
            offset = direction * i * step
            if offset < lowest - 1e-9:
                break
            q, error = leg_configuration(robot, offset, q0=q)
            if error > reach_tol:
                break
            offsets.append(offset)
            bounds.append(foot_force_bounds(robot, q))
            configurations.append(q)
    order = np.argsort(offsets)
    profile = ForceProfile(np.array(offsets)[order], np.array(bounds)[order], np.array(configurations)[order])
    _PROFILES[key] = profile
    return profile


@dataclass(frozen=True)
class LandingLimit:
    """What the legs' stroke can stop: ``speed`` [m/s] the fastest vertical touchdown stopped between
    ``touchdown`` and ``lowest`` [m] (base offsets above the nominal standing height), ``drop`` [m] the
    height of a fall from rest that arrives at that speed (``speed² / 2 g``)."""

    speed: float
    drop: float
    touchdown: float
    lowest: float


def landing_limit(robot: RobotModel, lowest: float = -0.2, touchdown: float | None = None,
                  gravity: float = 9.81) -> LandingLimit:  # fmt: skip
    """The fastest vertical touchdown the legs can stop, by energy: ``½ m v² = ∫ (Σ_feet F(s) − m g) ds``
    from the touchdown extension down to ``lowest`` [m] below standing (default −0.2: the paper's test
    env calls a base 0.3 m over the terrain a fall, 0.2 m under the packaged biped's standing height), with
    ``F`` the :func:`force_profile` bound (the trunk level, both feet pressing). ``touchdown`` defaults to
    the straightest leg of the profile. An upper bound: any pitch or spin left at touchdown, or a force
    that does not stay at its bound through the stroke, stops less."""
    profile = force_profile(robot, lowest=min(lowest, -0.2))
    top = float(profile.offsets.max()) if touchdown is None else float(touchdown)
    if not (math.isfinite(lowest) and math.isfinite(top) and lowest < top):
        raise ValueError(f"lowest: must lie below the touchdown extension {top:.3f} m, got {lowest!r}")
    s = np.linspace(lowest, top, 401)
    net = profile.at(s).sum(axis=-1) - robot.mass * gravity
    energy = float(np.sum((net[1:] + net[:-1]) * np.diff(s)) / 2)  # trapezoidal ∫ (F − m g) ds [J]
    speed = math.sqrt(max(2.0 * energy / robot.mass, 0.0))
    return LandingLimit(speed=speed, drop=speed**2 / (2 * gravity), touchdown=top, lowest=float(lowest))
