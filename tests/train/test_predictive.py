"""World copies (``TaskCore.copy_world``), the predictive-sampling expert and its distillation."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.envs.prior import interpolate_knots
from ogmp.train.distill import DistillSettings, distill, fit_actor
from ogmp.train.predictive import PredictivePlanner, PredictiveSampling, expert_episodes
from ogmp.train.rsl_env import RslVecEnv
from ogmp.train.trainer import TrainConfig, _make_env, _Runner, load_policy, ppo_config

_DIVE = dict(action_offset="reference", landing_pose="straight")


def _config() -> TaskConfig:
    return TaskConfig.dive(**_DIVE).as_test()


@pytest.mark.parametrize("task", ["dive", "parkour"])
def test_a_copied_world_steps_on_bitwise_as_its_source(task):
    """A world copied mid-episode into another core (whose worlds held another variant) gives the same
    observations, rewards, turns and modes as its source, bit for bit, for the same actions: through the
    dive's flight and touchdown (with the reward options that keep per-sample reference arrays: the
    angular momentum, the planned stance), and through parkour's re-plans every Δt on its own track."""
    options = {"angular_momentum_weight": 0.5, "stance_air_penalty": 0.3}
    config = replace(_config(), **options) if task == "dive" else TaskConfig.parkour().as_test()
    source, copies = TaskCore(config, 1), TaskCore(config, 3)
    if task == "dive":
        source.reset_world(0, seed=0, options={"height": 1.2, "direction": "left"})
        copies.reset_world(1, seed=0, options={"height": 1.7, "direction": "back"})
    else:
        source.reset_world(0, seed=3)
        copies.reset_world(1, seed=4)
    rng = np.random.default_rng(1)
    scale = 0.05 if task == "dive" else 0.01
    for _ in range(12):
        source.step(rng.normal(0.0, scale, (1, source.sim.nu)))
    copies.copy_world(source, 0, [0, 2])
    np.testing.assert_array_equal(copies.observations()[[0, 2]], np.repeat(source.observations(), 2, axis=0))
    starts = {int(source.ref_starts[0])}
    for _ in range(60):
        u = rng.normal(0.0, scale, (1, source.sim.nu))
        obs, reward, terminated, _, info = source.step(u)
        obs_c, reward_c, terminated_c, _, info_c = copies.step(np.repeat(u, 3, axis=0))
        for j in (0, 2):
            np.testing.assert_array_equal(obs_c[j], obs[0])
            assert reward_c[j] == reward[0] and terminated_c[j] == terminated[0]
            assert info_c["flip_turn"][j] == info["flip_turn"][0] and info_c["mode"][j] == info["mode"][0]
        starts.add(int(source.ref_starts[0]))
    if task == "parkour":
        assert len(starts) >= 2, "the test must cover a re-plan after the copy"
    else:
        assert abs(info["flip_turn"][0]) > 2.0  # well into the flip
    assert copies.worlds[1].variant is not source.worlds[0].variant  # the others keep their own


def test_copy_world_names_a_bad_source_or_index():
    config = _config()
    core = TaskCore(config, 2)
    with pytest.raises(ValueError, match="source"):
        core.copy_world(TaskCore(TaskConfig.dive().as_test(), 1), 0, [0])
    with pytest.raises(ValueError, match="targets"):
        core.copy_world(TaskCore(config, 1), 0, [2])
    with pytest.raises(ValueError, match="world"):
        core.copy_world(TaskCore(config, 1), 1, [0])


def test_the_planner_never_scores_below_its_nominal_and_is_deterministic():
    """The best plan's score is at least the nominal's, computed independently by rolling the nominal out
    in a fresh copy; the same seed gives the same plan."""
    config = _config()
    settings = PredictiveSampling(samples=4, horizon=6, knot_steps=2)
    source = TaskCore(config, 1)
    source.reset_world(0, seed=0, options={"height": 1.3, "direction": "front"})
    for _ in range(5):
        source.step(np.zeros((1, source.sim.nu)))
    nominal = np.zeros((1, settings.horizon, source.sim.nu))
    plans, scores = PredictivePlanner(config, settings).plan(source, [0], nominal)
    again, scores_again = PredictivePlanner(config, settings).plan(source, [0], nominal)
    np.testing.assert_array_equal(plans, again)
    assert scores[0] == scores_again[0]
    # the nominal's own score, by hand
    check = TaskCore(config, 1)
    check.copy_world(source, 0, [0])
    total, alive = 0.0, True
    for h in range(settings.horizon):
        _, reward, terminated, _, info = check.step(nominal[:, h])
        total += (reward[0] + settings.alive_weight) if alive else 0.0
        alive = alive and not terminated[0]
    flip_over = info["mode"][0] != "flip" or info["landed"][0]
    nominal_score = total + settings.terminal_alive * alive
    nominal_score -= settings.turn_weight * abs(info["flip_turn"][0] - 2 * np.pi) * flip_over
    nominal_score += settings.flip_bonus * info["flipped"][0]  # (the nominal's offsets are zero: no action cost)
    assert scores[0] >= nominal_score - 1e-9


def test_under_a_controller_the_robot_does_what_the_controller_says_and_the_expert_labels_it():
    """DAgger: the episode is the controller's own (its length equals a plain rollout of the controller),
    while the recorded actions are the planner's."""
    config = _config()
    settings = PredictiveSampling(samples=3, horizon=4, knot_steps=2, sigma=0.2, action_weight=0.0)
    (episode,) = expert_episodes(config, [("back", 1.1)], settings, controller=lambda o: np.zeros((len(o), 10)))
    plain = TaskCore(config, 1)
    plain.reset_world(0, seed=0, options={"height": 1.1, "direction": "back"})
    length, total = 0, 0.0
    while True:
        _, reward, terminated, truncated, _ = plain.step(np.zeros((1, 10)))
        length += 1
        total += reward[0]
        if terminated[0] or truncated[0]:
            break
    assert episode.length == length and episode.total_reward == pytest.approx(total, abs=1e-12)
    assert episode.actions.shape == (length, 10) and episode.observations.shape == (length, plain.obs_size)
    assert np.abs(episode.actions).max() > 0  # the expert's labels, not the zero action taken


def test_planner_settings_are_checked():
    with pytest.raises(ValueError, match="samples"):
        PredictiveSampling(samples=1)
    with pytest.raises(ValueError, match="replan_every"):
        PredictiveSampling(horizon=2, replan_every=3)
    with pytest.raises(ValueError, match="sigma"):
        PredictiveSampling(sigma=float("nan"))
    with pytest.raises(ValueError, match=r"config\.task"):
        expert_episodes(TaskConfig.parkour(), [("back", 1.0)])
    with pytest.raises(ValueError, match="epochs"):
        DistillSettings(epochs=0)


def test_fit_actor_fits_the_actions_and_its_normaliser_holds_the_datas_statistics():
    cfg = TrainConfig(task="dive", policy="mlp", history=0, num_envs=2, mini_batches=1, steps_per_env=4,
                      mlp_hidden=(32,), action_offset="reference")  # fmt: skip
    env = RslVecEnv(_make_env(cfg, test=True, num_envs=1), seed=0)
    runner = _Runner(env, ppo_config(cfg), log_dir=None, device="cpu")
    rng = np.random.default_rng(0)
    n_obs = env.env.core.obs_size
    obs = rng.normal(3.0, 2.0, (400, n_obs)).astype(np.float32)
    weights = rng.normal(size=(n_obs, env.num_actions)) / n_obs
    actions = np.tanh(obs @ weights)
    first = fit_actor(runner, obs, actions, epochs=1, batch_size=64, learning_rate=1e-3)
    last = fit_actor(runner, obs, actions, epochs=150, batch_size=64, learning_rate=1e-3)
    assert last < 0.2 * first
    normaliser = runner.alg.actor.obs_normalizer
    np.testing.assert_allclose(normaliser.mean.numpy(), obs.mean(axis=0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(normaliser.std.numpy(), obs.std(axis=0), rtol=1e-3)


def test_distill_writes_checkpoints_that_evaluate_and_fine_tune(tmp_path):
    """A tiny distillation (behaviour cloning + one DAgger round) writes model_0/model_1/last.pt and
    distill.json; the checkpoint loads as the run's policy and its evaluation is recorded."""
    cfg = TrainConfig(task="dive", policy="mlp", history=1, num_envs=2, mini_batches=1, steps_per_env=4,
                      mlp_hidden=(32,), action_offset="reference", landing_pose="straight")  # fmt: skip
    settings = DistillSettings(episodes=2, dagger_rounds=1, dagger_episodes=1, only_flipped=False, epochs=2,
                               batch=2, eval_episodes=2)  # fmt: skip
    expert = PredictiveSampling(samples=2, horizon=2, knot_steps=1, replan_every=1)
    distill(cfg, tmp_path, settings, expert, log=lambda _: None)
    for name in ("model_0.pt", "model_1.pt", "last.pt", "config.json", "distill.json"):
        assert (tmp_path / name).is_file(), name
    report = json.loads((tmp_path / "distill.json").read_text())
    assert [r["round"] for r in report["rounds"]] == [0, 1]
    assert report["rounds"][1]["samples"] > report["rounds"][0]["samples"]
    _, _, loaded = load_policy(tmp_path, "model_1.pt")
    assert loaded.policy == "mlp"
    assert report["rounds"][1]["eval"]["episodes"] == 2


def test_plans_on_a_base_controller_are_residuals_on_it():
    """With a constant base controller c, the plans (residuals) are those planned without it from a
    nominal shifted by c, less c; the scores agree when the action cost is off (same draws, same rollouts)."""
    config = _config()
    settings = PredictiveSampling(samples=3, horizon=4, knot_steps=2, action_weight=0.0, seed=3)
    source = TaskCore(config, 1)
    source.reset_world(0, seed=0, options={"height": 1.4, "direction": "right"})
    c = np.linspace(-0.05, 0.05, source.sim.nu)
    nominal = np.zeros((1, settings.horizon, source.sim.nu))
    residual, score = PredictivePlanner(config, settings).plan(
        source, [0], nominal, base=lambda o: np.tile(c, (len(o), 1))
    )
    direct, score_direct = PredictivePlanner(config, settings).plan(source, [0], nominal + c)
    np.testing.assert_allclose(residual + c, direct, atol=1e-12)
    assert score[0] == pytest.approx(score_direct[0], abs=1e-9)


def test_an_anchor_sequence_is_a_base_too_and_continuation_runs_height_by_height():
    config = _config()
    settings = PredictiveSampling(samples=3, horizon=4, knot_steps=2, action_weight=0.0, seed=4)
    source = TaskCore(config, 1)
    source.reset_world(0, seed=0, options={"height": 1.2, "direction": "front"})
    rng = np.random.default_rng(0)
    anchor = rng.normal(0.0, 0.05, (1, settings.horizon, source.sim.nu))
    nominal = np.zeros_like(anchor)
    residual, score = PredictivePlanner(config, settings).plan(source, [0], nominal, anchor=anchor)
    direct, score_direct = PredictivePlanner(config, settings).plan(source, [0], nominal + anchor)
    np.testing.assert_allclose(residual + anchor, direct, atol=1e-12)
    assert score[0] == pytest.approx(score_direct[0], abs=1e-9)
    with pytest.raises(ValueError, match="anchor"):
        PredictivePlanner(config, settings).plan(source, [0], nominal, anchor=anchor[:, :2])
    tiny = PredictiveSampling(samples=2, horizon=2, knot_steps=1)
    variants = [("left", 1.6), ("back", 1.1), ("left", 1.0), ("back", 1.5)]
    runs = expert_episodes(config, variants, tiny, continuation=True)
    assert [(e.direction, e.height) for e in runs] == [("left", 1.0), ("back", 1.1), ("left", 1.6), ("back", 1.5)]


def test_the_mppi_update_averages_the_candidates_by_their_scores():
    """Against the candidates rebuilt by hand (same common random numbers): a very hot average is the plain
    mean of the candidates, a very cold one the best candidate."""
    config = _config()
    source = TaskCore(config, 1)
    source.reset_world(0, seed=0, options={"height": 1.5, "direction": "left"})
    nominal = np.zeros((1, 4, source.sim.nu))
    common = dict(samples=4, horizon=4, knot_steps=2, seed=2, action_weight=0.0)
    best, _ = PredictivePlanner(config, PredictiveSampling(**common)).plan(source, [0], nominal)
    cold, _ = PredictivePlanner(config, PredictiveSampling(**common, update="mppi", temperature=1e-6)).plan(
        source, [0], nominal
    )
    hot, _ = PredictivePlanner(config, PredictiveSampling(**common, update="mppi", temperature=1e9)).plan(
        source, [0], nominal
    )
    np.testing.assert_allclose(cold, best, atol=1e-9)
    draws = np.random.default_rng((2, 0)).standard_normal((4, 4 // 2 + 2, source.sim.nu))
    candidates = interpolate_knots(0.15 * draws, 2, 4)
    candidates[0] = 0.0
    np.testing.assert_allclose(hot[0], candidates.mean(axis=0), atol=1e-6)
    with pytest.raises(ValueError, match="update"):
        PredictiveSampling(update="average")
