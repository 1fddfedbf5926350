"""``ogmp-rho-sweep``: a grid over ρ per oracle, ρ* by test return, and the isotonic α(ε̂) fit."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import pathlib

from ogmp.cli.argtypes import positive_float, positive_int
from ogmp.tasks import task_names

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    """``ogmp-rho-sweep --task dive --oracle prev li --rho 0.1 0.4 0.8``: grid over ρ, ρ* per oracle, α fit."""
    parser = argparse.ArgumentParser(prog="ogmp-rho-sweep", description="Pick ρ from the α(ε) trend.")
    parser.add_argument("--task", choices=task_names(), default="dive")
    parser.add_argument("--oracle", nargs="+", default=["prev", "li"])
    parser.add_argument("--rho", type=positive_float, nargs="+", default=[0.1, 0.4, 0.8])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--iterations", type=positive_int, default=50, help="PPO iterations per trial")
    parser.add_argument("--num-envs", type=positive_int, default=16)
    parser.add_argument("--steps-per-env", type=positive_int, default=64)
    parser.add_argument("--episodes", type=positive_int, default=20, help="test episodes per trial")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--workers", type=positive_int, default=1, help="trials at once")
    parser.add_argument("--epsilon-dir", type=pathlib.Path, default=None, help="ogmp-epsilon output to read ε̂ from")
    parser.add_argument("--predict", nargs="*", default=[], help="oracles to predict ρ for from the fit")
    parser.add_argument("--out", type=pathlib.Path, default=None, help="default runs/rho_sweep_<task>")
    args = parser.parse_args(argv)

    from ogmp.analysis.plots import plot_sweep
    from ogmp.analysis.rho import oracle_epsilon, run_sweep

    out = args.out or pathlib.Path("runs") / f"rho_sweep_{args.task}"
    _, fit = run_sweep(
        args.task,
        args.oracle,
        args.rho,
        out,
        seeds=tuple(args.seeds),
        iterations=args.iterations,
        num_envs=args.num_envs,
        steps_per_env=args.steps_per_env,
        episodes=args.episodes,
        backend=args.backend,
        workers=args.workers,
        epsilon_dir=args.epsilon_dir,
    )
    print(f"\n{'oracle':>8} {'ε̂ [m]':>8} {'ρ*':>6}  test return per ρ")
    for p in fit.points:
        returns = "  ".join(f"ρ={k}: {v:.2f}" for k, v in p["returns"].items())
        print(f"{p['oracle']:>8} {p['epsilon']:8.4f} {p['rho_star']:6g}  {returns}")
    print(f"α fit: ε knots {fit.epsilon_knots} → ρ knots {fit.rho_knots}; wrote {out / 'alpha_fit.json'}")
    for oracle in args.predict:
        epsilon = oracle_epsilon(args.task, oracle, args.epsilon_dir or out)
        print(f"predicted ρ for {oracle!r}: ε̂ = {epsilon:.4f} m → ρ = {fit.predict(epsilon):.3f} m")
    print(f"wrote {plot_sweep(fit, out / 'alpha_fit.png')}")
