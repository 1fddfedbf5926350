"""Body envelope and leg force bounds from the robot file, against MuJoCo's own computation."""

from __future__ import annotations

import pathlib

import mujoco
import numpy as np
import pytest

from ogmp.models import RobotModel, load_biped
from ogmp.models.limits import body_envelope, foot_force_bounds, force_profile, joint_torque_limits, leg_configuration
from ogmp.models.robot import biped_mjcf_path


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_biped()


@pytest.fixture(scope="module")
def mj():
    model = mujoco.MjModel.from_xml_path(str(biped_mjcf_path()))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nominal").id)
    mujoco.mj_forward(model, data)
    return model, data


def test_the_envelope_is_the_bounding_box_of_the_non_foot_geoms_mujoco_places(robot, mj):
    model, data = mj
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    R_base, p_base = data.xmat[base].reshape(3, 3), data.xpos[base]
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
    points = []
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if model.geom_bodyid[g] == 0 or name.endswith("_foot"):
            continue
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = centre + corners * half
        world = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        points.append((world - p_base) @ R_base)
    points = np.concatenate(points)
    env = body_envelope(robot)
    assert "trunk" in env.names and not any(n.endswith("_foot") for n in env.names)
    np.testing.assert_allclose(env.lower, points.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(env.upper, points.max(axis=0), atol=1e-9)
    # the lowest non-foot point sits just above the soles at the nominal stance
    assert 0.0 < robot.nominal_base_height + env.lower[2] < 0.05
    # rotated into the world by a pose
    R = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # upside down
    world = env.world_points(np.array([0.0, 0.0, 1.0]), R)
    assert world[:, 2].max() == pytest.approx(1.0 - env.lower[2])


def test_the_foot_force_bound_is_the_knee_limit_through_mujocos_jacobian(robot, mj):
    model, data = mj
    limits = joint_torque_limits(robot)
    np.testing.assert_array_equal(limits, [30, 30, 30, 50, 30] * 2)
    bounds = foot_force_bounds(robot)
    for foot, site in enumerate(("L_foot_site", "R_foot_site")):
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, None, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site))
        jz = np.abs(jacp[2, 6:])
        acting = jz > 1e-9
        hand = np.min(np.abs(model.actuator_forcerange[:, 1])[acting] / jz[acting])
        assert bounds[foot] == pytest.approx(hand, rel=1e-6)
    assert 1.8 < bounds[0] / (robot.mass * 9.81) < 2.0  # about 266 N: far from the 4 m·g the MPC allowed


@pytest.mark.parametrize("offset", [-0.15, 0.0, 0.1, 0.17])
def test_the_leg_configuration_puts_the_feet_where_mujoco_finds_them(robot, offset):
    """Inverse kinematics: MuJoCo, posed with the returned joints, finds each sole site ``offset`` below its
    nominal place (relative to the base) and level, and the force bound there is MuJoCo's Jacobian one."""
    q, error = leg_configuration(robot, offset)
    assert error < 1e-6
    model = mujoco.MjModel.from_xml_path(str(biped_mjcf_path()))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nominal").id)
    mujoco.mj_forward(model, data)
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in ("L_foot_site", "R_foot_site")]
    nominal = [data.site_xpos[s] - data.qpos[:3] for s in sites]
    data.qpos[7:] = q[7:]  # Pinocchio and MuJoCo order the biped's joints alike
    mujoco.mj_forward(model, data)
    for s, before in zip(sites, nominal, strict=True):
        np.testing.assert_allclose(data.site_xpos[s] - data.qpos[:3], before - [0.0, 0.0, offset], atol=1e-5)
        np.testing.assert_allclose(data.site_xmat[s].reshape(3, 3), np.eye(3), atol=1e-5)
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, None, s)
        jz = np.abs(jacp[2, 6:])
        acting = jz > 1e-9
        hand = np.min(np.abs(model.actuator_forcerange[:, 1])[acting] / jz[acting])
        assert force_profile(robot).per_foot(np.full(2, offset))[sites.index(s)] == pytest.approx(hand, rel=2e-3)


def test_the_force_profile_grows_as_the_legs_extend_up_to_their_reach(robot):
    profile = force_profile(robot)
    assert profile.offsets.min() == pytest.approx(-0.2) and 0.15 < profile.offsets.max() < 0.2
    np.testing.assert_allclose(profile.at(0.0), foot_force_bounds(robot), rtol=1e-9)
    assert np.all(np.diff(profile.bounds[:, 0]) > 0)  # deeper crouch, weaker legs
    assert profile.bounds[-1, 0] > 2.5 * profile.at(0.0)[0]  # nearly straight legs: about 800 N
    # beyond the straightest leg the inverse kinematics cannot put the feet there
    assert leg_configuration(robot, profile.offsets.max() + 0.05)[1] > 1e-3


def test_a_urdf_robot_gets_its_envelope_and_effort_limits(tmp_path: pathlib.Path):
    urdf = tmp_path / "two.urdf"
    urdf.write_text(
        """<robot name="two">
  <link name="base"><inertial><origin xyz="0 0 0"/><mass value="2.0"/>
    <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.2 0.1 0.1"/></geometry></collision></link>
  <link name="shin"><inertial><origin xyz="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="knee" type="revolute"><parent link="base"/><child link="shin"/>
    <origin xyz="0.1 0 -0.3"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="7" velocity="1"/></joint>
  <link name="sole"/>
  <joint name="ankle" type="fixed"><parent link="shin"/><child link="sole"/><origin xyz="0.2 0 0"/></joint>
</robot>"""
    )
    robot = RobotModel.from_file(urdf, foot_frames=("sole",))
    env = body_envelope(robot)
    np.testing.assert_allclose(env.lower, [-0.1, -0.05, -0.05], atol=1e-12)
    np.testing.assert_allclose(env.upper, [0.1, 0.05, 0.05], atol=1e-12)
    np.testing.assert_array_equal(joint_torque_limits(robot), [7.0])
    # a vertical push at a sole 0.2 m ahead of the knee axis: 7 N·m / 0.2 m
    assert foot_force_bounds(robot)[0] == pytest.approx(35.0)


def test_the_landing_limit_is_the_stroke_energy_of_the_force_profile(robot):
    """½ m v² equals the work the legs' bound does against gravity over the stroke, summed here over the
    profile's own tabulated points; a deeper stroke stops a faster touchdown; the packaged biped stops a
    drop of about 1.37 m down to the test env's fall height, less than the dive's 1.75 m platform."""
    from ogmp.models.limits import landing_limit

    profile = force_profile(robot)
    limit = landing_limit(robot)
    s = profile.offsets
    net = profile.bounds.sum(axis=1) - robot.mass * 9.81
    work = float(np.sum((net[1:] + net[:-1]) / 2 * np.diff(s)))
    assert 0.5 * robot.mass * limit.speed**2 == pytest.approx(work, rel=1e-3)
    assert limit.drop == pytest.approx(limit.speed**2 / (2 * 9.81))
    assert landing_limit(robot, lowest=-0.3).speed > limit.speed
    assert 1.3 < limit.drop < 1.45
    with pytest.raises(ValueError, match="lowest"):
        landing_limit(robot, lowest=0.5)
