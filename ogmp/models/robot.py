"""Rigid-body summary of a floating-base robot, computed with Pinocchio.

:class:`RobotModel` loads any floating-base URDF or MJCF file and reduces it to the numbers the
single-rigid-body (SRB) oracles need: total mass, composite inertia about the centre of mass (CoM),
the CoM offset from the base, the foot positions and the nominal heights. Every quantity is derived
from the model file, never typed in by hand, so swapping the robot swaps the oracle's model.

Conventions
-----------
* Units: metres, kilograms, seconds, radians.
* "World" is Pinocchio's/MuJoCo's inertial frame, z up.
* "Base frame" is the frame of the floating-base (free-flyer) joint, i.e. the trunk/pelvis frame.
  All vectors and the inertia tensor stored in :class:`RobotModel` use base-frame *axes*.
* Configuration vectors are in Pinocchio order: ``[x, y, z, qx, qy, qz, qw, joints...]``
  (MuJoCo stores the quaternion as ``w, x, y, z``).
"""

from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

__all__ = ["RobotModel", "biped_mjcf_path", "load_biped", "scaled_variant"]

_ASSETS = pathlib.Path(__file__).resolve().parent / "assets"

#: Froude-number leg length of the packaged biped used by the OGMP paper (m).
BIPED_LEG_LENGTH = 0.459


def biped_mjcf_path() -> pathlib.Path:
    """Path of the packaged 16-DoF biped MJCF (``ogmp/models/assets/biped.xml``).

    Returns
    -------
    pathlib.Path
        Absolute path of the self-contained MJCF file (loads in MuJoCo and Pinocchio).
    """
    return _ASSETS / "biped.xml"


def _build_pinocchio_model(path: pathlib.Path) -> pin.Model:
    """Parse ``path`` with Pinocchio and check that its root is a free-flyer."""
    suffix = path.suffix.lower()
    if suffix == ".xml":
        # A <freejoint> (or joint type="free") becomes Pinocchio's JointModelFreeFlyer.
        model = pin.buildModelFromMJCF(str(path))
    elif suffix == ".urdf":
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    else:
        raise ValueError(
            f"path: unknown model file extension {path.suffix!r} for {str(path)!r}; expected '.xml' (MJCF) or '.urdf'"
        )
    root = model.joints[1].shortname() if model.njoints > 1 else "none"
    if root != "JointModelFreeFlyer":
        raise ValueError(
            f"path: model {str(path)!r} has no floating base (first joint is {root!r}, expected a "
            "free-flyer; add <freejoint/> to the root body of the MJCF). Without it the base link's "
            "mass merges into the fixed world body and would silently vanish from the total mass, "
            "CoM and composite inertia."
        )
    return model


def _keyframe_from_xml(path: pathlib.Path, keyframe: str, nq: int) -> np.ndarray | None:
    """Read ``<key name=keyframe qpos=...>`` from an MJCF, converted to Pinocchio order.

    Only used when Pinocchio's parser did not load the keyframe itself. The joint order of a
    model made of one free joint followed by hinges/slides is the same in MuJoCo and Pinocchio
    (depth-first); only the free joint's quaternion order differs (w,x,y,z -> x,y,z,w).
    """
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return None
    for key in root.iter("key"):
        if key.get("name") != keyframe or key.get("qpos") is None:
            continue
        qpos = np.array([float(v) for v in key.get("qpos", "").split()], dtype=float)
        if qpos.shape != (nq,):
            raise ValueError(
                f"keyframe: <key name={keyframe!r}> in {str(path)!r} has {qpos.size} qpos entries, "
                f"the Pinocchio model has nq = {nq}"
            )
        q = qpos.copy()
        q[3:7] = qpos[[4, 5, 6, 3]]
        return q
    return None


def _nominal_configuration(
    model: pin.Model, path: pathlib.Path, nominal_q: Sequence[float] | np.ndarray | None, keyframe: str | None
) -> np.ndarray:
    """Pick and validate the nominal configuration (Pinocchio order, unit base quaternion)."""
    if nominal_q is not None:
        q = np.array(nominal_q, dtype=float)
        if q.shape != (model.nq,):
            raise ValueError(
                f"nominal_q: expected shape ({model.nq},) in Pinocchio order [x, y, z, qx, qy, qz, qw, "
                f"joints...], got shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise ValueError(f"nominal_q: entries must be finite, got {q.tolist()}")
    else:
        q = None
        if keyframe is not None:
            refs = model.referenceConfigurations
            if keyframe in refs:
                # Pinocchio's MJCF parser stores <key> qpos already in its own quaternion order.
                q = np.array(refs[keyframe], dtype=float)
            elif path.suffix.lower() == ".xml":
                q = _keyframe_from_xml(path, keyframe, model.nq)
        if q is None:
            q = np.array(pin.neutral(model), dtype=float)
    quat_norm = float(np.linalg.norm(q[3:7]))
    if not quat_norm > 1e-9:
        raise ValueError(f"nominal_q: base quaternion q[3:7] = {q[3:7].tolist()} has zero norm")
    q[3:7] /= quat_norm
    return q


def _joint_chain(model: pin.Model, joint_id: int) -> list[int]:
    """Joint ids from ``joint_id`` up to (excluding) the universe, leaf first."""
    chain = []
    while joint_id > 0:
        chain.append(joint_id)
        joint_id = model.parents[joint_id]
    return chain


def _straight_leg_length(model: pin.Model, frame_id: int) -> float:
    """Straight-leg length: sum of segment lengths from the hip-pitch joint down to the foot frame.

    The hip-pitch joint is the joint of the foot's chain whose name contains ``"hip_pitch"``; if no
    joint is named so, it is the third actuated joint below the floating base (yaw, roll, pitch
    convention), or the first one for legs with fewer than three joints.
    """
    frame = model.frames[frame_id]
    chain = _joint_chain(model, frame.parentJoint)  # leaf ... root (free-flyer last)
    leg = [j for j in chain if j != 1]  # drop the floating base
    if not leg:
        raise ValueError(f"foot_frames: frame {frame.name!r} is attached to the floating base, not to a leg")
    named = [j for j in leg if "hip_pitch" in model.names[j]]
    top_down = leg[::-1]
    hip = named[0] if named else top_down[min(2, len(top_down) - 1)]
    length = float(np.linalg.norm(frame.placement.translation))
    j = frame.parentJoint
    while j != hip:
        length += float(np.linalg.norm(model.jointPlacements[j].translation))
        j = model.parents[j]
    return length


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RobotModel:
    """Mass properties and nominal geometry of a floating-base robot.

    Built by :meth:`from_file` with Pinocchio; all arrays are read-only copies.

    Attributes
    ----------
    name : str
        Model name (from the file, or the one given).
    source : str
        Path of the URDF/MJCF file it was built from.
    mass : float
        Total mass (kg), the sum over all bodies including the base.
    inertia_com : numpy.ndarray, shape (3, 3)
        Composite (whole-body, locked-joint) rotational inertia about the CoM (kg m²), expressed in
        base-frame axes, at ``nominal_q``. Symmetric positive definite.
    com_offset_base : numpy.ndarray, shape (3,)
        CoM position minus base origin (m), base-frame axes, at ``nominal_q``.
    foot_names : tuple of str
        Names of the foot frames (Pinocchio frames; MJCF sites become frames), in order.
    foot_offsets_com : numpy.ndarray, shape (n_feet, 3)
        Foot frame positions minus the CoM (m), base-frame axes, at ``nominal_q``; row ``i`` is
        ``foot_names[i]``.
    nominal_base_height : float
        Height (world z) of the base origin above the lowest foot frame at ``nominal_q`` (m).
    nominal_com_height : float
        Height (world z) of the CoM above the lowest foot frame at ``nominal_q`` (m).
    leg_length : float
        Leg length for the Froude number (m): the value given, else the straight-leg length
        (sum of joint-to-joint segment lengths from the hip-pitch joint down to the foot frame,
        averaged over the feet).
    foot_half_length : float
        Half the length of a line foot along its x axis (m): how far toe and heel reach from the
        foot frame.
    foot_half_width : float
        Half the width of the foot across its x axis (m); it bounds the moment a foot can carry
        about its own length axis (0 for an ideal line foot).
    nominal_q : numpy.ndarray, shape (nq,)
        The nominal configuration used, Pinocchio order ``[x, y, z, qx, qy, qz, qw, joints...]``.
    """

    name: str
    source: str
    mass: float
    inertia_com: np.ndarray
    com_offset_base: np.ndarray
    foot_names: tuple[str, ...]
    foot_offsets_com: np.ndarray
    nominal_base_height: float
    nominal_com_height: float
    leg_length: float
    foot_half_length: float
    foot_half_width: float
    nominal_q: np.ndarray

    @classmethod
    def from_file(
        cls,
        path: str | pathlib.Path,
        foot_frames: Sequence[str] = ("L_foot_site", "R_foot_site"),
        nominal_q: Sequence[float] | np.ndarray | None = None,
        keyframe: str | None = "nominal",
        leg_length: float | None = None,
        foot_half_length: float = 0.075,
        foot_half_width: float = 0.01,
        name: str | None = None,
    ) -> RobotModel:
        """Load a floating-base URDF (``.urdf``) or MJCF (``.xml``) and summarise it.

        Parameters
        ----------
        path : str or pathlib.Path
            Model file. MJCF must be self-contained (no ``<include>``) and have a ``<freejoint>``
            on its root body; URDF gets a free-flyer root joint added.
        foot_frames : sequence of str
            Pinocchio frame names of the feet (for MJCF, ``<site>`` and body names are frames).
        nominal_q : array_like, shape (nq,), optional
            Nominal configuration in Pinocchio order. The base quaternion is normalised.
        keyframe : str or None
            Used when ``nominal_q`` is None: name of the MJCF ``<key>`` giving the nominal
            configuration. If absent (or None, or a URDF), ``pinocchio.neutral`` is used.
        leg_length : float, optional
            Froude-number leg length (m). Default: the straight-leg length, see the class docstring.
        foot_half_length : float
            Half length of a line foot (m), stored as given (default: the packaged biped's toe box).
        foot_half_width : float
            Half width of the foot (m), stored as given (default: the packaged biped's toe box).
        name : str, optional
            Name to store; default the model name in the file, else the file stem.

        Returns
        -------
        RobotModel

        Raises
        ------
        ValueError
            Unknown extension; no floating base; unknown foot frame; ``nominal_q`` of the wrong
            shape or with non-finite entries; non-positive ``leg_length``/``foot_half_length``.
        """
        path = pathlib.Path(path)
        model = _build_pinocchio_model(path)
        foot_frames = tuple(foot_frames)
        if not foot_frames:
            raise ValueError("foot_frames: at least one foot frame is needed, got ()")
        missing = [f for f in foot_frames if not model.existFrame(f)]
        if missing:
            available = [fr.name for fr in model.frames]
            raise ValueError(
                f"foot_frames: frame(s) {missing} not found in {str(path)!r}; available frames: {available}"
            )
        if not (math.isfinite(foot_half_width) and foot_half_width >= 0.0):
            raise ValueError(f"foot_half_width: must be a non-negative length in metres, got {foot_half_width!r}")
        for label, value in (("leg_length", leg_length), ("foot_half_length", foot_half_length)):
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{label}: must be a positive finite length in metres, got {value!r}")

        q = _nominal_configuration(model, path, nominal_q, keyframe)
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        pin.ccrba(model, data, q, np.zeros(model.nv))  # data.Ig: at the CoM, world axes
        com = np.array(pin.centerOfMass(model, data, q, False), dtype=float)
        mass = float(pin.computeTotalMass(model))

        base = data.oMi[1]
        R = np.array(base.rotation)  # base -> world
        p_base = np.array(base.translation)
        inertia_world = np.array(data.Ig.inertia)
        inertia_base = R.T @ inertia_world @ R
        inertia_base = 0.5 * (inertia_base + inertia_base.T)

        fids = [model.getFrameId(f) for f in foot_frames]
        feet_world = np.array([data.oMf[i].translation for i in fids], dtype=float)
        lowest = float(feet_world[:, 2].min())

        if leg_length is None:
            leg_length = float(np.mean([_straight_leg_length(model, i) for i in fids]))

        return cls(
            name=name if name is not None else (model.name or path.stem),
            source=str(path),
            mass=mass,
            inertia_com=_readonly(inertia_base),
            com_offset_base=_readonly(R.T @ (com - p_base)),
            foot_names=foot_frames,
            foot_offsets_com=_readonly((feet_world - com) @ R),
            nominal_base_height=float(p_base[2] - lowest),
            nominal_com_height=float(com[2] - lowest),
            leg_length=float(leg_length),
            foot_half_length=float(foot_half_length),
            foot_half_width=float(foot_half_width),
            nominal_q=_readonly(q),
        )


def load_biped(**kwargs) -> RobotModel:
    """The packaged 16-DoF biped (``biped.xml``), with the paper's leg length 0.459 m.

    Parameters
    ----------
    **kwargs
        Forwarded to :meth:`RobotModel.from_file` (``leg_length`` defaults to 0.459 m).

    Returns
    -------
    RobotModel
    """
    kwargs.setdefault("leg_length", BIPED_LEG_LENGTH)
    return RobotModel.from_file(biped_mjcf_path(), **kwargs)


def _scale_attr(elem: ET.Element, attr: str, scale: float) -> None:
    value = elem.get(attr)
    if value is None:
        return
    elem.set(attr, " ".join(repr(float(v) * scale) for v in value.split()))


def scaled_variant(src_path: str | pathlib.Path, dst_path: str | pathlib.Path, mass_scale: float) -> pathlib.Path:
    """Write a copy of an MJCF with every mass and inertia multiplied by ``mass_scale``.

    Scales the ``mass``, ``diaginertia`` and ``fullinertia`` attributes of every ``<inertial>``
    and the ``mass``/``density`` attributes of ``<geom>`` elements (including defaults), so the
    CoM stays put and the total mass and the composite inertia scale by ``mass_scale``. XML
    comments are not kept. Relative paths inside the file (meshes, textures) are not rewritten.

    Parameters
    ----------
    src_path : str or pathlib.Path
        Source MJCF.
    dst_path : str or pathlib.Path
        Where to write the scaled copy (parent directories are created).
    mass_scale : float
        Positive finite factor.

    Returns
    -------
    pathlib.Path
        ``dst_path``.
    """
    if not (math.isfinite(mass_scale) and mass_scale > 0.0):
        raise ValueError(f"mass_scale: must be positive and finite, got {mass_scale!r}")
    tree = ET.parse(src_path)
    root = tree.getroot()
    for inertial in root.iter("inertial"):
        for attr in ("mass", "diaginertia", "fullinertia"):
            _scale_attr(inertial, attr, mass_scale)
    for geom in root.iter("geom"):
        for attr in ("mass", "density"):
            _scale_attr(geom, attr, mass_scale)
    dst = pathlib.Path(dst_path)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tree.write(dst, encoding="utf-8", xml_declaration=False)
    return dst


def _mirrored(elem: ET.Element, attr: str) -> str | None:
    """``elem``'s position or quaternion attribute mirrored in the xz-plane: (x, −y, z) or (w, −x, y, −z)."""
    value = elem.get(attr)
    if value is None:
        return None
    v = [float(s) for s in value.split()]
    v = [v[0], -v[1], v[2]] if attr == "pos" else [v[0], -v[1], v[2], -v[3]]
    return " ".join(repr(x + 0.0) for x in v)


def symmetrised_variant(src_path: str | pathlib.Path, dst_path: str | pathlib.Path) -> pathlib.Path:
    """Write a copy of a biped MJCF whose right leg is the exact mirror (in the base's xz-plane) of its left.

    Every ``R_*`` body takes the placement, inertial, geometry and sites of its ``L_*`` partner with
    positions ``(x, y, z) → (x, −y, z)`` and quaternions ``(w, x, y, z) → (w, −x, y, −z)``; the right leg's
    joints (names, axes and ranges, which are already the mirrors of the left's in the packaged biped) are
    kept. The packaged biped's legs differ slightly in their hips' masses and inertias; the variant's
    rollouts mirror exactly. ``ValueError`` if the two legs' element trees differ in shape."""
    tree = ET.parse(src_path)
    bodies = {b.get("name"): b for b in tree.getroot().iter("body")}
    for name, right in bodies.items():
        if not (name and name.startswith("R_")) or "L_" + name[2:] not in bodies:
            continue
        left = bodies["L_" + name[2:]]
        for tag in ("inertial", "geom", "site"):
            l_elems, r_elems = left.findall(tag), right.findall(tag)
            if len(l_elems) != len(r_elems):
                raise ValueError(f"src_path: body {name!r} has {len(r_elems)} <{tag}>, its partner {len(l_elems)}")
            for l_elem, r_elem in zip(l_elems, r_elems, strict=True):
                for attr, value in l_elem.attrib.items():
                    if attr != "name":
                        r_elem.set(attr, _mirrored(l_elem, attr) if attr in ("pos", "quat") else value)
        for attr in ("pos", "quat"):
            if left.get(attr) is not None:
                right.set(attr, _mirrored(left, attr))
    dst = pathlib.Path(dst_path)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tree.write(dst, encoding="utf-8", xml_declaration=False)
    return dst
