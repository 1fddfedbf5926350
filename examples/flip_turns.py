"""Where a dive policy's flips go: per direction and platform height, one test episode each, its length, the
turn about the commanded axis at its end (2π is a flip), the trunk's tilt then, the reference's touchdown
step, and the whole body's angular momentum about the flip's axis that the robot and the (SRB) reference
have at the reference's take-off (the flip's spin: the trunk's rate there moves with the legs), and the
robot's own touchdown: the first step after which a foot touches the ground below the platform (the base
over the ground, less than 1 m above it), its trunk's tilt [°], rate ‖ω‖ [rad/s] and turn [rad] then. A
fall after a touchdown with the turn past 2π is a flip that lands and then topples over in its own sense.

    python examples/flip_turns.py RUN_DIR [--checkpoint last.pt] [--heights 1.0 1.2 1.4] [--zero]
        [--oracle li|lqr|prev|mpc] [--flight-pose nominal|tuck]

``--zero`` runs the action 0 instead of the policy (with the run's action offset: the untrained prior);
``--oracle`` swaps the run's oracle for another (with ``--zero``: that oracle's prior); ``--flight-pose``
the action offset's leg pose in flight (``TaskConfig.flight_pose``).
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
from ogmp.envs.core import FLIGHT_POSES
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.oracles.modes import FLIP_VECTORS
from ogmp.train import load_policy
from ogmp.train.policy import policy_actions, reset_policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--checkpoint", default="last.pt")
    parser.add_argument("--heights", type=float, nargs="+", default=[1.0, 1.2, 1.4])
    parser.add_argument("--zero", action="store_true", help="the action 0 instead of the policy")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--oracle", choices=["li", "lqr", "prev", "mpc"], help="instead of the run's oracle")
    parser.add_argument("--flight-pose", choices=FLIGHT_POSES, help="instead of the run's flight pose")
    args = parser.parse_args()
    policy, _, cfg = load_policy(args.run_dir, args.checkpoint, num_envs=1)
    if args.oracle is not None:
        cfg = dataclasses.replace(cfg, oracle=args.oracle)
    if args.flight_pose is not None:
        cfg = dataclasses.replace(cfg, flight_pose=args.flight_pose)
    cases = [(d, h) for d in FLIP_DIRECTIONS for h in args.heights]
    core = TaskCore(cfg.task_config().as_test(), len(cases))
    for i, (direction, height) in enumerate(cases):
        core.reset_world(i, seed=args.seed + i, options={"direction": direction, "height": height})
    reset_policy(policy)
    touchdown = [w.ref.touchdown_sample() for w in core.worlds]
    takeoff = np.array([w.ref.takeoff_sample() for w in core.worlds])
    # the flip's axis: horizontal, across the travel (a front flip's +y), so that every flip spins positive
    axes = np.array([np.cross([0.0, 0.0, 1.0], [*FLIP_VECTORS[d], 0.0]) for d, _ in cases])
    momentum = np.full((len(cases), 2), np.nan)  # robot, reference [N·m·s] at the reference's take-off sample
    alive = np.ones(len(cases), dtype=bool)
    length = np.zeros(len(cases), dtype=int)
    turn, tilt, flipped = np.zeros(len(cases)), np.zeros(len(cases)), np.zeros(len(cases), dtype=bool)
    landing = np.full((len(cases), 4), np.nan)  # the robot's touchdown: step, tilt [°], ‖ω‖ [rad/s], turn [rad]
    obs = core.observations()
    for k in range(core.config.episode_steps):
        actions = np.zeros((len(cases), core.sim.nu)) if args.zero else policy_actions(policy, obs)
        obs, _, terminated, truncated, info = core.step(actions)
        for i in np.flatnonzero(alive & (takeoff == k + 1)):  # the state after step k is sample k + 1
            reference = reference_angular_momentum(core.worlds[i].ref, core, k + 1)
            momentum[i] = body_angular_momentum(core, int(i)) @ axes[i], reference @ axes[i]
        quat = core.sim.state[:, core.sim.qpos_columns][:, 3:7]
        now = np.degrees(np.arccos(np.clip(1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2), -1.0, 1.0)))
        over_ground = np.abs(info["base_height"] - core.sim.state[:, core.sim.qpos_columns][:, 2]) <= 1e-9
        for i in np.flatnonzero(alive & np.isnan(landing[:, 0]) & over_ground & (info["base_height"] < 1.0)):
            if core.sim.feet_on_ground(int(i)):
                rate = np.linalg.norm(core.sim.state[i, core.sim.qvel_columns][3:6])
                landing[i] = k + 1, now[i], rate, info["flip_turn"][i]
        length[alive] = k + 1
        turn[alive], tilt[alive], flipped[alive] = info["flip_turn"][alive], now[alive], info["flipped"][alive]
        alive &= ~(terminated | truncated)
        if not alive.any():
            break
    print(f"{'direction':<9} {'height':>6} {'length':>6} {'touchdown':>9} {'turn':>6} {'tilt':>6}  flip"
          "  take-off momentum robot / reference [N·m·s]  robot's touchdown: step tilt ‖ω‖ turn")  # fmt: skip
    for i, (direction, height) in enumerate(cases):
        step, down_tilt, rate, down_turn = landing[i]
        robot = "none" if np.isnan(step) else f"{int(step):>4d} {down_tilt:5.1f} {rate:5.1f} {down_turn:5.2f}"
        print(f"{direction:<9} {height:>6.2f} {length[i]:>6d} {touchdown[i]:>9d} {turn[i]:>6.2f} {tilt[i]:>6.1f}  "
              f"{'yes' if flipped[i] else 'no ':<4}  {momentum[i, 0]:>6.2f} / {momentum[i, 1]:.2f}"
              f"{'':>25}{robot}")  # fmt: skip
    fell = ~flipped & (length < core.config.episode_steps)
    toppled = fell & ~np.isnan(landing[:, 0]) & (turn > 2 * np.pi)
    print(
        f"flips {flipped.sum()} of {len(cases)}; fell {fell.sum()}, of which {toppled.sum()} after a touchdown "
        "with the turn past 2π (toppled over in the flip's sense)"
    )
    print(
        f"mean |turn - 2π| {np.mean(np.abs(turn - 2 * np.pi)):.2f} rad; take-off momentum robot / reference "
        f"{np.nanmean(momentum[:, 0]):.2f} / {np.nanmean(momentum[:, 1]):.2f} N·m·s"
    )


if __name__ == "__main__":
    main()
