"""Open-loop action priors (``TaskConfig.action_prior``) and their search (``ogmp.train.open_loop``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.envs.prior import MODE_SIZE_PARAMS, OpenLoopPrior
from ogmp.envs.symmetry import mirror_map
from ogmp.train.open_loop import (
    PriorSearch,
    _search_config,
    build_arrival_prior,
    build_prior,
    optimise_open_loop,
    record_arrivals,
    refine_prior,
    rollout_scores,
    variant_options,
)


def _prior(nu: int = 3, k: int = 4, knot_steps: int = 2, seed: int = 0) -> OpenLoopPrior:
    rng = np.random.default_rng(seed)
    return OpenLoopPrior(("back", "left"), np.array([1.0, 1.5]), knot_steps, rng.normal(size=(2, 2, k, nu)))


@settings(max_examples=30, deadline=None)
@given(height=st.floats(0.5, 2.0), step=st.integers(0, 6), seed=st.integers(0, 100))
def test_the_sequence_interpolates_knots_in_time_and_height(height, step, seed):
    """Against a direct evaluation: linear in time between knots, linear in height between grid heights
    (clipped outside), zero at the span's end."""
    prior = _prior(seed=seed)
    seq = prior.sequence("left", height)
    assert seq.shape == (prior.span + 1, 3)
    h = min(max(height, 1.0), 1.5)
    w = (h - 1.0) / 0.5
    knots = (1 - w) * prior.knots[1, 0] + w * prior.knots[1, 1]
    if step >= prior.span:
        expected = np.zeros(3)
    else:
        k, frac = divmod(step, prior.knot_steps)
        expected = knots[k] + (frac / prior.knot_steps) * (knots[k + 1] - knots[k])
    np.testing.assert_allclose(seq[min(step, prior.span)], expected, atol=1e-12)


def test_a_prior_round_trips_through_its_file_and_bad_files_are_named(tmp_path):
    prior = _prior()
    path = prior.save(tmp_path / "prior.npz")
    back = OpenLoopPrior.load(path)
    assert back.directions == prior.directions and back.knot_steps == prior.knot_steps
    np.testing.assert_array_equal(back.knots, prior.knots)
    np.testing.assert_array_equal(back.heights, prior.heights)
    with pytest.raises(ValueError, match="path"):
        prior.save(tmp_path / "prior.bin")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="action_prior"):
        OpenLoopPrior.load(tmp_path / "junk.npz")
    with pytest.raises(ValueError, match="knots"):
        OpenLoopPrior(("back",), np.array([1.0]), 2, np.zeros((2, 1, 3, 3)))
    with pytest.raises(ValueError, match="heights"):
        OpenLoopPrior(("back",), np.array([1.5, 1.0]), 2, np.zeros((1, 2, 3, 3)))
    with pytest.raises(ValueError, match="direction"):
        prior.sequence("front", 1.2)
    with pytest.raises(ValueError, match="action_prior"):
        TaskConfig.dive(action_prior=str(tmp_path / "missing.npz"))
    with pytest.raises(ValueError, match="trigger"):  # a dive's prior (from the true start) is not parkour's
        TaskCore(TaskConfig.parkour(action_prior=str(path)), 1)
    assert OpenLoopPrior.load(path).trigger == "start"
    with pytest.raises(ValueError, match="trigger"):
        OpenLoopPrior(("jump",), np.array([0.2]), 2, np.zeros((1, 1, 3, 3)), trigger="sometimes")
    with pytest.raises(ValueError, match="directions"):  # a mode prior holds hop modes
        OpenLoopPrior(("back",), np.array([0.2]), 2, np.zeros((1, 1, 3, 3)), trigger="mode")


@pytest.fixture(scope="module")
def prior_file(tmp_path_factory):
    nu = TaskCore(TaskConfig.dive().as_test(), 1).sim.nu
    rng = np.random.default_rng(7)
    knots = 0.15 * rng.normal(size=(1, 2, 6, nu))
    path = tmp_path_factory.mktemp("prior") / "back.npz"
    return OpenLoopPrior(("back",), np.array([1.1, 1.4]), 3, knots).save(path)


def test_a_zero_action_on_the_prior_replays_the_prior_as_actions(prior_file):
    """The env with the prior and a zero action steps exactly as the env without it given the prior's
    offsets as its actions (both on the reference's leg pose), step for step."""
    base = TaskConfig.dive(action_offset="reference").as_test()
    with_prior = TaskCore(TaskConfig(**{**base.__dict__, "action_prior": str(prior_file)}), 1)
    without = TaskCore(base, 1)
    options = {"height": 1.3, "direction": "back"}
    with_prior.reset_world(0, seed=0, options=options)
    without.reset_world(0, seed=0, options=options)
    offsets = OpenLoopPrior.load(prior_file).sequence("back", 1.3)
    for t in range(20):
        _, r1, *_ = with_prior.step(np.zeros((1, with_prior.sim.nu)))
        _, r2, *_ = without.step(offsets[min(t, len(offsets) - 1)][None])
        np.testing.assert_array_equal(with_prior.sim.state, without.sim.state)
        np.testing.assert_array_equal(r1, r2)


def test_a_reference_start_takes_the_prior_from_its_sample(prior_file):
    """An RSI start at sample j adds the prior's offset of step j (and j + 1 at the next step)."""
    config = TaskConfig.dive(action_offset="reference", action_prior=str(prior_file))
    core = TaskCore(config, 1)
    j = 7
    core.reset_world(0, seed=0, options={"height": 1.3, "direction": "back", "reference_sample": j})
    offsets = OpenLoopPrior.load(prior_file).sequence("back", 1.3)
    for k in (j, j + 1):
        joints = core._ref_joints[0, core.steps[0] + 1 - core.ref_starts[0]]
        core.step(np.zeros((1, core.sim.nu)))
        np.testing.assert_allclose(core.sim.ctrl[0], joints + offsets[k], atol=1e-12)


def test_the_search_scores_the_zero_prior_first_and_never_loses_it():
    """The search's best is at least the zero prior's score (its first mean), computed independently by
    rolling the zeros out; the best-so-far history never decreases; the same seed gives the same knots."""
    search = PriorSearch(samples=4, elites=2, iterations=2, knot_steps=5, span=10, rollout_steps=15, n_heights=2)
    config = TaskConfig.dive(action_offset="reference")
    result = optimise_open_loop(config, "back", 1.2, search)
    again = optimise_open_loop(config, "back", 1.2, search)
    np.testing.assert_array_equal(result.knots, again.knots)
    core = TaskCore(config.as_test(), 2)
    zero = rollout_scores(core, np.zeros((1, search.n_knots, core.sim.nu)), "back", [1.17, 1.23], search)
    assert result.score >= zero["score"][0] - 1e-9
    assert all(b >= a for a, b in zip(result.history, result.history[1:], strict=False))
    with pytest.raises(ValueError, match="elites"):
        PriorSearch(samples=2, elites=3)
    with pytest.raises(ValueError, match="objective"):  # parkour's priors are take-offs
        optimise_open_loop(TaskConfig.parkour(), "jump", 0.2, search)
    with pytest.raises(ValueError, match="direction"):
        optimise_open_loop(TaskConfig.parkour(), "back", 0.2, replace(search, objective="takeoff"))


def test_the_right_flip_is_the_left_one_mirrored():
    search = PriorSearch(samples=2, elites=1, iterations=1, knot_steps=5, span=5, rollout_steps=6, n_heights=1)
    config = TaskConfig.dive(action_offset="reference")
    prior, results = build_prior(config, [1.2], directions=("left",), search=search)
    assert prior.directions == ("left", "right")
    mirror = mirror_map(TaskCore(config.as_test(), 1))
    np.testing.assert_array_equal(prior.knots[1, 0], mirror.actions(results[("left", 1.2)].knots))
    np.testing.assert_array_equal(mirror.actions(prior.knots[1, 0]), prior.knots[0, 0])


def test_a_second_sweep_runs_back_and_keeps_each_heights_better_result():
    """``sweeps=2``: the heights are searched up, then down again, each from its neighbour's kept knots; the
    kept score of every height is at least the one-sweep search's (the first sweep is the same search);
    a bad sweep count is named."""
    search = PriorSearch(samples=3, elites=1, iterations=2, knot_steps=5, span=5, rollout_steps=8, n_heights=1)
    config = TaskConfig.dive(action_offset="reference")
    seen: list[float] = []
    _, once = build_prior(config, [1.1, 1.4], directions=("back",), search=search)
    _, twice = build_prior(
        config, [1.1, 1.4], directions=("back",), search=search, sweeps=2, progress=lambda d, h, r: seen.append(h)
    )
    assert seen == [1.1, 1.4, 1.4, 1.1]
    for h in (1.1, 1.4):
        assert twice[("back", h)].score >= once[("back", h)].score
    with pytest.raises(ValueError, match="sweeps"):
        build_prior(config, [1.1], directions=("back",), search=search, sweeps=0)


def test_a_symmetric_search_keeps_the_legs_mirrored():
    """A back flip's offsets are their own mirror image (each leg the other's)."""
    search = PriorSearch(
        samples=3, elites=1, iterations=2, knot_steps=5, span=5, rollout_steps=6, n_heights=1, symmetric=None
    )
    config = TaskConfig.dive(action_offset="reference")
    mirror = mirror_map(TaskCore(config.as_test(), 1))
    back = optimise_open_loop(config, "back", 1.2, search).knots
    np.testing.assert_allclose(mirror.actions(back), back, atol=1e-12)
    assert np.abs(back).max() > 0  # a drawn candidate beat the zero mean (not only the zeros kept)


def test_a_run_keeps_its_own_copy_of_the_prior_and_evaluates_with_it(tmp_path, prior_file):
    """``ogmp-train --action-prior`` copies the file into the run (config.json names it relative to the run),
    so the run's test env still has it after the original is gone; the eval reads it from there, and a
    shipped policy carries its own copy."""
    import json
    import shutil

    from ogmp.cli import eval_main, train_main
    from ogmp.train.trainer import PRIOR_FILE, _read_config

    original = tmp_path / "elsewhere.npz"
    shutil.copyfile(prior_file, original)
    run = tmp_path / "run"
    train_main([
        *("--task", "dive", "--num-envs", "2", "--mini-batches", "1", "--steps-per-env", "4", "--iterations", "1"),
        *("--action-offset", "reference", "--action-prior", str(original), "--eval-episodes", "0"),
        *("--run-dir", str(run)),
    ])  # fmt: skip
    original.unlink()
    assert json.loads((run / "config.json").read_text())["action_prior"] == PRIOR_FILE
    cfg = _read_config(run)
    assert cfg.action_prior == str(run / PRIOR_FILE)
    np.testing.assert_array_equal(OpenLoopPrior.load(cfg.action_prior).knots, OpenLoopPrior.load(prior_file).knots)
    eval_main(["--run-dir", str(run), "--episodes", "2", "--num-envs", "2"])
    assert json.loads((run / "eval_last.json").read_text())["episodes"] == 2
    from ogmp.train.shipping import ship_policy

    shipped = ship_policy(run, "tiny", episodes=2, root=tmp_path / "policies")
    assert json.loads((shipped / "config.json").read_text())["action_prior"] == PRIOR_FILE
    np.testing.assert_array_equal(OpenLoopPrior.load(shipped / PRIOR_FILE).knots, OpenLoopPrior.load(prior_file).knots)
    assert _read_config(shipped).action_prior == str(shipped / PRIOR_FILE)


def test_recorded_states_start_rsi_episodes_in_the_whole_robot_state(tmp_path, prior_file):
    """States recorded from the prior's own rollouts (test env, zero action) restart training episodes: the
    MuJoCo state is the record's exactly, the reference and prior continue from its step, the turn so far is
    kept; the step after equals the recording's next step (same state, targets and reference sample)."""
    from ogmp.train.open_loop import record_states, save_states

    config = TaskConfig.dive(action_offset="reference", action_prior=str(prior_file), platform_heights=(1.2, 1.3))
    states = record_states(config, 2, (5, 8), seed=1)
    assert set(states["step"]) == {5, 6, 7} and len(states["step"]) == 6
    path = save_states(tmp_path / "states.npz", states)
    core = TaskCore(TaskConfig(**{**config.__dict__, "rsi_states": str(path), "rsi_fraction": 1.0}), 1)
    compared = 0
    for seed in range(8):
        core.reset_world(0, seed=seed)
        q = core.sim.state[0, core.sim.qpos_columns]
        match = [r for r in range(6) if np.array_equal(states["qpos"][r], q)]
        assert len(match) == 1
        r = match[0]
        np.testing.assert_array_equal(core.sim.state[0, core.sim.qvel_columns], states["qvel"][r])
        assert core.ref_starts[0] == -states["step"][r] and core._turned[0] == states["turn"][r]
        variant = core.worlds[0].variant
        assert (variant.height, variant.direction) == (states["height"][r], states["direction"][r])
        core.step(np.zeros((1, core.sim.nu)))
        same_episode = (states["height"] == variant.height) & (states["step"] == states["step"][r] + 1)
        for k in np.flatnonzero(same_episode):  # the recording went on from that state: so does the world
            np.testing.assert_allclose(core.sim.state[0, core.sim.qpos_columns], states["qpos"][k], atol=1e-9)
            compared += 1
    assert compared > 0
    reusing = TaskCore(TaskConfig(**{**core.config.__dict__, "rsi_reuse": 3, "rsi_fraction": 0.5}), 1)
    for seed in range(6):  # with rsi_reuse too, an RSI start is a recorded state or the true start, never both
        reusing.reset_world(0, seed=seed)
        q = reusing.sim.state[0, reusing.sim.qpos_columns]
        recorded = any(np.array_equal(states["qpos"][r], q) for r in range(6))
        assert recorded or reusing.ref_starts[0] == 0
    with pytest.raises(ValueError, match="rsi_states"):
        TaskConfig.dive(rsi_states=str(tmp_path / "none.npz"))


def test_a_stance_start_without_the_action_offset_takes_the_stance_pose_plus_the_prior(prior_file):
    """An RSI start in planned contact puts the legs at the stance pose (no action offset) and the prior's
    offset of that step on top of it, not the prior on the nominal pose."""
    core = TaskCore(TaskConfig.dive(action_prior=str(prior_file)), 1)
    core.reset_world(0, seed=0, options={"height": 1.3, "direction": "back", "reference_sample": 2})
    ref = core.worlds[0].ref
    assert ref.contact[2].any()
    offsets = OpenLoopPrior.load(prior_file).sequence("back", 1.3)
    expected = core.reference_joints(ref, 0)[2] + offsets[2]
    np.testing.assert_allclose(core.sim.state[0, core.sim.qpos_columns][7:], expected, atol=1e-12)


def _episode(direction: str, height: float, actions: np.ndarray, flipped: bool = True):
    from ogmp.train.predictive import ExpertEpisode

    obs = np.zeros((len(actions), 2), dtype=np.float32)
    return ExpertEpisode(direction, height, obs, actions, len(actions), 0.0, 6.3 if flipped else 0.0, flipped, 1.0)


@settings(max_examples=25, deadline=None)
@given(height=st.floats(0.9, 1.9), seed=st.integers(0, 50))
def test_a_prior_from_landed_episodes_replays_them_and_interpolates_between_them(height, seed):
    """Against a direct computation: at a landed episode's own height the prior's sequence is its actions
    (the shorter one held at its last action), between two landed heights the linear blend, outside the
    nearest; an episode that did not land is not used."""
    from ogmp.train.open_loop import prior_from_episodes

    rng = np.random.default_rng(seed)
    low, high, junk = rng.normal(size=(5, 3)), rng.normal(size=(4, 3)), rng.normal(size=(5, 3))
    episodes = [
        _episode("back", 1.0, low),
        _episode("back", 1.3, junk, flipped=False),
        _episode("back", 1.6, high),
        _episode("left", 1.2, high),
    ]
    prior = prior_from_episodes(episodes, [1.0, 1.6, height], directions=["back", "left"])
    assert prior.directions == ("back", "left") and prior.knot_steps == 1
    held = np.vstack([high, high[-1:]])  # padded to the longest (5 steps)
    for h in (1.0, 1.6, height):
        seq = prior.sequence("back", h)[:5]
        w = float(np.clip((h - 1.0) / 0.6, 0.0, 1.0))
        np.testing.assert_allclose(seq, (1 - w) * low + w * held, atol=1e-12)
        np.testing.assert_allclose(prior.sequence("left", h)[:5], held, atol=1e-12)
    np.testing.assert_array_equal(prior.sequence("back", 1.0)[:5], low)
    with pytest.raises(ValueError, match="front"):
        prior_from_episodes(episodes, [1.0], directions=["front"])
    with pytest.raises(ValueError, match="landed"):
        prior_from_episodes([_episode("back", 1.0, junk, flipped=False)])


def test_a_recorded_state_with_the_episodes_prior_continues_the_episode(tmp_path):
    """States recorded along an episode (open-loop replay) and its prior (from the same episode): an RSI
    start at the recorded state of step 6 with zero policy actions follows the episode's own path (the
    replay's base position within 1 mm over the next 4 steps; only the solver's warm start differs)."""
    from dataclasses import replace

    from ogmp.train.open_loop import prior_from_episodes, record_episode_states, save_states

    config = TaskConfig.dive(action_offset="reference", landing_pose="straight")
    nu = TaskCore(config.as_test(), 1).sim.nu
    actions = 0.05 * np.random.default_rng(3).normal(size=(20, nu))
    episode = _episode("back", 1.2, actions)
    states = record_episode_states(config, [episode], (6, 7))
    assert states["step"].tolist() == [6] and states["direction"].tolist() == ["back"]
    prior = prior_from_episodes([episode]).save(tmp_path / "prior.npz")
    path = save_states(tmp_path / "states.npz", states)
    replay = TaskCore(config.as_test(), 1)
    replay.reset_world(0, seed=0, options={"height": 1.2, "direction": "back"})
    for t in range(6):
        replay.step(actions[t][None])
    np.testing.assert_array_equal(replay.sim.state[0, replay.sim.qpos_columns], states["qpos"][0])
    rsi = TaskCore(replace(config, action_prior=str(prior), rsi_states=str(path), rsi_fraction=1.0), 1)
    rsi.reset_world(0, seed=0)
    np.testing.assert_allclose(rsi.sim.state[0, rsi.sim.qpos_columns], states["qpos"][0], atol=1e-12)
    for t in range(6, 10):
        replay.step(actions[t][None])
        rsi.step(np.zeros((1, nu)))
        np.testing.assert_allclose(rsi.sim.qpos[0, :3], replay.sim.qpos[0, :3], atol=1e-3)
    with pytest.raises(ValueError, match="steps"):
        record_episode_states(config, [episode], (5, 5))


def test_the_record_option_starts_any_env_in_a_recorded_state(tmp_path, prior_file):
    """Reset option ``record``: the test env (which never draws RSI starts) starts world 0 in the given
    recorded state on its variant, its reference continuing from the record's step and the turn so far
    kept, as an RSI start of the training env does; records out of range, options beside it and an env
    without recorded states are refused, naming the option."""
    from dataclasses import replace

    from ogmp.train.open_loop import record_states, save_states

    config = TaskConfig.dive(action_offset="reference", action_prior=str(prior_file), platform_heights=(1.2, 1.3))
    states = record_states(config, 2, (5, 8), seed=1)
    path = save_states(tmp_path / "states.npz", states)
    test = TaskCore(replace(config, rsi_states=str(path)).as_test(), 1)
    for r in (0, 4):
        test.reset_world(0, seed=0, options={"record": r})
        np.testing.assert_array_equal(test.sim.state[0, test.sim.qpos_columns], states["qpos"][r])
        np.testing.assert_array_equal(test.sim.state[0, test.sim.qvel_columns], states["qvel"][r])
        assert test.ref_starts[0] == -states["step"][r] and test._turned[0] == states["turn"][r]
        variant = test.worlds[0].variant
        assert (variant.height, variant.direction) == (states["height"][r], states["direction"][r])
    test.reset_world(0, seed=0)  # without the option the test env starts from the true start
    assert test.ref_starts[0] == 0 and test.sim.state[0, test.sim.qpos_columns][2] > 1.2
    for bad in ({"record": 6}, {"record": -1}, {"record": 1.0}, {"record": 0, "height": 1.2}):
        with pytest.raises(ValueError, match=r"options\.record"):
            test.reset_world(0, options=bad)
    with pytest.raises(ValueError, match=r"options\.record"):
        TaskCore(config.as_test(), 1).reset_world(0, options={"record": 0})


def test_the_takeoff_objective_scores_the_state_after_the_takeoff_against_the_reference():
    """``objective="takeoff"``: for the zero knots, the figures are the errors of the state 2 samples after
    the reference's take-off, computed here independently by stepping the env with zero actions (the
    whole body's angular momentum summed over MuJoCo's bodies, the base against the reference's sample);
    a short search lowers the momentum error below the zero prior's (its spin is a third of the
    reference's); a bad objective is named."""
    from ogmp.rotations import quat_conjugate, quat_multiply, rotvec_from_quat

    config = TaskConfig.dive(action_offset="reference", landing_pose="straight")
    search = PriorSearch(
        samples=12, elites=3, iterations=4, knot_steps=3, span=12, rollout_steps=14, n_heights=1,
        objective="takeoff", symmetric=True,
    )  # fmt: skip
    core = TaskCore(config.as_test(), 1)
    zero = rollout_scores(core, np.zeros((1, search.n_knots, core.sim.nu)), "back", [1.2], search)
    check = TaskCore(config.as_test(), 1)
    check.reset_world(0, seed=0, options={"height": 1.2, "direction": "back"})
    ref = check.worlds[0].ref
    k = ref.takeoff_sample() + 2
    for _ in range(k):
        check.step(np.zeros((1, check.sim.nu)))
    model, data = check.sim.models[0], check.sim.data(0)
    mujoco_bodies = range(1, model.nbody)
    mass = model.body_mass[1:]
    com = (mass[:, None] * data.xipos[1:]).sum(axis=0) / mass.sum()
    momentum = np.zeros(3)
    for b in mujoco_bodies:  # Σ m d × v + R I Rᵀ ω from the bodies' velocities (cvel: angular, linear at the CoM)
        R = data.ximat[b].reshape(3, 3)
        omega = data.cvel[b, :3]
        v = data.cvel[b, 3:] + np.cross(omega, data.xipos[b] - data.subtree_com[0])  # at the body's CoM
        momentum += (
            model.body_mass[b] * np.cross(data.xipos[b] - com, v) + R @ np.diag(model.body_inertia[b]) @ R.T @ omega
        )
    L_ref = check.reference_angular_momentum(ref)[k]
    base = check.sim.base_state(0)
    e_o = np.linalg.norm(rotvec_from_quat(quat_multiply(quat_conjugate(ref.quaternion[k]), base[3:7])))
    # the sensor reads the state at the start of the control step's last 2 ms substep (in flight, L barely moves)
    assert zero["momentum_error"][0] == pytest.approx(np.linalg.norm(momentum - L_ref), rel=1e-4)
    assert zero["velocity_error"][0] == pytest.approx(np.linalg.norm(base[7:10] - ref.linear_velocity[k]), rel=1e-9)
    assert zero["position_error"][0] == pytest.approx(np.linalg.norm(base[:3] - ref.position[k]), rel=1e-9)
    assert zero["orientation_error"][0] == pytest.approx(e_o, rel=1e-9)
    assert zero["momentum_error"][0] > 1.0  # the untrained prior leaves with too little spin
    result = optimise_open_loop(config, "back", 1.2, search)
    assert result.score > zero["score"][0]
    assert result.figures["momentum_error"] < zero["momentum_error"][0]
    with pytest.raises(ValueError, match="objective"):
        PriorSearch(objective="landing")


def test_an_exclusive_prior_drives_alone_over_its_span(prior_file):
    """``prior_exclusive``: within the prior's span from the true start the env steps as with a zero action
    whatever the action, and records 0 in the action history; from the span on the action counts again;
    without a prior the option is refused, naming it."""
    base = TaskConfig.dive(action_offset="reference", action_prior=str(prior_file), history=1).as_test()
    exclusive = TaskCore(TaskConfig(**{**base.__dict__, "prior_exclusive": True}), 1)
    zero = TaskCore(base, 1)
    for core in (exclusive, zero):
        core.reset_world(0, seed=0, options={"height": 1.3, "direction": "back"})
    span = OpenLoopPrior.load(prior_file).span
    rng = np.random.default_rng(0)
    nu = zero.sim.nu
    for _ in range(span):
        obs, *_ = exclusive.step(0.2 * rng.normal(size=(1, nu)))
        obs_zero, *_ = zero.step(np.zeros((1, nu)))
        np.testing.assert_array_equal(exclusive.sim.state, zero.sim.state)
        np.testing.assert_array_equal(obs, obs_zero)
    action = 0.2 * rng.normal(size=(1, nu))
    exclusive.step(action)
    zero.step(np.zeros((1, nu)))
    np.testing.assert_allclose(exclusive.sim.ctrl - zero.sim.ctrl, action, atol=1e-12)
    with pytest.raises(ValueError, match="prior_exclusive"):
        TaskConfig.dive(prior_exclusive=True)


def test_refining_a_prior_adds_searched_heights_and_keeps_its_own(prior_file):
    """``refine_prior``: the grid gains the new heights; the prior's own knots are kept bit for bit; each new
    height's search starts from the knots the env would interpolate there (the mean of the two neighbours'
    at the midpoint, computed here) and keeps a score at least theirs (rolled out here); the right flip's
    new knots are the left's mirrored; a search with another knot layout is refused, naming it. A run
    config with an exclusive prior can be searched in (its own prior is dropped for the search)."""
    search = PriorSearch(samples=3, elites=1, iterations=2, knot_steps=5, span=5, rollout_steps=6, n_heights=1)
    config = TaskConfig.dive(action_offset="reference", action_prior=str(prior_file), prior_exclusive=True)
    nu = TaskCore(config.as_test(), 1).sim.nu
    rng = np.random.default_rng(3)
    prior = OpenLoopPrior(("back", "left", "right"), np.array([1.0, 1.4]), 5, 0.2 * rng.normal(size=(3, 2, 2, nu)))
    seen: list[tuple[str, float]] = []
    refined, results = refine_prior(
        config, prior, [1.0, 1.2, 1.4], search, progress=lambda d, h, r: seen.append((d, h))
    )
    assert seen == [("back", 1.2), ("left", 1.2)]
    np.testing.assert_array_equal(refined.heights, [1.0, 1.2, 1.4])
    np.testing.assert_array_equal(refined.knots[:, [0, 2]], prior.knots)
    plain = TaskConfig.dive(action_offset="reference").as_test()  # the search's scene: no prior of its own
    core = TaskCore(plain, 1)
    for a, direction in enumerate(("back", "left")):
        midpoint = 0.5 * (prior.knots[a, 0] + prior.knots[a, 1])
        np.testing.assert_allclose(prior.knots_at(direction, 1.2), midpoint, atol=1e-12)
        start = rollout_scores(core, midpoint[None], direction, [1.2], search)["score"][0]
        assert results[(direction, 1.2)].score >= start - 1e-9
        np.testing.assert_array_equal(refined.knots[a, 1], results[(direction, 1.2)].knots)
    mirror = mirror_map(TaskCore(config.as_test(), 1))
    np.testing.assert_array_equal(refined.knots[2, 1], mirror.actions(results[("left", 1.2)].knots))
    with pytest.raises(ValueError, match="knot_steps"):
        refine_prior(config, prior, [1.2], PriorSearch(knot_steps=3, span=6))


def test_refining_some_directions_leaves_the_others_as_they_ran(prior_file):
    """``refine_prior(directions=...)``: only those are searched; another direction's knots at a new height
    are its old interpolation (the midpoint of its neighbours', computed here), so it runs as before; with
    the left flip searched the right one is its mirror; a direction the prior lacks is refused by name."""
    search = PriorSearch(samples=3, elites=1, iterations=2, knot_steps=5, span=5, rollout_steps=6, n_heights=1)
    config = TaskConfig.dive(action_offset="reference")
    nu = TaskCore(config.as_test(), 1).sim.nu
    rng = np.random.default_rng(5)
    prior = OpenLoopPrior(("back", "left", "right"), np.array([1.0, 1.4]), 5, 0.2 * rng.normal(size=(3, 2, 2, nu)))
    midpoints = 0.5 * (prior.knots[:, 0] + prior.knots[:, 1])
    seen: list[tuple[str, float]] = []
    refined, results = refine_prior(
        config, prior, [1.2], search, directions=["back"], progress=lambda d, h, r: seen.append((d, h))
    )
    assert seen == [("back", 1.2)] and set(results) == {("back", 1.2)}
    np.testing.assert_array_equal(refined.knots[0, 1], results[("back", 1.2)].knots)
    np.testing.assert_allclose(refined.knots[1:, 1], midpoints[1:], atol=1e-12)
    np.testing.assert_array_equal(refined.knots[:, [0, 2]], prior.knots)
    seen.clear()
    refined, results = refine_prior(
        config, prior, [1.2], search, directions=["left"], progress=lambda d, h, r: seen.append((d, h))
    )
    assert seen == [("left", 1.2)]
    mirror = mirror_map(TaskCore(config.as_test(), 1))
    np.testing.assert_array_equal(refined.knots[2, 1], mirror.actions(results[("left", 1.2)].knots))
    np.testing.assert_allclose(refined.knots[0, 1], midpoints[0], atol=1e-12)
    with pytest.raises(ValueError, match="directions"):
        refine_prior(config, prior, [1.2], search, directions=["front"])


@pytest.fixture(scope="module")
def jump_prior_file(tmp_path_factory):
    nu = TaskCore(TaskConfig.parkour().as_test(), 1).sim.nu
    knots = 0.1 * np.random.default_rng(3).normal(size=(1, 2, 5, nu))
    path = tmp_path_factory.mktemp("prior") / "jump.npz"
    return OpenLoopPrior(("jump",), np.array([0.2, 0.35]), 3, knots, trigger="mode").save(path)


def test_a_mode_prior_runs_from_the_start_of_each_jump_reference(jump_prior_file):
    """Parkour (trigger "mode"): from standing before a 0.3 m block the first reference is that jump, and
    the env with the prior and a zero action steps exactly as the env without it given the prior's offsets
    at the jump's height change as actions; on a flat track (pace) the prior adds nothing, and an exclusive
    prior leaves the policy's action in force there. A dive refuses a mode prior, by its trigger."""
    base = TaskConfig.parkour(action_offset="reference").as_test()
    with_prior = TaskCore(replace(base, action_prior=str(jump_prior_file)), 1)
    without = TaskCore(base, 1)
    options = variant_options(without, "jump", 0.3, PriorSearch())
    with_prior.reset_world(0, seed=0, options=options)
    without.reset_world(0, seed=0, options=options)
    ref = with_prior.worlds[0].ref
    assert ref.mode.mode == "jump" and ref.mode.params["h"] == pytest.approx(0.3)
    prior = OpenLoopPrior.load(jump_prior_file)
    offsets = prior.sequence("jump", 0.3)
    assert prior.span + 3 < ref.horizon  # the loop stays within the jump's reference
    for t in range(prior.span + 3):
        with_prior.step(np.zeros((1, with_prior.sim.nu)))
        without.step(offsets[min(t, prior.span)][None])
        np.testing.assert_array_equal(with_prior.sim.state, without.sim.state)
    from ogmp.oracles import Track, TrackElement

    flat = {"track": Track((TrackElement("flat", 5.0),), x0=0.0)}
    exclusive = TaskCore(replace(base, action_prior=str(jump_prior_file), prior_exclusive=True), 1)
    exclusive.reset_world(0, seed=0, options=flat)
    assert exclusive.worlds[0].ref.mode.mode == "pace"
    action = 0.05 * np.ones((1, exclusive.sim.nu))
    j = exclusive.steps[0] + 1 - exclusive.ref_starts[0]
    joints = exclusive._ref_joints[0, j].copy()
    exclusive.step(action)
    np.testing.assert_allclose(exclusive.sim.ctrl[0] - joints, action[0], atol=1e-12)  # no offset, no zeroing
    with pytest.raises(ValueError, match="trigger"):
        TaskCore(TaskConfig.dive(action_offset="reference", action_prior=str(jump_prior_file)), 1)


def test_a_parkour_search_builds_a_mode_prior_for_the_jump():
    """The take-off search runs for parkour's jump from standing before the edge and returns a prior that
    parkour's env takes (trigger "mode"), its offsets left-right symmetric with ``symmetric`` None."""
    search = PriorSearch(samples=3, elites=1, iterations=1, knot_steps=4, span=8, rollout_steps=16, n_heights=1,
                         objective="takeoff", symmetric=None)  # fmt: skip
    config = TaskConfig.parkour(action_offset="reference")
    prior, results = build_prior(config, [0.25], directions=("jump",), search=search)
    assert prior.trigger == "mode" and prior.directions == ("jump",)
    assert prior.knots.shape == (1, 1, search.n_knots, TaskCore(config.as_test(), 1).sim.nu)
    mirror = mirror_map(TaskCore(config.as_test(), 1))
    np.testing.assert_allclose(mirror.actions(prior.knots[0, 0]), prior.knots[0, 0], atol=1e-12)
    assert np.isfinite(results[("jump", 0.25)].score)


@pytest.fixture(scope="module")
def zero_arrivals():
    """Arrivals of the zero action on 6 parkour test tracks (seeded): both hop modes, from standing at the
    track's start and moving later."""
    config = TaskConfig.parkour(action_offset="reference")
    nu = TaskCore(config.as_test(), 1).sim.nu
    return config, record_arrivals(config, lambda obs: np.zeros((len(obs), nu)), 6, seed=0)


def test_an_arrival_is_where_a_hop_reference_begins_and_a_world_restarts_there(zero_arrivals):
    """Every recorded arrival is a jump or leap with its size parameter; a test-env world reset from its
    options stands in exactly that state and its oracle plans the same hop (mode and size). Scored from a
    moving arrival, the zero candidate's take-off errors are those of the env stepped by hand from that
    state (the base against the reference 2 samples after its take-off). Bad inputs are named."""
    config, arrivals = zero_arrivals
    assert {a.mode for a in arrivals} == {"jump", "leap"}
    assert any(a.step == 0 for a in arrivals) and any(a.step > 0 and abs(a.qvel[0]) > 0.2 for a in arrivals)
    search = PriorSearch(samples=2, elites=1, iterations=1, knot_steps=4, span=8, rollout_steps=40, n_heights=1,
                         objective="takeoff", symmetric=None)  # fmt: skip
    check = TaskCore(_search_config(config, search), 1)
    for a in arrivals:
        check.reset_world(0, seed=0, options=a.options())
        ref = check.worlds[0].ref
        assert ref.mode.mode == a.mode
        assert ref.mode.params[MODE_SIZE_PARAMS[a.mode]] == pytest.approx(a.size, abs=1e-12)
        np.testing.assert_array_equal(check.sim.state[0, check.sim.qpos_columns], a.qpos)
    moving = next(a for a in arrivals if a.step > 0 and abs(a.qvel[0]) > 0.2 and a.mode == "leap")
    core = TaskCore(_search_config(config, search), 1)
    zero = rollout_scores(core, np.zeros((1, search.n_knots, core.sim.nu)), "leap", [moving.size], search, [moving])
    check.reset_world(0, seed=0, options=moving.options())
    ref = check.worlds[0].ref
    k = ref.takeoff_sample() + search.takeoff_after
    for _ in range(k):
        check.step(np.zeros((1, check.sim.nu)))
    base = check.sim.base_state(0)
    assert zero["velocity_error"][0] == pytest.approx(np.linalg.norm(base[7:10] - ref.linear_velocity[k]), rel=1e-9)
    assert zero["position_error"][0] == pytest.approx(np.linalg.norm(base[:3] - ref.position[k]), rel=1e-9)
    with pytest.raises(ValueError, match="starts"):
        optimise_open_loop(config, "jump", 0.3, search, starts=[moving])  # a leap's arrival for a jump
    with pytest.raises(ValueError, match="starts"):
        optimise_open_loop(TaskConfig.dive(), "back", 1.2, replace(search, objective="flip"), starts=[moving])
    with pytest.raises(ValueError, match=r"config\.task"):
        record_arrivals(TaskConfig.dive(), lambda obs: np.zeros((len(obs), 10)), 1)
    with pytest.raises(ValueError, match="modes"):
        record_arrivals(config, lambda obs: np.zeros((len(obs), 10)), 1, modes=("pace",))


def test_the_offset_weight_charges_the_mean_squared_offset(zero_arrivals):
    """``offset_weight``: the take-off score of the same rollouts less the weight times each candidate's mean
    squared offset over its knots and joints [rad²], computed here from the knots."""
    config, arrivals = zero_arrivals
    start = next(a for a in arrivals if a.mode == "jump")
    search = PriorSearch(samples=3, elites=1, iterations=1, knot_steps=4, span=8, rollout_steps=40, n_heights=1,
                         objective="takeoff", symmetric=None)  # fmt: skip
    core = TaskCore(_search_config(config, search), 3)
    knots = np.random.default_rng(0).normal(scale=0.2, size=(3, search.n_knots, core.sim.nu))
    plain = rollout_scores(core, knots, "jump", [start.size], search, [start])
    charged = rollout_scores(core, knots, "jump", [start.size], replace(search, offset_weight=2.0), [start])
    np.testing.assert_allclose(charged["score"], plain["score"] - 2.0 * (knots**2).mean(axis=(1, 2)), rtol=1e-12)
    np.testing.assert_array_equal(charged["velocity_error"], plain["velocity_error"])
    with pytest.raises(ValueError, match="offset_weight"):
        PriorSearch(offset_weight=-1.0)


def test_a_prior_from_arrivals_holds_each_mode_on_the_union_of_the_grids(zero_arrivals, tmp_path):
    """``build_arrival_prior`` searches every mode's sizes from its nearest arrivals and returns a "mode"
    prior on the union of the grids, a mode's knots at another mode's size those of its own nearest size;
    parkour's env takes it."""
    config, arrivals = zero_arrivals
    search = PriorSearch(samples=2, elites=1, iterations=1, knot_steps=4, span=8, rollout_steps=40, n_heights=1,
                         objective="takeoff", symmetric=None)  # fmt: skip
    prior, results = build_arrival_prior(config, arrivals, {"jump": [0.22, 0.5], "leap": [0.24]}, search, per_size=2)
    assert prior.trigger == "mode" and prior.directions == ("jump", "leap")
    np.testing.assert_allclose(prior.heights, [0.22, 0.24, 0.5])
    jump, leap = prior.knots
    np.testing.assert_array_equal(jump[0], results[("jump", 0.22)].knots)
    np.testing.assert_array_equal(jump[1], results[("jump", 0.22)].knots)  # nearest own size to 0.24
    np.testing.assert_array_equal(jump[2], results[("jump", 0.5)].knots)
    for b in range(3):
        np.testing.assert_array_equal(leap[b], results[("leap", 0.24)].knots)
    path = prior.save(tmp_path / "arrival_prior.npz")
    TaskCore(TaskConfig.parkour(action_offset="reference", action_prior=str(path)), 1)
    # started from a prior, each size's search scores that prior's knots first: never worse than them there
    _, results_again = build_arrival_prior(config, arrivals, {"jump": [0.22, 0.5]}, search, per_size=2,
                                           initial=prior)  # fmt: skip
    for size in (0.22, 0.5):
        assert results_again[("jump", size)].score >= results[("jump", size)].score
    with pytest.raises(ValueError, match="initial"):
        build_arrival_prior(config, arrivals, {"jump": [0.3]}, replace(search, span=12), initial=prior)
    with pytest.raises(ValueError, match="arrivals"):
        build_arrival_prior(config, [a for a in arrivals if a.mode == "leap"], {"jump": [0.3]}, search)
    with pytest.raises(ValueError, match="sizes"):
        build_arrival_prior(config, arrivals, {"pace": [0.3]}, search)


def test_states_recorded_under_a_controller_are_its_rollouts(prior_file):
    """``record_states(controller=...)``: the controller gets the test env's observations every step and its
    actions drive the recording; a controller of zeros records exactly what the zero action does, another
    one other states."""
    from ogmp.train.open_loop import record_states

    config = TaskConfig.dive(action_offset="reference", action_prior=str(prior_file), platform_heights=(1.2, 1.3))
    nu = TaskCore(config, 1).sim.nu
    seen = []

    def zeros(obs):
        seen.append(obs.shape)
        return np.zeros((obs.shape[0], nu))

    base = record_states(config, 2, (5, 8), seed=1)
    same = record_states(config, 2, (5, 8), seed=1, controller=zeros)
    assert len(seen) == 8 and all(shape[0] == 2 for shape in seen)
    for key in base:
        np.testing.assert_array_equal(base[key], same[key])
    bent = record_states(config, 2, (5, 8), seed=1, controller=lambda obs: np.full((obs.shape[0], nu), 0.2))
    assert not np.allclose(bent["qpos"], base["qpos"])


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 400),
    weights=st.lists(st.floats(0.0, 10.0), min_size=4, max_size=4).filter(lambda w: sum(w) > 0.01),
)
def test_direction_counts_share_the_episodes_in_proportion(n, weights):
    """Largest remainder: the counts sum to ``n``, each is within one of its exact share, a zero weight
    gets none, and a larger weight never gets fewer episodes than a smaller one."""
    from ogmp.train.open_loop import direction_counts

    counts = direction_counts(n, weights)
    share = n * np.array(weights) / sum(weights)
    assert sum(counts) == n
    assert all(abs(c - s) < 1.0 for c, s in zip(counts, share, strict=True))
    assert all(c == 0 for c, w in zip(counts, weights, strict=True) if w == 0)
    for a in range(4):
        for b in range(4):
            if weights[a] > weights[b]:
                assert counts[a] >= counts[b]


def test_direction_counts_refuse_bad_weights_by_name():
    from ogmp.train.open_loop import direction_counts

    for bad in ([1, 1, 1], [0, 0, 0, 0], [1, -1, 1, 1], [1, float("nan"), 1, 1]):
        with pytest.raises(ValueError, match="direction_weights"):
            direction_counts(8, bad)


def test_weighted_recordings_fly_each_direction_in_proportion(prior_file):
    """``record_states(direction_weights=...)``: 3 : 1 : 0 : 0 of 8 episodes fly six front flips and two back
    ones (every episode alive at the first recorded step), and each recorded state is the one the same
    variant's zero-action episode passes through (an unweighted recording of the same heights)."""
    from ogmp.train.open_loop import record_states

    config = TaskConfig.dive(action_offset="reference", platform_heights=(1.2, 1.3))
    low = 3
    states = record_states(config, 8, (low, low + 2), seed=4, direction_weights=[3, 1, 0, 0])
    first = states["step"] == low
    assert sorted(states["direction"][first].tolist()) == ["back"] * 2 + ["front"] * 6
    # independently: each front world's state at that step from its own reset and zero actions
    core = TaskCore(config.as_test(), 1)
    for j in np.flatnonzero(first & (states["direction"] == "front"))[:2]:
        core.reset_world(0, seed=0, options={"height": float(states["height"][j]), "direction": "front"})
        for _ in range(low):
            core.step(np.zeros((1, core.sim.nu)))
        np.testing.assert_allclose(states["qpos"][j], core.sim.state[0, core.sim.qpos_columns], atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), length=st.floats(1.0, 10.0), x0=st.floats(-1.0, 1.0))
def test_a_track_record_gives_back_its_tracks(seed, length, x0):
    """``track_record`` then ``record_track`` is the identity on tracks of different lengths and origins."""
    from ogmp.oracles import Track
    from ogmp.tasks.parkour import record_track, track_record

    rng = np.random.default_rng(seed)
    tracks = [Track(Track.random(rng, length * (k + 1) / 3).elements, x0=x0 + k) for k in range(3)]
    records = track_record(tracks)
    assert [record_track(records, k) for k in range(3)] == tracks


def test_track_states_start_parkour_rsi_episodes_where_they_were_recorded(tmp_path):
    """States recorded on parkour test tracks (zero action, every 4th step) restart training episodes in
    exactly the recorded MuJoCo state on the recorded track, the oracle re-planning from there: the same
    reference as a test-env world reset by hand in that state on that track (not the true start's
    reference continued). Each record's track is the test env's track of its world's seed. Bad inputs
    are named."""
    from ogmp.tasks.parkour import record_track
    from ogmp.train.open_loop import record_track_states, save_states

    config = TaskConfig.parkour(action_offset="reference")
    states = record_track_states(config, 3, (4, 20), stride=4, seed=5)
    assert set(states["step"]) <= {4, 8, 12, 16} and 4 in states["step"]
    drawn = TaskCore(config.as_test(), 1)
    tracks = []
    for i in range(3):
        drawn.reset_world(0, seed=5 + i)
        tracks.append(drawn.worlds[0].variant)
    assert all(record_track(states, r) in tracks for r in range(len(states["step"])))
    path = save_states(tmp_path / "track_states.npz", states)
    core = TaskCore(replace(config, rsi_states=str(path), rsi_fraction=1.0), 1)
    by_hand = TaskCore(config.as_test(), 1)
    for seed in range(4):
        core.reset_world(0, seed=seed)
        q = core.sim.state[0, core.sim.qpos_columns]
        match = [r for r in range(len(states["step"])) if np.array_equal(states["qpos"][r], q)]
        assert len(match) >= 1
        r = match[0]
        np.testing.assert_array_equal(core.sim.state[0, core.sim.qvel_columns], states["qvel"][r])
        assert core.worlds[0].variant == record_track(states, r) and core.ref_starts[0] == 0
        by_hand.reset_world(0, seed=0, options={"track": record_track(states, r), "qpos": states["qpos"][r],
                                                "qvel": states["qvel"][r]})  # fmt: skip
        np.testing.assert_allclose(core.worlds[0].ref.position, by_hand.worlds[0].ref.position, atol=1e-12)
        assert core.worlds[0].ref.mode.mode == by_hand.worlds[0].ref.mode.mode
    with pytest.raises(ValueError, match="rsi_states"):  # a parkour file is no dive's
        TaskCore(TaskConfig.dive(rsi_states=str(path), rsi_fraction=1.0), 1)
    with pytest.raises(ValueError, match=r"config\.task"):
        record_track_states(TaskConfig.dive(), 1, (0, 5))
    with pytest.raises(ValueError, match="stride"):
        record_track_states(config, 1, (0, 5), stride=0)
    with pytest.raises(ValueError, match="steps"):
        record_track_states(config, 1, (5, 5))


def test_a_parkour_policys_own_states_are_recorded_with_their_tracks():
    """``record_policy_states`` on the shipped parkour policy records its test-track states every
    ``stride`` steps, each with its track; a dive's direction weights and a stride for a dive are refused."""
    from ogmp.policies import policies_root
    from ogmp.tasks.parkour import record_track
    from ogmp.train.open_loop import record_policy_states

    parkour, dive = policies_root() / "parkour", policies_root() / "dive"
    states = record_policy_states(parkour, "last.pt", 2, (0, 7), stride=3, seed=4)
    assert sorted(set(states["step"])) == [0, 3, 6] and len(states["step"]) == 6
    assert record_track(states, 0) != record_track(states, 1)  # two worlds, two test tracks
    assert states["qpos"][0][0] < states["qpos"][4][0]  # the policy moves along its track
    with pytest.raises(ValueError, match="direction_weights"):
        record_policy_states(parkour, "last.pt", 2, (0, 7), direction_weights=(1, 1, 1, 1))
    with pytest.raises(ValueError, match="stride"):
        record_policy_states(dive, "last.pt", 2, (0, 7), stride=2)
