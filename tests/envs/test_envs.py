"""The task environments: Gymnasium's checker, the paper's reward and termination, determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ogmp.envs  # noqa: F401  (registers the environments)
from ogmp.envs import DiveEnv, ParkourEnv, TaskConfig, TaskCore
from ogmp.oracles import Track, TrackElement

FLAT = Track((TrackElement("flat", 20.0),))


@pytest.mark.parametrize("env_id", ["ogmp/Parkour-v0", "ogmp/Dive-v0"])
def test_gymnasium_checker_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def test_observation_sizes_follow_the_configuration():
    assert ParkourEnv().observation_space.shape == (31 + 2 + 5 + 13,)
    assert DiveEnv().observation_space.shape == (31 + 2 + 4,)
    assert DiveEnv(observations=()).observation_space.shape == (31,)
    with pytest.raises(ValueError, match="observations: unknown part"):
        DiveEnv(observations=("lidar",))


def test_standing_against_a_settle_reference_lasts_100_steps():
    env = ParkourEnv(episode_steps=100)
    obs, _ = env.reset(seed=1, options={"track": FLAT, "mode": "settle", "params": {"v": 0.0}})
    nominal = env.core.nominal_q[7:]
    rewards = []
    for step in range(100):
        obs, reward, terminated, truncated, info = env.step(nominal)
        assert not terminated, f"terminated at step {step}: {info}"
        rewards.append(reward)
    assert truncated  # the time limit, reported as truncation
    assert np.mean(rewards) > 0.6 and min(rewards) > 0.5
    assert obs[0] == pytest.approx(env.core.robot.nominal_base_height, abs=0.05)


def test_zero_action_off_the_platform_terminates():
    env = DiveEnv()
    env.reset(seed=2, options={"height": 1.5, "direction": "front"})
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(np.zeros(10))
        if terminated:
            break
    assert terminated and not truncated
    assert info["weighted_error"] > env.config.rho or info["orientation"] + info["position"] < 0.5


def test_a_fall_ends_the_test_episode():
    env = DiveEnv(test=True)
    qpos = env.core.nominal_q.copy()
    qpos[0] = 0.6  # beyond the platform edge, at the platform's height: it falls
    qpos[2] += 1.5
    env.reset(seed=3, options={"height": 1.5, "direction": "front", "qpos": qpos})
    heights = []
    for _ in range(40):
        obs, _, terminated, _, _ = env.step(env.core.nominal_q[7:])
        heights.append(obs[0])
        if terminated:
            break
    assert terminated and obs[0] < 0.3 and max(heights) > 0.3


def test_a_fall_ends_a_training_episode_with_eq12_relaxed():
    """With Eq. 12's bounds relaxed (``min_reward`` −100, ρ 100: the fall-only training rules), a training
    episode ends at a fall as the test episode does, with and without transition grace windows (outside
    them it used to run on with the robot on the ground); above the fall line it runs on."""
    for grace in ((0, 0), (6, 60)):
        core = TaskCore(TaskConfig.dive(min_reward=-100.0, rho=100.0, transition_grace=grace), 2, nthread=0)
        for i in range(2):
            core.reset_world(i, seed=i)
            qpos = core.sim.state[i, core.sim.qpos_columns].copy()
            qpos[2] = core.terrain.heights[i] + (0.2 if i == 0 else 0.5)  # world 0 under the 0.3 m fall line
            core.sim.reset(i, qpos=qpos)
        *_, terminated, _truncated, info = core.step(np.zeros((2, core.sim.nu)))
        assert info["base_height"][0] < core.config.fall_height < info["base_height"][1]
        assert terminated.tolist() == [True, False], grace


def hand_placed(core: TaskCore, offset: np.ndarray, rotvec: np.ndarray | None = None) -> None:
    """Put world 0's base at its reference sample plus ``offset`` (and rotated), without stepping."""
    from ogmp.rotations import quat_from_rotvec, quat_multiply

    world = core.worlds[0]
    j = core._ref_sample(0)
    qpos = core.sim.qpos[0]
    qpos[0:3] = world.ref.position[j] + offset
    q = world.ref.quaternion[j]
    qpos[3:7] = q if rotvec is None else quat_multiply(q, quat_from_rotvec(rotvec))
    core.sim.reset(0, qpos=qpos)


def test_reward_terms_are_equation_11():
    core = TaskCore(TaskConfig.parkour(), 1, nthread=0)
    core.reset_world(0, seed=0, options={"track": FLAT, "mode": "settle", "params": {"v": 0.0}})
    hand_placed(core, np.array([0.0, 0.1, 0.0]), rotvec=np.array([0.0, 0.0, 0.2]))
    reward, terms = core.reward(np.zeros((1, 10)))
    torque = np.linalg.norm(core.sim.datas[0].actuator_force)
    assert terms["position_error"][0] == pytest.approx(0.1)
    assert terms["orientation_error"][0] == pytest.approx(0.2)
    expected = 0.475 * np.exp(-5 * 0.2) + 0.475 * np.exp(-5 * 0.1) + 0.05 * np.exp(-0.01 * torque)
    assert reward[0] == pytest.approx(expected, rel=1e-9)
    # on the reference exactly, with no torque and no body contact, the reward is its maximum, 1
    hand_placed(core, np.zeros(3))
    reward, terms = core.reward(np.zeros((1, 10)))
    assert reward[0] == pytest.approx(0.95 + 0.05 * np.exp(-0.01 * np.linalg.norm(core.sim.datas[0].actuator_force)))
    assert reward[0] <= 1.0


def test_the_angular_velocity_term_rewards_the_reference_spin():
    """``angular_velocity_weight`` w adds w·exp(−k_ω ‖ω − ω_ref‖) with the base's world-frame angular
    velocity: at a take-off sample of a back flip (ω_ref about 4-9 rad/s), a base spinning with the
    reference gets w (up to rounding), a base at rest w·exp(−k_ω ‖ω_ref‖); the paper's reward (w = 0) has no
    such term."""
    from ogmp.rotations import quat_to_matrix

    paper = TaskCore(TaskConfig.dive(), 1, nthread=0)
    core = TaskCore(TaskConfig.dive(angular_velocity_weight=0.2), 1, nthread=0)
    for c in (paper, core):
        c.reset_world(0, seed=0, options={"height": 1.2, "direction": "back"})
    ref = core.worlds[0].ref
    j = ref.takeoff_sample()  # the take-off
    core.steps[0] = j  # compare with sample j
    w_ref = ref.angular_velocity[j]
    assert np.linalg.norm(w_ref) > 3.0
    for spin, expected in ((w_ref, 0.2), (np.zeros(3), 0.2 * np.exp(-0.1 * np.linalg.norm(w_ref)))):
        qpos = core.sim.state[0, core.sim.qpos_columns].copy()
        qpos[3:7] = ref.quaternion[j]
        qvel = np.zeros(core.sim.nv)
        qvel[3:6] = quat_to_matrix(ref.quaternion[j]).T @ spin  # MuJoCo's free joint: body frame
        core.sim.reset(0, qpos=qpos, qvel=qvel)
        reward, terms = core.reward(np.zeros((1, 10)))
        assert terms["angular_velocity"][0] == pytest.approx(expected, rel=1e-9)
        rest = terms["orientation"] + terms["position"] + terms["torque"] + terms["contact"]
        assert reward[0] == pytest.approx(rest[0] + expected, rel=1e-12)
    _, terms = paper.reward(np.zeros((1, 10)))
    assert "angular_velocity" not in terms
    with pytest.raises(ValueError, match="angular_velocity_weight"):
        TaskConfig.dive(angular_velocity_weight=-1.0)


def _rigid_spin(core: TaskCore, quaternion: np.ndarray, omega: np.ndarray) -> None:
    """World 0 at the nominal joint pose, oriented ``quaternion``, spinning rigidly at ``omega`` (world)."""
    from ogmp.rotations import quat_to_matrix

    qpos = core.nominal_q.copy()
    qpos[:3] = [0.0, 0.0, 3.0]  # in the air, away from every terrain
    qpos[3:7] = quaternion
    qvel = np.zeros(core.sim.nv)
    qvel[3:6] = quat_to_matrix(quaternion).T @ omega  # MuJoCo's free joint: body frame
    core.sim.reset(0, qpos=qpos, qvel=qvel)


def test_the_whole_body_angular_momentum_is_that_of_the_bodies_summed():
    """``BatchedSim.angular_momentum`` (the scene's subtree sensor) against the bodies' momenta summed by
    hand for a rigid spin, Σ m_i d_i × (ω × d_i) + R_i I_i R_iᵀ ω about the CoM, at a tilted orientation;
    and after a control step of free flight it is unchanged (no external moment about the CoM)."""
    from ogmp.rotations import quat_from_rotvec

    core = TaskCore(TaskConfig.dive(), 1, nthread=0)
    core.reset_world(0, seed=0)
    omega = np.array([1.5, -4.0, 2.5])
    _rigid_spin(core, quat_from_rotvec(np.array([0.3, -0.5, 0.2])), omega)
    model, data = core.sim.models[0], core.sim.data(0)
    bodies = np.arange(1, model.nbody)
    mass = model.body_mass[bodies]
    com = (mass[:, None] * data.xipos[bodies]).sum(axis=0) / mass.sum()
    expected = np.zeros(3)
    for b in bodies:
        d = data.xipos[b] - com
        R = data.ximat[b].reshape(3, 3)
        spin = R @ np.diag(model.body_inertia[b]) @ R.T @ omega
        expected += model.body_mass[b] * np.cross(d, np.cross(omega, d)) + spin
    measured = core.sim.angular_momentum()[0]
    np.testing.assert_allclose(measured, expected, rtol=1e-9, atol=1e-9)
    core.sim.step(core.sim.ctrl.copy())  # the joints' servos act inside the body: L is kept
    np.testing.assert_allclose(core.sim.angular_momentum()[0], expected, rtol=1e-3)


def test_the_angular_momentum_term_rewards_the_reference_spin():
    """``angular_momentum_weight`` w adds w·exp(−k_L ‖L − L_ref‖), L_ref the SRB reference's inertia (turned
    to the sample's orientation) times its angular velocity: at a back flip's take-off sample, the robot
    in the nominal pose spinning rigidly with the reference's ω gets w (the SRB inertia is the nominal
    pose's), at rest w·exp(−k_L ‖L_ref‖) (L_ref about 3 N·m·s); the paper's reward has no such term."""
    paper = TaskCore(TaskConfig.dive(), 1, nthread=0)
    core = TaskCore(TaskConfig.dive(angular_momentum_weight=0.4, angular_momentum_scale=0.5), 1, nthread=0)
    for c in (paper, core):
        c.reset_world(0, seed=0, options={"height": 1.2, "direction": "back"})
    ref = core.worlds[0].ref
    j = ref.takeoff_sample()
    core.steps[0] = j
    L_ref = core._ref_angular_momentum[0, j]
    assert 2.0 < np.linalg.norm(L_ref) < 5.0
    for spin, expected in ((ref.angular_velocity[j], 0.4), (np.zeros(3), 0.4 * np.exp(-0.5 * np.linalg.norm(L_ref)))):
        _rigid_spin(core, ref.quaternion[j], spin)
        reward, terms = core.reward(np.zeros((1, 10)))
        assert terms["angular_momentum"][0] == pytest.approx(expected, rel=1e-6)
        rest = terms["orientation"] + terms["position"] + terms["torque"] + terms["contact"]
        assert reward[0] == pytest.approx(rest[0] + expected, rel=1e-12)
    _, terms = paper.reward(np.zeros((1, 10)))
    assert "angular_momentum" not in terms
    with pytest.raises(ValueError, match="angular_momentum_scale"):
        TaskConfig.dive(angular_momentum_scale=float("nan"))


def test_the_upright_bonus_rewards_an_upright_trunk_and_leaves_eq12_alone():
    """``upright_bonus`` b adds b while the trunk is tilted less than ``landed_tilt`` and nothing when it is
    tilted more (a quarter turn about x here); Eq. 12's reward rule sees the reward without it (a bonus
    that lifts the reward over ``min_reward`` does not keep the episode going)."""
    from ogmp.rotations import quat_from_rotvec

    paper = TaskCore(TaskConfig.dive(), 1, nthread=0)
    core = TaskCore(TaskConfig.dive(upright_bonus=0.5, min_reward=1.2), 1, nthread=0)  # over Eq. 11's maximum
    for c in (paper, core):
        c.reset_world(0, seed=0, options={"height": 1.2, "direction": "back"})
    for tilt, bonus in ((0.0, 0.5), (np.pi / 2, 0.0)):
        for c in (paper, core):
            qpos = c.sim.state[0, c.sim.qpos_columns].copy()
            qpos[3:7] = quat_from_rotvec(np.array([tilt, 0.0, 0.0]))
            c.sim.reset(0, qpos=qpos)
        r_paper, _ = paper.reward(np.zeros((1, 10)))
        reward, terms = core.reward(np.zeros((1, 10)))
        assert terms["upright"][0] == bonus
        assert reward[0] == pytest.approx(r_paper[0] + bonus, rel=1e-12)
        assert core.terminated(reward, terms)[0]  # upright, the reward with the bonus is over 1.2: it ends still
    _, terms = paper.reward(np.zeros((1, 10)))
    assert "upright" not in terms
    with pytest.raises(ValueError, match="upright_bonus"):
        TaskConfig.dive(upright_bonus=-1.0)


def test_the_stance_air_penalty_fires_only_off_the_ground_in_a_planned_stance():
    """``stance_air_penalty`` p subtracts p where the reference plans a foot on the ground and the robot has
    none there: 0 standing on the platform at the start (planned stance), p with the robot lifted 0.2 m
    over it, 0 lifted at a flight sample of the reference (none planned); the paper's reward has no such
    term, and the penalty comes out of the reward otherwise unchanged."""
    paper = TaskCore(TaskConfig.dive(), 1, nthread=0)
    core = TaskCore(TaskConfig.dive(stance_air_penalty=0.4), 1, nthread=0)
    for c in (paper, core):
        c.reset_world(0, seed=0, options={"height": 1.2, "direction": "back"})
    ref = core.worlds[0].ref
    flight = ref.takeoff_sample() + 3
    assert ref.contact[0].any() and not ref.contact[flight].any()
    start = core.sim.state[0, core.sim.qpos_columns].copy()
    for sample, lift, expected in ((0, 0.0, 0.0), (0, 0.2, -0.4), (flight, 0.2, 0.0)):
        for c in (paper, core):
            qpos = start.copy()
            qpos[2] += lift
            c.sim.reset(0, qpos=qpos)
            c.steps[0] = sample
        assert core.sim.feet_on_ground(0) == (lift == 0.0)
        r_paper, _ = paper.reward(np.zeros((1, 10)))
        reward, terms = core.reward(np.zeros((1, 10)))
        assert terms["stance_air"][0] == expected
        assert reward[0] == pytest.approx(r_paper[0] + expected, rel=1e-12)
    _, terms = paper.reward(np.zeros((1, 10)))
    assert "stance_air" not in terms
    with pytest.raises(ValueError, match="stance_air_penalty"):
        TaskConfig.dive(stance_air_penalty=-0.1)


def test_termination_fires_exactly_at_rho():
    config = TaskConfig.dive()
    core = TaskCore(config, 1, nthread=0)
    core.reset_world(0, seed=0, options={"height": 1.2, "direction": "back"})
    for offset, expected in ((config.rho - 1e-6, False), (config.rho + 1e-6, True)):
        hand_placed(core, np.array([0.0, 0.0, offset]))
        _, terms = core.reward(np.zeros((1, 10)))
        assert terms["weighted_error"][0] == pytest.approx(offset)
        assert bool(core.terminated(np.ones(1), terms)[0]) is expected
    # the x error does not count for the dive (W picks z)
    hand_placed(core, np.array([0.5, 0.0, 0.0]))
    _, terms = core.reward(np.zeros((1, 10)))
    assert not core.terminated(np.ones(1), terms)[0]
    assert core.terminated(np.array([0.49]), terms)[0]  # a reward below 0.5 ends it too


@pytest.mark.parametrize("cls", [ParkourEnv, DiveEnv])
def test_same_seed_and_actions_give_identical_observations(cls):
    actions = np.random.default_rng(0).normal(0.0, 0.3, (25, 10))

    def rollout():
        env = cls()
        obs = [env.reset(seed=11)[0]]
        for a in actions:
            o, _, terminated, truncated, _ = env.step(a)
            obs.append(o)
            if terminated or truncated:
                break
        return np.array(obs)

    a, b = rollout(), rollout()
    np.testing.assert_array_equal(a, b)


def test_reference_is_indexed_by_env_time():
    env = ParkourEnv()
    env.reset(seed=5, options={"track": FLAT})
    first = env.reference
    for _ in range(env.config.horizon):
        env.step(env.core.nominal_q[7:])
        if env.reference is not first:
            break
    # the reference is replaced exactly when its samples are used up
    assert env.core.ref_starts[0] in (0, env.config.horizon)


def test_rgb_array_frames_show_the_robot_and_its_ghost():
    try:
        env = DiveEnv(render_mode="rgb_array", width=160, height=120)
        env.reset(seed=0, options={"height": 1.2, "direction": "front"})
        frame = env.render()
    except Exception as exc:  # no offscreen GL on this machine
        pytest.skip(f"offscreen rendering unavailable: {exc}")
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    green = (frame[..., 1].astype(int) - frame[..., 0] > 40).sum()
    assert green > 20  # the translucent green ghost is drawn
    no_ghost = DiveEnv(render_mode="rgb_array", width=160, height=120, ghost=False)
    no_ghost.reset(seed=0, options={"height": 1.2, "direction": "front"})
    assert (no_ghost.render()[..., 1].astype(int) - no_ghost.render()[..., 0] > 40).sum() < green
    env.close()
    no_ghost.close()


def test_an_encoder_latent_becomes_the_mode_command(tmp_path):
    from ogmp.encoder import EncoderConfig, build_dataset, save_encoder, train_encoder
    from ogmp.oracles import make_oracle

    dataset = build_dataset("dive", make_oracle("prev"), n_variants=2, n_states=1)
    trained, _ = train_encoder(dataset, EncoderConfig(epochs=2, latent=2))
    path = save_encoder(tmp_path / "dive_encoder.pt", trained)
    env = DiveEnv(encoder=str(path))
    assert env.observation_space.shape == (31 + 2 + 2,)
    obs, _ = env.reset(seed=0, options={"height": 1.3, "direction": "left"})
    np.testing.assert_allclose(obs[-2:], trained.encode(env.reference), rtol=1e-6)


def test_batched_terrain_height_equals_each_worlds_terrain():
    """The padded per-world arrays give Track.height_at for every parkour world (tracks of different
    lengths) and the platform-or-ground rule for every dive world."""
    core = TaskCore(TaskConfig.parkour(), 3, nthread=0)
    rng = np.random.default_rng(2)
    for i, length in enumerate((1.5, 6.0, 3.0)):
        core.reset_world(i, options={"track": Track.random(rng, length)})
    x = rng.uniform(-1.0, 8.0, (3, 200))
    x[:, :5] = np.array([w.variant.edges[:5] for w in core.worlds])  # exactly on element edges
    h = core.terrain_height(x, np.zeros_like(x))
    for i, world in enumerate(core.worlds):
        np.testing.assert_array_equal(h[i], world.variant.height_at(x[i]))
    dive = TaskCore(TaskConfig.dive(), 2, nthread=0)
    dive.reset_world(0, options={"height": 1.2, "direction": "left"})
    dive.reset_world(1, options={"height": 1.6, "direction": "back"})
    pts = rng.uniform(-1.0, 1.0, (2, 100, 2))
    h = dive.terrain_height(pts[..., 0], pts[..., 1])
    edge = dive.config.platform_edge
    np.testing.assert_array_equal(h[0], np.where(pts[0, :, 1] <= edge, 1.2, 0.0))
    np.testing.assert_array_equal(h[1], np.where(-pts[1, :, 0] <= edge, 1.6, 0.0))


def test_standing_upright_below_the_platform_is_a_landing_but_not_a_flip():
    """Placed on the ground beyond the edge, upright: ``landed`` (upright on the ground below the platform),
    but the base has turned nothing about the commanded axis, so not ``flipped``: stepping off the edge and
    landing upright is not a flip. The turn accumulates from the episode's start."""
    env = DiveEnv(test=True)
    qpos = env.core.nominal_q.copy()
    qpos[0] = 1.5  # well beyond the front edge, standing on the ground
    env.reset(seed=3, options={"height": 1.2, "direction": "front", "qpos": qpos})
    np.testing.assert_allclose(env.core._turn_axis[0], [0.0, 1.0, 0.0])  # front: ẑ × x̂
    _, _, _, _, info = env.step(env.core.nominal_q[7:])
    assert info["landed"] and not info["flipped"]
    assert abs(info["flip_turn"]) < 0.05
