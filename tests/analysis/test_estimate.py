"""Task variants, aggregation and the ogmp-epsilon command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ogmp.analysis.epsilon import bootstrap_interval, task_cases
from ogmp.cli.epsilon import main as epsilon_main
from ogmp.models.robot import load_biped
from ogmp.oracles import select_mode

ROBOT = load_biped()


def test_task_cases_are_seeded_and_match_their_terrain():
    a = task_cases("parkour", ROBOT, 4, seed=3)
    b = task_cases("parkour", ROBOT, 4, seed=3)
    assert [(c.mode, c.params) for c in a] == [(c.mode, c.params) for c in b]
    assert [c.mode for c in a] == ["pace"] * 4 + ["jump"] * 4 + ["leap"] * 4
    for case in a:
        com_x = case.state[0] + ROBOT.com_offset_base[0]
        if case.mode == "leap":  # the mode selector reads the same leap off the generated track
            mode, params = select_mode(case.terrain, com_x)
            assert mode == "leap"
            assert params["w"] == pytest.approx(case.params["w"], abs=0.011)
            assert params["d"] == pytest.approx(case.params["d"], abs=0.011)
        if case.mode == "jump":
            h = case.params["h"]
            assert case.terrain.height_at(np.array([com_x + case.params["w"]]))[0] == pytest.approx(h)
    dive = task_cases("dive", ROBOT, 4, seed=0)
    flips = [c for c in dive if c.mode == "flip"]
    assert sorted(c.params["direction"] for c in flips) == ["back", "front", "left", "right"]
    assert all(
        c.horizon is None and c.state[2] == pytest.approx(ROBOT.nominal_base_height + c.params["h"]) for c in flips
    )
    with pytest.raises(ValueError, match="task"):
        task_cases("swim", ROBOT)


def test_bootstrap_interval_covers_the_mean():
    rng = np.random.default_rng(0)
    x = rng.normal(1.0, 0.1, 200)
    lo, hi = bootstrap_interval(x)
    assert lo < x.mean() < hi
    assert hi - lo == pytest.approx(2 * 1.96 * x.std() / np.sqrt(len(x)), rel=0.2)  # the normal-theory width


def test_ogmp_epsilon_writes_a_table_json_and_plot(tmp_path, capsys):
    epsilon_main(["--task", "dive", "--oracle", "li", "mpc", "--per-mode", "1", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "ε̂ lower bound, oracle 'li'" in out and "ε̂ lower bound, oracle 'mpc'" in out
    li = json.loads((tmp_path / "epsilon_dive_li.json").read_text())
    mpc = json.loads((tmp_path / "epsilon_dive_mpc.json").read_text())
    assert {c["mode"] for c in li["cases"]} == {"flip", "settle"}
    for table in (li, mpc):
        assert all(np.isfinite(c["epsilon"]) and c["epsilon"] >= 0.0 for c in table["cases"])
    # the MPC's wrenches keep to the cone and the line feet; the linear interpolation's implied ones leave
    # the line feet in the spin-up (with the ballistic plans both flips are a few cm from feasible, so ε̂
    # does not order them)
    for case in mpc["cases"]:
        assert case["violations"]["friction"] < 1e-6 and case["violations"]["negative_normal"] < 1e-6
        assert case["violations"]["line_moment"] < 0.2
    assert max(c["violations"]["line_moment"] for c in li["cases"] if c["mode"] == "flip") > 5.0
    assert (tmp_path / "epsilon_dive.png").stat().st_size > 10_000


def test_ogmp_epsilon_rollout_from_a_training_run(tmp_path, capsys):
    from ogmp.cli import train_main

    run = tmp_path / "run"
    tiny = [
        *("--task", "dive", "--num-envs", "2", "--mini-batches", "1"),
        *("--steps-per-env", "4", "--iterations", "1", "--eval-episodes", "0"),
    ]
    train_main([*tiny, "--run-dir", str(run)])
    epsilon_main(["--rollout", str(run), "--episodes", "2", "--out", str(tmp_path / "eps")])
    result = json.loads((tmp_path / "eps" / "rollout_dive_prev.json").read_text())
    assert len(result["success"]) == 2 and len(result["episode_max"]) == 2
    assert "rollout ε̂, task 'dive'" in capsys.readouterr().out
