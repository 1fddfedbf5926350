"""A dive by two policies in the test environment: a take-off policy from the platform until the reference's
touchdown + ``--offset`` samples, then a landing policy (both trained on the same task setup, e.g. a landing
run started from a take-off run's config). Per direction and platform height: the whole body's angular
momentum about the flip's axis at the reference's take-off (robot / SRB reference; the flip's spin), the
base's distance to the reference at the switch, the steps lasted, the turn about the commanded axis and
whether that is a landed flip.

    python examples/phase_switched_dive.py LANDING_RUN [--checkpoint last.pt] [--takeoff RUN CHECKPOINT]
        [--offset 0] [--heights 1.0 1.25 1.5 1.75] [--steps 150]

Without ``--takeoff`` the take-off is the untrained prior (the action 0 with the run's action offset).
Only a fall ends an episode (the test environment); the landing run's task config is the one used.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses
import pathlib

import numpy as np

from ogmp.analysis.landing import body_angular_momentum, reference_angular_momentum
from ogmp.envs import TaskCore
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.oracles.modes import FLIP_VECTORS
from ogmp.train import load_policy
from ogmp.train.policy import policy_actions, reset_policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=pathlib.Path, help="the landing policy's run")
    parser.add_argument("--checkpoint", default="last.pt")
    parser.add_argument("--takeoff", nargs=2, metavar=("RUN", "CHECKPOINT"), help="the take-off policy")
    parser.add_argument("--offset", type=int, default=0, help="switch at the reference's touchdown + this")
    parser.add_argument("--heights", type=float, nargs="+", default=[1.0, 1.25, 1.5, 1.75])
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--seed", type=int, default=100)
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    landing, _, cfg = load_policy(args.run_dir, args.checkpoint, num_envs=1)
    takeoff = load_policy(pathlib.Path(args.takeoff[0]), args.takeoff[1], num_envs=1)[0] if args.takeoff else None
    test = dataclasses.replace(cfg.task_config().as_test(), episode_steps=args.steps)
    cases = [(d, h) for h in args.heights for d in FLIP_DIRECTIONS]
    core = TaskCore(test, len(cases))
    for i, (direction, height) in enumerate(cases):
        core.reset_world(i, seed=args.seed + i, options={"direction": direction, "height": height})
    refs = [w.ref for w in core.worlds]
    switch = np.array([ref.touchdown_sample() + args.offset for ref in refs])
    lift = np.array([ref.takeoff_sample() for ref in refs])
    axes = np.array([np.cross([0.0, 0.0, 1.0], [*FLIP_VECTORS[d], 0.0]) for d, _ in cases])  # ẑ × travel
    reset_policy(landing)
    if takeoff is not None:
        reset_policy(takeoff)
    momentum = np.full((len(cases), 2), np.nan)  # robot, reference at the reference's take-off [N·m·s]
    gap = np.full(len(cases), np.nan)  # base to reference at the switch [m]
    alive = np.ones(len(cases), dtype=bool)
    lasted = np.zeros(len(cases), dtype=int)
    turn, flipped = np.zeros(len(cases)), np.zeros(len(cases), dtype=bool)
    obs = core.observations()
    for k in range(args.steps):
        for i in np.flatnonzero(switch == k):
            gap[i] = np.linalg.norm(core.sim.state[i, core.sim.qpos_columns][:3] - refs[i].position[k])
        late = policy_actions(landing, obs)
        early = policy_actions(takeoff, obs) if takeoff is not None else np.zeros_like(late)
        obs, _, terminated, truncated, info = core.step(np.where((k < switch)[:, None], early, late))
        for i in np.flatnonzero(alive & (lift == k + 1)):  # the state after step k is sample k + 1
            momentum[i] = (
                body_angular_momentum(core, int(i)) @ axes[i],
                reference_angular_momentum(refs[i], core, k + 1) @ axes[i],
            )
        lasted[alive] = k + 1
        turn[alive] = info["flip_turn"][alive]
        flipped[alive] = info["flipped"][alive] & truncated[alive]
        alive &= ~(terminated | truncated)
        if not alive.any():
            break
    header = f"{'direction':<9} {'height':>6} {'take-off L':>15} {'switch':>6} {'gap m':>6} {'lasted':>6}"
    print(f"{header} {'turn':>6}  flip")
    for i, (direction, height) in enumerate(cases):
        print(f"{direction:<9} {height:>6.2f} {momentum[i, 0]:>6.2f} / {momentum[i, 1]:<5.2f} {switch[i]:>6d} "
              f"{gap[i]:>6.3f} {lasted[i]:>6d} {turn[i]:>6.2f}  {'yes' if flipped[i] else 'no'}")  # fmt: skip
    by_direction = ", ".join(
        f"{d} {sum(bool(flipped[i]) for i, (d2, _) in enumerate(cases) if d2 == d)}" for d in FLIP_DIRECTIONS
    )
    mean_momentum = f"{np.nanmean(momentum[:, 0]):.2f} / {np.nanmean(momentum[:, 1]):.2f}"
    print(f"landed {int(flipped.sum())} of {len(cases)} ({by_direction}); mean lasted {lasted.mean():.1f} steps; "
          f"take-off momentum robot / reference {mean_momentum} N·m·s")  # fmt: skip


if __name__ == "__main__":
    main()
