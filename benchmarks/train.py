"""Training throughput: samples per second of oracle-guided PPO against the environment's own rate.

Runs :func:`ogmp.train.train` (dive, preview oracle) for a few iterations at each world count and, in
the same run, times

* the environment's own stepping inside the rollouts (``BipedTaskVectorEnv.step``: physics, oracle,
  reward, resets), which gives the env's rate under the policy's actions;
* the training loop (``OnPolicyRunner.learn``: the iterations, without set-up);
* the PPO update; the rest of the loop is the collection phase (env + policy inference + rsl_rl's
  storage and logging).

Each size runs the paper's learner (``PAPER_LEARNER``: LSTM 2×128, 8 epochs × 4 mini-batches) with
rsl_rl's own recurrent model, whose update pass steps the LSTM over episodes padded to the rollout length
(the baseline), with ogmp's packed update (:class:`ogmp.train.packed_rnn.PackedRNNModel`), with a
feed-forward learner at the same PPO settings (``policy="mlp"``: MLP 256×256 actor and critic,
observation normalisation), and with ``TrainConfig``'s default learner (``default``: MLP 128×128, a
2-step history, 3 epochs × 2 mini-batches: the skills issue's throughput goal is about it); ``--skills`` adds the
skills setup's rows (MLP with a 2-step history, RSI 0.5 and symmetry augmentation, at 5 and 3 epochs, at
128×128, and without the symmetry, and the 5-epoch row with torch's threads at every CPU throughout, as
before ``TrainConfig.torch_threads``, whose default (1, 0) collects on one torch thread and updates on
every CPU); the last column is each run's training rate over the padded one's.

It prints samples per second of the whole training loop and of the collection phase, each as a ratio
to the env's own rate at the same number of worlds (goal: the whole loop at ≥ 60 %), and the update's
share of the time. Usage::

    python benchmarks/train.py [--worlds N ...] [--steps-per-env T ...] [--iterations K] [--skills]
        [--shipped dive] [--rows default ...]

``--rows`` keeps only the rows of those labels (the last column is then over the first row kept).

``--shipped NAME`` adds a row that trains with the shipped policy's own configuration (``ogmp/policies``):
the setup that policy trained with; before it, the same configuration with
rsl_rl's own ``PPO`` class in place of :class:`ogmp.train.ppo.MirrorPPO` (whose augmentation-only update
skips rsl_rl's logging pass of the actor), the baseline of that saving in the same run; after it, the same
configuration with the ablation's light learner (MLP 128×128, 3 epochs: ``examples/ablation.py``'s
``light`` row) and with its lean one, the default learner (``lean``: no mirror augmentation, 2 mini-batches).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import contextlib
import tempfile
import time
from collections.abc import Iterator

from rsl_rl.algorithms import PPO
from rsl_rl.runners import OnPolicyRunner

import ogmp.train.trainer as trainer
from ogmp.envs.vector_env import BipedTaskVectorEnv
from ogmp.train import TrainConfig, train
from ogmp.train.trainer import DEFAULT_LEARNER, PAPER_LEARNER


class Clock:
    """Adds up the seconds spent in a method, by wrapping it on its class for the duration of a run."""

    def __init__(self, owner: type, name: str) -> None:
        self.owner, self.name, self.seconds, self.calls = owner, name, 0.0, 0
        self.original = getattr(owner, name)

    def __enter__(self) -> Clock:
        clock, original = self, self.original

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                clock.seconds += time.perf_counter() - start
                clock.calls += 1

        setattr(self.owner, self.name, timed)
        return self

    def __exit__(self, *exc: object) -> None:
        setattr(self.owner, self.name, self.original)


#: the rows before the default learner changed spell out the learner they measured (the paper's)
SKILLS = {**PAPER_LEARNER, "policy": "mlp", "mlp_hidden": (256, 256), "history": 2, "rsi_fraction": 0.5,
          "symmetry": "augment"}  # fmt: skip
ROWS = [
    ("padded", {**PAPER_LEARNER, "packed_update": False}),
    ("packed", PAPER_LEARNER),
    ("mlp", {**PAPER_LEARNER, "policy": "mlp", "mlp_hidden": (256, 256)}),
    ("default", {}),  # TrainConfig's default learner (MLP 128×128, history 2, 3 epochs × 2 mini-batches)
]
SKILL_ROWS = [
    ("skills e5", {**SKILLS, "epochs": 5}),
    ("skills e5 2/2", {**SKILLS, "epochs": 5, "torch_threads": (0, 0)}),
    ("skills e3", {**SKILLS, "epochs": 3}),
    ("skills e5 128", {**SKILLS, "epochs": 5, "mlp_hidden": (128, 128)}),
    ("skills e3 128", {**SKILLS, "epochs": 3, "mlp_hidden": (128, 128)}),
    ("no-sym e5", {**SKILLS, "epochs": 5, "symmetry": "none"}),
]


@contextlib.contextmanager
def algorithm_class(name: str | None) -> Iterator[None]:
    """Within the block, runs train with the PPO class ``name`` (rsl_rl's ``class_name``; None: ogmp's own)."""
    original = trainer.ppo_config

    def with_class(cfg: TrainConfig) -> dict:
        config = original(cfg)
        return {**config, "algorithm": {**config["algorithm"], "class_name": name}}

    if name is not None:
        trainer.ppo_config = with_class
    try:
        yield
    finally:
        trainer.ppo_config = original


def measure(
    worlds: int, steps_per_env: int, iterations: int, algorithm: str | None = None, **overrides
) -> dict[str, float]:
    """Time ``iterations`` of dive training (preview oracle) with ``TrainConfig`` ``overrides`` (and the PPO
    class ``algorithm``, by default ogmp's)."""
    cfg = TrainConfig(
        **{
            "task": "dive",
            "oracle": "prev",
            "num_envs": worlds,
            "steps_per_env": steps_per_env,
            "iterations": iterations,
            "eval_episodes": 0,
            "save_interval": 10**6,
            **overrides,
        }
    )
    with tempfile.TemporaryDirectory() as run_dir, algorithm_class(algorithm):
        train(TrainConfig(**{**cfg.__dict__, "iterations": 1}), run_dir)  # warm-up: compile, caches
    with (
        algorithm_class(algorithm),
        tempfile.TemporaryDirectory() as run_dir,
        Clock(OnPolicyRunner, "learn") as loop,
        Clock(BipedTaskVectorEnv, "step") as env,
        Clock(PPO, "update") as update,
    ):
        train(cfg, run_dir)
    samples = worlds * steps_per_env * iterations
    return {
        "env_rate": samples / env.seconds,
        "train_rate": samples / loop.seconds,  # the iterations: collection, update, logging
        "collection_rate": samples / (loop.seconds - update.seconds),
        "update_share": update.seconds / loop.seconds,
    }


def shipped_config(name: str) -> dict:
    """The training configuration of the shipped policy ``name`` as ``measure`` overrides (its learner, PPO
    settings and env options, its prior; the run's length, budget and checkpoints are the benchmark's)."""
    from ogmp.policies import policy_dir
    from ogmp.train import load_policy

    cfg = load_policy(policy_dir(name), num_envs=1)[2]
    skip = {"num_envs", "steps_per_env", "iterations", "eval_episodes", "save_interval", "time_budget", "init_from"}
    return {key: value for key, value in cfg.__dict__.items() if key not in skip}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--worlds", type=int, nargs="+", default=[16, 64])
    parser.add_argument("--steps-per-env", type=int, nargs="+", default=[24, 64])
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument("--skills", action="store_true", help="add the skills setup's rows (history, RSI, symmetry)")
    parser.add_argument(
        "--shipped", nargs="+", default=[], metavar="NAME",
        help="add a row per shipped policy (ogmp/policies): its own training configuration (learner, PPO, env options)",
    )  # fmt: skip
    parser.add_argument("--rows", nargs="+", metavar="LABEL", help="only these rows (by label, e.g. default)")
    args = parser.parse_args()
    rows = ROWS + (SKILL_ROWS if args.skills else [])
    for name in args.shipped:
        shipped = shipped_config(name)  # loads the policy and its env once
        rows += [
            (f"{name} rsl PPO", {**shipped, "algorithm": "PPO"}),
            (f"shipped {name}", shipped),
            # the ablation's light learner on that configuration: MLP 128×128, 3 epochs
            (f"{name} 128 e3", {**shipped, "mlp_hidden": (128, 128), "epochs": 3}),
            # and its lean one, the default learner: without the mirror augmentation, 2 mini-batches
            (f"{name} lean", {**shipped, **DEFAULT_LEARNER, "symmetry": "none"}),
        ]
    if args.rows:
        unknown = sorted(set(args.rows) - {label for label, _ in rows})
        if unknown:
            parser.error(f"--rows: no row {unknown} (rows: {[label for label, _ in rows]})")
        rows = [(label, overrides) for label, overrides in rows if label in args.rows]
    print(
        f"{os.cpu_count()} CPUs; dive, preview oracle; padded/packed/mlp: the paper's PPO (8 epochs × 4 mini-batches), "
        "LSTM 2×128 or MLP 256×256; default: TrainConfig's learner (MLP 128×128, 3 epochs × 2 mini-batches)"
    )
    print(
        f"{'worlds':>6} {'steps/env':>9} {'update':>13} {'env rate':>9} {'training':>9} {'ratio':>6} "
        f"{'collection':>10} {'ratio':>6} {'update share':>12} {'vs padded':>9}"
    )
    for worlds in args.worlds:
        for steps in args.steps_per_env:
            baseline = None
            for label, overrides in rows:
                r = measure(worlds, steps, args.iterations, **overrides)
                baseline = baseline or r["train_rate"]
                print(
                    f"{worlds:>6} {steps:>9} {label:>13} {r['env_rate']:>9,.0f} "
                    f"{r['train_rate']:>9,.0f} {r['train_rate'] / r['env_rate']:>6.2f} {r['collection_rate']:>10,.0f} "
                    f"{r['collection_rate'] / r['env_rate']:>6.2f} {r['update_share']:>12.0%} "
                    f"{r['train_rate'] / baseline:>8.2f}×"
                )


if __name__ == "__main__":
    main()
