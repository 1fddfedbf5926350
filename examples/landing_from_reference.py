"""Where a dive is lost: a dive policy (or with ``--zero`` its untrained prior) started on the flip's own
reference a few samples before or after its touchdown (``reset_world`` option ``reference_sample``), in
the test environment (only a fall ends an episode). Per start, direction and platform height: the steps it
lasted, its tilt at the end, its turn about the commanded axis and whether that is a landed flip.

    python examples/landing_from_reference.py RUN_DIR [--checkpoint last.pt] [--zero]
        [--offsets -4 -2 0] [--heights 1.0 1.3] [--steps 60] [--noise STD --repeats K]

``--noise STD`` adds Gaussian noise [rad] to every joint target, as PPO's exploration does in training
(``--repeats K`` runs each case K times with fresh noise and prints only the counts).

A policy that cannot land from the reference's own touchdown state cannot land a flip it took off for.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses
import pathlib

import numpy as np

from ogmp.envs import TaskCore
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.train import load_policy
from ogmp.train.policy import policy_actions, reset_policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--checkpoint", default="last.pt")
    parser.add_argument("--zero", action="store_true", help="the action 0 instead of the policy")
    parser.add_argument("--offsets", type=int, nargs="+", default=[-4, -2, 0], help="samples from the touchdown")
    parser.add_argument("--heights", type=float, nargs="+", default=[1.0, 1.3])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--noise", type=float, default=0.0, help="std [rad] of noise added to the joint targets")
    parser.add_argument("--repeats", type=int, default=1, help="runs of every case (fresh noise each)")
    args = parser.parse_args()
    if args.noise < 0 or args.repeats < 1:
        parser.error("--noise must be >= 0 and --repeats >= 1")
    policy, _, cfg = load_policy(args.run_dir, args.checkpoint, num_envs=1)
    test = dataclasses.replace(cfg.task_config().as_test(), episode_steps=args.steps)
    cases = [(d, h) for h in args.heights for d in FLIP_DIRECTIONS] * args.repeats
    noise = np.random.default_rng(args.seed)
    core = TaskCore(test, len(cases))
    print(f"{'start':>5} {'direction':<9} {'height':>6} {'lasted':>6} {'tilt':>6} {'turn':>6}  flip")
    landed = 0
    for offset in args.offsets:
        for i, (direction, height) in enumerate(cases):
            options = {"direction": direction, "height": height}
            core.reset_world(i, seed=args.seed + i, options=options)
            ref = core.worlds[i].ref
            touchdown = int(np.flatnonzero(~ref.contact.any(axis=1))[-1]) + 1
            sample = min(max(touchdown + offset, 0), ref.horizon - 1)
            core.reset_world(i, seed=args.seed + i, options={**options, "reference_sample": sample})
        reset_policy(policy)
        alive = np.ones(len(cases), dtype=bool)
        lasted = np.zeros(len(cases), dtype=int)
        turn, tilt, flipped = np.zeros(len(cases)), np.zeros(len(cases)), np.zeros(len(cases), dtype=bool)
        obs = core.observations()
        for k in range(test.episode_steps):
            actions = np.zeros((len(cases), core.sim.nu)) if args.zero else policy_actions(policy, obs)
            actions = actions + args.noise * noise.standard_normal(actions.shape)
            obs, _, terminated, truncated, info = core.step(actions)
            quat = core.sim.state[:, core.sim.qpos_columns][:, 3:7]
            now = np.degrees(np.arccos(np.clip(1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2), -1.0, 1.0)))
            lasted[alive] = k + 1
            turn[alive], tilt[alive] = info["flip_turn"][alive], now[alive]
            flipped[alive] = info["flipped"][alive] & truncated[alive]
            alive &= ~(terminated | truncated)
            if not alive.any():
                break
        for i, (direction, height) in enumerate(cases if args.repeats == 1 else []):
            print(f"{offset:>+5d} {direction:<9} {height:>6.2f} {lasted[i]:>6d} {tilt[i]:>6.1f} {turn[i]:>6.2f}  "
                  f"{'yes' if flipped[i] else 'no'}")  # fmt: skip
        landed += int(flipped.sum())
        if args.repeats > 1:
            print(f"{offset:>+5d} landed {int(flipped.sum())} of {len(cases)}")
    print(f"landed {landed} of {len(args.offsets) * len(cases)} (ran {args.steps} steps, fall-only)")


if __name__ == "__main__":
    main()
