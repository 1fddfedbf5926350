"""Environment throughput: env steps per second against the bare physics ceiling, and the oracle's cost.

For 1, 16 and 64 worlds of each task, with a fixed action (the nominal joint targets) and the preview
oracle in the loop, the script measures env (control) steps per second of the batched environment
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``) and, in the same run, the bare
physics ceiling: the same worlds (models, states, substeps) stepped by the same batched physics
(:class:`~ogmp.envs.BatchedSim`, MuJoCo's rollout thread pool) with no env code at all. It prints the
ratio, then the extra cost of each oracle backend in the loop (the same batched env with li, lqr, prev
and mpc), and the speed-up over the paper's code, which stepped its
parkour env at about 53 and its dive env at about 66 control steps per second on this machine
(``shared/reference``; not re-measured here).

Usage::

    python benchmarks/envs.py [--seconds S]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse

import gymnasium as gym
import numpy as np
from common import steps_per_second

import ogmp.envs  # noqa: F401  (registers the environments)

PAPER_RATE = {"ogmp/Parkour-v0": 53.0, "ogmp/Dive-v0": 66.0}
WORLDS = (1, 16, 64)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs; fixed action = nominal joint targets; episodes reset as they end")
    header = f"{'env':<18} {'oracle':<6} {'worlds':>6} {'env steps/s':>12} {'bare physics':>13} {'ratio':>6}"
    print(f"{header} {'vs paper':>9}")
    for env_id in PAPER_RATE:
        for oracle in ("prev", "li", "lqr", "mpc"):
            for n in WORLDS if oracle == "prev" else (16,):
                env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", oracle=oracle)
                env.reset(seed=0)
                action = np.repeat(env.unwrapped.core.nominal_q[7:][None], n, axis=0)
                rate = steps_per_second(lambda env=env, a=action: env.step(a), n, args.seconds)
                # the ceiling: the same worlds (models, states, substeps) stepped by the same batched
                # physics with no env code around it
                sim = env.unwrapped.core.sim
                ceiling = steps_per_second(lambda sim=sim, a=action: sim.step(a), n, args.seconds / 2)
                print(
                    f"{env_id:<18} {oracle:<6} {n:>6} {rate:>12,.0f} {ceiling:>13,.0f} {rate / ceiling:>6.2f}"
                    f" {rate / PAPER_RATE[env_id]:>8.1f}×"
                )


if __name__ == "__main__":
    main()
