"""Reference state initialisation and the observation history of the task core."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ogmp.envs.core import TaskConfig, TaskCore, proprioception_size
from ogmp.rotations import quat_conjugate, quat_multiply, quat_to_matrix, rotation_about, rotvec_from_quat


@pytest.fixture(scope="module")
def rsi_core():
    return TaskCore(TaskConfig.dive(rsi_fraction=1.0), 1)


def test_rsi_starts_on_a_reference_sample_and_continues_the_reference_from_it(rsi_core):
    core = rsi_core
    seen_air = seen_stance = 0
    for seed in range(12):
        core.reset_world(0, seed=seed)
        ref = core.worlds[0].ref
        j = int(-core.ref_starts[0])
        assert 0 <= j < ref.horizon
        qpos = core.sim.state[0, core.sim.qpos_columns]
        qvel = core.sim.state[0, core.sim.qvel_columns]
        np.testing.assert_allclose(qpos[:2], ref.position[j, :2], atol=1e-12)
        assert abs(qpos[2] - ref.position[j, 2]) < 0.03  # moved onto (not into) the terrain by centimetres at most
        np.testing.assert_allclose(qpos[3:7], ref.quaternion[j], atol=1e-12)
        np.testing.assert_allclose(qvel[:3], ref.linear_velocity[j], atol=1e-12)
        np.testing.assert_allclose(quat_to_matrix(qpos[3:7]) @ qvel[3:6], ref.angular_velocity[j], atol=1e-9)
        data = core.sim.data(0)
        assert all(data.contact[k].dist > -1e-6 for k in range(data.ncon))  # nothing starts inside the terrain
        if ref.contact[j].any():
            seen_stance += 1  # the legs hold the base at its height: a foot sole on the terrain
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
            lowest = np.inf
            for name in ("L_foot", "R_foot"):
                g = data.model.geom(name).id
                points = data.geom_xpos[g] + (corners * data.model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3).T
                lowest = min(lowest, points[:, 2].min())
            ground = core.terrain_height(qpos[None, :1], qpos[None, 1:2])[0, 0]
            assert 0.0 <= lowest - ground < 2e-3
        else:
            seen_air += 1
            np.testing.assert_allclose(qpos[7:], core.nominal_q[7:])
        # the state after the next step is compared with the reference's next sample
        core.step(np.zeros((1, core.sim.nu)))
        np.testing.assert_allclose(core._last_ref[0][0], ref.position[min(j + 1, ref.horizon)])
    assert seen_air and seen_stance


def test_an_rsi_window_draws_its_starts_within_that_part_of_the_reference():
    """(0.7, 1.0) of a dive's flip: every start lies in its last 30 % (the last flight samples and the
    landing); over 24 seeds the starts cover most of that window and none lies before it."""
    core = TaskCore(TaskConfig.dive(rsi_fraction=1.0, rsi_window=(0.7, 1.0)), 1)
    starts = []
    for seed in range(24):
        core.reset_world(0, seed=seed)
        horizon = core.worlds[0].ref.horizon
        j = int(-core.ref_starts[0])
        assert int(np.floor(0.7 * horizon)) <= j < horizon
        starts.append(j / horizon)
    assert max(starts) - min(starts) > 0.2


def test_the_test_env_and_explicit_starts_ignore_rsi():
    core = TaskCore(TaskConfig.dive(rsi_fraction=1.0).as_test(), 1)
    for seed in range(3):
        core.reset_world(0, seed=seed)
        assert core.ref_starts[0] == 0
    train = TaskCore(TaskConfig.dive(rsi_fraction=1.0), 1)
    train.reset_world(0, seed=0, options={"qpos": train.task.start_qpos(train.nominal_q, train.task.draw_variant(
        np.random.default_rng(0), train.config, {"height": 1.2}))})  # fmt: skip
    assert train.ref_starts[0] == 0


def test_rsi_along_a_parkour_chain_queries_the_next_references():
    core = TaskCore(TaskConfig.parkour(oracle="li", rsi_fraction=1.0, rsi_steps=90), 1)
    later = 0
    for seed in range(8):
        core.reset_world(0, seed=seed)
        later += core.worlds[0].ref.mode.mode != "pace" or core.sim.state[0, 1] > 0.5  # moved on along the track
        assert 0 <= -core.ref_starts[0] < core.worlds[0].ref.horizon
    assert later


def test_the_history_holds_the_previous_proprioception_and_joint_targets():
    core = TaskCore(TaskConfig.dive(history=2), 2)
    for i in range(2):
        core.reset_world(i, seed=i)
    n_prop, nu = proprioception_size(core.sim.nu), core.sim.nu
    hist = dict(core.layout)["history"]
    obs0 = core.observations()
    first = obs0[:, hist].reshape(2, 2, n_prop + nu)
    for k in range(2):  # before the episode: its first state, held at its joint positions
        np.testing.assert_array_equal(first[:, k, :n_prop], obs0[:, :n_prop])
        np.testing.assert_allclose(first[:, k, n_prop:], core.sim.ctrl, rtol=1e-6)
    a1 = np.full((2, nu), 0.05)
    obs1, *_ = core.step(a1)
    a2 = np.full((2, nu), -0.05)
    obs2, *_ = core.step(a2)
    h2 = obs2[:, hist].reshape(2, 2, n_prop + nu)
    np.testing.assert_array_equal(h2[:, 0, :n_prop], obs1[:, :n_prop])
    np.testing.assert_allclose(h2[:, 0, n_prop:], a2, rtol=1e-6)
    np.testing.assert_array_equal(h2[:, 1, :n_prop], obs0[:, :n_prop])
    np.testing.assert_allclose(h2[:, 1, n_prop:], a1, rtol=1e-6)


BAD_SETTINGS = [
    ("rsi_fraction", 1.5),
    ("history", -1),
    ("rsi_steps", 0),
    ("robot_file", "/no/such.xml"),
    ("transition_grace", (1, -1)),
    ("rsi_window", (0.8, 0.2)),
    ("rsi_window", (0.0, 1.5)),
    ("rsi_window", (0.5,)),
    ("rsi_reuse", -1),
    ("rsi_reuse", 1.5),
    ("rsi_momentum_scale", (1.0, 0.5)),
    ("rsi_momentum_scale", (-0.1, 1.0)),
    ("rsi_momentum_scale", (0.0, float("inf"))),
]


@pytest.mark.parametrize(("field", "value"), BAD_SETTINGS)
def test_bad_rsi_and_history_settings_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        TaskConfig.dive(**{field: value})


def test_transition_grace_suspends_eq12_around_contact_changes_but_not_a_fall():
    """Holding still from the dive's start: the paper's rule ends every episode at the take-off (the reference
    rises and spins away); with a grace of 3 steps before and 10 after each planned contact change the
    episode runs on through the window and ends after it; a fall ends a graced episode at once."""
    lengths = {}
    for grace in ((0, 0), (3, 10)):
        core = TaskCore(TaskConfig.dive(transition_grace=grace), 4)
        for i in range(4):
            core.reset_world(i, seed=200 + i)
        takeoff = [w.ref.takeoff_sample() for w in core.worlds]
        steps = np.zeros(4, dtype=int)
        alive = np.ones(4, dtype=bool)
        for _ in range(60):
            *_, terminated, truncated, _info = core.step(np.zeros((4, core.sim.nu)))
            steps[alive] += 1
            alive &= ~(terminated | truncated)
        lengths[grace] = (steps, np.array(takeoff))
    paper, takeoff = lengths[(0, 0)]
    graced, _ = lengths[(3, 10)]
    assert np.all(paper <= takeoff)  # ended by Eq. 12 before the flight
    assert np.all(graced >= takeoff + 10)  # the window after the take-off ran out first
    core = TaskCore(TaskConfig.dive(transition_grace=(100, 100)), 1)
    core.reset_world(0, seed=0)
    qpos = core.sim.state[0, core.sim.qpos_columns].copy()
    qpos[2] = core.terrain.heights[0] + 0.2  # the base 0.2 m over the platform: under the fall line
    core.sim.reset(0, qpos=qpos)
    *_, terminated, _truncated, _info = core.step(np.zeros((1, core.sim.nu)))
    assert terminated[0]


def test_a_reference_sample_starts_any_env_there_the_test_env_included():
    """``options["reference_sample"]`` j: the world starts on its first reference's sample j (base pose and
    velocity from it, the reference continuing from j) in the test env as in training; out-of-range or
    non-integer samples are named."""
    core = TaskCore(TaskConfig.dive().as_test(), 1)
    core.reset_world(0, seed=5, options={"direction": "front", "height": 1.2})
    ref = core.worlds[0].ref
    touchdown = ref.touchdown_sample()
    for j in (touchdown - 3, touchdown):
        core.reset_world(0, seed=5, options={"direction": "front", "height": 1.2, "reference_sample": j})
        assert int(-core.ref_starts[0]) == j
        qvel = core.sim.state[0, core.sim.qvel_columns]
        np.testing.assert_allclose(qvel[:3], core.worlds[0].ref.linear_velocity[j], atol=1e-12)
        core.step(np.zeros((1, core.sim.nu)))
        np.testing.assert_allclose(core._last_ref[0][0], core.worlds[0].ref.position[j + 1])
    for bad in (-1, ref.horizon, 2.5, True):
        with pytest.raises(ValueError, match="reference_sample"):
            core.reset_world(0, seed=5, options={"direction": "front", "height": 1.2, "reference_sample": bad})


def test_rsi_reuse_restarts_on_the_last_drawn_reference_which_a_fresh_query_reproduces():
    """With ``rsi_reuse`` 2 and every episode an RSI start, a world's unseeded resets run in groups of
    three on one platform: the first draws it and queries the oracle, the next two start on that same
    reference (no query), then a new platform is drawn. The reused reference and its leg pose are what
    a fresh world given that platform queries; a seeded reset always draws anew."""
    cfg = TaskConfig.dive(rsi_fraction=1.0, rsi_reuse=2, action_offset="reference")
    core = TaskCore(cfg, 1)
    core.reset_world(0, seed=3)
    variants, refs = [core.worlds[0].variant], [core.worlds[0].ref]
    for _ in range(5):
        core.reset_world(0)
        variants.append(core.worlds[0].variant)
        refs.append(core.worlds[0].ref)
    assert refs[1] is refs[0] and refs[2] is refs[0] and refs[3] is not refs[0]
    assert refs[4] is refs[3] and refs[5] is refs[3]
    assert variants[1] is variants[0] and variants[3].height != variants[0].height
    # an independent world, given the reused platform, queries the same reference and leg pose
    platform = variants[5]
    fresh = TaskCore(TaskConfig.dive(action_offset="reference"), 1)
    fresh.reset_world(0, seed=0, options={"height": platform.height, "direction": platform.direction})
    ref = fresh.worlds[0].ref
    np.testing.assert_allclose(refs[5].position, ref.position, atol=1e-9)
    np.testing.assert_allclose(refs[5].quaternion, ref.quaternion, atol=1e-9)
    n1 = len(ref.t)
    np.testing.assert_allclose(core._ref_joints[0, :n1], fresh._ref_joints[0, :n1], atol=1e-9)
    # the reused episode still starts on a sample of it, as an RSI start does
    j = int(-core.ref_starts[0])
    np.testing.assert_allclose(core.sim.state[0, core.sim.qpos_columns][3:7], refs[5].quaternion[j], atol=1e-12)
    core.reset_world(0, seed=11)
    assert core.worlds[0].ref is not refs[5]


def test_an_rsi_flight_start_with_the_action_offset_puts_the_joints_at_its_pose():
    """With ``action_offset`` "reference" a flight start's joints are the offset's pose at that sample
    (straight legs aimed at the touchdown in the last flight samples with ``landing_pose`` "straight"),
    so that the zero action does not swing the legs at the start."""
    cfg = TaskConfig.dive(action_offset="reference", landing_pose="straight")
    core = TaskCore(cfg, 1)
    core.reset_world(0, seed=2, options={"direction": "back", "height": 1.2})
    ref = core.worlds[0].ref
    touchdown = ref.touchdown_sample()
    for j in (touchdown - 2, touchdown - 8):
        core.reset_world(0, seed=2, options={"direction": "back", "height": 1.2, "reference_sample": j})
        assert not ref.contact[j].any()
        joints = core.sim.state[0, core.sim.qpos_columns][7:]
        np.testing.assert_allclose(joints, core._ref_joints[0, j], atol=1e-12)
    assert np.abs(core._ref_joints[0, touchdown - 2]).max() > 0.1  # reaching: not the nominal pose


@pytest.mark.parametrize("scale", [0.0, 0.5])
def test_a_scaled_momentum_start_scales_spin_and_travel_and_turns_back_towards_the_touchdown(scale):
    """A start 5 flight samples before a back flip's touchdown with its momentum scaled: the whole robot's
    CoM falls as the reference's and travels at the scale × its horizontal velocity (MuJoCo's subtree
    velocity, an independent computation), the angular velocity is the reference's × the scale, and the
    orientation still to turn before the touchdown is scaled too (0: the touchdown's own orientation);
    the turn counted so far is that of the scaled orientation."""
    core = TaskCore(TaskConfig.dive(), 1)
    options = {"direction": "back", "height": 1.2}
    core.reset_world(0, seed=0, options=options)
    ref = core.worlds[0].ref
    touchdown = ref.touchdown_sample()
    j = touchdown - 5
    core.reset_world(0, seed=0, options={**options, "reference_sample": j, "momentum_scale": scale})
    qpos, qvel = core.sim.qpos[0], core.sim.qvel[0]
    data = core.sim.data(0)
    mujoco.mj_subtreeVel(data.model, data)
    np.testing.assert_allclose(data.subtree_linvel[1], [scale, scale, 1.0] * ref.com_velocity[j], atol=1e-6)
    assert abs(ref.com_velocity[j, 0]) > 0.5  # a back flip travels: the scale shows
    R = quat_to_matrix(qpos[3:7])
    np.testing.assert_allclose(R @ qvel[3:6], scale * ref.angular_velocity[j], atol=1e-9)
    remaining = rotvec_from_quat(quat_multiply(quat_conjugate(ref.quaternion[touchdown]), qpos[3:7]))
    full = rotvec_from_quat(quat_multiply(quat_conjugate(ref.quaternion[touchdown]), ref.quaternion[j]))
    np.testing.assert_allclose(remaining, scale * full, atol=1e-9)
    axis = core._turn_axis[0]
    turned = np.sum(rotation_about(ref.quaternion[:touchdown], ref.quaternion[1 : touchdown + 1], axis))
    still_to_turn = float((quat_to_matrix(ref.quaternion[touchdown]) @ full) @ axis)  # negative: the turn ahead
    assert abs(core._turned[0] - (turned + scale * still_to_turn)) < 1e-6


def test_a_dive_that_never_leaves_the_platform_ends_when_its_flip_is_over():
    """With ``end_on_platform``, a robot holding its standing pose on the platform (the transition grace
    covering the whole flight) ends its training episode at the step its flip reference is used up;
    without it, the episode goes on into the settle re-planned where it stands. The test env ignores it."""
    runs = {}
    for end, test in ((True, False), (False, False), (True, True)):
        config = TaskConfig.dive(transition_grace=(6, 60), end_on_platform=end, platform_heights=(1.2, 1.2))
        core = TaskCore(config.as_test() if test else config, 1)
        core.reset_world(0, seed=0, options={"direction": "back"})
        horizon = int(core._ref_horizon[0])
        hold = core.nominal_q[7:][None]
        steps = 0
        while steps < horizon + 9:
            _, _, terminated, truncated, info = core.step(hold)
            steps += 1
            if terminated[0] or truncated[0]:
                break
        runs[(end, test)] = (steps, bool(terminated[0]), horizon, info["base_height"][0])
    step, terminated, horizon, height = runs[(True, False)]
    assert terminated and step == horizon and height > 0.3  # ended standing, not fallen
    assert runs[(False, False)][0] == horizon + 9  # went on
    assert runs[(True, True)][0] == runs[(True, True)][2] + 9
    with pytest.raises(ValueError, match="end_on_platform"):
        TaskConfig.parkour(end_on_platform=True)
