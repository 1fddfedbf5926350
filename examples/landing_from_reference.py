"""Where a dive is lost: a dive policy (or with ``--zero`` its untrained prior) started on the flip's own
reference a few samples before or after its touchdown (``reset_world`` option ``reference_sample``), in
the test environment (only a fall ends an episode). Per start, direction and platform height: the steps it
lasted, its tilt at the end, its turn about the commanded axis and whether that is a landed flip.

    python examples/landing_from_reference.py RUN_DIR [--checkpoint last.pt] [--zero]
        [--offsets -4 -2 0] [--heights 1.0 1.3] [--steps 60] [--noise STD --repeats K] [--contacts]
        [--momentum-scale S]

``--contacts`` also prints, per start, where the feet first touched the ground against the reference's
planned landing point, both along the flip's travel and from the CoM, and the whole body's angular
momentum about that point at that instant (positive: turning the body over the point in the travel's
sense): the control step that first has a foot contact is re-run physics step by physics step from a copy
of its start, with the same joint targets, up to the first step with a foot geom in contact (the mean
contact point; ``mj_subtreeVel`` for the momentum). A landing whose feet meet the plan's momentum balance
reads about 0 there.

``--noise STD`` adds Gaussian noise [rad] to every joint target, as PPO's exploration does in training
(``--repeats K`` runs each case K times with fresh noise and prints only the counts).

A policy that cannot land from the reference's own touchdown state cannot land a flip it took off for.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import copy
import dataclasses
import pathlib

import mujoco
import numpy as np

from ogmp.envs import TaskCore
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.oracles.modes import FLIP_VECTORS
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
    parser.add_argument(
        "--momentum-scale",
        type=float,
        default=1.0,
        help="scale the start's spin and horizontal velocity (reset option momentum_scale; 0: a straight drop)",
    )
    parser.add_argument("--contacts", action="store_true", help="where the feet first touched, against the plan")
    args = parser.parse_args()
    if args.noise < 0 or args.repeats < 1 or not args.momentum_scale >= 0:
        parser.error("--noise must be >= 0, --repeats >= 1 and --momentum-scale >= 0")
    policy, _, cfg = load_policy(args.run_dir, args.checkpoint, num_envs=1)
    test = dataclasses.replace(cfg.task_config().as_test(), episode_steps=args.steps)
    cases = [(d, h) for h in args.heights for d in FLIP_DIRECTIONS] * args.repeats
    noise = np.random.default_rng(args.seed)
    core = TaskCore(test, len(cases))
    model = core.sim.models[0]
    foot_bodies = {int(model.site_bodyid[model.site(name).id]) for name in core.robot.foot_names}
    foot_geoms = {g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in foot_bodies}
    header = f"{'start':>5} {'direction':<9} {'height':>6} {'lasted':>6} {'tilt':>6} {'turn':>6}  flip"
    if args.contacts:
        header += "   touched: vs plan [m]  from CoM (plan) [m]  L about it [N·m·s]"
    print(header)
    runs: list[tuple[str, float, bool, int]] = []  # (direction, height, landed, lasted) of every start
    travel = np.array([[*FLIP_VECTORS[d], 0.0][:3] for d, _ in cases])
    for offset in args.offsets:
        planned = np.zeros((len(cases), 3))
        touched = np.full((len(cases), 4), np.nan)  # vs plan, from the CoM, the plan from the CoM, L
        for i, (direction, height) in enumerate(cases):
            options = {"direction": direction, "height": height}
            core.reset_world(i, seed=args.seed + i, options=options)
            ref = core.worlds[i].ref
            touchdown = ref.touchdown_sample()
            sample = min(max(touchdown + offset, 0), ref.horizon - 1)
            start = {**options, "reference_sample": sample, "momentum_scale": args.momentum_scale}
            core.reset_world(i, seed=args.seed + i, options=start)
            planned[i] = ref.foot_positions[touchdown].mean(axis=0)
        reset_policy(policy)
        alive = np.ones(len(cases), dtype=bool)
        lasted = np.zeros(len(cases), dtype=int)
        turn, tilt, flipped = np.zeros(len(cases)), np.zeros(len(cases)), np.zeros(len(cases), dtype=bool)
        obs = core.observations()
        for k in range(test.episode_steps):
            actions = np.zeros((len(cases), core.sim.nu)) if args.zero else policy_actions(policy, obs)
            actions = actions + args.noise * noise.standard_normal(actions.shape)
            pending = np.flatnonzero(alive & np.isnan(touched[:, 0])) if args.contacts else []
            before = {int(i): copy.copy(core.sim.data(int(i))) for i in pending}  # to re-run a first touch
            obs, _, terminated, truncated, info = core.step(actions)
            for i in pending:
                if _foot_contacts(core.sim.data(int(i)), foot_geoms):
                    touched[i] = _first_touch(core, int(i), before[i], foot_geoms, planned[i], travel[i])
            quat = core.sim.state[:, core.sim.qpos_columns][:, 3:7]
            now = np.degrees(np.arccos(np.clip(1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2), -1.0, 1.0)))
            lasted[alive] = k + 1
            turn[alive], tilt[alive] = info["flip_turn"][alive], now[alive]
            flipped[alive] = info["flipped"][alive] & truncated[alive]
            alive &= ~(terminated | truncated)
            if not alive.any():
                break
        for i, (direction, height) in enumerate(cases if args.repeats == 1 else []):
            line = (f"{offset:>+5d} {direction:<9} {height:>6.2f} {lasted[i]:>6d} {tilt[i]:>6.1f} {turn[i]:>6.2f}  "
                    f"{'yes' if flipped[i] else 'no ':<4}")  # fmt: skip
            if args.contacts:
                line += (
                    f"  {touched[i, 0]:>+16.3f}  {touched[i, 1]:>+8.3f} ({touched[i, 2]:+.3f})  {touched[i, 3]:>+14.2f}"
                )
            print(line)
        runs += [(d, h, bool(ok), int(n)) for (d, h), ok, n in zip(cases, flipped, lasted, strict=True)]
        if args.repeats > 1:
            print(f"{offset:>+5d} landed {int(flipped.sum())} of {len(cases)}")
    print("landed by direction: " + ", ".join(_count(runs, 0, d, d) for d in FLIP_DIRECTIONS))
    print("landed by height:    " + ", ".join(_count(runs, 1, h, f"{h:.2f} m") for h in dict.fromkeys(args.heights)))
    landed = sum(run[2] for run in runs)
    print(f"landed {landed} of {len(runs)} (ran {args.steps} steps, fall-only; "
          f"mean lasted {np.mean([run[3] for run in runs]):.1f} steps)")  # fmt: skip


def _count(runs: list[tuple[str, float, bool, int]], field: int, value: object, label: str) -> str:
    """``label landed/started`` over the starts whose ``field`` (0: direction, 1: height) is ``value``."""
    chosen = [run[2] for run in runs if run[field] == value]
    return f"{label} {sum(chosen)}/{len(chosen)}"


def _foot_contacts(data: mujoco.MjData, foot_geoms: set[int]) -> list[np.ndarray]:
    return [data.contact[c].pos.copy() for c in range(data.ncon)
            if data.contact[c].geom1 in foot_geoms or data.contact[c].geom2 in foot_geoms]  # fmt: skip


def _first_touch(core: TaskCore, i: int, start: mujoco.MjData, foot_geoms: set[int], planned: np.ndarray,
                 travel: np.ndarray) -> list[float]:  # fmt: skip
    """Re-run world ``i``'s last control step from ``start`` physics step by physics step to its first foot
    contact: [contact point − planned point, contact point − CoM, planned point − CoM] along ``travel`` [m]
    and the angular momentum about the contact point about the axis across the travel [N·m·s]."""
    model, data = core.sim.models[i], start
    data.ctrl[:] = core.sim.ctrl[i]
    for _ in range(round(core.config.control_dt / model.opt.timestep)):
        mujoco.mj_step(model, data)
        points = _foot_contacts(data, foot_geoms)
        if points:
            break
    else:
        return [float("nan")] * 4
    point = np.mean(points, axis=0)
    mujoco.mj_subtreeVel(model, data)
    com = data.subtree_com[1]
    about = data.subtree_angmom[1] + np.cross(com - point, model.body_subtreemass[1] * data.subtree_linvel[1])
    axis = np.cross([0.0, 0.0, 1.0], travel)
    return [(point - planned) @ travel, (point - com) @ travel, (planned - com) @ travel, float(about @ axis)]


if __name__ == "__main__":
    main()
