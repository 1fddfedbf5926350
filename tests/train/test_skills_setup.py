"""The skills setup in the trainer: history, RSI and mirror symmetry reach the run; progress, the command
and the shipped policy (its model card, loading by name) are written."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest
import torch

from ogmp.cli import eval_main, train_main

TINY = [
    *("--task", "dive", "--oracle", "prev", "--num-envs", "2", "--mini-batches", "1"),
    *("--steps-per-env", "8", "--save-interval", "1", "--eval-episodes", "0"),
]
SKILLS = ["--policy", "mlp", "--mlp-hidden", "32", "--history", "2", "--rsi", "0.5", "--symmetry", "both"]


def test_symmetry_appends_mirrored_samples_and_needs_a_feed_forward_learner():
    from ogmp.train import TrainConfig, ppo_config
    from ogmp.train.rsl_env import RslVecEnv
    from ogmp.train.trainer import _make_env, _mirror_batch

    cfg = TrainConfig(policy="mlp", history=1, symmetry="augment", num_envs=2, mini_batches=1)
    algorithm = ppo_config(cfg)["algorithm"]["symmetry_cfg"]
    assert algorithm["use_data_augmentation"] and not algorithm["use_mirror_loss"]
    assert ppo_config(TrainConfig(policy="mlp"))["algorithm"]["symmetry_cfg"] is None
    env = RslVecEnv(_make_env(cfg), seed=0)
    obs = env.get_observations()
    actions = torch.randn(2, env.num_actions)
    both_obs, both_actions = _mirror_batch(env, obs, actions)
    assert both_obs.batch_size[0] == 4 and both_actions.shape == (4, env.num_actions)
    torch.testing.assert_close(both_obs["policy"][2:], env.mirror.observations(obs["policy"]))
    torch.testing.assert_close(env.mirror.actions(both_actions[2:]), actions)  # mirroring back
    with pytest.raises(ValueError, match="symmetry: 'loss' needs policy='mlp'"):
        TrainConfig(policy="lstm", symmetry="loss")
    with pytest.raises(ValueError, match="symmetry: expected one of"):
        TrainConfig(policy="mlp", symmetry="mirror")


def test_the_logged_mirror_loss_under_augmentation_is_rsl_rls_without_its_second_actor_pass():
    """Under augmentation alone the mirror loss is logged from the PPO step's own forward over the augmented
    batch: the value rsl_rl's extra pass computes, with no gradient, and no actor call of its own; with the
    mirror loss in the objective it is rsl_rl's (differentiable) loss."""
    from types import SimpleNamespace

    from rsl_rl.extensions import Symmetry

    from ogmp.train import TrainConfig, ppo_config
    from ogmp.train.ppo import MirrorPPO, ReusedForwardSymmetry
    from ogmp.train.rsl_env import RslVecEnv
    from ogmp.train.trainer import _make_env, _mirror_batch

    cfg = TrainConfig(policy="mlp", mlp_hidden=(16, 16), history=1, symmetry="augment", num_envs=3, mini_batches=1)
    env = RslVecEnv(_make_env(cfg), seed=0)
    for _ in range(3):  # states that differ from their mirrors
        env.step(0.3 * torch.randn(3, env.num_actions))
    obs = env.get_observations()
    ppo = MirrorPPO.construct_algorithm(obs, env, ppo_config(cfg), "cpu")
    assert isinstance(ppo.symmetry, ReusedForwardSymmetry)
    augmented, _ = _mirror_batch(env, obs, None)
    batch = SimpleNamespace(observations=augmented)
    ppo.actor(augmented, stochastic_output=True)  # the PPO step's forward over the augmented batch
    expected = Symmetry.compute_loss(ppo.symmetry, ppo.actor, batch, 3)  # rsl_rl's, with its own pass
    calls = []
    hook = ppo.actor.register_forward_hook(lambda *args: calls.append(1))
    try:
        logged = ppo.symmetry.compute_loss(ppo.actor, batch, 3)
    finally:
        hook.remove()
    assert calls == [] and not logged.requires_grad
    assert float(expected) > 1e-6
    torch.testing.assert_close(logged, expected)
    loss_cfg = TrainConfig(**{**cfg.__dict__, "symmetry": "both"})
    ppo = MirrorPPO.construct_algorithm(obs, env, ppo_config(loss_cfg), "cpu")
    ppo.actor(augmented, stochastic_output=True)
    assert ppo.symmetry.compute_loss(ppo.actor, batch, 3).requires_grad  # in the objective: rsl_rl's own


def test_a_skills_run_trains_records_its_progress_and_ships_with_a_model_card(tmp_path, capsys):
    from ogmp.policies import policy_dir
    from ogmp.train.pipeline import InferencePipeline
    from ogmp.train.shipping import ship_policy, training_lineage

    run = tmp_path / "run"
    train_main([*TINY, *SKILLS, "--iterations", "2", "--run-dir", str(run)])
    config = json.loads((run / "config.json").read_text())
    assert (config["history"], config["rsi_fraction"], config["symmetry"]) == (2, 0.5, "both")
    progress = json.loads((run / "progress.json").read_text())
    assert progress["iteration"] == 1 and progress["samples"] == 2 * 2 * 8 and progress["wall_clock_s"] > 0
    assert (run / "command.txt").read_text().startswith("ogmp-train --task dive")
    first_wall = progress["wall_clock_s"]
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--resume"])
    progress = json.loads((run / "progress.json").read_text())
    assert progress["iteration"] == 2 and progress["wall_clock_s"] > first_wall  # summed over the resume
    assert len((run / "command.txt").read_text().splitlines()) == 2

    folder = ship_policy(run, "tiny_dive", episodes=4, seed=3, root=tmp_path / "policies")
    card = (folder / "MODEL_CARD.md").read_text()
    assert "oracle: prev" in card and "samples: 48" in card and "ogmp-train --task dive" in card
    assert "flips_landed" in card and "wall clock of training, to iteration 2:" in card
    shipped = torch.load(folder / "last.pt", weights_only=False)
    assert "optimizer_state_dict" not in shipped and "actor_state_dict" in shipped
    assert json.loads((folder / "eval.json").read_text())["episodes"] == 4
    # the shipped folder evaluates as a run directory, to the numbers on its card
    eval_main(["--run-dir", str(folder), "--episodes", "4", "--seed", "3"])
    assert json.loads((folder / "eval_last.json").read_text()) == json.loads((folder / "eval.json").read_text())
    pipe = InferencePipeline.from_run(folder, num_envs=1)
    out = pipe.rollout(5, seed=0)
    assert out.base_position.shape == (6, 1, 3)
    with pytest.raises(ValueError, match="no shipped policy 'tiny_dive'"):
        policy_dir("tiny_dive")  # it was written elsewhere, not into the package
    with pytest.raises(SystemExit):
        eval_main(["--policy", "nope"])
    assert "no shipped policy 'nope'" in capsys.readouterr().err
    # a run started from another's checkpoint: the card lists the chain, the first run first, and its totals
    second = tmp_path / "second"
    train_main([*TINY, *SKILLS, "--iterations", "1", "--run-dir", str(second), "--init-from", str(run / "last.pt")])
    lineage = training_lineage(second)
    assert [pathlib.Path(stage["run_dir"]).name for stage in lineage] == ["run", "second"]
    assert [stage["samples"] for stage in lineage] == [48, 16]
    assert "--init-from" in lineage[1]["command"] and "--resume" in lineage[0]["command"]
    chained = ship_policy(second, "chained", episodes=2, root=tmp_path / "policies", notes="prior: searched")
    card = (chained / "MODEL_CARD.md").read_text()
    assert "Training lineage (2 runs" in card and "In all: 64 samples" in card and "prior: searched" in card
    # the shipped folder does not point back at this machine's runs (it loads where they do not exist)
    assert json.loads((chained / "config.json").read_text())["init_from"] is None
    assert [pathlib.Path(stage["run_dir"]).name for stage in json.loads((chained / "lineage.json").read_text())] == [
        "run",
        "second",
    ]
    # a run started from the shipped policy, shipped over it: the lineage goes on through the shipped record
    third = tmp_path / "third"
    train_main([*TINY, *SKILLS, "--iterations", "1", "--run-dir", str(third), "--init-from", str(chained / "last.pt")])
    ship_policy(third, "chained", episodes=2, root=tmp_path / "policies")
    card = (chained / "MODEL_CARD.md").read_text()
    assert "Training lineage (3 runs" in card and "In all: 80 samples" in card
    names = [pathlib.Path(stage["run_dir"]).name for stage in json.loads((chained / "lineage.json").read_text())]
    assert names == ["run", "second", "third"]
    (run / "last.pt").unlink()
    assert InferencePipeline.from_run(chained, num_envs=1).rollout(2, seed=0).base_position.shape == (3, 1, 3)
    assert training_lineage(tmp_path / "nowhere") == []


def test_standing_still_outscores_the_jumping_prior_on_return_but_lands_no_flip():
    """The dive's test return is not a flip measure (examples/untrained_baselines.py): the nominal pose held
    on the platform survives the episode and, once the settle is planned from where it stands, tracks it;
    the untrained leg-pose prior jumps and falls. Neither lands a flip; ``evaluate_controller`` runs the
    same stratified episodes as ``evaluate_policy``."""
    import numpy as np

    from ogmp.envs.core import TaskConfig, TaskCore
    from ogmp.train.trainer import evaluate_controller

    def zero(observations):
        return np.zeros((len(observations), 10))

    results = {}
    for offset in ("none", "reference"):
        core = TaskCore(TaskConfig.dive(action_offset=offset).as_test(), 4)
        results[offset] = evaluate_controller(zero, core, 4, "dive", seed=1).summary()
    stand, prior = results["none"], results["reference"]
    assert stand["episodes"] == prior["episodes"] == 4
    assert stand["flips_landed"] == prior["flips_landed"] == 0.0
    assert stand["length_mean"] > 2 * prior["length_mean"] and stand["return_mean"] > 3 * prior["return_mean"]
    assert abs(stand["displacement_mean"]) < 0.3  # it stayed near its start
    # the graded dive figures: standing on the platform is no upright landing below it and turns nothing
    assert stand["landed_upright"] == 0.0 and abs(stand["flip_turn_mean"]) < 0.2
    assert 0.0 <= prior["landed_upright"] <= 1.0 and np.isfinite(prior["flip_turn_mean"])
    assert "tracks_completed" not in stand and "max_heading_speed_mean" in stand


def test_zero_init_actor_starts_the_residual_policy_at_the_prior(tmp_path):
    """With ``--zero-init-actor`` the actor's last layer starts at 0: the mean action is 0 for any observation
    (with ``--action-offset reference`` the untrained policy is the leg-pose prior); without it, it is not."""
    from ogmp.train import load_policy
    from ogmp.train.policy import policy_actions

    means = {}
    for flag in ([], ["--zero-init-actor"]):
        run = tmp_path / ("zero" if flag else "plain")
        train_main([*TINY, "--policy", "mlp", "--mlp-hidden", "8", "8", "--action-offset", "reference",
                    "--learning-rate", "1e-12", "--iterations", "1", "--run-dir", str(run), *flag])  # fmt: skip
        policy, env, _ = load_policy(run, num_envs=2)
        means[bool(flag)] = np.abs(policy_actions(policy, env.env.core.observations())).max()
    assert means[True] < 1e-6 < means[False]


def test_the_rsi_window_and_the_landing_pose_reach_the_run_and_its_environments(tmp_path):
    """``--rsi-window``, ``--landing-pose`` / ``--landing-hold`` and ``--flight-pose`` are stored in the run's
    config and rebuild its environments: the loaded run's env has them (and its test env the landing and
    flight poses, which are part of what an action means, but no RSI)."""
    import json

    from ogmp.train import load_policy

    run = tmp_path / "run"
    train_main([*TINY, "--policy", "mlp", "--mlp-hidden", "8", "8", "--action-offset", "reference", "--rsi", "1",
                "--rsi-window", "0.7", "1.0", "--landing-pose", "straight", "--landing-hold", "2", "--rsi-reuse", "3",
                "--flight-pose", "tuck", "--init-std", "0.02", "--timing", "flip_landing_feet=momentum",
                "flip_spin_stop=0.05", "--iterations", "1", "--run-dir", str(run)])  # fmt: skip
    saved = json.loads((run / "config.json").read_text())
    assert saved["rsi_window"] == [0.7, 1.0] and saved["landing_pose"] == "straight" and saved["landing_hold"] == 2
    _, _, cfg = load_policy(run, num_envs=1)
    task = cfg.task_config()
    assert task.rsi_window == (0.7, 1.0) and task.landing_pose == "straight" and task.landing_hold == 2
    assert saved["rsi_reuse"] == 3 and task.rsi_reuse == 3 and saved["init_std"] == 0.02
    test = task.as_test()
    assert test.landing_pose == "straight" and test.test
    assert saved["flight_pose"] == "tuck" and task.flight_pose == "tuck" and test.flight_pose == "tuck"
    assert saved["timing"] == {"flip_landing_feet": "momentum", "flip_spin_stop": 0.05}
    from ogmp.envs.core import TaskCore

    oracle_timing = TaskCore(test, 1).oracle.timing  # the test env plans with the run's timing too
    assert oracle_timing.flip_landing_feet == "momentum" and oracle_timing.flip_spin_stop == 0.05


def test_rollouts_and_updates_run_with_their_own_torch_thread_counts(tmp_path):
    """``torch_threads`` (collection, update): the PPO update runs with the second count (0: every CPU),
    the rollouts with the first, also after an update that failed; the run keeps the choice; bad values
    are named."""
    from ogmp.train import TrainConfig
    from ogmp.train.trainer import _split_threads

    before = torch.get_num_threads()
    seen: list[int] = []

    class Algorithm:  # stands in for rsl_rl's PPO: only its update is wrapped
        def update(self, fail: bool = False) -> dict:
            seen.append(torch.get_num_threads())
            if fail:
                raise RuntimeError("update failed")
            return {}

    class Runner:
        alg = Algorithm()

    runner = Runner()
    try:
        _split_threads(runner, (1, 2))
        assert torch.get_num_threads() == 1
        runner.alg.update()
        assert seen == [2] and torch.get_num_threads() == 1
        with pytest.raises(RuntimeError, match="update failed"):
            runner.alg.update(fail=True)
        assert torch.get_num_threads() == 1
        _split_threads(Runner(), (2, 0))  # 0: every CPU
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
    train_main([*TINY, "--iterations", "1", "--torch-threads", "1", "2", "--run-dir", str(tmp_path / "r")])
    assert torch.get_num_threads() == before  # the caller's count, put back when training ends
    assert json.loads((tmp_path / "r" / "config.json").read_text())["torch_threads"] == [1, 2]
    for bad in ((1,), (1, -1), (1.5, 1), (True, 1)):
        with pytest.raises(ValueError, match="torch_threads: expected"):
            TrainConfig(torch_threads=bad)


def test_a_time_budget_ends_the_run_after_the_iteration_that_reaches_it_and_a_resume_continues(tmp_path, capsys):
    """``--time-budget S``: training stops after the first iteration whose end passes S seconds of the
    run's wall clock and saves a loadable checkpoint of it (progress.json counts it); a resume with a new
    budget continues from there; a budget that is not a positive number of seconds is named."""
    from ogmp.train import TrainConfig, load_policy

    run = tmp_path / "budget"
    train_main([*TINY, "--iterations", "50", "--time-budget", "0.001", "--run-dir", str(run)])
    assert "time_budget: 0.001 s of wall clock reached after iteration 0" in capsys.readouterr().out
    progress = json.loads((run / "progress.json").read_text())
    assert progress["iteration"] == 0 and progress["samples"] == 16 and (run / "model_0.pt").is_file()
    assert json.loads((run / "config.json").read_text())["time_budget"] == 0.001
    load_policy(run, "last.pt")  # a checkpoint like any other
    budget = progress["wall_clock_s"] + 1e-3  # one more iteration at most
    train_main(["--run-dir", str(run), "--iterations", "50", "--resume", "--time-budget", str(budget)])
    assert json.loads((run / "progress.json").read_text())["iteration"] == 1
    for bad in (0.0, -5.0, float("nan"), True):
        with pytest.raises(ValueError, match="time_budget: must be a positive number of seconds"):
            TrainConfig(time_budget=bad)


def test_init_from_starts_a_new_run_at_another_runs_policy(tmp_path, capsys):
    """``--init-from CHECKPOINT``: a fresh run (its own settings: here another momentum scale and gamma)
    whose actor and critic weights and std start as the checkpoint's and whose observation normaliser goes
    on from its statistics; a checkpoint of another size is refused naming it, and --zero-init-actor with
    it is refused."""
    first = tmp_path / "first"
    common = [*TINY, "--policy", "mlp", "--mlp-hidden", "8", "8", "--action-offset", "reference", "--rsi", "1"]
    train_main([*common, "--learning-rate", "1e-2", "--iterations", "2", "--run-dir", str(first)])
    second = tmp_path / "second"
    train_main([*common, "--learning-rate", "1e-12", "--iterations", "1", "--rsi-momentum-scale", "0", "1",
                "--gamma", "0.99", "--init-from", str(first / "last.pt"), "--run-dir", str(second)])  # fmt: skip
    saved = json.loads((second / "config.json").read_text())
    assert saved["init_from"] == str(first / "last.pt") and saved["gamma"] == 0.99
    assert saved["rsi_momentum_scale"] == [0.0, 1.0]
    start = torch.load(first / "last.pt", weights_only=False)
    after = torch.load(second / "model_0.pt", weights_only=False)  # one iteration at a learning rate of 1e-12
    for part in ("actor_state_dict", "critic_state_dict"):
        for key, value in start[part].items():
            if "obs_normalizer" in key:
                continue
            torch.testing.assert_close(after[part][key], value, atol=1e-6, rtol=0)
    # the normaliser continued from the checkpoint's statistics (its count grew by this run's samples)
    count = start["actor_state_dict"]["obs_normalizer.count"]
    assert after["actor_state_dict"]["obs_normalizer.count"] > count > 0
    assert np.abs(start["actor_state_dict"]["mlp.4.weight"].numpy()).max() > 1e-3  # not a zero policy
    with pytest.raises(SystemExit):  # another hidden size: the checkpoint is named
        train_main([*TINY, "--policy", "mlp", "--mlp-hidden", "16", "--action-offset", "reference", "--iterations",
                    "1", "--init-from", str(first / "last.pt"), "--run-dir", str(tmp_path / "x")])  # fmt: skip
    err = capsys.readouterr().err
    assert "checkpoint" in err and "last.pt" in err
    with pytest.raises(SystemExit):
        train_main([*common, "--iterations", "1", "--zero-init-actor", "--init-from", str(first / "last.pt"),
                    "--run-dir", str(tmp_path / "y")])  # fmt: skip


def test_the_reward_bound_of_eq12_is_an_option_and_the_papers_by_default():
    """``--min-reward`` sets Eq. 12's reward bound (the task default, the paper's 0.5, when not given); a
    non-finite bound is refused naming the field."""
    from ogmp.train.trainer import TrainConfig

    assert TrainConfig().task_config().min_reward == 0.5
    assert TrainConfig(min_reward=-100.0).task_config().min_reward == -100.0
    with pytest.raises(ValueError, match="min_reward"):
        TrainConfig(min_reward=float("nan")).task_config()


def test_a_parkour_run_observes_its_encoders_latent_keeps_a_copy_and_ships_it(tmp_path):
    """``ogmp-train --encoder FILE``: the mode command is the encoder's 2-D latent (the paper's parkour
    observation), the run keeps its own copy (config.json names it relative to the run), so evaluation and
    shipping work after the original is gone; the shipped folder carries it too."""
    import shutil

    from ogmp.encoder import EncoderConfig, build_dataset, load_encoder, save_encoder, train_encoder
    from ogmp.envs.core import TaskCore
    from ogmp.oracles import make_oracle
    from ogmp.train.shipping import ship_policy
    from ogmp.train.trainer import ENCODER_FILE, _read_config

    dataset = build_dataset("parkour", make_oracle("prev"), n_variants=2, n_states=1)
    trained, _ = train_encoder(dataset, EncoderConfig(epochs=2, latent=2))
    original = save_encoder(tmp_path / "elsewhere.pt", trained)
    run = tmp_path / "run"
    train_main([
        *("--task", "parkour", "--num-envs", "2", "--mini-batches", "1", "--steps-per-env", "4", "--iterations", "1"),
        *("--encoder", str(original), "--eval-episodes", "0", "--run-dir", str(run)),
    ])  # fmt: skip
    shutil.move(original, tmp_path / "gone.pt")
    assert json.loads((run / "config.json").read_text())["env_overrides"]["encoder"] == ENCODER_FILE
    config = _read_config(run).task_config()
    assert config.encoder == str(run / ENCODER_FILE)
    core = TaskCore(config.as_test(), 1, nthread=0)
    core.reset_world(0, seed=0)
    mode = dict(core.layout)["mode"]
    latent = load_encoder(tmp_path / "gone.pt").encode(core.worlds[0].ref)
    assert latent.shape == (2,) and mode.stop - mode.start == 2
    np.testing.assert_allclose(core.observations()[0][mode], latent, rtol=1e-5)
    eval_main(["--run-dir", str(run), "--episodes", "2", "--num-envs", "2"])
    shipped = ship_policy(run, "tiny", episodes=2, root=tmp_path / "policies")
    assert json.loads((shipped / "config.json").read_text())["env_overrides"]["encoder"] == ENCODER_FILE
    assert _read_config(shipped).task_config().encoder == str(shipped / ENCODER_FILE)
