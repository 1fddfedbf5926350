"""The predictive-sampling expert as the dive's controller in the test env: how many flips it lands.

Runs :func:`ogmp.train.predictive.expert_episodes` over ``N`` stratified variants (the directions in turn,
platform heights uniform over the test env's range, drawn with ``--variants-seed``) from the true start,
and prints the flips landed, per direction, the failures, the offsets' rms and the wall clock. The env is
the skills runs' (prev, the action offset on the reference, the straight landing pose, the flip's landing
timing 1.5 s with a 0.05 m stroke, a 2-step history); ``--save FILE.npz`` keeps the episodes for
``ogmp-distill --data``.

Usage::

    python examples/predictive_dive.py --episodes 16 [--horizon 36] [--samples 32] [--sigma 0.15]
        [--action-weight 5] [--update best|mppi] [--variants-seed 5] [--save FILE.npz]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

import numpy as np

from ogmp.envs.core import TaskConfig
from ogmp.train.distill import stratified_variants
from ogmp.train.predictive import PredictiveSampling, expert_episodes, save_episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--horizon", type=int, default=36)
    parser.add_argument("--sigma", type=float, default=0.15)
    parser.add_argument("--action-weight", type=float, default=5.0)
    parser.add_argument("--update", choices=("best", "mppi"), default="best")
    parser.add_argument("--seed", type=int, default=5, help="the planner's draws")
    parser.add_argument("--variants-seed", type=int, default=5)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--save", default=None)
    args = parser.parse_args()
    timing = {"flip_landing": 1.5, "flip_landing_stroke": 0.05}
    config = TaskConfig.dive(oracle="prev", action_offset="reference", landing_pose="straight", timing=timing,
                             transition_grace=(6, 60), history=2)  # fmt: skip
    settings = PredictiveSampling(
        samples=args.samples, horizon=args.horizon, sigma=args.sigma, action_weight=args.action_weight,
        update=args.update, seed=args.seed,
    )  # fmt: skip
    variants = stratified_variants(args.episodes, config.platform_heights, np.random.default_rng(args.variants_seed))
    began = time.monotonic()
    episodes = expert_episodes(config, variants, settings, batch=args.batch)
    seconds = time.monotonic() - began
    landed = sum(e.flipped for e in episodes)
    print(f"flips landed: {landed} of {len(episodes)} ({seconds:.0f} s)")
    for direction in ("front", "back", "left", "right"):
        mine = [e for e in episodes if e.direction == direction]
        if mine:
            print(f"  {direction:>5}: {sum(e.flipped for e in mine)} of {len(mine)}")
    for e in episodes:
        if not e.flipped:
            print(f"  not landed: {e.direction} {e.height:.3f} m, {e.length} steps, turn {e.turn:.2f} rad")
    actions = np.concatenate([e.actions for e in episodes])
    print(f"offsets rms {np.sqrt(np.mean(actions**2)):.3f} rad")
    if args.save:
        print(f"wrote {save_episodes(args.save, episodes)}")


if __name__ == "__main__":
    main()
