"""Command-line entry points: ``ogmp-train`` and ``ogmp-eval`` (``ogmp-encoder`` lives in
:mod:`ogmp.encoder.cli`)."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import pathlib

from ogmp.argtypes import non_negative_float, non_negative_int, positive_float, positive_int
from ogmp.envs.core import OBSERVATION_PARTS
from ogmp.io import safe_name, save_figure, write_atomic, write_json, write_text
from ogmp.tasks import task_names


def _observations(text: str) -> tuple[str, ...]:
    parts = tuple(p for p in text.split(",") if p)
    unknown = set(parts) - set(OBSERVATION_PARTS)
    if unknown:
        raise argparse.ArgumentTypeError(f"--obs: unknown part(s) {sorted(unknown)}; choose from {OBSERVATION_PARTS}")
    return parts


def _rho(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of metres or 'auto', got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number of metres, got {text!r}")
    return value


def _train_defaults():
    from ogmp.train.trainer import TrainConfig

    return TrainConfig()


def train_main(argv: list[str] | None = None) -> None:
    """``ogmp-train --task {parkour,dive} --oracle {li,lqr,prev,mpc} --rho R --horizon H --obs ...``"""
    parser = argparse.ArgumentParser(prog="ogmp-train", description="Oracle-guided PPO on a task environment.")
    parser.add_argument("--task", choices=task_names(), default="dive")
    parser.add_argument("--oracle", default="prev", help="li, lqr, prev, mpc or module:Class")
    parser.add_argument(
        "--rho",
        type=_rho,
        default=None,
        help="exploration bound [m] (task default), or 'auto': predicted from the oracle's ε̂ by --alpha-fit",
    )
    parser.add_argument(
        "--alpha-fit",
        type=pathlib.Path,
        default=None,
        help="α fit for --rho auto (default runs/rho_sweep_<task>/alpha_fit.json, written by ogmp-rho-sweep)",
    )
    parser.add_argument(
        "--epsilon-dir",
        type=pathlib.Path,
        default=None,
        help="--rho auto: where ogmp-epsilon wrote the oracle's ε̂ (default: the fit's folder; estimated if absent)",
    )
    parser.add_argument("--horizon", type=positive_int, default=30, help="oracle horizon Δt [control steps]")
    parser.add_argument(
        "--obs",
        type=_observations,
        default=None,
        help=f"comma-separated observation parts beyond proprioception, of {OBSERVATION_PARTS}",
    )
    defaults = _train_defaults()
    parser.add_argument("--num-envs", type=positive_int, default=defaults.num_envs, help="worlds stepped together")
    parser.add_argument(
        "--steps-per-env",
        type=positive_int,
        default=defaults.steps_per_env,
        help="rollout steps per world and iteration",
    )
    parser.add_argument(
        "--mini-batches",
        type=positive_int,
        default=defaults.mini_batches,
        help="PPO mini-batches per epoch (must divide --num-envs: each holds whole worlds)",
    )
    parser.add_argument("--epochs", type=positive_int, default=defaults.epochs, help="PPO epochs per iteration")
    parser.add_argument("--iterations", type=positive_int, default=100)
    parser.add_argument("--save-interval", type=positive_int, default=10)
    parser.add_argument(
        "--eval-episodes",
        type=non_negative_int,
        default=10,
        help="test-environment episodes at every checkpoint (0: none)",
    )
    parser.add_argument(
        "--entropy-coef",
        type=non_negative_float,
        default=0.0,
        help="PPO entropy bonus (0: none; the learned std may collapse)",
    )
    parser.add_argument(
        "--min-std",
        type=non_negative_float,
        default=1e-6,
        help="floor of the learned action std (the paper fixed it at 0.13)",
    )
    parser.add_argument(
        "--device", default="cpu", help="torch device of the policy and the PPO update, e.g. cuda (worlds: CPU)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--paper", action="store_true", help="the paper's scale (≈51k samples per iteration)")
    parser.add_argument("--run-dir", type=pathlib.Path, default=None, help="default runs/<task>_<oracle>")
    parser.add_argument("--resume", action="store_true", help="continue the run in --run-dir from last.pt")
    args = parser.parse_args(argv)

    from ogmp.train import TrainConfig, train

    if args.rho == "auto":
        from ogmp.train.rho import resolve_auto_rho

        fit = args.alpha_fit or pathlib.Path("runs") / f"rho_sweep_{args.task}" / "alpha_fit.json"
        try:
            args.rho = resolve_auto_rho(args.task, args.oracle, fit, args.epsilon_dir)
        except ValueError as err:
            parser.error(str(err))
    fields = dict(
        task=args.task,
        oracle=args.oracle,
        rho=args.rho,
        horizon=args.horizon,
        observations=args.obs,
        iterations=args.iterations,
        save_interval=args.save_interval,
        eval_episodes=args.eval_episodes,
        entropy_coef=args.entropy_coef,
        min_std=args.min_std,
        device=args.device,
        seed=args.seed,
    )
    if not args.paper:
        fields.update(
            num_envs=args.num_envs, steps_per_env=args.steps_per_env, mini_batches=args.mini_batches, epochs=args.epochs
        )
    try:
        cfg = TrainConfig.paper(**fields) if args.paper else TrainConfig(**fields)
    except ValueError as err:
        parser.error(str(err))
    run_dir = args.run_dir or pathlib.Path("runs") / f"{args.task}_{safe_name(args.oracle)}"
    from ogmp.train.trainer import RunSetupError

    try:
        last = train(cfg, run_dir, resume=args.resume)
    except RunSetupError as err:  # an unreadable run directory or checkpoint, named; nothing was written
        parser.error(str(err))
    print(f"wrote {last}")


def eval_main(argv: list[str] | None = None) -> None:
    """``ogmp-eval --run-dir DIR [--episodes 100]``: the policy in the paper's test environment."""
    parser = argparse.ArgumentParser(prog="ogmp-eval", description="Evaluate a trained policy.")
    parser.add_argument("--run-dir", type=pathlib.Path, required=True)
    parser.add_argument("--checkpoint", default="last.pt")
    parser.add_argument("--episodes", type=positive_int, default=100)
    parser.add_argument("--num-envs", type=positive_int, default=10)
    parser.add_argument(
        "--curve", action="store_true", help="evaluate every model_<it>.pt: write eval_curve.csv and eval_curve.png"
    )
    parser.add_argument("--video", type=pathlib.Path, default=None, help="also render one episode to this GIF")
    parser.add_argument("--seed", type=int, default=0, help="seed of the rendered episode")
    args = parser.parse_args(argv)

    from ogmp.train import evaluate
    from ogmp.train.trainer import RunSetupError

    try:
        if args.curve:
            _curve(args, evaluate)
            return
        result = evaluate(args.run_dir, episodes=args.episodes, checkpoint=args.checkpoint, num_envs=args.num_envs)
    except RunSetupError as err:  # a missing or unreadable run directory or checkpoint, named
        parser.error(str(err))
    summary = result.summary()
    for key, value in summary.items():
        print(f"{key:>18}: {value:.3f}" if isinstance(value, float) else f"{key:>18}: {value}")
    write_json(args.run_dir / f"eval_{pathlib.Path(args.checkpoint).stem}.json", summary)
    if args.video is not None:
        _video(args.run_dir, args.checkpoint, args.video, args.seed)


def _video(run_dir: pathlib.Path, checkpoint: str, path: pathlib.Path, seed: int) -> None:
    """One test episode through the inference pipeline, rendered with the reference ghost, as a GIF."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from PIL import Image

    from ogmp.train.pipeline import InferencePipeline

    pipe = InferencePipeline.from_run(run_dir, checkpoint, render=True)
    rollout = pipe.rollout(seed=seed)
    pipe.close()
    images = [Image.fromarray(frame) for frame in rollout.frames]
    frames = {"format": "GIF", "save_all": True, "append_images": images[1:], "duration": 30, "loop": 0}
    write_atomic(path, lambda tmp: images[0].save(tmp, **frames))
    print(f"wrote {path}: {len(images)} frames, return {rollout.returns[0]:.2f}, length {rollout.lengths[0]}")


def _curve(args: argparse.Namespace, evaluate) -> None:
    """The evaluation-return curve over a run's checkpoints (test environment)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    checkpoints = sorted(args.run_dir.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    if not checkpoints:
        raise ValueError(f"run_dir: no model_<iteration>.pt checkpoints in {str(args.run_dir)!r}")
    rows = []
    for path in checkpoints:
        summary = evaluate(args.run_dir, episodes=args.episodes, checkpoint=path.name, num_envs=args.num_envs).summary()
        rows.append({"iteration": int(path.stem.split("_")[1]), **summary})
        print(
            f"iteration {rows[-1]['iteration']:6d}: return {summary['return_mean']:7.2f} ± {summary['return_std']:.2f}"
            f", length {summary['length_mean']:6.1f}, flips landed {summary['flips_landed']:.2f}"
        )
    csv = args.run_dir / "eval_curve.csv"
    keys = list(rows[0])
    write_text(csv, ",".join(keys) + "\n" + "\n".join(",".join(str(r[k]) for k in keys) for r in rows) + "\n")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    its = [r["iteration"] for r in rows]
    ax.errorbar(its, [r["return_mean"] for r in rows], yerr=[r["return_std"] for r in rows], marker="o", ms=3)
    ax.set_xlabel("PPO iteration")
    ax.set_ylabel(f"test return (mean of {args.episodes})")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, args.run_dir / "eval_curve.png")
    print(f"wrote {csv} and eval_curve.png")


def rho_sweep_main(argv: list[str] | None = None) -> None:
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

    from ogmp.train.rho import oracle_epsilon, run_sweep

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
    _plot_sweep(fit, out / "alpha_fit.png")


def _plot_sweep(fit, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    print(f"wrote {save_figure(fig, path)}")
