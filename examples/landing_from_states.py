"""How a dive policy (or with ``--zero`` its prior alone) does from recorded robot states: the states an RSI
stage trains on (``TaskConfig.rsi_states``, e.g. ``examples/expert_prior.py``'s ``states.npz``), each
started on its own variant with the reference and the run's ``action_prior`` continuing from the record's
step (reset option ``record``), under the test env's rules (only a fall ends an episode; a flip counts
when the episode reaches ``--steps`` upright on the ground below the platform, having turned 2π ± π/4).

    python examples/landing_from_states.py RUN_DIR --states FILE [--checkpoint last.pt] [--zero]
        [--records 64] [--steps 100] [--noise 0 0.02] [--seed 100]

``--records N`` takes N records evenly spaced over the file (all of them if it holds fewer). ``--noise``
adds per-step Gaussian noise [rad] to the actions, as PPO's exploration does in training (one row per
value). One line per noise level: flips landed of the records, by direction, and the mean steps lasted.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses
import pathlib

import numpy as np

from ogmp.envs import TaskCore
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.train import load_policy
from ogmp.train.rollout import Controller, collect_episodes, policy_controller


class NoisyController:
    """``controller``'s actions plus Gaussian noise of ``std`` [rad] per step (PPO's exploration)."""

    def __init__(self, controller: Controller, std: float, rng: np.random.Generator) -> None:
        self.controller, self.std, self.rng = controller, std, rng

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        actions = self.controller(observations)
        return actions + self.std * self.rng.standard_normal(actions.shape) if self.std > 0 else actions

    def reset(self, done: np.ndarray | None = None) -> None:
        reset = getattr(self.controller, "reset", None)
        if reset is not None:
            reset(done)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--states", required=True, help="an .npz of recorded states (rsi_states)")
    parser.add_argument("--checkpoint", default="last.pt")
    parser.add_argument("--zero", action="store_true", help="the action 0 (the prior alone) instead of the policy")
    parser.add_argument("--records", type=int, default=64)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0])
    parser.add_argument("--seed", type=int, default=100)
    args = parser.parse_args()
    if args.records < 1 or args.steps < 1 or any(not s >= 0 for s in args.noise):
        parser.error("--records and --steps must be >= 1 and --noise >= 0")
    policy, _, cfg = load_policy(args.run_dir, args.checkpoint, num_envs=1)
    test = dataclasses.replace(cfg.task_config().as_test(), rsi_states=args.states, episode_steps=args.steps)
    with np.load(args.states) as data:
        total = len(data["step"])
        directions = data["direction"].astype(str)
        record_steps = data["step"]
    records = sorted({int(r) for r in np.linspace(0, total - 1, min(args.records, total)).round()})
    core = TaskCore(test, len(records))
    print(f"{len(records)} of {total} records (steps {record_steps[records].min()}-{record_steps[records].max()}),"
          f" {'zero action' if args.zero else args.checkpoint}, {args.steps} steps, fall-only")  # fmt: skip
    rng = np.random.default_rng(args.seed)

    def zero(observations: np.ndarray) -> np.ndarray:  # the prior alone
        return np.zeros((len(observations), core.sim.nu))

    controller = zero if args.zero else policy_controller(policy)
    for noise in args.noise:  # one episode per record (reset option ``record``), each run to its end
        episodes = collect_episodes(core, NoisyController(controller, noise, rng), len(records),
                                    episode_options=lambda k: {"record": records[k]}, every_started=True)  # fmt: skip
        flipped = np.array([e.truncated and e.flipped for e in episodes])  # as ogmp-eval counts a flip
        per = ", ".join(
            f"{d} {int(flipped[directions[records] == d].sum())}/{int((directions[records] == d).sum())}"
            for d in FLIP_DIRECTIONS
        )
        lasted = np.mean([e.length for e in episodes])
        print(f"noise {noise:.3f} rad: landed {int(flipped.sum())} of {len(records)} ({per}); "
              f"lasted {lasted:.1f} steps")  # fmt: skip


if __name__ == "__main__":
    main()
