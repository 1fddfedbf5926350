"""Where a run's training episodes end: their length, steps after the flip's take-off, and the cause (Eq. 12).

The run's policy acts in its *training* environment (ρ and the reward rule end episodes), through the
rollout engine; each episode's end is classed as the reward below ``min_reward``, the W-distance above ρ,
or the time limit.

    python examples/training_episode_ends.py runs/dive_prev [--episodes 64]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import pathlib

import numpy as np

from ogmp.envs import TaskCore
from ogmp.train import load_policy
from ogmp.train.rollout import collect_episodes, policy_controller


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--seed", type=int, default=12345)
    args = parser.parse_args()
    policy, _, cfg = load_policy(args.run_dir, num_envs=1)
    task = cfg.task_config()  # training, not test
    episodes = collect_episodes(TaskCore(task, args.worlds), policy_controller(policy), args.episodes, seed=args.seed)
    causes = {"reward": 0, "rho": 0, "time limit": 0}
    for e in episodes:
        if e.truncated:
            causes["time limit"] += 1
        elif e.rewards[-1] < task.min_reward:
            causes["reward"] += 1
        else:
            causes["rho"] += 1
    lengths = np.array([e.length for e in episodes])
    summary = {"episodes": len(episodes), "length_mean": float(lengths.mean()), "causes": causes}
    if task.task == "dive":  # the flip's take-off stance: the oracle's timing
        from ogmp.oracles import make_oracle

        takeoff = round(make_oracle(task.oracle).timing.flip_stance / task.control_dt)
        summary["ended_before_takeoff"] = int((lengths <= takeoff).sum())
        summary["steps_after_takeoff_median"] = float(np.median(lengths - takeoff))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
