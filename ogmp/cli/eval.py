"""``ogmp-eval``: a trained policy in the paper's test environment, its evaluation curve over the
checkpoints, and a rendered episode."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# --video renders off screen: MuJoCo picks its GL platform when it is first imported, which the evaluation
# does before the rendering, so the choice has to be made here (a user's own MUJOCO_GL wins)
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import pathlib

from ogmp.cli.argtypes import positive_int
from ogmp.io import write_json

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    """``ogmp-eval --run-dir DIR | --policy NAME [--episodes 100]``: a policy in the paper's test environment."""
    parser = argparse.ArgumentParser(prog="ogmp-eval", description="Evaluate a trained policy.")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--run-dir", type=pathlib.Path, help="a training run's directory")
    source.add_argument("--policy", help="a shipped policy by name (ogmp/policies: e.g. dive)")
    parser.add_argument(
        "--ship", metavar="NAME", default=None,
        help="evaluate --run-dir's checkpoint and package it as the shipped policy NAME, with its model card",
    )  # fmt: skip
    parser.add_argument(
        "--notes", type=pathlib.Path, default=None, metavar="FILE",
        help="with --ship: a Markdown file whose text the model card gets as its notes",
    )  # fmt: skip
    parser.add_argument("--checkpoint", default="last.pt")
    parser.add_argument("--episodes", type=positive_int, default=100)
    parser.add_argument("--num-envs", type=positive_int, default=10)
    parser.add_argument(
        "--curve", action="store_true", help="evaluate every model_<it>.pt: write eval_curve.csv and eval_curve.png"
    )
    parser.add_argument("--video", type=pathlib.Path, default=None, help="also render one episode to this GIF")
    parser.add_argument(
        "--seed", type=int, default=None,
        help="seed of the test episodes (default the run's seed + 1) and of the rendered one (default 0)",
    )  # fmt: skip
    args = parser.parse_args(argv)

    from ogmp.train import evaluate
    from ogmp.train.trainer import RunSetupError

    if args.policy is not None:
        from ogmp.policies import policy_dir

        if args.ship or args.curve:
            parser.error("--ship and --curve take a --run-dir")
        try:
            args.run_dir = policy_dir(args.policy)
        except ValueError as err:
            parser.error(str(err))
    if args.ship is not None:
        from ogmp.train.shipping import ship_policy

        try:
            notes = "" if args.notes is None else args.notes.read_text()
            folder = ship_policy(args.run_dir, args.ship, checkpoint=args.checkpoint, episodes=args.episodes,
                                 seed=args.seed, notes=notes)  # fmt: skip
        except (RunSetupError, ValueError, OSError) as err:
            parser.error(str(err))
        print(f"wrote {folder} ({(folder / 'MODEL_CARD.md').read_text().splitlines()[0]})")
        return
    try:
        if args.curve:
            _curve(args)
            return
        result = evaluate(
            args.run_dir, episodes=args.episodes, checkpoint=args.checkpoint, num_envs=args.num_envs, seed=args.seed
        )
    except RunSetupError as err:  # a missing or unreadable run directory or checkpoint, named
        parser.error(str(err))
    summary = result.summary()
    for key, value in summary.items():
        print(f"{key:>18}: {value:.3f}" if isinstance(value, float) else f"{key:>18}: {value}")
    if args.policy is None:  # a shipped policy's folder is the package's: its eval.json is the card's
        write_json(args.run_dir / f"eval_{pathlib.Path(args.checkpoint).stem}.json", summary)
    if args.video is not None:
        _video(args.run_dir, args.checkpoint, args.video, 0 if args.seed is None else args.seed)


def _video(run_dir: pathlib.Path, checkpoint: str, path: pathlib.Path, seed: int) -> None:
    """One test episode through the inference pipeline, rendered with the reference ghost, as a GIF."""
    from ogmp.io import write_gif
    from ogmp.train.pipeline import InferencePipeline

    pipe = InferencePipeline.from_run(run_dir, checkpoint, render=True)
    rollout = pipe.rollout(seed=seed)
    pipe.close()
    write_gif(path, rollout.frames, frame_seconds=0.03)
    print(f"wrote {path}: {len(rollout.frames)} frames, return {rollout.returns[0]:.2f}, length {rollout.lengths[0]}")


def _curve(args: argparse.Namespace) -> None:
    """The evaluation-return curve over a run's checkpoints (test environment)."""
    from ogmp.analysis.plots import plot_eval_curve, write_csv
    from ogmp.train import evaluate_checkpoints

    rows = evaluate_checkpoints(args.run_dir, episodes=args.episodes, num_envs=args.num_envs)
    for row in rows:
        flips = f", flips landed {row['flips_landed']:.2f}" if "flips_landed" in row else ""
        print(
            f"iteration {row['iteration']:6d}: return {row['return_mean']:7.2f} ± {row['return_std']:.2f}"
            f", length {row['length_mean']:6.1f}{flips}"
        )
    csv = write_csv(args.run_dir / "eval_curve.csv", rows)
    plot_eval_curve(rows, args.episodes, args.run_dir / "eval_curve.png")
    print(f"wrote {csv} and eval_curve.png")
