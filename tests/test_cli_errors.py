"""Rejected command lines: exit status 2, one error line naming the argument or file, nothing left behind."""

from __future__ import annotations

import json
import pathlib
from dataclasses import asdict

import pytest

from ogmp.cli import eval_main, rho_sweep_main, train_main
from ogmp.cli.epsilon import main as epsilon_main
from ogmp.train import TrainConfig


def _rejects(main, argv, capsys, *fragments: str) -> str:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("ogmp-") and ": error: " in err[-1], err
    for fragment in fragments:
        assert fragment in err[-1], err[-1]
    return err[-1]


@pytest.mark.parametrize(
    ("argv", "fragments"),
    [
        (["--oracle", "nope"], ("oracle: unknown oracle 'nope'",)),
        (["--rho", "inf"], ("--rho", "positive finite")),
        (["--rho", "-1"], ("--rho",)),
        (["--horizon", "0"], ("--horizon", "positive integer")),
        (["--min-std", "-1"], ("--min-std",)),
        (["--entropy-coef", "nan"], ("--entropy-coef",)),
        (["--num-envs", "6", "--mini-batches", "4"], ("mini_batches: must divide num_envs",)),
        (["--oracle", "no/such/file.py:Cls"], ("oracle: cannot import",)),
        (["--reward", "position_weight=-1"], ("--reward", "position_weight")),
        (["--reward", "rho=1"], ("--reward", "orientation_weight")),
        (["--task", "parkour", "--track", "kinds=flat,wall"], ("training_track_options", "kinds")),
        (["--task", "parkour", "--track", "block_height=a,b"], ("--track", "block_height")),
        (["--task", "dive", "--pace-speeds", "0", "1"], ("pace_speeds", "parkour")),
        (["--task", "parkour", "--pace-speeds", "1", "0.5"], ("pace_speeds",)),
    ],
)
def test_ogmp_train_rejects_a_bad_argument_and_leaves_no_run_directory(tmp_path, capsys, argv, fragments):
    run = tmp_path / "run"
    _rejects(train_main, [*argv, "--run-dir", str(run)], capsys, *fragments)
    assert not run.exists()


def _run_dir(tmp_path: pathlib.Path) -> pathlib.Path:
    """A run directory as ogmp-train writes it, before its first checkpoint."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(asdict(TrainConfig(num_envs=2, mini_batches=1))))
    return run


def test_a_corrupt_checkpoint_is_named_by_eval_resume_and_epsilon(tmp_path, capsys):
    run = _run_dir(tmp_path)
    (run / "last.pt").write_bytes(b"not a torch checkpoint")
    checkpoint = str(run / "last.pt")
    _rejects(eval_main, ["--run-dir", str(run), "--episodes", "1"], capsys, "checkpoint:", checkpoint)
    _rejects(train_main, ["--run-dir", str(run), "--resume"], capsys, "checkpoint:", checkpoint)
    _rejects(epsilon_main, ["--rollout", str(run), "--out", str(tmp_path / "eps")], capsys, checkpoint)
    assert not (tmp_path / "eps").exists()


@pytest.mark.parametrize("content", ["{not json", "[1, 2]", '{"task": "dive", "bogus_field": 3}'])
def test_a_corrupt_config_is_named(tmp_path, capsys, content):
    run = _run_dir(tmp_path)
    (run / "config.json").write_text(content)
    (run / "last.pt").write_bytes(b"")
    config = str(run / "config.json")
    _rejects(eval_main, ["--run-dir", str(run)], capsys, "config:", config)
    _rejects(train_main, ["--run-dir", str(run), "--resume"], capsys, "config:", config)


def test_eval_rejects_zero_episodes_and_a_directory_that_is_no_run(tmp_path, capsys):
    _rejects(eval_main, ["--run-dir", str(tmp_path), "--episodes", "0"], capsys, "--episodes")
    _rejects(eval_main, ["--run-dir", str(tmp_path)], capsys, "checkpoint: no file")
    (tmp_path / "last.pt").write_bytes(b"")
    _rejects(eval_main, ["--run-dir", str(tmp_path)], capsys, "no config.json")


def test_the_sweep_and_epsilon_reject_bad_counts(tmp_path, capsys):
    _rejects(rho_sweep_main, ["--workers", "0", "--out", str(tmp_path / "s")], capsys, "--workers")
    _rejects(rho_sweep_main, ["--rho", "0", "--out", str(tmp_path / "s")], capsys, "--rho")
    _rejects(epsilon_main, ["--per-mode", "0", "--out", str(tmp_path / "e")], capsys, "--per-mode")
    _rejects(epsilon_main, ["--oracle", "nope", "--out", str(tmp_path / "e")], capsys, "oracle: unknown oracle")
    assert not (tmp_path / "s").exists() and not (tmp_path / "e").exists()


def test_ogmp_train_reward_sets_the_named_weights_of_the_run():
    """``--reward FIELD=VALUE``: the run's task config has those weights (saved with the run), the rest the
    paper's."""
    from ogmp.cli.train import build_parser, config_from_args

    parser = build_parser()
    args = parser.parse_args(["--task", "dive", "--reward", "position_weight=0", "orientation_weight=0.25"])
    cfg, _ = config_from_args(args, parser)
    task = cfg.task_config()
    assert (task.position_weight, task.orientation_weight, task.torque_weight) == (0.0, 0.25, 0.05)
    assert asdict(cfg)["env_overrides"] == {"position_weight": 0.0, "orientation_weight": 0.25}
    args = parser.parse_args(["--task", "dive", "--reward", "angular_momentum_weight=0.5", "angular_momentum_scale=2"])
    task = config_from_args(args, parser)[0].task_config()
    assert (task.angular_momentum_weight, task.angular_momentum_scale) == (0.5, 2.0)


def test_ogmp_train_track_and_pace_speeds_set_the_training_curriculum():
    """``--pace-speeds LOW HIGH --track FIELD=VALUE ...``: the run's training env gets them, its test env not."""
    from ogmp.cli.train import build_parser, config_from_args

    parser = build_parser()
    argv = ["--task", "parkour", "--pace-speeds", "0", "0.5", "--track", "kinds=flat,block", "block_height=0.1,0.2"]
    task = config_from_args(parser.parse_args(argv), parser)[0].task_config()
    assert task.pace_speeds == (0.0, 0.5)
    assert task.training_track_options == {"kinds": ("flat", "block"), "block_height": (0.1, 0.2)}


def test_ogmp_train_lr_schedule_reaches_rsl_rl():
    """``--lr-schedule adaptive --desired-kl K``: rsl_rl's PPO gets the KL-adaptive schedule and K; the default
    is the fixed rate; an unknown schedule is refused, naming the field."""
    from ogmp.cli.train import build_parser, config_from_args
    from ogmp.train.trainer import ppo_config

    parser = build_parser()
    cfg, _ = config_from_args(parser.parse_args(["--lr-schedule", "adaptive", "--desired-kl", "0.002"]), parser)
    algorithm = ppo_config(cfg)["algorithm"]
    assert (algorithm["schedule"], algorithm["desired_kl"]) == ("adaptive", 0.002)
    assert ppo_config(TrainConfig())["algorithm"]["schedule"] == "adaptive"  # the default learner's
    assert ppo_config(TrainConfig.paper())["algorithm"]["schedule"] == "fixed"  # the paper's
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="cosine")


def test_ogmp_train_takes_the_default_learner_and_paper_takes_the_papers():
    """Without learner flags ``ogmp-train`` trains ``TrainConfig``'s default learner (DEFAULT_LEARNER, the
    dataclass's own defaults); ``--paper`` the paper's (PAPER_LEARNER: LSTM, 8 epochs, 1e-4 fixed) at the
    paper's scale, in 2 mini-batches; a learner flag given beside ``--paper`` still applies."""
    from ogmp.cli.train import build_parser, config_from_args
    from ogmp.train.trainer import DEFAULT_LEARNER, PAPER_LEARNER

    parser = build_parser()

    def config(*argv: str) -> TrainConfig:
        return config_from_args(parser.parse_args(list(argv)), parser)[0]

    default, paper = config(), config("--paper")
    assert {k: getattr(TrainConfig(), k) for k in DEFAULT_LEARNER} == DEFAULT_LEARNER
    assert {k: getattr(default, k) for k in DEFAULT_LEARNER} == DEFAULT_LEARNER
    assert {k: getattr(paper, k) for k in PAPER_LEARNER if k != "mini_batches"} == {
        k: v for k, v in PAPER_LEARNER.items() if k != "mini_batches"
    }
    assert (paper.num_envs, paper.steps_per_env, paper.mini_batches) == (128, 400, 2)
    assert TrainConfig.paper().policy == "lstm" and TrainConfig.paper(policy="mlp").policy == "mlp"
    mixed = config("--paper", "--epochs", "4", "--policy", "mlp", "--history", "1")
    assert (mixed.policy, mixed.epochs, mixed.history, mixed.learning_rate) == ("mlp", 4, 1, 1e-4)
