"""Search an open-loop prior for the dive or parkour's jumps (``ogmp.train.open_loop``) and replay it.

    python examples/open_loop_prior.py --heights 1.0 1.25 1.5 1.75 --out out/prior.npz
    python examples/open_loop_prior.py --replay out/prior.npz       # replay a prior only
    python examples/open_loop_prior.py --replay out/prior.npz --record out/states.npz   # and record its states
    python examples/open_loop_prior.py --objective takeoff --run-dir RUN --span 12 --out out/takeoff.npz
    python examples/open_loop_prior.py --objective takeoff --run-dir RUN --span 12 --refine out/takeoff.npz \
        --heights 1.125 1.375 1.625 --out out/takeoff_dense.npz    # the grid made denser
                                                                    # (--directions front: that one only)

For every direction searched (a right flip is the left one mirrored) and every grid height, the cross-entropy
search rolls candidates out in MuJoCo in the test scene (the config's oracle, ``--action-offset reference``
and ``--landing-pose``); then the prior alone (a zero policy action) is replayed from the true start at each
height of ``--replay-heights`` (by default the grid and the midpoints between its heights) for the test
episode's 150 steps: landed flips, turn about the commanded axis, steps before a fall. Train on it with
``ogmp-train --task dive --action-offset reference --action-prior out/prior.npz ...``.

``--task parkour`` searches parkour's hops (``--directions jump leap``, ``--heights`` their height changes
or gap lengths [m]) from standing before the edge, with the ``takeoff`` objective; the replay then runs
the prior alone on that track and reports whether the robot stands on the far side (on the block, or
beyond the gap) after ``--replay-steps``:

    python examples/open_loop_prior.py --task parkour --directions jump --heights 0.2 0.275 0.35 \
        --objective takeoff --span 12 --rollout-steps 16 --symmetric --out out/jump_prior.npz

``--objective takeoff`` searches the take-off alone (offsets over the first ``--span`` steps, scored by the
state ``--takeoff-after`` samples after the reference's take-off against the reference's: angular momentum,
velocity, position, orientation); ``--run-dir`` takes a training run's task config (its oracle, timing,
action offset and poses) instead of ``--oracle`` and ``--landing-pose``.

``--arrivals-from RUN`` (parkour) searches from where RUN's policy arrives at its hops instead of from
standing: the policy runs ``--arrival-episodes`` test tracks (its prior included), every state where a
jump or leap reference begins is kept (``ogmp.train.open_loop.record_arrivals``), and each grid size of
``--sizes MODE=S,S,...`` is searched over the ``--per-size`` arrivals nearest to it; the replay then runs
the prior alone from the arrivals of as many other tracks and counts the hops that end on the far side:

    python examples/open_loop_prior.py --task parkour --run-dir RUN --arrivals-from RUN \
        --sizes jump=-0.35,-0.275,-0.2,0.2,0.275,0.35 leap=0.2,0.275,0.35,0.5 --objective takeoff \
        --span 18 --rollout-steps 20 --symmetric --out out/arrival_prior.npz
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from dataclasses import replace

import numpy as np

from ogmp.envs.core import LANDING_POSES, TaskConfig, TaskCore
from ogmp.envs.prior import OpenLoopPrior
from ogmp.io import write_json
from ogmp.train import load_policy
from ogmp.train.open_loop import (
    OBJECTIVES,
    Arrival,
    PriorSearch,
    build_arrival_prior,
    build_prior,
    record_arrivals,
    record_states,
    refine_prior,
    save_states,
    variant_options,
)
from ogmp.train.rollout import policy_controller


def replay(config: TaskConfig, path: str, directions: list[str], heights: list[float]) -> list[dict]:
    """The prior alone from the true start in the test env: one row per direction × height."""
    test = replace(config.as_test(), action_prior=path)
    cases = [(d, h) for d in directions for h in heights]
    core = TaskCore(test, len(cases))
    for i, (d, h) in enumerate(cases):
        core.reset_world(i, seed=0, options={"height": h, "direction": d})
    alive = np.ones(len(cases), dtype=bool)
    length, turn, flipped = np.zeros(len(cases), dtype=int), np.zeros(len(cases)), np.zeros(len(cases), dtype=bool)
    for _ in range(test.episode_steps):
        _, _, terminated, _, info = core.step(np.zeros((len(cases), core.sim.nu)))
        length += alive
        turn = np.where(alive, info["flip_turn"], turn)
        flipped = np.where(alive, info["flipped"], flipped)
        alive &= ~terminated
    return [
        {"direction": d, "height": h, "flipped": bool(flipped[i]), "turn": float(turn[i]), "length": int(length[i])}
        for i, (d, h) in enumerate(cases)
    ]


def replay_hops(config: TaskConfig, path: str, modes: list[str], sizes: list[float], steps: int,
                search: PriorSearch) -> list[dict]:  # fmt: skip
    """Parkour: the prior alone (a zero action) from standing before each hop's edge in the test env; per
    mode × size whether the robot is alive after ``steps`` with its base beyond the edge on the far
    surface (the block's top, or the ground past the gap), and its base's highest point [m]."""
    test = replace(config.as_test(), action_prior=path)
    cases = [(m, h) for m in modes for h in sizes]
    core = TaskCore(test, len(cases))
    tracks = []
    for i, (m, h) in enumerate(cases):
        options = variant_options(core, m, h, search)
        tracks.append(options["track"])
        core.reset_world(i, seed=0, options=options)
    alive = np.ones(len(cases), dtype=bool)
    top = np.zeros(len(cases))
    for _ in range(steps):
        _, _, terminated, _, _ = core.step(np.zeros((len(cases), core.sim.nu)))
        alive &= ~terminated
        top = np.maximum(top, core.sim.state[:, core.sim.qpos_columns][:, 2])
    rows = []
    for i, ((m, h), track) in enumerate(zip(cases, tracks, strict=True)):
        x = float(core.sim.state[i, core.sim.qpos_columns][0])
        far = float(track.edges[1] + (track.elements[1].length if m == "leap" else 0.05))
        on_far = bool(x > far and (m == "leap" or abs(float(track.height_at(np.array([x]))[0]) - h) < 1e-6))
        rows.append({"mode": m, "size": h, "across": bool(alive[i] and on_far), "top": float(top[i]), "x": x})
    return rows


def hop_across(arrival: Arrival, x: float) -> bool:
    """Whether base position ``x`` [m] lies on the far side of the hop that ``arrival`` began: past the
    gap of a leap, or past the edge on the surface beyond it for a jump."""
    track = arrival.track
    edges = np.asarray(track.edges)
    x0 = float(arrival.qpos[0])
    here = float(track.height_at(np.array([x0]))[0])
    k = int(np.searchsorted(edges, x0, side="right"))  # the first edge ahead where the height changes
    while k < len(track.elements) and abs(track.elements[k].height - here) < 1e-9:
        k += 1
    if k >= len(edges):
        return False
    if arrival.mode == "leap":
        return x > float(edges[min(k + 1, len(edges) - 1)])
    target = track.elements[k].height if k < len(track.elements) else 0.0
    return x > float(edges[k]) + 0.05 and abs(float(track.height_at(np.array([x]))[0]) - target) < 1e-6


def replay_arrivals(config: TaskConfig, path: str, arrivals: list[Arrival], steps: int) -> list[dict]:
    """Parkour: the prior alone (a zero action) from each recorded arrival in the test env; per arrival
    whether the robot is alive after ``steps`` on the far side of its hop (:func:`hop_across`)."""
    test = replace(config.as_test(), action_prior=path)
    core = TaskCore(test, len(arrivals))
    for i, arrival in enumerate(arrivals):
        core.reset_world(i, seed=0, options=arrival.options())
    alive = np.ones(len(arrivals), dtype=bool)
    for _ in range(steps):
        _, _, terminated, _, _ = core.step(np.zeros((len(arrivals), core.sim.nu)))
        alive &= ~terminated
    xs = core.sim.state[:, core.sim.qpos_columns][:, 0]
    return [
        {"mode": a.mode, "size": a.size, "moving": float(np.linalg.norm(a.qvel[:2])) > 0.2,
         "across": bool(alive[i] and hop_across(a, float(xs[i])))}
        for i, a in enumerate(arrivals)
    ]  # fmt: skip


def print_arrival_replay(rows: list[dict], label: str) -> None:
    for mode in sorted({r["mode"] for r in rows}):
        for moving in (False, True):
            mine = [r for r in rows if r["mode"] == mode and r["moving"] == moving]
            if mine:
                start = "moving" if moving else "standing"
                print(f"{label}: {mode} from {start}: {sum(r['across'] for r in mine)} of {len(mine)} across")


def parse_sizes(items: list[str]) -> dict[str, list[float]]:
    """``MODE=S,S,...`` items as {mode: sizes [m]}."""
    sizes = {}
    for item in items:
        mode, _, values = item.partition("=")
        try:
            sizes[mode] = [float(v) for v in values.split(",")]
        except ValueError:
            raise SystemExit(f"--sizes: expected MODE=S,S,... (sizes in m), got {item!r}") from None
    return sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=["dive", "parkour"], default="dive")
    parser.add_argument("--heights", type=float, nargs="+", help="dive: 1.0 1.25 1.5 1.75; parkour: 0.2 0.275 0.35")
    parser.add_argument("--directions", nargs="+", help="dive: front back left; parkour: jump")
    parser.add_argument("--approach", type=float, default=PriorSearch.approach, help="parkour: CoM to edge [m]")
    parser.add_argument("--replay-steps", type=int, default=60, help="parkour: steps of the replay")
    parser.add_argument("--oracle", default="prev")
    parser.add_argument("--landing-pose", choices=LANDING_POSES, default="straight")
    parser.add_argument("--samples", type=int, default=PriorSearch.samples)
    parser.add_argument("--elites", type=int, default=PriorSearch.elites)
    parser.add_argument("--iterations", type=int, default=PriorSearch.iterations)
    parser.add_argument("--knot-steps", type=int, default=PriorSearch.knot_steps)
    parser.add_argument("--span", type=int, default=PriorSearch.span)
    parser.add_argument("--rollout-steps", type=int, default=PriorSearch.rollout_steps)
    parser.add_argument("--symmetric", action="store_true", help="front and back flips: the legs' offsets mirrored")
    parser.add_argument("--height-spread", type=float, default=PriorSearch.height_spread)
    parser.add_argument("--n-heights", type=int, default=PriorSearch.n_heights)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objective", choices=OBJECTIVES, default=PriorSearch.objective)
    parser.add_argument("--takeoff-after", type=int, default=PriorSearch.takeoff_after)
    parser.add_argument(
        "--offset-weight", type=float, default=PriorSearch.offset_weight,
        help="takeoff: control cost per rad² of mean squared offset (keeps unconstrained knots at 0)",
    )  # fmt: skip
    parser.add_argument("--run-dir", help="search in this training run's task config")
    parser.add_argument(
        "--descending", action="store_true", help="search each direction from the highest platform down"
    )
    parser.add_argument("--sweeps", type=int, default=1, help="sweeps over the heights, each back the other way")
    parser.add_argument(
        "--refine", metavar="PRIOR", help="add the --heights this prior lacks, each searched from its interpolation"
    )
    parser.add_argument("--out", default="out/open_loop_prior/prior.npz")
    parser.add_argument("--replay", metavar="FILE", help="replay this prior only (no search)")
    parser.add_argument("--replay-heights", type=float, nargs="+")
    parser.add_argument("--record", metavar="FILE", help="also record the prior's states for --rsi-states here")
    parser.add_argument("--record-episodes", type=int, default=64)
    parser.add_argument("--record-steps", type=int, nargs=2, default=[15, 45], metavar=("LOW", "HIGH"))
    parser.add_argument("--arrivals-from", metavar="RUN", help="parkour: search from this run's policy's arrivals")
    parser.add_argument("--arrival-episodes", type=int, default=64, help="test tracks to record arrivals on")
    parser.add_argument("--per-size", type=int, default=6, help="arrivals searched from per grid size")
    parser.add_argument("--initial", metavar="PRIOR", help="--arrivals-from: start each size from this prior's knots")
    parser.add_argument(
        "--sizes",
        nargs="+",
        default=["jump=-0.35,-0.275,-0.2,0.2,0.275,0.35", "leap=0.2,0.275,0.35"],
        metavar="MODE=S,S",
        help="--arrivals-from: each mode's grid of sizes [m]",
    )
    args = parser.parse_args()
    parkour = args.task == "parkour"
    args.heights = args.heights or ([0.2, 0.275, 0.35] if parkour else [1.0, 1.25, 1.5, 1.75])
    args.directions = args.directions or (["jump"] if parkour else ["front", "back", "left"])
    if args.run_dir is not None:
        run_config = load_policy(args.run_dir, num_envs=1)[2].task_config()
        config = replace(run_config, action_prior=None, prior_exclusive=False)
    elif parkour:
        config = TaskConfig.parkour(oracle=args.oracle, action_offset="reference")
    else:
        config = TaskConfig.dive(oracle=args.oracle, action_offset="reference", landing_pose=args.landing_pose)
    path = args.replay or args.out
    search = PriorSearch(
        samples=args.samples, elites=args.elites, iterations=args.iterations, knot_steps=args.knot_steps,
        span=args.span, rollout_steps=args.rollout_steps, symmetric=None if args.symmetric else False,
        height_spread=args.height_spread, n_heights=args.n_heights, seed=args.seed, objective=args.objective,
        takeoff_after=args.takeoff_after, approach=args.approach, offset_weight=args.offset_weight,
    )  # fmt: skip
    arrival_run = None  # the arrivals' task config (its prior included) and policy, loaded once
    if args.arrivals_from is not None:
        if not parkour:
            parser.error("--arrivals-from: arrivals are parkour's (--task parkour)")
        policy, _, run_cfg = load_policy(args.arrivals_from, num_envs=1)
        arrival_run = (run_cfg.task_config(), policy_controller(policy))
    if args.replay is None:
        started = time.monotonic()

        def progress(direction: str, height: float, result) -> None:
            if search.objective == "takeoff":
                figures = ", ".join(f"{k} {v:.3f}" for k, v in result.figures.items())
                print(f"{direction:5s} {height:.3f} m: score {result.score:7.3f}, {figures}", flush=True)
                return
            print(
                f"{direction:5s} {height:.3f} m: score {result.score:7.2f}, flips landed {result.flipped:.2f} of the"
                f" {search.n_heights} heights, turn {result.turn:.2f} rad, {result.length:.0f} steps"
                f" ({time.monotonic() - started:.0f} s)",
                flush=True,
            )

        if arrival_run is not None:
            arrivals = record_arrivals(*arrival_run, args.arrival_episodes, seed=args.seed + 1000)
            counts = {m: sum(a.mode == m for a in arrivals) for m in ("jump", "leap")}
            print(f"{len(arrivals)} arrivals on {args.arrival_episodes} tracks: {counts}", flush=True)
            prior, results = build_arrival_prior(
                config, arrivals, parse_sizes(args.sizes), search, per_size=args.per_size, progress=progress,
                initial=None if args.initial is None else OpenLoopPrior.load(args.initial),
            )  # fmt: skip
        elif args.refine is not None:
            prior, results = refine_prior(config, OpenLoopPrior.load(args.refine), args.heights, search,
                                          directions=args.directions, progress=progress)  # fmt: skip
        else:
            prior, results = build_prior(
                config,
                args.heights,
                args.directions,
                search,
                descending=args.descending,
                sweeps=args.sweeps,
                progress=progress,
            )
        prior.save(path)
        write_json(
            str(path).removesuffix(".npz") + ".json",
            {
                "search": search.__dict__,
                "oracle": args.oracle,
                "landing_pose": args.landing_pose,
                "seconds": time.monotonic() - started,
                "results": [
                    {
                        "direction": d,
                        "height": h,
                        "score": r.score,
                        "flipped": r.flipped,
                        "turn": r.turn,
                        "length": r.length,
                        "figures": r.figures,
                        "history": r.history,
                    }
                    for (d, h), r in results.items()
                ],
            },
        )
        print(f"wrote {path}")
    prior = OpenLoopPrior.load(path)
    grid = list(prior.heights)
    heights = args.replay_heights or sorted(grid + [0.5 * (a + b) for a, b in itertools.pairwise(grid)])
    if arrival_run is not None:
        held_out = record_arrivals(*arrival_run, args.arrival_episodes, seed=args.seed + 100_000)
        print_arrival_replay(replay_arrivals(config, str(path), held_out, args.replay_steps), "the prior alone")
        return
    if parkour:
        hops = replay_hops(config, str(path), list(prior.directions), heights, args.replay_steps, search)
        print("mode   size [m]  across  base top [m]  base x [m]")
        for row in hops:
            across, top, x = int(row["across"]), row["top"], row["x"]
            print(f"{row['mode']:5s}  {row['size']:8.3f}  {across:6d}  {top:12.2f}  {x:10.2f}")
        print(f"hops across by the prior alone: {sum(r['across'] for r in hops)} of {len(hops)}")
        return
    rows = replay(config, str(path), list(prior.directions), heights)
    print("direction  height  flipped  turn [rad]  |turn-2pi|  steps")
    for row in rows:
        print(
            f"{row['direction']:9s}  {row['height']:.3f}  {int(row['flipped']):7d}  {row['turn']:10.2f}"
            f"  {abs(row['turn'] - 2 * math.pi):10.2f}  {row['length']:5d}"
        )
    print(f"flips landed by the prior alone: {sum(r['flipped'] for r in rows)} of {len(rows)}")
    if args.record:
        states = record_states(
            replace(config, action_prior=str(path)), args.record_episodes, tuple(args.record_steps), seed=args.seed
        )
        save_states(args.record, states)
        print(f"wrote {len(states['step'])} states of {args.record_episodes} episodes to {args.record}")


if __name__ == "__main__":
    main()
