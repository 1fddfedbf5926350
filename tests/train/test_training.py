"""ogmp-train / ogmp-eval smoke test: checkpoints, resume, atomic writes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from ogmp.cli import eval_main, train_main

TINY = [
    *("--task", "dive", "--oracle", "prev", "--num-envs", "2", "--mini-batches", "1"),
    *("--steps-per-env", "8", "--save-interval", "1"),
]


def test_train_resume_and_eval(tmp_path, capsys):
    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "2", "--run-dir", str(run)])
    assert (run / "last.pt").is_file() and (run / "config.json").is_file()
    assert torch.load(run / "last.pt", weights_only=False)["iter"] == 1  # iterations 0 and 1
    assert list(run.glob("events.out.tfevents.*")), "TensorBoard log written"
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--resume"])
    assert torch.load(run / "last.pt", weights_only=False)["iter"] == 2  # continued, not restarted
    eval_main(["--run-dir", str(run), "--episodes", "2", "--num-envs", "2"])
    summary = json.loads((run / "eval_last.json").read_text())
    assert summary["episodes"] == 2 and summary["length_mean"] >= 1
    assert "return_mean" in capsys.readouterr().out


def test_a_trainer_killed_while_writing_leaves_the_last_checkpoint_intact(tmp_path, monkeypatch):
    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run)])
    good = torch.load(run / "last.pt", weights_only=False)

    real_save = torch.save

    def dies_midway(obj, path, *args, **kwargs):
        with open(path, "wb") as f:  # half a file, then the process "dies"
            f.write(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", dies_midway)
    with pytest.raises(KeyboardInterrupt):
        train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--resume"])
    monkeypatch.setattr(torch, "save", real_save)
    survivor = torch.load(run / "last.pt", weights_only=False)
    assert survivor["iter"] == good["iter"]
    assert not (run / "model_1.pt").exists()  # the interrupted checkpoint never appeared under its name


def test_bad_arguments_are_named(tmp_path):
    from ogmp.train import TrainConfig, train

    with pytest.raises(SystemExit):
        train_main(["--obs", "lidar"])
    with pytest.raises(ValueError, match="resume: no checkpoint"):
        train(TrainConfig(iterations=1), tmp_path / "empty", resume=True)
    # rsl_rl gives each mini-batch num_envs // mini_batches whole worlds: 2 // 4 would be empty batches
    with pytest.raises(ValueError, match="mini_batches: must divide num_envs = 2"):
        TrainConfig(num_envs=2, mini_batches=4)
    with pytest.raises(ValueError, match="mini_batches: must divide num_envs = 3"):
        TrainConfig(num_envs=3)  # the default 2 mini-batches
    with pytest.raises(ValueError, match="gamma: must lie in"):
        TrainConfig(gamma=1.5)
    with pytest.raises(ValueError, match="task: unknown task 'swim'"):
        TrainConfig(task="swim")
    with pytest.raises(ValueError, match="device: not a torch device"):
        TrainConfig(device="gpu0")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            TrainConfig(device="cuda")
    with pytest.raises(SystemExit):
        train_main(["--num-envs", "6", "--mini-batches", "4"])  # argparse-style exit with the message


def test_paper_scale_is_the_papers_batch():
    from ogmp.train import TrainConfig

    cfg = TrainConfig.paper()
    assert cfg.num_envs * cfg.steps_per_env == 51_200  # paper: about 50,000 samples per iteration
    assert cfg.num_envs // cfg.mini_batches == 64  # mini-batches of 64 trajectories
    assert (cfg.epochs, cfg.learning_rate, cfg.gamma) == (8, 1e-4, 0.95)


def test_eval_curve_over_checkpoints(tmp_path):
    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "2", "--run-dir", str(run)])
    eval_main(["--run-dir", str(run), "--episodes", "2", "--num-envs", "2", "--curve"])
    lines = (run / "eval_curve.csv").read_text().splitlines()
    assert lines[0].startswith("iteration,") and len(lines) == 1 + 2  # model_0 and model_1
    assert (run / "eval_curve.png").is_file()


def test_periodic_evaluation_logs_without_perturbing_training(tmp_path):
    """Evaluating at every checkpoint writes eval_periodic.csv and Eval/* scalars, and leaves the
    training itself bitwise unchanged (the actor's memory and the RNG are set aside)."""
    with_eval, without = tmp_path / "eval", tmp_path / "plain"
    train_main([*TINY, "--iterations", "2", "--run-dir", str(with_eval), "--eval-episodes", "2"])
    train_main([*TINY, "--iterations", "2", "--run-dir", str(without), "--eval-episodes", "0"])
    rows = (with_eval / "eval_periodic.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,episodes,return_mean")
    assert [r.split(",")[0] for r in rows[1:]] == ["0", "1"]
    assert not (without / "eval_periodic.csv").exists()
    a = torch.load(with_eval / "last.pt", weights_only=False)["actor_state_dict"]
    b = torch.load(without / "last.pt", weights_only=False)["actor_state_dict"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(with_eval))
    events.Reload()
    assert "Eval/return_mean" in events.Tags()["scalars"]


def test_inference_pipeline_and_video(tmp_path):
    from PIL import Image

    from ogmp.train.pipeline import InferencePipeline

    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--eval-episodes", "0"])
    pipe = InferencePipeline.from_run(run, num_envs=2)
    options = {"height": 1.25, "direction": "back"}
    first = pipe.rollout(20, seed=3, options=options)
    again = pipe.rollout(20, seed=3, options=options)
    steps = first.rewards.shape[0]
    assert first.base_position.shape == (steps + 1, 2, 3) and first.ref_position.shape == (steps, 2, 3)
    assert np.array_equal(first.qpos, again.qpos)  # seeded and deterministic
    assert first.base_position[0, 0, 2] == pytest.approx(1.25 + pipe.core.nominal_q[2], abs=1e-9)
    assert np.all(first.lengths <= steps) and np.all(np.isfinite(first.returns))
    # a fixed latent command reaches the policy's observation
    latent = np.array([0.0, 1.0, 0.3, -0.2])
    pipe.reset(seed=0, options={**options, "latent": latent})
    mode_part = pipe.core.observations()[:, 31 + 2 : 31 + 2 + 4]
    assert np.allclose(mode_part, latent)
    with pytest.raises(ValueError, match="latent"):
        pipe.reset(seed=0, options={"latent": [1.0]})
    # the video as a user makes it: a fresh process without MUJOCO_GL set (the evaluation imports MuJoCo before the
    # rendering, so the command itself must choose the off-screen platform first)
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    command = "from ogmp.cli.eval import main; import sys; main(sys.argv[1:])"
    out = tmp_path / "fresh.gif"
    args = ["--run-dir", str(run), "--episodes", "1", "--num-envs", "1", "--video", str(out)]
    subprocess.run([sys.executable, "-c", command, *args], env=env, check=True, capture_output=True, timeout=300)
    assert Image.open(out).n_frames >= 2


def test_entropy_bonus_reaches_ppo_and_the_run_config(tmp_path):
    from ogmp.train import TrainConfig, ppo_config

    assert ppo_config(TrainConfig(entropy_coef=0.01))["algorithm"]["entropy_coef"] == 0.01
    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--entropy-coef", "0.005", "--eval-episodes", "0"])
    assert json.loads((run / "config.json").read_text())["entropy_coef"] == 0.005


def test_min_std_floors_the_policy_std(tmp_path):
    from ogmp.train import load_policy

    run = tmp_path / "run"
    args = [*TINY, "--iterations", "1", "--run-dir", str(run), "--eval-episodes", "0", "--min-std", "0.2"]
    train_main(args)  # init std 0.13 lies below the floor: the policy acts with std 0.2
    policy, _, cfg = load_policy(run)
    assert cfg.min_std == 0.2
    policy.distribution.update(torch.zeros(1, 10))  # the action distribution for some mean
    assert torch.allclose(policy.distribution.std, torch.full((1, 10), 0.2))


def test_a_feed_forward_learner_with_observation_normalisation(tmp_path):
    """``--policy mlp``: rsl_rl's MLP actor and critic, their empirical observation normalisers fed by the
    rollouts (counts after two iterations of 2 worlds × 8 steps), saved, resumed and evaluated; the run's
    config keeps the choice; bad layer sizes are named."""
    from ogmp.train import TrainConfig

    run = tmp_path / "mlp"
    train_main([*TINY, "--policy", "mlp", "--mlp-hidden", "32", "16", "--iterations", "2", "--run-dir", str(run)])
    checkpoint = torch.load(run / "last.pt", weights_only=False)
    actor = checkpoint["actor_state_dict"]
    assert actor["mlp.0.weight"].shape[0] == 32 and actor["mlp.2.weight"].shape == (16, 32)
    assert not any("rnn" in key for key in actor)
    assert float(actor["obs_normalizer.count"]) >= 16  # the rollouts' observations were counted
    assert float(checkpoint["critic_state_dict"]["obs_normalizer.count"]) >= 16
    config = json.loads((run / "config.json").read_text())
    assert config["policy"] == "mlp" and config["mlp_hidden"] == [32, 16]
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--resume"])
    assert torch.load(run / "last.pt", weights_only=False)["iter"] == 2
    eval_main(["--run-dir", str(run), "--episodes", "2", "--num-envs", "2"])
    assert json.loads((run / "eval_last.json").read_text())["episodes"] == 2
    with pytest.raises(ValueError, match="policy: expected one of"):
        TrainConfig(policy="transformer")
    with pytest.raises(ValueError, match="mlp_hidden"):
        TrainConfig(policy="mlp", mlp_hidden=(64, 0))


def test_polyak_average_of_the_actor_is_saved_beside_every_checkpoint(tmp_path):
    """``--weight-average 0.5``: each ``model_<it>.pt`` gets a twin ``ema_<it>.pt`` whose actor is the average
    moved half-way to that iteration's weights (checked against the checkpoints' own weights), integer
    buffers copied; the twin loads for evaluation; a bad decay is named."""
    from ogmp.train import TrainConfig

    run = tmp_path / "ema"
    train_main([*TINY, "--policy", "mlp", "--iterations", "3", "--weight-average", "0.5", "--run-dir", str(run)])
    models = [torch.load(run / f"model_{i}.pt", weights_only=False)["actor_state_dict"] for i in range(3)]
    twins = [torch.load(run / f"ema_{i}.pt", weights_only=False)["actor_state_dict"] for i in range(3)]
    moved = False
    for i in (1, 2):
        for key, value in models[i].items():
            if value.is_floating_point():
                torch.testing.assert_close(twins[i][key], 0.5 * twins[i - 1][key] + 0.5 * value)
                moved |= not torch.equal(twins[i][key], value)
            else:
                assert torch.equal(twins[i][key], value)
    assert moved, "the average lags the weights"
    assert json.loads((run / "config.json").read_text())["weight_average"] == 0.5
    eval_main(["--run-dir", str(run), "--checkpoint", "ema_2.pt", "--episodes", "2", "--num-envs", "2"])
    with pytest.raises(ValueError, match="weight_average"):
        TrainConfig(weight_average=1.0)
