"""Figures and tables of the studies: ε̂ per oracle and mode, the ρ sweep and its α fit, evaluation
curves over a run's checkpoints. Each writes its file atomically and returns its path."""

from __future__ import annotations

import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from ogmp.io import save_figure, write_text

__all__ = ["plot_estimates", "plot_eval_curve", "plot_sweep", "write_csv"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_csv(path: pathlib.Path, rows: Sequence[dict[str, Any]]) -> pathlib.Path:
    """``rows`` (dicts with the same keys) as a CSV file with a header line, atomically."""
    keys = list(rows[0])
    text = ",".join(keys) + "\n" + "\n".join(",".join(str(r[k]) for k in keys) for r in rows) + "\n"
    return write_text(path, text)


def plot_eval_curve(rows: Sequence[dict[str, Any]], episodes: int, path: pathlib.Path) -> pathlib.Path:
    """Test return (mean ± std over ``episodes``) against the PPO iteration of each checkpoint."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    its = [r["iteration"] for r in rows]
    ax.errorbar(its, [r["return_mean"] for r in rows], yerr=[r["return_std"] for r in rows], marker="o", ms=3)
    ax.set_xlabel("PPO iteration")
    ax.set_ylabel(f"test return (mean of {episodes})")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_estimates(estimates: list[Any], path: pathlib.Path) -> pathlib.Path:
    """One panel per mode: every case's ε̂ per oracle (dots) with the mean and its 95 % interval."""
    plt = _pyplot()
    modes = [*dict.fromkeys(m for e in estimates for m in e.per_mode), "all"]
    fig, axes = plt.subplots(1, len(modes), figsize=(2.6 * len(modes), 3.2), sharey=True, squeeze=False)
    rng = np.random.default_rng(0)
    for ax, mode in zip(axes[0], modes, strict=True):
        for j, est in enumerate(estimates):
            values = [c.epsilon for c in est.cases if c.success and mode in ("all", c.mode)]
            stats = est.overall if mode == "all" else est.per_mode[mode]
            ax.scatter(j + rng.uniform(-0.12, 0.12, len(values)), values, s=9, alpha=0.5, color=f"C{j}")
            ax.errorbar(
                [j],
                [stats["mean"]],
                yerr=[[stats["mean"] - stats["ci_low"]], [stats["ci_high"] - stats["mean"]]],
                fmt="D",
                color="k",
                ms=4,
                capsize=3,
            )
        ax.set_xticks(range(len(estimates)), [e.oracle for e in estimates], rotation=30)
        ax.set_title(mode)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("ε̂ (lower bound) [m]")
    fig.suptitle(f"{estimates[0].task}: W = diag{estimates[0].weights}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_sweep(fit: Any, path: pathlib.Path) -> pathlib.Path:
    """Test return against ρ per oracle, and ρ* against ε̂ with the isotonic α."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3.2))
    for p in fit.points:
        rhos = [float(k) for k in p["returns"]]
        ax1.plot(rhos, list(p["returns"].values()), marker="o", label=f"{p['oracle']} (ε̂ {p['epsilon']:.3f})")
    ax1.set_xlabel("ρ [m]")
    ax1.set_ylabel("test return")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    ax2.scatter([p["epsilon"] for p in fit.points], [p["rho_star"] for p in fit.points], color="k", zorder=3)
    for p in fit.points:
        ax2.annotate(p["oracle"], (p["epsilon"], p["rho_star"]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax2.plot(fit.epsilon_knots, fit.rho_knots, drawstyle="default", color="tab:red", label="isotonic α")
    ax2.set_xlabel("ε̂ [m]")
    ax2.set_ylabel("ρ* [m]")
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3)
    fig.suptitle(f"{fit.task}: ρ* = α(ε̂)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
