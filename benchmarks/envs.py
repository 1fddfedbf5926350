"""Environment throughput: env steps per second against the bare physics ceiling, and the oracle's cost.

For 1, 16 and 64 worlds of each task, with a fixed action (the nominal joint targets) and the preview
oracle in the loop, the script measures env (control) steps per second of the batched environment
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``) and, in the same run, the bare
physics ceiling: the time spent inside MuJoCo's rollout call (:class:`mujoco.rollout.Rollout`:
``mj_step`` only, ``substeps`` per control step, on MuJoCo's thread pool) for exactly the models and
states the env stepped. Everything else, the oracle queries, resets, rewards, observations and
Python, is the env's overhead, so the ratio env rate / ceiling is the share of the time the env
spends in physics. (An independent rollout of the same worlds would not see the env's resets, whose
fresh impacts cost the constraint solver more than robots at rest, and would flatter the ratio or
not depending on where its robots come to lie.) It prints the ratio, then the extra cost of each
oracle backend in the loop (the same batched env with li, lqr, prev and mpc, 16 worlds), the training
env with reference state initialisation on (``rsi_fraction`` 0.5, 64 worlds, prev; its episodes start
mid-reference and end sooner, so its resets and their oracle queries come more often), the same with
actions offset from the reference's leg pose (``action_offset`` "reference": the pose is computed at
every query), the same with ``rsi_reuse`` (an RSI episode restarting on its world's last drawn
reference, no query: printed with its speed-up over the row without it, measured in the same run), the
dive's training env with its platform heights on a grid (``platform_height_step``: a reset on a height
seen before installs the first reference the env kept, no query; printed with its speed-up over the
offset row without it, after a warm-up that has seen most of the grid), and the speed-up over the
paper's code, which stepped its parkour env at about 53 and its dive env at about 66 control steps
per second on this machine (``shared/reference``; not re-measured here).

Usage::

    python benchmarks/envs.py [--seconds S] [--worlds N ...]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time

import gymnasium as gym
import numpy as np
from mujoco import rollout

import ogmp.envs  # noqa: F401  (registers the environments)
from ogmp.envs.sim import BatchedSim

PAPER_RATE = {"ogmp/Parkour-v0": 53.0, "ogmp/Dive-v0": 66.0}
WORLDS = (1, 16, 64)


class TimedRollout:
    """Stands in for a :class:`BatchedSim`'s rollout pool and adds up the seconds spent in MuJoCo."""

    def __init__(self, pool: rollout.Rollout) -> None:
        self.pool = pool
        self.seconds = 0.0

    def rollout(self, *args, **kwargs):
        start = time.perf_counter()
        out = self.pool.rollout(*args, **kwargs)
        self.seconds += time.perf_counter() - start
        return out


def rates(env, action: np.ndarray, n: int, seconds: float) -> tuple[float, float]:
    """World-steps per second of ``env.step(action)`` and of the physics inside it, over ``seconds``."""
    sim: BatchedSim = env.unwrapped.core.sim
    timed = TimedRollout(sim._pool)
    sim._pool = timed
    try:
        count, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            env.step(action)
            count += 1
        elapsed = time.perf_counter() - start
    finally:
        sim._pool = timed.pool
    return count * n / elapsed, count * n / timed.seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="timing per configuration")
    parser.add_argument("--worlds", type=int, nargs="+", default=list(WORLDS), help="world counts (preview oracle)")
    parser.add_argument("--oracles", nargs="+", default=["prev", "li", "lqr", "mpc"], help="oracles in the loop")
    parser.add_argument("--rsi", type=float, default=0.5, help="rsi_fraction of the RSI rows (0: no RSI rows)")
    parser.add_argument("--no-offset", action="store_true", help="leave out the RSI + action-offset rows")
    parser.add_argument("--rsi-reuse", type=int, default=3, help="rsi_reuse of the reuse rows (0: no reuse rows)")
    parser.add_argument(
        "--height-step", type=float, default=0.01, help="platform_height_step of the dive grid row [m] (0: none)"
    )
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs; fixed action = nominal joint targets; episodes reset as they end")
    header = f"{'env':<18} {'oracle':<18} {'worlds':>6} {'env steps/s':>12} {'bare physics':>13} {'ratio':>6}"
    print(f"{header} {'vs paper':>9}")
    rows = [(env_id, oracle, n, 0.0, "none", 0, 0.0) for env_id in PAPER_RATE for oracle in args.oracles
            for n in (args.worlds if oracle == "prev" else (16,))]  # fmt: skip
    if args.rsi > 0:
        rows += [(env_id, "prev", 64, args.rsi, "none", 0, 0.0) for env_id in PAPER_RATE]
        if not args.no_offset:
            rows += [(env_id, "prev", 64, args.rsi, "reference", 0, 0.0) for env_id in PAPER_RATE]
            if args.rsi_reuse > 0:
                rows += [(env_id, "prev", 64, args.rsi, "reference", args.rsi_reuse, 0.0) for env_id in PAPER_RATE]
            if args.height_step > 0:
                rows += [("ogmp/Dive-v0", "prev", 64, args.rsi, "reference", 0, args.height_step)]
    measured: dict[tuple, float] = {}
    for env_id, oracle, n, rsi, offset, reuse, step in rows:
        options = {"oracle": oracle, "action_offset": offset, **({"rsi_fraction": rsi} if rsi else {})}
        if reuse:
            options["rsi_reuse"] = reuse
        if step:
            options["platform_height_step"] = step
        env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **options)
        env.reset(seed=0)
        action = np.repeat(env.unwrapped.core.nominal_q[7:][None], n, axis=0)
        # warm-up (RSI: its first resets fill the oracle's caches; the grid: the env's kept references)
        for _ in range(5 if not rsi else 1500 if step else 200):
            env.step(action)
        rate, ceiling = rates(env, action, n, args.seconds)
        label = oracle + ("+rsi" if rsi else "") + ("+off" if offset != "none" else "") + ("+reuse" if reuse else "")
        label += "+grid" if step else ""
        measured[(env_id, oracle, n, rsi, offset, reuse, step)] = rate
        without = measured.get((env_id, oracle, n, rsi, offset, 0, 0.0)) if reuse or step else None
        print(
            f"{env_id:<18} {label:<18} {n:>6} {rate:>12,.0f} {ceiling:>13,.0f} {rate / ceiling:>6.2f}"
            f" {rate / PAPER_RATE[env_id]:>8.1f}×"
            + (f"  ({rate / without:.2f}× the row without {'reuse' if reuse else 'the grid'})" if without else "")
        )


if __name__ == "__main__":
    main()
