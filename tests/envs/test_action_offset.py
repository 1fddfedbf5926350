"""Actions as offsets from the reference's leg pose (``TaskConfig.action_offset = "reference"``)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.rotations import rotation_about


@pytest.fixture(scope="module")
def offset_core():
    core = TaskCore(TaskConfig.dive(action_offset="reference", platform_heights=(1.2, 1.2)), 1)
    core.reset_world(0, seed=3, options={"direction": "back"})
    return core


def _feet(core: TaskCore, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The foot sites' world positions and the soles' tilt from level [deg], by MuJoCo's forward
    kinematics of ``qpos``."""
    model = core.sim.models[0]
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    sites = np.array([data.site_xpos[model.site(name).id] for name in core.robot.foot_names])
    z = np.array([data.geom_xmat[model.geom(name).id].reshape(3, 3)[:, 2] for name in ("L_foot", "R_foot")])
    return sites, np.degrees(np.arccos(np.clip(z[:, 2], -1.0, 1.0)))


@pytest.mark.parametrize("direction", ["back", "front", "left"])
def test_the_leg_pose_puts_the_feet_on_the_planned_foot_points(direction):
    """At every stance sample of a flip (the take-off stance with its spin-up, the landing), the reference's
    leg pose with the sample's base pose puts the foot sites on the reference's planned foot points (MuJoCo's
    forward kinematics, independent of the pose's construction): within 1.5 cm for front and back flips,
    with the soles level; a side flip's trunk roll exceeds the hip roll's range at one landing sample (about
    8 cm there) and the biped has no ankle roll to level its soles."""
    core = TaskCore(TaskConfig.dive(action_offset="reference", platform_heights=(1.2, 1.2)), 1)
    core.reset_world(0, seed=3, options={"direction": direction})
    ref = core.worlds[0].ref
    joints = core.reference_joints(ref, 0)
    contact = ref.contact.any(axis=1)
    flight = np.flatnonzero(~contact)
    assert len(flight) > 10
    np.testing.assert_array_equal(joints[flight[:-4]], 0.0)  # the nominal pose in flight
    touchdown = np.tile(joints[flight[-1] + 1], (4, 1))
    np.testing.assert_array_equal(joints[flight[-4:]], touchdown)  # the legs reach for the ground
    errors, tilts, trunk = [], [], []
    for k in np.flatnonzero(contact):
        qpos = core.nominal_q.copy()
        qpos[:3], qpos[3:7], qpos[7:] = ref.position[k], ref.quaternion[k], joints[k]
        feet, sole_tilt = _feet(core, qpos)
        errors.append(np.linalg.norm(feet - ref.foot_positions[k], axis=1).max())
        tilts.append(sole_tilt.max())
        _, x, y, _ = ref.quaternion[k]
        trunk.append(np.degrees(np.arccos(1 - 2 * (x * x + y * y))))
    assert max(trunk) > 10.0  # the stance samples include a tilted trunk (the take-off's spin-up: 14°)
    if direction in ("back", "front"):
        assert max(errors) < 0.015 and max(tilts) < 1.0
    else:
        assert np.median(errors) < 0.01 and max(errors) < 0.1


def test_a_zero_action_applies_the_reference_leg_pose_of_the_next_sample(offset_core):
    core = offset_core
    core.reset_world(0, seed=3, options={"direction": "back"})
    ref = core.worlds[0].ref
    joints = core.reference_joints(ref, 0)
    for k in range(1, 4):
        core.step(np.zeros((1, core.sim.nu)))
        np.testing.assert_allclose(core.sim.ctrl[0], joints[k])
    action = np.full((1, core.sim.nu), 0.05)
    core.step(action)
    np.testing.assert_allclose(core.sim.ctrl[0], joints[4] + 0.05)


def test_the_paper_applies_the_action_as_the_targets():
    core = TaskCore(TaskConfig.dive(), 1)
    core.reset_world(0, seed=3)
    action = np.full((1, core.sim.nu), 0.05)
    core.step(action)
    np.testing.assert_allclose(core.sim.ctrl[0], action[0])


def test_the_test_env_keeps_the_papers_platforms_whatever_the_training_range():
    cfg = TaskConfig.dive(platform_heights=(1.0, 1.2))
    assert cfg.platform_heights == (1.0, 1.2)
    assert cfg.as_test().platform_heights == (1.0, 1.75)
    core = TaskCore(cfg, 1)
    for seed in range(5):
        core.reset_world(0, seed=seed)
        assert 1.0 <= core.worlds[0].variant.height <= 1.2


@pytest.mark.parametrize(
    ("field", "value"),
    [("action_offset", "residual"), ("platform_heights", (1.5, 1.0)), ("platform_heights", (0.0, 1.0)),
     ("platform_heights", (1.0,)), ("platform_heights", (1.0, float("nan"))), ("platform_heights", (True, 1.5))],
)  # fmt: skip
def test_bad_offset_and_heights_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        TaskConfig.dive(**{field: value})


def test_the_lead_takes_the_pose_further_along_the_reference():
    core = TaskCore(TaskConfig.dive(action_offset="reference", action_lead=2, platform_heights=(1.2, 1.2)), 1)
    core.reset_world(0, seed=3, options={"direction": "back"})
    ref = core.worlds[0].ref
    joints = core.reference_joints(ref, 0)
    for k in range(1, 4):
        core.step(np.zeros((1, core.sim.nu)))
        np.testing.assert_allclose(core.sim.ctrl[0], joints[k + 2])
    with pytest.raises(ValueError, match="action_lead"):
        TaskConfig.dive(action_lead=-1)


@pytest.mark.parametrize("direction", ["back", "front"])
def test_a_straight_landing_aims_straight_legs_at_the_touchdown_points_and_eases_into_the_stance(direction):
    """``landing_pose="straight"``: from 4 samples before the flip's touchdown to ``landing_hold`` samples
    after it, one pose whose legs (MuJoCo's forward kinematics at the touchdown sample's base pose) are as
    long as the force profile's straightest leg and point at the planned foot points (within 2°); after the
    hold it eases into the stance pose, which it equals from :data:`LANDING_BLEND` samples on; the take-off
    stance is the stance pose's."""
    from ogmp.envs.core import LANDING_BLEND
    from ogmp.models.limits import force_profile

    poses = {}
    for pose in ("stance", "straight"):
        core = TaskCore(TaskConfig.dive(action_offset="reference", landing_pose=pose, landing_hold=3,
                                        platform_heights=(1.2, 1.2)), 1)  # fmt: skip
        core.reset_world(0, seed=3, options={"direction": direction})
        poses[pose] = core.reference_joints(core.worlds[0].ref, 0)
    ref = core.worlds[0].ref
    contact = ref.contact.any(axis=1)
    k = int(np.flatnonzero(contact[1:] & ~contact[:-1])[0]) + 1  # the flip's touchdown
    straight, stance = poses["straight"], poses["stance"]
    np.testing.assert_array_equal(straight[: k - 4], stance[: k - 4])  # take-off and flight as before
    for j in range(k - 4, k + 3):
        np.testing.assert_array_equal(straight[j], straight[k])
    assert not np.allclose(straight[k], stance[k])
    np.testing.assert_allclose(straight[k + 3 + LANDING_BLEND :], stance[k + 3 + LANDING_BLEND :])
    m = k + 3 + LANDING_BLEND // 2  # half-way through the ease: between the straight and the stance pose
    assert np.all(np.minimum(straight[k], stance[m]) - 1e-9 <= straight[m])
    assert np.all(straight[m] <= np.maximum(straight[k], stance[m]) + 1e-9)
    # the legs at the touchdown: straight, aimed at the planned foot points
    model = core.sim.models[0]
    data = mujoco.MjData(model)
    data.qpos[:] = core.nominal_q
    data.qpos[:3], data.qpos[3:7], data.qpos[7:] = ref.position[k], ref.quaternion[k], straight[k]
    mujoco.mj_kinematics(model, data)
    profile = force_profile(core.robot)
    zero = mujoco.MjData(model)
    zero.qpos[:] = core.nominal_q
    zero.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
    zero.qpos[7:] = profile.configurations[int(np.argmax(profile.offsets)), 7:]
    mujoco.mj_kinematics(model, zero)
    for foot, side in zip(core.robot.foot_names, ("L_", "R_"), strict=True):
        hip = data.xanchor[model.joint(side + "hip_pitch").id]
        leg = data.site_xpos[model.site(foot).id] - hip
        longest = zero.site_xpos[model.site(foot).id] - zero.xanchor[model.joint(side + "hip_pitch").id]
        assert abs(np.linalg.norm(leg) - np.linalg.norm(longest)) < 0.01
        aim = ref.foot_positions[k, core.robot.foot_names.index(foot)] - hip
        angle = np.degrees(np.arccos(leg @ aim / np.linalg.norm(leg) / np.linalg.norm(aim)))
        assert angle < 2.0, (foot, angle)


def _inertia_about_com(core: TaskCore, legs: np.ndarray) -> np.ndarray:
    """The whole body's inertia about its CoM ``(3, 3)`` [kg·m², world = trunk frame: the trunk upright] with
    the leg joints at ``legs``, summed from MuJoCo's body masses and inertias (an independent computation)."""
    model = core.sim.models[0]
    data = mujoco.MjData(model)
    data.qpos[:] = core.nominal_q
    data.qpos[:7] = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    data.qpos[7:] = legs
    mujoco.mj_forward(model, data)
    com = data.subtree_com[1]
    inertia = np.zeros((3, 3))
    for body in range(1, model.nbody):
        rot, r = data.ximat[body].reshape(3, 3), data.xipos[body] - com
        inertia += rot @ np.diag(model.body_inertia[body]) @ rot.T
        inertia += model.body_mass[body] * (r @ r * np.eye(3) - np.outer(r, r))
    return inertia


@pytest.mark.parametrize("direction", ["front", "left"])
def test_a_tucked_flight_folds_the_legs_between_take_off_and_the_reach_and_turns_the_body_faster(direction):
    """``flight_pose="tuck"``: from the sample after the flip's take-off to ``TUCK_RELEASE`` samples before
    the reach window the offset's pose is the tuck (within the joints' control ranges), elsewhere the nominal
    flight's; the tuck cuts the roll and pitch inertia about the CoM by over a third (MuJoCo's bodies); and
    in MuJoCo, from the same airborne state with the same spin, the tucked body turns further over the
    flight than the extended one (the same whole-body angular momentum about the flip's axis, 1 N·m·s)."""
    from ogmp.envs.core import LANDING_REACH, TUCK_RELEASE

    poses, cores = {}, {}
    for pose in ("nominal", "tuck"):
        core = TaskCore(TaskConfig.dive(action_offset="reference", flight_pose=pose, platform_heights=(1.5, 1.5)), 1)
        core.reset_world(0, seed=3, options={"direction": direction})
        poses[pose], cores[pose] = core.reference_joints(core.worlds[0].ref, 0), core
    ref = cores["tuck"].worlds[0].ref
    takeoff, touchdown = ref.takeoff_sample(), ref.touchdown_sample()
    tucked = np.arange(takeoff + 1, touchdown - LANDING_REACH - TUCK_RELEASE)
    assert len(tucked) >= 8
    other = np.setdiff1d(np.arange(len(ref.t)), tucked)
    np.testing.assert_array_equal(poses["tuck"][other], poses["nominal"][other])
    tuck = poses["tuck"][tucked[0]]
    np.testing.assert_array_equal(poses["tuck"][tucked], np.broadcast_to(tuck, (len(tucked), len(tuck))))
    model = cores["tuck"].sim.models[0]
    names = [model.joint(int(model.actuator_trnid[k, 0])).name for k in range(model.nu)]
    for k, name in enumerate(names):
        low, high = model.actuator_ctrlrange[k]
        assert low <= tuck[k] <= high
        assert (abs(tuck[k]) > 1.0) == (name.endswith("hip_pitch") or name.endswith("knee")), name
    inertia = {"nominal": _inertia_about_com(cores["tuck"], poses["nominal"][tucked[0]]),
               "tuck": _inertia_about_com(cores["tuck"], tuck)}  # fmt: skip
    assert np.all(np.diag(inertia["tuck"])[:2] < 0.67 * np.diag(inertia["nominal"])[:2]), inertia
    # free flight, the joints held at each pose, the same angular momentum about the flip's axis
    axis = np.asarray(cores["tuck"].task.commanded_turn_axis(cores["tuck"].worlds[0].variant), dtype=float)
    turned = {}
    for pose, legs in (("nominal", poses["nominal"][tucked[0]]), ("tuck", tuck)):
        data = mujoco.MjData(model)
        data.qpos[:] = cores["tuck"].nominal_q
        data.qpos[:7] = [0.0, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0]
        data.qpos[7:] = legs
        data.qvel[3:6] = 1.0 / (axis @ inertia[pose] @ axis) * axis  # body frame = world frame at the identity
        data.ctrl[:] = legs
        mujoco.mj_forward(model, data)
        start = data.xquat[1].copy()
        for _ in range(round(0.3 / model.opt.timestep)):
            mujoco.mj_step(model, data)
        turned[pose] = float(rotation_about(start[None], data.xquat[1][None], axis[None])[0])
    assert turned["tuck"] > 1.3 * turned["nominal"] > 0, turned


@pytest.mark.parametrize(("field", "value"), [("flight_pose", "pike")])
def test_a_bad_flight_pose_is_named(field, value):
    with pytest.raises(ValueError, match=field):
        TaskConfig.dive(**{field: value})


@pytest.mark.parametrize(("field", "value"), [("landing_pose", "bent"), ("landing_hold", -1), ("landing_hold", 1.5)])
def test_bad_landing_settings_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        TaskConfig.dive(**{field: value})


def test_a_robot_standing_on_straight_legs_replans_a_stance_not_a_fall():
    """After a landing on straight legs the base stands 0.16-0.18 m above its standing height, over the
    oracle's airborne threshold. The env tells the oracle that the feet touch the ground (MuJoCo's
    contacts), so the settle it replans keeps the feet down from its first sample and its leg pose starts
    at the straight legs the robot stands on (within 0.05 rad), changing < 0.3 rad per sample (without
    the hint: a 1.15 rad jump of the hips); lifted 0.3 m off the terrain, the same state replans the
    ballistic fall first."""
    from ogmp.models.limits import force_profile

    core = TaskCore(TaskConfig.dive(action_offset="reference", landing_pose="straight"), 1)
    core.reset_world(0, seed=3, options={"direction": "back"})  # standing on the platform
    profile = force_profile(core.robot)
    top = int(np.argmax(profile.offsets))
    straight = profile.configurations[top, 7:]
    qpos = core.sim.qpos[0].copy()
    qpos[7:] = straight
    core.sim.reset(0, qpos=qpos, qvel=np.zeros(core.sim.nv))
    data = core.sim.data(0)
    top_surface = core.task.oracle_terrain(core.worlds[0].variant, core.config).height_at(float(qpos[0]))
    soles = min(data.site_xpos[data.model.site(name).id][2] for name in core.robot.foot_names)
    qpos[2] -= soles - top_surface  # the foot sites on the platform's top: the soles a little into it
    core.sim.reset(0, qpos=qpos, qvel=np.zeros(core.sim.nv))
    data = core.sim.data(0)
    qpos[2] += max(-data.contact[k].dist for k in range(data.ncon)) - 1e-4  # lifted to touch 0.1 mm deep
    for lift, stance in ((0.0, True), (0.3, False)):
        q = qpos.copy()
        q[2] += lift
        core.sim.reset(0, qpos=q, qvel=np.zeros(core.sim.nv))
        assert core.sim.feet_on_ground(0) is stance
        core.worlds[0].command = ("settle", {})
        core._replan(0)
        ref = core.worlds[0].ref
        assert bool(ref.contact[0].all()) is stance
        if stance:  # from the straight legs it stands on, with no jump between samples
            joints = core._ref_joints[0, : len(ref.t)]
            assert np.abs(joints[0] - straight).max() < 0.05
            assert np.abs(np.diff(joints, axis=0)).max() < 0.3
