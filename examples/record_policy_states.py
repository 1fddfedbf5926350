"""Record a trained policy's own states (a dive's around its landings, parkour's along its test tracks), for
RSI from them (``--rsi-states``).

    python examples/record_policy_states.py RUN [--checkpoint last.pt] --episodes 128 --steps 25 45 \\
        --out states.npz
    ogmp-train ... --init-from RUN/last.pt --rsi 0.8 --rsi-states states.npz ...

Dive: the policy flies its test flips from the true start (directions in turn, or in proportion to
``--direction-weights FRONT BACK LEFT RIGHT``; platform heights uniform over the
run's range, drawn with ``--seed``) and every state at control steps ``LOW <= t < HIGH`` before a fall is
kept (``ogmp.train.open_loop.record_states`` with the policy as its controller). A dive's touchdown comes at
steps 29-35 (1.0-1.75 m), so ``--steps 25 45`` covers the last flight steps and the catch: the states the
test's landings start from, which the reference's samples (``--rsi-window``) only approximate.

Parkour: the policy runs ``--episodes`` test tracks (world ``i`` seeded ``--seed`` + i) and every
``--stride``-th state at steps ``LOW <= t < HIGH`` before the episode ends is kept with its track
(``record_track_states``): an RSI episode then re-plans from that state on that track, so that the hops
after the first are practised from where the policy's own landings leave it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

import numpy as np

from ogmp.train.open_loop import record_policy_states, save_states


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("--checkpoint", default="last.pt")
    parser.add_argument("--episodes", type=int, default=128)
    parser.add_argument("--steps", type=int, nargs=2, default=[25, 45], metavar=("LOW", "HIGH"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--direction-weights",
        type=float,
        nargs=4,
        default=None,
        metavar=("FRONT", "BACK", "LEFT", "RIGHT"),
        help="episodes per direction in proportion to these (default: the directions in turn)",
    )
    parser.add_argument("--stride", type=int, default=1, help="parkour: keep every STRIDE-th step (default 1)")
    parser.add_argument("--out", required=True, help="the .npz to write")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    started = time.monotonic()
    try:
        states = record_policy_states(args.run_dir, args.checkpoint, args.episodes, tuple(args.steps), seed=args.seed,
                                      direction_weights=args.direction_weights, stride=args.stride)  # fmt: skip
    except ValueError as err:
        parser.error(str(err))
    path = save_states(args.out, states)
    per_step = np.bincount((states["step"] - args.steps[0]) // args.stride)
    print(f"{len(states['step'])} states of {args.episodes} episodes written to {path} "
          f"({time.monotonic() - started:.1f} s); alive per step: {per_step.tolist()}")  # fmt: skip


if __name__ == "__main__":
    main()
