"""ρ selection: the isotonic α fit, ρ* per oracle, a tiny end-to-end sweep and ``--rho auto``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ogmp.analysis.rho import AlphaFit, Trial, best_rho, fit_alpha, resolve_auto_rho
from ogmp.cli import rho_sweep_main, train_main


def trials_for(table: dict[str, dict[float, float]]) -> list[Trial]:
    return [Trial(o, rho, 0, "", return_mean=r) for o, row in table.items() for rho, r in row.items()]


def test_best_rho_takes_the_best_return_and_the_smaller_rho_on_ties():
    trials = trials_for({"a": {0.1: 5.0, 0.4: 9.0, 0.8: 9.0}, "b": {0.1: 3.0, 0.4: 1.0}})
    assert best_rho(trials, "a") == 0.4
    assert best_rho(trials, "b") == 0.1
    with pytest.raises(ValueError, match="'c'"):
        best_rho(trials, "c")


def test_alpha_fit_reproduces_the_papers_trend():
    """Paper dive: ρ* 0.1 for prev, 0.4 for li and lqr; a larger ε̂ never predicts a smaller ρ."""
    trials = trials_for(
        {
            "prev": {0.1: 90.0, 0.4: 85.0, 0.8: 60.0},
            "lqr": {0.1: 40.0, 0.4: 70.0, 0.8: 50.0},
            "li": {0.1: 30.0, 0.4: 62.0, 0.8: 45.0},
        }
    )
    fit = fit_alpha("dive", {"prev": 0.05, "lqr": 0.15, "li": 0.25}, trials)
    assert [p["rho_star"] for p in fit.points] == [0.1, 0.4, 0.4]
    assert fit.predict(0.05) == pytest.approx(0.1)
    assert fit.predict(0.2) == pytest.approx(0.4)
    assert fit.predict(0.10) == pytest.approx(0.25)  # linear between the knots
    assert fit.predict(10.0) == pytest.approx(0.4)  # clipped outside
    with pytest.raises(ValueError, match="epsilon"):
        fit.predict(float("nan"))


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.0, 1.0), st.sampled_from([0.1, 0.2, 0.4, 0.8])),
        min_size=1,
        max_size=6,
        unique_by=lambda t: t[0],
    )
)
def test_alpha_is_non_decreasing(points):
    table = {f"o{i}": {rho: 1.0} for i, (_, rho) in enumerate(points)}
    fit = fit_alpha("dive", {f"o{i}": eps for i, (eps, _) in enumerate(points)}, trials_for(table))
    grid = np.linspace(0.0, 1.0, 101)
    predictions = [fit.predict(e) for e in grid]
    assert np.all(np.diff(predictions) >= -1e-12)


def _write_epsilon(directory, task, oracle, value):
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"epsilon_{task}_{oracle}.json").write_text(json.dumps({"epsilon": value}))


def test_a_tiny_sweep_runs_end_to_end_and_train_uses_rho_auto(tmp_path, capsys):
    eps_dir = tmp_path / "eps"
    for oracle, value in (("prev", 0.05), ("li", 0.25), ("lqr", 0.15)):
        _write_epsilon(eps_dir, "dive", oracle, value)
    out = tmp_path / "sweep"
    args = ["--task", "dive", "--oracle", "prev", "li", "--rho", "0.1", "0.4", "--iterations", "1"]
    args += ["--num-envs", "2", "--steps-per-env", "4", "--episodes", "2", "--out", str(out)]
    args += ["--epsilon-dir", str(eps_dir), "--predict", "lqr"]
    rho_sweep_main(args)
    sweep = json.loads((out / "sweep.json").read_text())
    assert len(sweep["trials"]) == 4
    assert all(np.isfinite(t["return_mean"]) for t in sweep["trials"])
    fit = AlphaFit.load(out / "alpha_fit.json")
    assert {p["oracle"] for p in fit.points} == {"prev", "li"}
    assert (out / "alpha_fit.png").is_file()
    text = capsys.readouterr().out
    assert "predicted ρ for 'lqr'" in text
    # a second sweep over the same directory reuses the finished trials
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/trial.json")}
    rho_sweep_main(args)
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/trial.json")} == stamps
    # --rho auto: the fit's prediction from the oracle's ε̂ becomes the run's ρ
    expected = resolve_auto_rho("dive", "lqr", out / "alpha_fit.json", str(eps_dir))
    run = tmp_path / "auto"
    (out / "epsilon_dive_lqr.json").write_text(json.dumps({"epsilon": 0.15}))
    auto = ["--task", "dive", "--oracle", "lqr", "--rho", "auto", "--alpha-fit", str(out / "alpha_fit.json")]
    tiny = ["--num-envs", "2", "--mini-batches", "1", "--steps-per-env", "4", "--iterations", "1"]
    train_main([*auto, *tiny, "--run-dir", str(run)])
    assert json.loads((run / "config.json").read_text())["rho"] == pytest.approx(expected)


def test_missing_fit_and_bad_rho_are_named(tmp_path):
    with pytest.raises(ValueError, match="alpha_fit"):
        AlphaFit.load(tmp_path / "none.json")
    with pytest.raises(SystemExit):
        train_main(["--rho", "-1"])
