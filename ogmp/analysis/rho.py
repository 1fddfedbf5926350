"""Picking the exploration bound ρ from an oracle's ε (paper Sec. II-A: ρ* = α(ε), α non-decreasing).

:func:`run_sweep` trains one policy per (oracle, ρ, seed) of a grid (:func:`ogmp.analysis.grid.run_grid`:
local processes by default, Ray Tune when asked), evaluates each in the test environment, and
takes ρ* per oracle as the ρ of the best mean test return. :func:`fit_alpha` fits a monotone
non-decreasing α to the (ε̂, ρ*) pairs by isotonic regression (scikit-learn); the :class:`AlphaFit`
is stored as JSON and predicts ρ for a new oracle from its ε̂ (``ogmp-train --rho auto``).

Every finished trial writes ``trial.json`` in its run directory (atomically); a sweep started again
over the same output directory reuses finished trials instead of training them again.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from sklearn.isotonic import IsotonicRegression

from ogmp.analysis.grid import run_grid
from ogmp.io import safe_name, write_json

__all__ = [
    "AlphaFit",
    "Trial",
    "best_rho",
    "fit_alpha",
    "oracle_epsilon",
    "resolve_auto_rho",
    "run_sweep",
    "trial_of",
]


@dataclass(frozen=True)
class Trial:
    """One training run of the grid and its test-environment result."""

    oracle: str
    rho: float
    seed: int
    run_dir: str
    return_mean: float = math.nan
    return_std: float = math.nan
    length_mean: float = math.nan
    flips_landed: float = math.nan
    samples: int = 0
    seconds: float = 0.0


def trial_of(record: dict[str, Any]) -> Trial:
    """The :class:`Trial` of a grid record (:func:`ogmp.analysis.grid.run_point`), or of a ``trial.json``
    written by an earlier version of the sweep (the Trial's own fields)."""
    if "summary" not in record:
        return Trial(**{k: record[k] for k in Trial.__dataclass_fields__ if k in record})
    fields, summary = record["fields"], record["summary"]
    return Trial(
        oracle=fields["oracle"],
        rho=float(fields["rho"]),
        seed=int(fields["seed"]),
        run_dir=record["run_dir"],
        return_mean=summary["return_mean"],
        return_std=summary["return_std"],
        length_mean=summary["length_mean"],
        flips_landed=summary.get("flips_landed", math.nan),  # a dive figure: parkour summaries have none
        samples=int(record["samples"]),
        seconds=float(record["seconds"]),
    )


def best_rho(trials: list[Trial], oracle: str) -> float:
    """ρ* of ``oracle``: the ρ with the best mean test return over seeds (ties: the smaller ρ)."""
    by_rho: dict[float, list[float]] = {}
    for t in trials:
        if t.oracle == oracle:
            by_rho.setdefault(t.rho, []).append(t.return_mean)
    if not by_rho:
        raise ValueError(f"oracle: no trials of {oracle!r} in the sweep")
    means = sorted((rho, float(np.mean(v))) for rho, v in by_rho.items())
    best = max(m for _, m in means)
    return next(rho for rho, m in means if m >= best - 1e-9)


@dataclass
class AlphaFit:
    """The isotonic fit ρ* = α(ε̂) of a task: ``points`` (oracle, epsilon, rho_star, returns per ρ) and
    the fitted knots ``epsilon_knots`` → ``rho_knots`` (non-decreasing; linear in between, clipped
    outside)."""

    task: str
    points: list[dict[str, Any]]
    epsilon_knots: list[float]
    rho_knots: list[float]
    rho_grid: list[float] = field(default_factory=list)

    def predict(self, epsilon: float) -> float:
        """ρ [m] for an oracle of ε̂ ``epsilon`` [m]."""
        if not math.isfinite(epsilon) or epsilon < 0:
            raise ValueError(f"epsilon: must be a finite non-negative number of metres, got {epsilon!r}")
        return float(np.interp(epsilon, self.epsilon_knots, self.rho_knots))

    def save(self, path: str | os.PathLike) -> pathlib.Path:
        return write_json(pathlib.Path(path), asdict(self))

    @classmethod
    def load(cls, path: str | os.PathLike) -> AlphaFit:
        path = pathlib.Path(path)
        if not path.is_file():
            raise ValueError(f"alpha_fit: no file {str(path)!r} (run ogmp-rho-sweep first)")
        return cls(**json.loads(path.read_text()))


def fit_alpha(task: str, epsilons: dict[str, float], trials: list[Trial]) -> AlphaFit:
    """Fit a non-decreasing α to (ε̂, ρ*) over the oracles of ``trials`` (isotonic regression)."""
    points = []
    for oracle in dict.fromkeys(t.oracle for t in trials):
        if oracle not in epsilons:
            raise ValueError(f"epsilons: no ε̂ for oracle {oracle!r}")
        returns: dict[str, list[float]] = {}
        for t in trials:
            if t.oracle == oracle:
                returns.setdefault(f"{t.rho:g}", []).append(t.return_mean)
        points.append(
            {
                "oracle": oracle,
                "epsilon": float(epsilons[oracle]),
                "rho_star": best_rho(trials, oracle),
                "returns": {k: float(np.mean(v)) for k, v in returns.items()},
            }
        )
    x = np.array([p["epsilon"] for p in points])
    y = np.array([p["rho_star"] for p in points])
    iso = IsotonicRegression(increasing=True, out_of_bounds="clip").fit(x, y)
    return AlphaFit(
        task=task,
        points=points,
        epsilon_knots=[float(v) for v in iso.X_thresholds_],
        rho_knots=[float(v) for v in iso.y_thresholds_],
        rho_grid=sorted({t.rho for t in trials}),
    )


def oracle_epsilon(
    task: str, oracle: str, epsilon_dir: str | os.PathLike | None = None, *, n_per_mode: int = 4, seed: int = 0
) -> float:
    """ε̂ of ``oracle`` on ``task``: read from ``epsilon_dir/epsilon_<task>_<oracle>.json`` (written by
    ``ogmp-epsilon``) when there, else estimated now (and written there)."""
    from ogmp.analysis.epsilon import epsilon_filename, estimate_epsilon
    from ogmp.oracles import make_oracle

    path = pathlib.Path(epsilon_dir) / epsilon_filename(task, oracle) if epsilon_dir is not None else None
    if path is not None and path.is_file():
        return float(json.loads(path.read_text())["epsilon"])
    est = estimate_epsilon(make_oracle(oracle), task, n_per_mode=n_per_mode, seed=seed)
    if path is not None:
        est.save(path)
    return est.epsilon


def run_sweep(
    task: str,
    oracles: list[str],
    rhos: list[float],
    out_dir: str | os.PathLike,
    *,
    seeds: tuple[int, ...] = (0,),
    iterations: int = 50,
    num_envs: int = 16,
    steps_per_env: int = 64,
    episodes: int = 20,
    backend: str = "local",
    workers: int = 1,
    epsilon_dir: str | os.PathLike | None = None,
    epsilon_per_mode: int = 4,
) -> tuple[list[Trial], AlphaFit]:
    """Train the grid ``oracles × rhos × seeds``, then fit α; writes ``sweep.json`` and
    ``alpha_fit.json`` in ``out_dir`` (atomically) and returns the trials and the fit."""
    if backend not in ("local", "ray"):
        raise ValueError(f"backend: expected 'local' or 'ray', got {backend!r}")
    if not rhos or any(not (math.isfinite(r) and r > 0) for r in rhos):
        raise ValueError(f"rhos: expected positive exploration bounds [m], got {rhos!r}")
    if not oracles:
        raise ValueError("oracles: at least one oracle is needed")
    out = pathlib.Path(out_dir)
    base = {"task": task, "iterations": iterations, "num_envs": num_envs, "steps_per_env": steps_per_env}
    axes = {"oracle": list(oracles), "rho": [float(r) for r in rhos], "seed": [int(v) for v in seeds]}
    results = run_grid(
        base,
        axes,
        out,
        episodes=episodes,
        backend=backend,
        workers=workers,
        name=lambda p: f"{safe_name(p['oracle'])}_rho{p['rho']:g}_seed{p['seed']}",
        on_record=lambda r: print(_trial_line(trial_of(r)), flush=True),
    )
    trials = [trial_of(r) for r in results]
    write_json(out / "sweep.json", {"task": task, "trials": [asdict(t) for t in trials]})
    epsilons = {o: oracle_epsilon(task, o, epsilon_dir or out, n_per_mode=epsilon_per_mode) for o in oracles}
    fit = fit_alpha(task, epsilons, trials)
    fit.save(out / "alpha_fit.json")
    return trials, fit


def _trial_line(t: Trial) -> str:
    return (
        f"{t.oracle:>6} ρ={t.rho:<5g} seed {t.seed}: test return {t.return_mean:7.2f} ± "
        f"{t.return_std:.2f}, length {t.length_mean:6.1f}, flips landed {t.flips_landed:.2f} "
        f"({t.samples} samples, {t.seconds:.0f} s)"
    )


def resolve_auto_rho(
    task: str, oracle: str, alpha_fit: str | os.PathLike, epsilon_dir: str | os.PathLike | None = None
) -> float:
    """``--rho auto``: ρ predicted by the stored α fit from the oracle's ε̂."""
    fit = AlphaFit.load(alpha_fit)
    if fit.task != task:
        raise ValueError(f"alpha_fit: the fit in {str(alpha_fit)!r} is for task {fit.task!r}, not {task!r}")
    epsilon = oracle_epsilon(task, oracle, epsilon_dir or pathlib.Path(alpha_fit).parent)
    rho = fit.predict(epsilon)
    print(f"ρ auto: oracle {oracle!r} has ε̂ = {epsilon:.4f} m → ρ = {rho:.3f} m (fit {alpha_fit})")
    return rho
