"""A motion library for the dive: the predictive-sampling expert's landed flips as an open-loop prior.

Runs the expert (:func:`ogmp.train.predictive.expert_episodes`, with ``continuation``: each height of a
direction plans residuals on the last landed one below it, so that neighbouring heights get neighbouring
action sequences) over ``--heights`` evenly spaced platform heights per direction in the test env from the
true start, keeps the episodes (``OUT/episodes.npz``, written after every episode), builds the prior from
the landed ones (:func:`ogmp.train.open_loop.prior_from_episodes`, ``OUT/prior.npz``: one knot per control
step, linear between heights), records their whole-robot states at ``--states-steps`` for RSI
(:func:`ogmp.train.open_loop.record_episode_states`, ``OUT/states.npz``), and replays the prior alone (a
zero policy action) on ``--test`` stratified test variants (the directions in turn, heights uniform, drawn
with ``--variants-seed``): flips landed per direction. The env is ``examples/predictive_dive.py``'s (the
skills runs'). Train a residual on it with ``ogmp-train --task dive --action-prior OUT/prior.npz --rsi 0.5
--rsi-states OUT/states.npz ...`` and that env's flags.

Usage::

    python examples/expert_prior.py --heights 26 --out DIR [--horizon 36] [--samples 32] [--test 100]
    python examples/expert_prior.py --episodes DIR/episodes.npz --out DIR      # rebuild and replay only
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import pathlib
import time
from dataclasses import replace

import numpy as np

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.io import write_json
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.train.distill import stratified_variants
from ogmp.train.open_loop import prior_from_episodes, record_episode_states, save_states
from ogmp.train.predictive import ExpertEpisode, PredictiveSampling, expert_episodes, load_episodes, save_episodes


def skills_config() -> TaskConfig:
    """The dive env of the skills runs and of ``examples/predictive_dive.py``."""
    timing = {"flip_landing": 1.5, "flip_landing_stroke": 0.05}
    return TaskConfig.dive(oracle="prev", action_offset="reference", landing_pose="straight", timing=timing,
                           transition_grace=(6, 60), history=2)  # fmt: skip


def replay_prior(config: TaskConfig, prior_path: str, variants: list[tuple[str, float]]) -> list[dict]:
    """The prior alone (zero policy action) from the true start in the test env, one row per variant."""
    test = replace(config.as_test(), action_prior=prior_path)
    core = TaskCore(test, len(variants))
    for i, (d, h) in enumerate(variants):
        core.reset_world(i, seed=0, options={"height": h, "direction": d})
    n = len(variants)
    alive = np.ones(n, dtype=bool)
    length, turn, flipped = np.zeros(n, dtype=int), np.zeros(n), np.zeros(n, dtype=bool)
    for _ in range(test.episode_steps):
        _, _, terminated, _, info = core.step(np.zeros((n, core.sim.nu)))
        length += alive
        turn = np.where(alive, info["flip_turn"], turn)
        flipped = np.where(alive, info["flipped"], flipped)
        alive &= ~terminated
    return [
        {"direction": d, "height": h, "flipped": bool(flipped[i]), "turn": float(turn[i]), "length": int(length[i])}
        for i, (d, h) in enumerate(variants)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--heights", type=int, default=26, help="grid heights per direction over the test range")
    parser.add_argument("--directions", nargs="+", default=list(FLIP_DIRECTIONS))
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--horizon", type=int, default=36)
    parser.add_argument("--seed", type=int, default=5, help="the planner's draws")
    parser.add_argument("--episodes", default=None, help="an episodes .npz to build from (no planning)")
    parser.add_argument("--test", type=int, default=100, help="stratified test variants for the prior (0: none)")
    parser.add_argument("--variants-seed", type=int, default=1)
    parser.add_argument("--states-steps", type=int, nargs=2, default=[15, 60], metavar=("LOW", "HIGH"),
                        help="control steps of the landed episodes' states kept for --rsi-states")  # fmt: skip
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    config = skills_config()
    low, high = config.platform_heights
    grid = [float(h) for h in np.linspace(low, high, args.heights)]
    began = time.monotonic()
    if args.episodes is None:
        settings = PredictiveSampling(samples=args.samples, horizon=args.horizon, seed=args.seed)
        variants = [(d, h) for h in grid for d in args.directions]
        done: list[ExpertEpisode] = []

        def progress(episode: ExpertEpisode) -> None:
            done.append(episode)
            save_episodes(out / "episodes.npz", done)
            print(
                f"{episode.direction:>5} {episode.height:.3f} m: {'landed' if episode.flipped else 'not landed'},"
                f" {episode.length} steps, turn {episode.turn:.2f} rad ({time.monotonic() - began:.0f} s)",
                flush=True,
            )

        episodes = expert_episodes(config, variants, settings, batch=len(args.directions), continuation=True,
                                   progress=progress)  # fmt: skip
        save_episodes(out / "episodes.npz", episodes)
    else:
        episodes = load_episodes(args.episodes)
    plan_seconds = time.monotonic() - began
    for d in args.directions:
        mine = [e for e in episodes if e.direction == d]
        print(f"expert {d:>5}: {sum(e.flipped for e in mine)} of {len(mine)} landed")
    prior = prior_from_episodes(episodes, grid, directions=args.directions)
    prior.save(out / "prior.npz")
    states = record_episode_states(config, episodes, tuple(args.states_steps))
    save_states(out / "states.npz", states)
    print(f"wrote {out / 'prior.npz'} and {out / 'states.npz'} ({len(states['step'])} states)")
    if args.test == 0:  # no replay asked for
        return
    variants = stratified_variants(args.test, config.platform_heights, np.random.default_rng(args.variants_seed))
    rows = replay_prior(config, str(out / "prior.npz"), variants)
    per = {d: [r for r in rows if r["direction"] == d] for d in args.directions}
    landed = sum(r["flipped"] for r in rows)
    print(f"prior alone on {len(rows)} stratified test variants: {landed} landed")
    for d, mine in per.items():
        print(f"  {d:>5}: {sum(r['flipped'] for r in mine)} of {len(mine)}")
    write_json(
        out / "prior_replay.json",
        {
            "grid": grid,
            "expert_seconds": plan_seconds,
            "expert_landed": {d: int(sum(e.flipped for e in episodes if e.direction == d)) for d in args.directions},
            "replay": rows,
            "landed": int(landed),
        },
    )


if __name__ == "__main__":
    main()
