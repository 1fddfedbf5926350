"""``ogmp-lineage``: stages that continue from the best checkpoint of the stage before, chosen at test seeds;
the stage commands, the choice against an independent evaluation, the resume, refusals by name."""

from __future__ import annotations

import json
import math
import pathlib
import shlex

import pytest

from ogmp.cli.lineage import main as lineage_main
from ogmp.cli.train import build_parser, config_from_args
from ogmp.train import evaluate
from ogmp.train.choose import best_checkpoint, recent_checkpoints

TINY = [
    *("--task", "dive", "--oracle", "prev", "--num-envs", "2", "--mini-batches", "1", "--steps-per-env", "4"),
    *("--save-interval", "1", "--eval-episodes", "0", "--iterations", "3", "--weight-average", "0.9"),
    "--zero-init-actor",
]


def _config(argv: list[str]):
    parser = build_parser()
    return config_from_args(parser.parse_args(argv), parser)[0]


def test_later_stages_write_the_preset_out_less_its_zero_init_and_continue_from_the_chosen(tmp_path, capsys):
    lineage_main(["--preset", "dive-flight", "--budgets", "60", "120", "--run-dir", str(tmp_path), "--dry-run",
                  "--", "--gamma", "0.99", "--direction-code", "vector"])  # fmt: skip
    first, second = (shlex.split(line)[1:] for line in capsys.readouterr().out.strip().splitlines())
    assert first[:2] == ["--preset", "dive-flight"] and "--zero-init-actor" not in first[2:]
    assert "--preset" not in second and "--zero-init-actor" not in second
    assert second[second.index("--init-from") + 1] == "<the checkpoint chosen in stage 1>"
    assert second.count("--time-budget") == 1 and second[second.index("--time-budget") + 1] == "120"
    # the same training, field by field, but for what a continuation changes
    a = _config(first).__dict__
    (tmp_path / "x.pt").touch()  # the flag wants a file; the configuration is all this compares
    b = _config([arg if not arg.startswith("<") else str(tmp_path / "x.pt") for arg in second]).__dict__
    assert (a["zero_init_actor"], b["zero_init_actor"], a["time_budget"], b["time_budget"]) == (True, False, 60, 120)
    assert (a["gamma"], dict(a["env_overrides"])["direction_code"], a["seed"]) == (0.99, "vector", 0)
    changed = {key for key in a if a[key] != b[key]}
    assert changed == {"zero_init_actor", "time_budget", "init_from"}, changed


def test_a_stages_own_flags_go_to_that_stage_alone_after_the_common_ones(tmp_path, capsys):
    lineage_main(["--preset", "dive-flight", "--budgets", "60", "120", "180", "--run-dir", str(tmp_path), "--dry-run",
                  "--stage-flags", "3=--desired-kl 0.005 --gamma 0.95", "--", "--gamma", "0.99"])  # fmt: skip
    lines = [shlex.split(line)[1:] for line in capsys.readouterr().out.strip().splitlines()]
    (tmp_path / "x.pt").touch()
    configs = [_config([arg if not arg.startswith("<") else str(tmp_path / "x.pt") for arg in line]) for line in lines]
    assert [(c.desired_kl, c.gamma) for c in configs] == [(0.01, 0.99), (0.01, 0.99), (0.005, 0.95)]
    # otherwise stage 3 is stage 2's training with its own budget and start
    b, c = configs[1].__dict__, configs[2].__dict__
    assert {key for key in b if b[key] != c[key]} == {"desired_kl", "gamma", "time_budget"}


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--budgets", "60", "--run-dir", "R", "--stage-flags", "2=--gamma 0.9"], "expected a stage number in 1..1"),
        (["--budgets", "60", "--run-dir", "R", "--stage-flags", "one=--gamma 0.9"], "got 'one'"),
        (
            ["--budgets", "60", "60", "--run-dir", "R", "--stage-flags", "2=--gamma 0.9", "--stage-flags", "2="],
            "stage 2 given twice",
        ),
        (
            ["--budgets", "60", "60", "--run-dir", "R", "--stage-flags", "2=--seed 4"],
            "--seed: set by the lineage, not among the ogmp-train flags of --stage-flags 2",
        ),
        (["--budgets", "60", "60", "--run-dir", "R", "--stage-flags", "2=--gamma 'x"], "do not split"),
        (
            ["--budgets", "60", "60", "--run-dir", "R", "--stage-flags", "2=--gamma x", "--", "--task", "dive"],
            "flags of --stage-flags 2 are refused",
        ),
        (  # ogmp-train's configuration checks too, not only its parser's: 2 mini-batches do not divide 3 worlds
            ["--budgets", "60", "60", "--run-dir", "R", "--stage-flags", "2=--num-envs 3", "--", "--task", "dive"],
            "flags of --stage-flags 2 are refused",
        ),
        (["--budgets", "60", "--run-dir", "R", "--", "--seed", "3"], "--seed: set by the lineage"),
        (["--budgets", "60", "--run-dir", "R", "--", "--run-dir=elsewhere"], "--run-dir: set by the lineage"),
        (["--budgets", "0", "--run-dir", "R"], "--budgets"),
        (["--budgets", "60", "--run-dir", "R", "--", "--oracle", "nope"], "ogmp-train flags after -- are refused"),
        (["--budgets", "60", "60", "--run-dir", "R", "--own-states", "1"], "stage 1 has no policy before it"),
        (["--budgets", "60", "60", "--run-dir", "R", "--own-states", "3"], "expected stages in 2..2"),
        (["--budgets", "60", "60", "--run-dir", "R", "--own-states", "2", "2"], "a stage given twice"),
        (
            ["--budgets", "60", "60", "--run-dir", "R", "--own-states", "2", "--own-states-steps", "5", "5"],
            "expected control steps 0 <= LOW < HIGH",
        ),
        (
            ["--budgets", "60", "60", "--run-dir", "R", "--own-states", "2", "--", "--task", "dive"],
            "stage 2 cannot start from its policy's own states: its RSI fraction is 0",
        ),
        (
            ["--budgets", "60", "60", "--run-dir", "R", "--own-states", "2", "--", "--task", "parkour", "--rsi", "0.5"],
            "recorded flights are a dive's; task is 'parkour'",
        ),
    ],
)
def test_bad_lineage_lines_are_refused_by_name(argv, fragment, capsys):
    with pytest.raises(SystemExit) as exit_:
        lineage_main(argv)
    assert exit_.value.code == 2
    assert fragment in capsys.readouterr().err


def test_recent_checkpoints_are_the_newest_by_iteration_twins_first(tmp_path):
    for name in ("model_5.pt", "model_40.pt", "model_100.pt", "model_300.pt"):
        (tmp_path / name).touch()
    assert recent_checkpoints(tmp_path, 2) == ["model_100.pt", "model_300.pt"]  # by number, not by text
    for name in ("ema_40.pt", "ema_100.pt", "ema_300.pt"):
        (tmp_path / name).touch()
    assert recent_checkpoints(tmp_path, 5) == ["ema_40.pt", "ema_100.pt", "ema_300.pt"]


def test_the_best_sums_over_seeds_a_tie_goes_to_the_newer_and_nan_never_wins():
    assert best_checkpoint({"ema_9.pt": {1: 0.6, 11: 0.2}, "ema_10.pt": {1: 0.3, 11: 0.4}}) == "ema_9.pt"
    assert best_checkpoint({"ema_10.pt": {1: 0.5}, "ema_9.pt": {1: 0.5}}) == "ema_10.pt"
    assert best_checkpoint({"ema_10.pt": {1: -math.inf}, "ema_9.pt": {1: 0.0}}) == "ema_9.pt"


def test_a_lineage_chooses_by_its_seeds_continues_from_the_choice_and_resumes(tmp_path, capsys):
    run = tmp_path / "lineage"
    argv = ["--budgets", "600", "600", "--run-dir", str(run), "--choose-seeds", "1", "2", "--choose-last", "2",
            "--episodes", "2", "--num-envs", "2", "--metric", "return_mean", "--", *TINY]  # fmt: skip
    lineage_main(argv)
    record = json.loads((run / "lineage.json").read_text())
    assert [stage["trained"] for stage in record["stages"]] == [True, True]
    first, second = record["stages"]
    assert sorted(first["scores"]) == ["ema_1.pt", "ema_2.pt"]  # the Polyak twins, the newest 2
    # the recorded scores are the test env's returns at those seeds, evaluated here again
    for name, scores in first["scores"].items():
        for seed in (1, 2):
            again = evaluate(run / "stage1", episodes=2, checkpoint=name, num_envs=2, seed=seed).summary()
            assert scores[str(seed)] == pytest.approx(again["return_mean"])
    best = max(first["scores"], key=lambda n: (sum(first["scores"][n].values()), int(n[4:-3])))
    assert first["chosen"] == best
    # stage 2 started from that checkpoint, without zeroing its actor
    config = json.loads((run / "stage2" / "config.json").read_text())
    assert pathlib.Path(config["init_from"]) == run / "stage1" / best and config["zero_init_actor"] is False
    assert "--init-from" in (run / "stage2" / "command.txt").read_text()
    # the same command again trains nothing and evaluates nothing
    stamps = {p: p.stat().st_mtime_ns for p in run.glob("stage*/last.pt")}
    capsys.readouterr()
    lineage_main(argv)
    assert {p: p.stat().st_mtime_ns for p in run.glob("stage*/last.pt")} == stamps
    out = capsys.readouterr().out
    assert "training" not in out and "return_mean" not in out and f"chose {second['chosen']}" in out
    # a lineage of other settings in that folder is refused by name
    with pytest.raises(SystemExit):
        lineage_main([*argv[: argv.index("--")], "--seed", "3", *argv[argv.index("--") :]])
    err = capsys.readouterr().err
    assert "--run-dir" in err and "holds a lineage with seed 0, not 3" in err
    # a stage trained already keeps its flags; a new stage may have its own, as a record of before the field
    record = json.loads((run / "lineage.json").read_text())
    del record["settings"]["stage_flags"]
    (run / "lineage.json").write_text(json.dumps(record))
    cut = argv.index("--")
    with pytest.raises(SystemExit):
        lineage_main([*argv[:cut], "--stage-flags", "2=--gamma 0.9", *argv[cut:]])
    assert "holds a lineage with stage_flags {}, not {'2': ['--gamma', '0.9']}" in capsys.readouterr().err
    budgets = argv.index("--budgets") + 1
    third = [*argv[:budgets], "600", *argv[budgets:cut], "--stage-flags", "3=--gamma 0.9", *argv[cut:]]
    lineage_main(third)
    record = json.loads((run / "lineage.json").read_text())
    assert record["settings"]["stage_flags"] == {"3": ["--gamma", "0.9"]}
    assert [stage["trained"] for stage in record["stages"]] == [True, True, True]
    assert [shlex.split(stage["command"]).count("--gamma") for stage in record["stages"]] == [0, 0, 1]
    config = json.loads((run / "stage3" / "config.json").read_text())
    assert config["gamma"] == 0.9 and pathlib.Path(config["init_from"]) == run / "stage2" / second["chosen"]
    assert json.loads((run / "stage2" / "config.json").read_text())["gamma"] != 0.9


def test_a_folder_of_stages_without_its_record_or_with_a_broken_one_is_refused_by_name(tmp_path, capsys):
    argv = ["--budgets", "60", "--run-dir", str(tmp_path), "--", *TINY]
    (tmp_path / "stage1").mkdir()  # someone else's run: never resumed as if it were this lineage's
    with pytest.raises(SystemExit):
        lineage_main(argv)
    assert "has stage folders but no lineage.json" in capsys.readouterr().err
    (tmp_path / "lineage.json").write_text("{not json")
    with pytest.raises(SystemExit):
        lineage_main(argv)
    assert "is not a lineage record" in capsys.readouterr().err
    assert not any((tmp_path / "stage1").iterdir())  # nothing trained


def test_a_stage_of_own_states_starts_from_the_chosen_policys_recorded_flights(tmp_path, capsys):
    import numpy as np

    from ogmp.train import load_policy
    from ogmp.train.open_loop import record_states
    from ogmp.train.rollout import policy_controller

    run = tmp_path / "lineage"
    argv = ["--budgets", "600", "600", "--run-dir", str(run), "--choose-seeds", "1", "--choose-last", "2",
            "--episodes", "2", "--num-envs", "2", "--metric", "return_mean", "--own-states", "2",
            "--own-states-episodes", "4", "--own-states-steps", "2", "6", "--", *TINY, "--rsi", "0.5"]  # fmt: skip
    cut = argv.index("--")
    lineage_main([*argv[:cut], "--dry-run", *argv[cut:]])
    first, second = (shlex.split(line)[1:] for line in capsys.readouterr().out.strip().splitlines())
    assert "--rsi-states" not in first and second[second.index("--rsi-states") + 1] == str(run / "stage2_states.npz")
    lineage_main(argv)
    record = json.loads((run / "lineage.json").read_text())
    chosen = run / "stage1" / record["stages"][0]["chosen"]
    own = record["stages"][1]["own_states"]
    assert pathlib.Path(own["checkpoint"]) == chosen and own["seed"] == 102
    assert record["settings"]["own_states"] == {"stages": [2], "steps": [2, 6], "episodes": 4, "seed": 100}
    # stage 2 trained from its copy of exactly the states of the chosen policy's own flights, recorded here again
    config = json.loads((run / "stage2" / "config.json").read_text())
    assert config["rsi_fraction"] == 0.5 and pathlib.Path(config["rsi_states"]).name == "rsi_states.npz"
    policy, _, cfg = load_policy(run / "stage1", checkpoint=chosen.name, num_envs=1)
    again = record_states(cfg.task_config(), 4, (2, 6), seed=102, controller=policy_controller(policy))
    with np.load(run / "stage2" / "rsi_states.npz") as used:
        assert own["states"] == len(again["step"]) == len(used["step"]) > 0
        for key in ("step", "qpos", "qvel", "height"):
            np.testing.assert_allclose(used[key], again[key], rtol=0, atol=1e-12, err_msg=key)
    # the same command again records and trains nothing
    stamp = (run / "stage2_states.npz").stat().st_mtime_ns
    capsys.readouterr()
    lineage_main(argv)
    assert "recording" not in capsys.readouterr().out
    assert (run / "stage2_states.npz").stat().st_mtime_ns == stamp
    # other recording settings for a stage that started from its own states are refused by name
    with pytest.raises(SystemExit):
        lineage_main([*argv[:cut], "--own-states-seed", "7", *argv[cut:]])
    assert "holds a lineage with own_states" in capsys.readouterr().err
