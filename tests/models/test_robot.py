"""RobotModel (Pinocchio) against MuJoCo's own view of the same biped MJCF."""

from __future__ import annotations

import pathlib
import re
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from ogmp.models import RobotModel, biped_mjcf_path, load_biped, scaled_variant
from ogmp.models.robot import _keyframe_from_xml

BIPED_MASS = 14.046
JOINTS = [f"{side}_{j}" for side in ("L", "R") for j in ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle")]


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_biped()


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(biped_mjcf_path()))
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "nominal")
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    return model, data


def mujoco_composite_inertia(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Whole-body CoM and rotational inertia about it (world axes), from MuJoCo's per-body data."""
    com = data.subtree_com[0].copy()
    inertia = np.zeros((3, 3))
    for b in range(1, model.nbody):
        m = model.body_mass[b]
        R = data.ximat[b].reshape(3, 3)  # principal inertia frame -> world
        c = data.xipos[b] - com
        inertia += R @ np.diag(model.body_inertia[b]) @ R.T + m * (c @ c * np.eye(3) - np.outer(c, c))
    return com, inertia


def test_mass_matches_mujoco(robot: RobotModel, mj) -> None:
    model, _ = mj
    assert robot.mass == pytest.approx(model.body_mass.sum(), rel=1e-9)
    assert robot.mass == pytest.approx(mujoco.mj_getTotalmass(model), rel=1e-9)
    assert robot.mass == pytest.approx(BIPED_MASS, rel=1e-9)


def test_composite_inertia_and_com_match_mujoco(robot: RobotModel, mj) -> None:
    model, data = mj
    com_w, inertia_w = mujoco_composite_inertia(model, data)
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    R = data.xmat[trunk].reshape(3, 3)
    inertia_b = R.T @ inertia_w @ R
    np.testing.assert_allclose(robot.inertia_com, inertia_b, rtol=0, atol=1e-6)
    # relative to the largest entry, to report a scale-free agreement
    assert np.abs(robot.inertia_com - inertia_b).max() / np.abs(inertia_b).max() < 1e-6
    np.testing.assert_allclose(robot.com_offset_base, R.T @ (com_w - data.xpos[trunk]), rtol=0, atol=1e-9)
    # symmetric positive definite; the robot is nearly mirror-symmetric in y
    np.testing.assert_array_equal(robot.inertia_com, robot.inertia_com.T)
    assert np.all(np.linalg.eigvalsh(robot.inertia_com) > 0)
    assert abs(robot.com_offset_base[1]) < 1e-3


def test_feet_match_mujoco_sites_and_touch_ground(robot: RobotModel, mj) -> None:
    model, data = mj
    com = data.subtree_com[0]
    for i, name in enumerate(robot.foot_names):
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        assert sid >= 0
        np.testing.assert_allclose(robot.foot_offsets_com[i], data.site_xpos[sid] - com, atol=1e-9)
        assert abs(data.site_xpos[sid][2]) < 1e-3  # sole on the floor in the nominal keyframe
    assert robot.nominal_base_height == pytest.approx(0.4956, abs=1e-3)
    assert robot.nominal_com_height == pytest.approx(com[2] - data.site_xpos[:, 2].min(), abs=1e-9)
    # the nominal keyframe made it into Pinocchio order (identity quaternion has w last)
    np.testing.assert_allclose(robot.nominal_q[:7], [0, 0, 0.4956, 0, 0, 0, 1])


def test_dof_counts(mj) -> None:
    model, _ = mj
    pm = pin.buildModelFromMJCF(str(biped_mjcf_path()))
    assert (model.nq, model.nv, pm.nq, pm.nv) == (17, 16, 17, 16)
    hinges = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert hinges == JOINTS
    assert list(pm.names)[2:] == JOINTS
    assert pm.joints[1].shortname() == "JointModelFreeFlyer"
    np.testing.assert_allclose(model.dof_damping[6:], 0.1)
    np.testing.assert_allclose(model.dof_frictionloss[6:], 0.1)


def test_actuators(mj) -> None:
    model, _ = mj
    assert model.nu == 10
    for a in range(model.nu):
        name = model.actuator(a).name
        assert name == JOINTS[a]
        j = model.actuator_trnid[a, 0]
        assert model.joint(j).name == name
        assert model.actuator_gainprm[a, 0] == pytest.approx(30.0)
        assert tuple(model.actuator_biasprm[a, :3]) == pytest.approx((0.0, -30.0, -0.5))
        limit = 50.0 if name.endswith("knee") else 30.0
        assert model.actuator_forcelimited[a]
        assert tuple(model.actuator_forcerange[a]) == pytest.approx((-limit, limit))
        assert model.actuator_ctrllimited[a]
        np.testing.assert_allclose(model.actuator_ctrlrange[a], model.jnt_range[j])


def test_geoms_massless_and_no_self_collision(mj) -> None:
    model, _ = mj
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    for g in range(model.ngeom):
        if g == floor:
            continue
        # robot geoms collide with the floor but not with each other
        assert not (model.geom_contype[g] & model.geom_conaffinity[g])
        assert model.geom_contype[floor] & model.geom_conaffinity[g]
    for name in ("L_foot", "R_foot"):
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        np.testing.assert_allclose(model.geom_size[g], [0.075, 0.01, 0.02])


def test_rotated_keyframe_quaternion_order(tmp_path: pathlib.Path) -> None:
    """A tilted, bent keyframe: Pinocchio's parsed key (and our XML fallback) agree with MuJoCo."""
    quat_wxyz = np.array([0.9, 0.1, -0.3, 0.2])
    quat_wxyz /= np.linalg.norm(quat_wxyz)
    joints = np.linspace(-0.2, 0.2, 10)
    qpos = np.concatenate([[0.1, -0.2, 0.6], quat_wxyz, joints])
    tree = ET.parse(biped_mjcf_path())
    key = tree.getroot().find("keyframe/key")
    key.set("name", "tilted")
    key.set("qpos", " ".join(repr(float(v)) for v in qpos))
    path = tmp_path / "tilted.xml"
    tree.write(path)

    r = RobotModel.from_file(path, keyframe="tilted")
    np.testing.assert_allclose(r.nominal_q[3:7], quat_wxyz[[1, 2, 3, 0]], atol=1e-12)
    np.testing.assert_allclose(_keyframe_from_xml(path, "tilted", 17), r.nominal_q, atol=1e-12)

    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    com_w, inertia_w = mujoco_composite_inertia(model, data)
    R = data.xmat[1].reshape(3, 3)
    np.testing.assert_allclose(r.inertia_com, R.T @ inertia_w @ R, atol=1e-6)
    np.testing.assert_allclose(r.com_offset_base, R.T @ (com_w - data.xpos[1]), atol=1e-9)
    feet = np.array([data.site(n).xpos for n in r.foot_names])
    np.testing.assert_allclose(r.foot_offsets_com, (feet - com_w) @ R, atol=1e-9)


def test_nominal_q_override_and_neutral(robot: RobotModel) -> None:
    q = np.array(robot.nominal_q)
    q[2] += 1.0  # lifting the base changes no base-relative quantity
    r = RobotModel.from_file(biped_mjcf_path(), nominal_q=q, leg_length=0.459)
    np.testing.assert_allclose(r.inertia_com, robot.inertia_com, atol=1e-12)
    np.testing.assert_allclose(r.foot_offsets_com, robot.foot_offsets_com, atol=1e-12)
    assert r.nominal_base_height == pytest.approx(robot.nominal_base_height)
    # no such keyframe -> pinocchio.neutral (base at the origin, same joint angles here)
    r0 = RobotModel.from_file(biped_mjcf_path(), keyframe="missing")
    np.testing.assert_allclose(r0.nominal_q[:7], [0, 0, 0, 0, 0, 0, 1])
    np.testing.assert_allclose(r0.inertia_com, robot.inertia_com, atol=1e-12)
    # default leg length: straight leg from hip pitch to sole, 0.22 + 0.22 + |sole offset|
    assert r0.leg_length == pytest.approx(0.44 + np.linalg.norm([0.01, 0.0194, 0.04]))
    assert robot.leg_length == 0.459
    assert robot.foot_half_length == 0.075
    with pytest.raises(ValueError):
        robot.nominal_q[0] = 1.0  # read-only arrays


def test_scaled_variant(robot: RobotModel, tmp_path: pathlib.Path) -> None:
    dst = scaled_variant(biped_mjcf_path(), tmp_path / "sub" / "heavy.xml", 1.5)
    assert dst.exists()
    heavy = RobotModel.from_file(dst, leg_length=0.459)
    assert heavy.mass == pytest.approx(1.5 * robot.mass, rel=1e-12)
    np.testing.assert_allclose(heavy.inertia_com, 1.5 * robot.inertia_com, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(heavy.com_offset_base, robot.com_offset_base, atol=1e-12)
    np.testing.assert_allclose(heavy.foot_offsets_com, robot.foot_offsets_com, atol=1e-12)
    assert mujoco.mj_getTotalmass(mujoco.MjModel.from_xml_path(str(dst))) == pytest.approx(1.5 * BIPED_MASS)
    with pytest.raises(ValueError, match="mass_scale"):
        scaled_variant(biped_mjcf_path(), tmp_path / "bad.xml", -1.0)


def test_urdf_gets_free_flyer(tmp_path: pathlib.Path) -> None:
    urdf = tmp_path / "two.urdf"
    urdf.write_text(
        """<robot name="two">
  <link name="base"><inertial><origin xyz="0 0 0"/><mass value="2.0"/>
    <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="foot"><inertial><origin xyz="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="knee" type="revolute"><parent link="base"/><child link="foot"/>
    <origin xyz="0 0 -0.3"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""
    )
    r = RobotModel.from_file(urdf, foot_frames=("foot",))
    assert r.mass == pytest.approx(3.0)  # the base link's mass is kept
    np.testing.assert_allclose(r.com_offset_base, [0, 0, -0.1], atol=1e-12)
    np.testing.assert_allclose(r.foot_offsets_com, [[0, 0, -0.2]], atol=1e-12)
    assert r.nominal_base_height == pytest.approx(0.3)
    assert r.name == "two"


def test_bad_inputs(tmp_path: pathlib.Path) -> None:
    with pytest.raises(ValueError, match="nope_site") as err:
        RobotModel.from_file(biped_mjcf_path(), foot_frames=("L_foot_site", "nope_site"))
    assert "L_toe" in str(err.value)  # the available frames are listed
    with pytest.raises(ValueError, match=re.escape("nominal_q")) as err:
        RobotModel.from_file(biped_mjcf_path(), nominal_q=np.zeros(16))
    assert "(16,)" in str(err.value) and "17" in str(err.value)
    bad = np.array(load_biped().nominal_q)
    bad[8] = np.nan
    with pytest.raises(ValueError, match=r"nominal_q.*finite"):
        RobotModel.from_file(biped_mjcf_path(), nominal_q=bad)
    with pytest.raises(ValueError, match="extension"):
        RobotModel.from_file(tmp_path / "robot.sdf")
    with pytest.raises(ValueError, match="leg_length"):
        RobotModel.from_file(biped_mjcf_path(), leg_length=-1.0)

    fixed = tmp_path / "fixed.xml"
    fixed.write_text(
        """<mujoco model="fixed"><compiler angle="radian"/><worldbody>
  <body name="link" pos="0 0 1"><joint name="j" type="hinge" axis="0 1 0"/>
    <inertial pos="0 0 -0.1" mass="1" diaginertia="0.01 0.01 0.01"/>
    <site name="tip" pos="0 0 -0.2"/></body>
</worldbody></mujoco>"""
    )
    with pytest.raises(ValueError, match="floating base") as err:
        RobotModel.from_file(fixed, foot_frames=("tip",))
    assert "vanish" in str(err.value)


def test_pd_holds_pose_with_fixed_base(tmp_path: pathlib.Path) -> None:
    """Trunk welded in the air, ctrl = 0: the PD settles with the error gravity torque / kp predicts."""
    tree = ET.parse(biped_mjcf_path())
    trunk = tree.getroot().find(".//body[@name='trunk']")
    trunk.remove(trunk.find("freejoint"))
    trunk.set("pos", "0 0 1.0")
    tree.getroot().remove(tree.getroot().find("keyframe"))
    path = tmp_path / "hung.xml"
    tree.write(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    data.qpos[:] = 0.1  # start off target
    for _ in range(1000):  # 1 s
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    assert np.abs(data.qvel).max() < 1e-2
    # static balance: kp * (0 - q) = gravity torque (+ friction loss up to 0.1 N m)
    predicted = -data.qfrc_bias / 30.0
    assert np.abs(data.qpos - predicted).max() < 0.1 / 30.0 + 1e-3
    assert np.abs(data.qpos).max() < 0.1


def test_free_standing_simulation_stays_finite(mj) -> None:
    """1 s from the nominal keyframe with ctrl = 0 (Kp 30, Kd 0.5).

    Finding: with the paper's gains the crouch sags (hip-pitch/knee gravity torques of ~10 N m give
    ~0.4 rad errors) and the robot tips over within ~0.5 s; it stands with Kp >= 100. Only numerical
    sanity (finite state, no blow-up, no ground penetration) is asserted here.
    """
    model, _ = mj
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    heights = []
    for _ in range(1000):
        mujoco.mj_step(model, data)
        heights.append(data.qpos[2])
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert np.abs(data.qvel).max() < 50.0
    assert min(heights) > 0.0
    assert np.all(np.abs(data.actuator_force) <= np.abs(model.actuator_forcerange[:, 1]) + 1e-9)
