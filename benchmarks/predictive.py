"""The predictive-sampling expert's planning rate: branching from copies against replaying from the start.

A plan at env step ``t`` of a dive episode needs ``samples`` worlds in the episode's state. Two ways,
timed in the same run (the dive's test env, ``--oracle prev``, the straight landing pose, the action
offset on the reference, the flip's landing timing of the expert's runs; ``samples`` 32, ``horizon`` 24;
the episode itself driven by the planner, so that it is alive at every t timed):

* ``replay`` (the baseline, the first probe's way): reset every planning world to the true start and
  replay the ``t`` actions taken so far (bitwise the same state: the env is deterministic), then roll
  out the candidates for ``horizon`` steps;
* ``copy``: :meth:`ogmp.envs.core.TaskCore.copy_world` copies the episode's world into the planning
  worlds (:meth:`PredictivePlanner.plan`), then the same rollout.

It prints plans per second at t = 10, 40 and 100 and ``copy``'s rate as a ratio to ``replay``'s, and the
rollout's own rate (``samples × horizon`` world-steps of the planning core, the ceiling) for scale.

Usage::

    python benchmarks/predictive.py [--samples S] [--horizon H] [--repeats R]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

import numpy as np

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.train.predictive import PredictivePlanner, PredictiveSampling


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--horizon", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    timing = {"flip_landing": 1.5, "flip_landing_stroke": 0.05}  # the expert's runs' (README)
    config = TaskConfig.dive(oracle="prev", action_offset="reference", landing_pose="straight", timing=timing)
    config = config.as_test()
    settings = PredictiveSampling(samples=args.samples, horizon=args.horizon)
    planner = PredictivePlanner(config, settings)
    source = TaskCore(config, 1)
    options = {"height": 1.3, "direction": "back"}
    source.reset_world(0, seed=0, options=options)
    taken: list[np.ndarray] = []
    nominal = np.zeros((1, args.horizon, source.sim.nu))
    plan_ahead = nominal.copy()
    terminated = np.zeros(1, dtype=bool)
    replay_core = planner.core  # the same worlds, reset and replayed
    n = replay_core.n_worlds
    print(f"{'t':>4} {'replay plans/s':>15} {'copy plans/s':>13} {'ratio':>6} {'rollout world-steps/s':>22}")
    for t_plan in (10, 40, 100):
        while len(taken) < t_plan:  # the episode runs on under the planner itself (alive, mid-flip at t = 40)
            if len(taken) % settings.replan_every == 0:
                plan, _ = planner.plan(source, [0], plan_ahead)
                plan_ahead = plan
            u = plan_ahead[:, 0]
            plan_ahead = np.concatenate([plan_ahead[:, 1:], plan_ahead[:, -1:]], axis=1)
            _, _, terminated, _, _ = source.step(u)
            taken.append(u[0])
        if terminated[0]:
            print(f"{t_plan:>4} the episode fell before this step; no figures")
            continue

        live = plan_ahead.copy()  # the episode's own plan: the candidates stay alive over the horizon

        def replay() -> None:
            for i in range(n):
                replay_core.reset_world(i, seed=0, options=options)
            for u in taken:
                replay_core.step(np.tile(u, (n, 1)))
            for h in range(args.horizon):
                replay_core.step(np.tile(live[0, h], (n, 1)))  # noqa: B023 (timed at once, in its loop)

        def copy() -> None:
            planner.plan(source, [0], live)  # noqa: B023

        def rollout() -> None:
            for h in range(args.horizon):
                replay_core.step(np.tile(live[0, h], (n, 1)))  # noqa: B023

        rates = {}
        for name, fn in (("replay", replay), ("copy", copy), ("rollout", rollout)):
            fn()  # warm-up
            start = time.perf_counter()
            for _ in range(args.repeats):
                fn()
            rates[name] = args.repeats / (time.perf_counter() - start)
        world_steps = rates["rollout"] * n * args.horizon
        print(
            f"{t_plan:>4} {rates['replay']:>15.2f} {rates['copy']:>13.2f} {rates['copy'] / rates['replay']:>6.2f} "
            f"{world_steps:>22.0f}"
        )


if __name__ == "__main__":
    main()
