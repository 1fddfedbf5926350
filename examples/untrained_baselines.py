"""What the dive's test metrics give without any training: scripted controllers over the same stratified
100 test episodes that ``ogmp-eval`` runs (25 per direction, platform heights U[1.0, 1.75] m).

* ``stand``: the action 0 as the joint targets (the nominal pose): the robot stays on the platform;
* ``prior``: the action 0 as the offset from the reference's leg pose (``action_offset="reference"``): the
  robot pushes, turns and falls on the landing, with no learning at all.

The first scores a high test return while never flipping (the settle reference queried after the flip's
is planned from where the robot stands), which is why ``flips_landed`` is the dive's measure.

    python examples/untrained_baselines.py [--episodes 100] [--oracle prev] [--seed 1]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json

import numpy as np
from numpy.typing import NDArray

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.train.trainer import evaluate_controller


class ZeroAction:
    """The action 0 for every world."""

    def __init__(self, nu: int) -> None:
        self.nu = nu

    def __call__(self, observations: NDArray[np.float32]) -> NDArray[np.float64]:
        return np.zeros((len(observations), self.nu))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--oracle", default="prev")
    parser.add_argument("--seed", type=int, default=1, help="test-episode seed (a run of seed 0 evaluates with 1)")
    args = parser.parse_args()
    for name, offset in (("stand", "none"), ("prior", "reference")):
        core = TaskCore(TaskConfig.dive(oracle=args.oracle, action_offset=offset).as_test(), 10)
        result = evaluate_controller(ZeroAction(core.sim.nu), core, args.episodes, "dive", seed=args.seed)
        print(json.dumps({"controller": name, **result.summary()}))


if __name__ == "__main__":
    main()
