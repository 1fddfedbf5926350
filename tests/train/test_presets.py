"""``ogmp-train --preset NAME``: a named recipe expands to its flags, flags beside it override, the run
records the expanded command."""

from __future__ import annotations

import pathlib
import shlex

import pytest

from ogmp.cli import train_main
from ogmp.cli.presets import PRESETS, expand_preset
from ogmp.cli.train import build_parser, config_from_args
from ogmp.policies import policy_dir


def _config(argv: list[str]):
    parser = build_parser()
    return config_from_args(parser.parse_args(argv), parser)[0]


def test_the_dive_preset_is_the_measured_recipe():
    cfg = _config(["--preset", "dive-flight"])
    # the recipe of the training log's D4 run (sixth session of 2026-12-24), field by field
    assert (cfg.task, cfg.oracle, cfg.gamma, cfg.symmetry) == ("dive", "prev", 0.95, "augment")
    assert (cfg.rsi_fraction, tuple(cfg.rsi_window), cfg.rsi_reuse) == (0.8, (0.2, 0.42), 3)
    assert (cfg.init_std, cfg.min_std, cfg.zero_init_actor, cfg.weight_average) == (0.05, 0.02, True, 0.995)
    assert (cfg.action_offset, cfg.landing_pose, tuple(cfg.transition_grace)) == ("reference", "straight", (6, 60))
    assert cfg.prior_exclusive and cfg.time_budget == 1200
    # the prior is the shipped dive policy's, a file of the package
    assert pathlib.Path(cfg.action_prior) == policy_dir("dive") / "action_prior.npz"
    assert pathlib.Path(cfg.action_prior).is_file()
    # without the preset, none of it
    plain = _config([])
    assert (plain.symmetry, plain.action_prior, plain.rsi_fraction, plain.zero_init_actor) == ("none", None, 0.0, False)


def test_flags_beside_a_preset_override_it_wherever_they_stand():
    for argv in (["--preset", "dive-flight", "--gamma", "0.99", "--seed", "4", "--symmetry", "none"],
                 ["--gamma", "0.99", "--seed", "4", "--symmetry", "none", "--preset=dive-flight"]):  # fmt: skip
        cfg = _config(argv)
        assert (cfg.gamma, cfg.seed, cfg.symmetry, cfg.rsi_fraction) == (0.99, 4, "none", 0.8), argv


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--preset", "nope"], "unknown preset 'nope'"),
        (["--preset"], "expected a preset name"),
        (["--preset", "dive-flight", "--preset", "dive-flight"], "given twice"),
        (["--preset", "dive-flight", "--task", "parkour"], "the preset is a dive recipe"),
        (["--pres", "dive-flight"], "write the flag in full"),  # argparse's abbreviation would drop the recipe
    ],
)
def test_bad_preset_lines_are_refused_by_name(argv, fragment, capsys):
    with pytest.raises(SystemExit) as exit_:
        train_main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--preset" in err or "--task" in err, err
    assert fragment in err, err


def test_every_preset_parses_to_a_valid_config():
    for name, preset in PRESETS.items():
        cfg = _config(["--preset", name])
        assert cfg.task == preset.task, name
        expanded, found = expand_preset(["--preset", name])
        assert found is preset and "--preset" not in expanded


def test_a_preset_run_records_its_expanded_command(tmp_path):
    run = tmp_path / "run"
    tiny = ["--num-envs", "2", "--mini-batches", "1", "--steps-per-env", "4", "--iterations", "1"]
    train_main(["--preset", "dive-flight", *tiny, "--run-dir", str(run)])
    command = shlex.split((run / "command.txt").read_text().strip().splitlines()[-1])
    assert command[0] == "ogmp-train" and "--preset" not in command
    # the command as written trains the same configuration as the preset line did
    again = _config(command[1:])
    assert again == _config(["--preset", "dive-flight", *tiny, "--run-dir", str(run)])
    assert again.symmetry == "augment" and again.iterations == 1
