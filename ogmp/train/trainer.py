"""Oracle-guided PPO (rsl_rl) on the batched task environments: configuration, atomic checkpoints,
resume, and evaluation in the test environment.

A run directory holds ``config.json`` (the environment and PPO configuration), TensorBoard event
files, ``progress.json`` (the last checkpoint's iteration, samples and wall clock in seconds, summed over
resumes), ``model_<iteration>.pt`` checkpoints and ``last.pt`` (always the newest, replaced atomically:
a checkpoint is written to a temporary file and renamed, so a trainer killed while writing never
leaves a corrupt one).
"""

from __future__ import annotations

import itertools
import json
import os
import pathlib
import shutil
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.envs.vector_env import BipedTaskVectorEnv
from ogmp.io import write_atomic, write_json, write_text
from ogmp.oracles import FLIP_DIRECTIONS, oracle_class
from ogmp.tasks import get_task
from ogmp.train.rollout import Controller, Episode, collect_episodes, policy_controller
from ogmp.train.rsl_env import RslVecEnv

#: the name of a run's own copy of its open-loop prior (TrainConfig.action_prior)
PRIOR_FILE = "action_prior.npz"
#: the name of a run's own copy of its recorded RSI states (TrainConfig.rsi_states)
STATES_FILE = "rsi_states.npz"
#: the name of a run's own copy of its mode encoder (TaskConfig.encoder, through env_overrides)
ENCODER_FILE = "encoder.pt"

__all__ = [
    "EvalResult",
    "RunSetupError",
    "TrainConfig",
    "evaluate",
    "evaluate_checkpoints",
    "evaluate_policy",
    "load_policy",
    "ppo_config",
    "train",
]


class RunSetupError(ValueError):
    """A run could not start: its directory, configuration or checkpoint is missing or unreadable, or its
    environment cannot be built. Raised before anything is written."""


#: the learners ``TrainConfig.policy`` chooses from
POLICIES: tuple[str, ...] = ("lstm", "mlp")
#: PPO learning-rate schedules (rsl_rl's): the fixed rate, or adapted to keep the KL per update near desired_kl
LR_SCHEDULES: tuple[str, ...] = ("fixed", "adaptive")
#: how ``TrainConfig.symmetry`` uses the left-right mirror (rsl_rl's symmetry extension; feed-forward only)
SYMMETRY: tuple[str, ...] = ("none", "augment", "loss", "both")


#: the learner of the paper's code (TrainConfig.paper; the defaults before the skills issue's ablation)
PAPER_LEARNER: dict[str, Any] = {
    "policy": "lstm", "history": 0, "epochs": 8, "mini_batches": 4, "learning_rate": 1e-4, "lr_schedule": "fixed",
}  # fmt: skip
#: the learner fields' defaults before the default learner changed (2026-12-24): a run's config.json
#: written before one of these fields existed trained with this value (read back by _read_config)
LEGACY_DEFAULTS: dict[str, Any] = {**PAPER_LEARNER, "mlp_hidden": (256, 256)}
#: the default learner (TrainConfig's defaults; see its docstring for the measurements that chose it)
DEFAULT_LEARNER: dict[str, Any] = {
    "policy": "mlp", "mlp_hidden": (128, 128), "history": 2, "epochs": 3, "mini_batches": 2,
    "learning_rate": 3e-4, "lr_schedule": "adaptive",
}  # fmt: skip


@dataclass
class TrainConfig:
    """A training run. Defaults are sized for a 2-vCPU machine: 64 worlds × 24 steps = 1536 samples per
    iteration (the batched env runs closest to its physics ceiling at 64 worlds). The 24 steps were
    chosen when the update used rsl_rl's padded recurrent pass, which made long rollouts of the dive's
    short episodes train mostly on padding; with the packed update (the default) 64 × 64 trains at 1.2×
    the samples per second of 64 × 24 on a fresh policy (``benchmarks/train.py``), though in two seeds at
    equal samples it learned a little less per sample. :meth:`paper` gives the paper's scale (51,200
    samples per iteration).

    The learner by default is the feed-forward one that the skills issue's measurements chose
    (:data:`DEFAULT_LEARNER`): an MLP 128×128 actor and critic with observation normalisation and a 2-step
    observation history, 3 PPO epochs × 2 mini-batches, learning rate 3e-4 under rsl_rl's KL-adaptive
    schedule. The only learner that has landed flips in this project is an MLP (the shipped dive policy;
    the paper's LSTM landed none in hour-long runs), and in the equal-wall-clock ablation
    (``examples/ablation.py``, 7 min per row, 2 seeds) the 128×128 3-epoch learner without mirror
    augmentation and with 2 mini-batches learned as much as the 256×256 5-epoch one with it (test return
    24.0 / 24.4 against 24.5 / 27.2 and 23.8 / 24.4 for 128×128 with the mirror) at 1.3-1.5× its
    samples. :meth:`paper` gives the paper's learner and scale (2-layer LSTM(128), 8 epochs, 51,200
    samples per iteration).

    At every checkpoint (``save_interval`` iterations) the current policy is evaluated over
    ``eval_episodes`` episodes of the test environment (0: never): TensorBoard ``Eval/*`` and
    ``eval_periodic.csv`` in the run directory.

    ``packed_update`` runs the PPO update's LSTM passes over packed episodes
    (:class:`~ogmp.train.packed_rnn.PackedRNNModel`: the same result as rsl_rl's padded pass without
    the compute on padding); ``False`` gives rsl_rl's own ``RNNModel``.

    ``history`` (observation history, control steps), ``rsi_fraction``, ``rsi_steps``, ``rsi_window``,
    ``rsi_reuse`` and ``rsi_momentum_scale`` (reference state initialisation in the training env),
    ``transition_grace`` (no Eq. 12 episode end around a planned contact change), ``action_offset``,
    ``action_lead``, ``landing_pose``, ``landing_hold`` and ``flight_pose`` are the :class:`~ogmp.envs.TaskConfig`
    fields of those names.
    ``symmetry`` uses the biped's left-right mirror (:mod:`ogmp.envs.symmetry`) through rsl_rl's symmetry
    extension: ``"augment"`` appends every sample's mirror to the PPO mini-batches, ``"loss"`` adds the
    mirror loss (weight ``mirror_loss_coef``), ``"both"`` does both; ``"none"`` (the paper's) neither. rsl_rl
    takes it for feed-forward learners only (``policy="mlp"``).

    ``device`` is where the policy, the critic and the PPO update live (a torch device, e.g. ``"cuda"``;
    the MuJoCo worlds always step on the CPU). Evaluation and :func:`load_policy` run on the CPU."""

    task: str = "dive"
    oracle: str = "prev"
    rho: float | None = None
    horizon: int = 30
    observations: tuple[str, ...] | None = None
    num_envs: int = 64
    steps_per_env: int = 24
    iterations: int = 100
    learning_rate: float = 3e-4
    # "fixed" (the paper's) keeps learning_rate; "adaptive" (the default) is rsl_rl's KL-adaptive schedule
    # (÷1.5 above 2·desired_kl, ×1.5 under half of it, within [1e-5, 1e-2]), as legged_gym trains: with an
    # action std of 0.01-0.05 rad a fixed Adam step moves the mean by many stds per update
    lr_schedule: str = "adaptive"
    desired_kl: float = 0.01
    gamma: float = 0.95
    lam: float = 0.95
    epochs: int = 3
    mini_batches: int = 2
    init_std: float = 0.13
    entropy_coef: float = 0.0
    min_std: float = 1e-6
    rnn_hidden: int = 128
    rnn_layers: int = 2
    packed_update: bool = True
    # the learner: "lstm" (the paper's recurrent actor and critic) or "mlp" (feed-forward, hidden layers
    # mlp_hidden, rsl_rl's empirical observation normalisation when obs_normalization; the default)
    policy: str = "mlp"
    mlp_hidden: tuple[int, ...] = (128, 128)
    obs_normalization: bool = True
    history: int = 2
    rsi_fraction: float = 0.0
    rsi_steps: int | None = None
    rsi_window: tuple[float, float] = (0.0, 1.0)
    rsi_reuse: int = 0
    rsi_momentum_scale: tuple[float, float] = (1.0, 1.0)
    symmetry: str = "none"
    mirror_loss_coef: float = 1.0
    transition_grace: tuple[int, int] = (0, 0)
    # how actions become joint targets (TaskConfig.action_offset: "none" the paper's, "reference")
    action_offset: str = "none"
    action_lead: int = 0  # samples ahead of the reference for the action offset's leg pose
    # the action offset's leg pose around touchdowns (TaskConfig.landing_pose: "stance" or "straight")
    landing_pose: str = "stance"
    landing_hold: int = 4
    flight_pose: str = "nominal"  # the action offset's leg pose in flight (TaskConfig.flight_pose: or "tuck")
    # TaskConfig.action_prior: an open-loop prior file (ogmp.train.open_loop) added to the action; the run
    # keeps its own copy (action_prior.npz, named relative to the run directory in config.json)
    action_prior: str | None = None
    # TaskConfig.prior_exclusive: the prior drives alone over its span (the policy from then on)
    prior_exclusive: bool = False
    # TaskConfig.min_reward: Eq. 12's reward bound that ends a training episode (None: the paper's 0.5)
    min_reward: float | None = None
    # TaskConfig.end_on_platform: a dive episode ends when its flip is over and the base never left the platform
    end_on_platform: bool = False
    # TaskConfig.rsi_states: recorded states for RSI (ogmp.train.open_loop.record_states); the run keeps a
    # copy (rsi_states.npz)
    rsi_states: str | None = None
    # TaskConfig.angular_velocity_weight: a reward term on the base's angular velocity (0: the paper's)
    angular_velocity_weight: float = 0.0
    # TaskConfig.upright_bonus: a reward per step with the trunk upright (0: the paper's)
    upright_bonus: float = 0.0
    # TaskConfig.timing: the oracle plan's ModeTiming fields changed by name
    timing: dict[str, Any] = field(default_factory=dict)
    # start the actor's mean action at exactly 0 (its last layer zeroed): with action_offset "reference"
    # the untrained policy is then the prior itself
    zero_init_actor: bool = False
    # start a fresh run from another run's checkpoint (its actor and critic, their observation
    # normalisers and the learned action std; not its optimiser or iteration count): a stage of a
    # curriculum, or fine-tuning with other settings. The observation and action sizes must match
    init_from: str | None = None
    # dive: the training env's platform heights [m] (None: the task's); the test env keeps the paper's
    platform_heights: tuple[float, float] | None = None
    # dive: the training env's relative weights of the flip directions (front, back, left, right; None:
    # uniform); the test env keeps them uniform
    flip_direction_weights: tuple[float, float, float, float] | None = None
    device: str = "cpu"
    # torch's CPU threads while collecting rollouts and during the PPO update (0: every CPU). The batched
    # MuJoCo step owns the CPUs while it collects, and torch's idle threads spinning beside it cost the
    # env about a fifth of its rate on 2 vCPUs; the update then has the CPUs to itself.
    torch_threads: tuple[int, int] = (1, 0)
    # the run's wall clock [s], summed over resumes as progress.json counts it: training stops after the
    # first iteration past it and saves a checkpoint there (None: no limit); equal-wall-clock comparisons
    time_budget: float | None = None
    save_interval: int = 10
    # Polyak averaging of the actor: after every PPO update the average is moved towards the actor's
    # weights (its observation normaliser and action std included) by 1 - weight_average, and every
    # checkpoint model_<it>.pt gets a twin ema_<it>.pt with the averaged actor (and the current critic;
    # no optimiser state). 0 (the paper's) keeps no average. A resume starts the average afresh.
    weight_average: float = 0.0
    eval_episodes: int = 10
    seed: int = 0
    env_overrides: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        get_task(self.task)  # ValueError naming an unknown task
        for name in ("num_envs", "steps_per_env", "iterations", "epochs", "mini_batches", "rnn_hidden", "rnn_layers"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        if self.num_envs % self.mini_batches:
            # rsl_rl cuts a recurrent rollout into mini-batches of whole worlds: num_envs // mini_batches each
            raise ValueError(
                f"mini_batches: must divide num_envs = {self.num_envs} (each mini-batch holds whole worlds), "
                f"got {self.mini_batches}"
            )
        if self.policy not in POLICIES:
            raise ValueError(f"policy: expected one of {list(POLICIES)}, got {self.policy!r}")
        hidden = tuple(self.mlp_hidden) if isinstance(self.mlp_hidden, list | tuple) else None
        if not hidden or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden):
            raise ValueError(f"mlp_hidden: expected positive integer layer sizes, got {self.mlp_hidden!r}")
        object.__setattr__(self, "mlp_hidden", hidden)
        if self.symmetry not in SYMMETRY:
            raise ValueError(f"symmetry: expected one of {list(SYMMETRY)}, got {self.symmetry!r}")
        if self.symmetry != "none" and self.policy != "mlp":
            raise ValueError(f"symmetry: {self.symmetry!r} needs policy='mlp' (rsl_rl refuses it for recurrent models)")
        if not (isinstance(self.mirror_loss_coef, int | float) and np.isfinite(self.mirror_loss_coef)
                and self.mirror_loss_coef >= 0):  # fmt: skip
            raise ValueError(f"mirror_loss_coef: must be a finite non-negative number, got {self.mirror_loss_coef!r}")
        if not isinstance(self.obs_normalization, bool):
            raise ValueError(f"obs_normalization: expected True or False, got {self.obs_normalization!r}")
        if self.init_from is not None:
            if not pathlib.Path(self.init_from).is_file():
                raise ValueError(f"init_from: no checkpoint file at {self.init_from!r}")
            if self.zero_init_actor:
                raise ValueError("init_from: given with zero_init_actor (the actor comes from the checkpoint)")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule: expected one of {list(LR_SCHEDULES)}, got {self.lr_schedule!r}")
        for name in ("learning_rate", "init_std", "desired_kl"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be positive, got {value!r}")
        for name in ("gamma", "lam"):
            value = getattr(self, name)
            if not (0.0 < value <= 1.0):
                raise ValueError(f"{name}: must lie in (0, 1], got {value!r}")
        for name in ("entropy_coef", "min_std"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be a finite non-negative number, got {value!r}")
        threads = tuple(self.torch_threads) if isinstance(self.torch_threads, list | tuple) else ()
        if len(threads) != 2 or not all(isinstance(t, int) and not isinstance(t, bool) and t >= 0 for t in threads):
            raise ValueError(
                f"torch_threads: expected (collection, update) thread counts, non-negative integers (0: every "
                f"CPU), got {self.torch_threads!r}"
            )
        object.__setattr__(self, "torch_threads", threads)
        budget = self.time_budget
        if budget is not None and not (
            isinstance(budget, int | float) and not isinstance(budget, bool) and np.isfinite(budget) and budget > 0
        ):
            raise ValueError(f"time_budget: must be a positive number of seconds or None, got {budget!r}")
        if not (isinstance(self.save_interval, int) and self.save_interval >= 1):
            raise ValueError(f"save_interval: must be a positive integer, got {self.save_interval!r}")
        if not (isinstance(self.weight_average, float | int) and 0.0 <= self.weight_average < 1.0):
            raise ValueError(f"weight_average: must be a number in [0, 1), got {self.weight_average!r}")
        if not (isinstance(self.eval_episodes, int) and self.eval_episodes >= 0):
            raise ValueError(f"eval_episodes: must be a non-negative integer, got {self.eval_episodes!r}")
        if self.rho is not None and not (isinstance(self.rho, int | float) and np.isfinite(self.rho) and self.rho > 0):
            raise ValueError(f"rho: must be a positive finite number of metres, got {self.rho!r}")
        oracle_class(self.oracle)  # an unknown oracle is named now, not when the worlds are built
        self.task_config()  # the environment's own checks (horizon, observations, overrides)
        try:
            device = torch.device(self.device)
        except RuntimeError as err:
            raise ValueError(f"device: not a torch device, got {self.device!r}") from err
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device: {self.device!r} asked for, but torch sees no CUDA device here")

    @classmethod
    def paper(cls, **overrides: Any) -> TrainConfig:
        """The paper's learner (:data:`PAPER_LEARNER`: 2-layer LSTM(128) actor and critic, no observation
        history, 8 epochs, a fixed learning rate of 1e-4) at the paper's scale: 128 worlds × 400 steps =
        51,200 samples per iteration in 2 mini-batches of 64 worlds' trajectories (paper: about 50,000
        samples, mini-batches of 64 trajectories; needs many cores)."""
        return cls(**{**PAPER_LEARNER, "num_envs": 128, "steps_per_env": 400, "mini_batches": 2, **overrides})

    def samples(self, iteration: int) -> int:
        """Training samples collected up to and including ``iteration`` (counted from 0)."""
        return (iteration + 1) * self.num_envs * self.steps_per_env

    def task_config(self) -> TaskConfig:
        base = TaskConfig.for_task(self.task)
        overrides: dict[str, Any] = {"oracle": self.oracle, "horizon": self.horizon, "history": self.history,
                                     "rsi_fraction": self.rsi_fraction, "rsi_steps": self.rsi_steps,
                                     "rsi_window": tuple(self.rsi_window), "rsi_reuse": self.rsi_reuse,
                                     "rsi_momentum_scale": tuple(self.rsi_momentum_scale),
                                     "transition_grace": tuple(self.transition_grace),
                                     "action_offset": self.action_offset,
                                     "action_lead": self.action_lead, "landing_pose": self.landing_pose,
                                     "landing_hold": self.landing_hold, "flight_pose": self.flight_pose,
                                     "action_prior": self.action_prior, "prior_exclusive": self.prior_exclusive,
                                     "end_on_platform": self.end_on_platform, "rsi_states": self.rsi_states,
                                     "angular_velocity_weight": self.angular_velocity_weight,
                                     "upright_bonus": self.upright_bonus,
                                     "timing": dict(self.timing),
                                     **self.env_overrides}  # fmt: skip
        if self.platform_heights is not None:
            overrides["platform_heights"] = tuple(self.platform_heights)
        if self.flip_direction_weights is not None:
            overrides["flip_direction_weights"] = tuple(self.flip_direction_weights)
        if self.rho is not None:
            overrides["rho"] = self.rho
        if self.min_reward is not None:
            overrides["min_reward"] = self.min_reward
        if self.observations is not None:
            overrides["observations"] = tuple(self.observations)
        return TaskConfig(**{**base.__dict__, **overrides})


def _mirror_batch(env: RslVecEnv, obs: Any = None, actions: Any = None) -> tuple[Any, Any]:
    """rsl_rl's symmetry function: ``obs`` (a TensorDict) and ``actions`` with their mirrors appended."""
    mirror = env.mirror
    if obs is not None:
        obs = torch.cat([obs, obs.apply(mirror.observations)], dim=0)
    if actions is not None:
        actions = torch.cat([actions, mirror.actions(actions)], dim=0)
    return obs, actions


def _symmetry_cfg(cfg: TrainConfig) -> dict[str, Any] | None:
    if cfg.symmetry == "none":
        return None
    return {
        "data_augmentation_func": _mirror_batch,
        "use_data_augmentation": cfg.symmetry in ("augment", "both"),
        "use_mirror_loss": cfg.symmetry in ("loss", "both"),
        "mirror_loss_coeff": float(cfg.mirror_loss_coef),
    }


def ppo_config(cfg: TrainConfig) -> dict[str, Any]:
    """rsl_rl (5.x) runner configuration: separate actor and critic (2-layer LSTMs, or with ``policy="mlp"``
    feed-forward networks with empirical observation normalisation), GAE, a learned std."""
    if cfg.policy == "mlp":
        rnn = {
            "class_name": "MLPModel",
            "hidden_dims": list(cfg.mlp_hidden),
            "activation": "elu",
            "obs_normalization": cfg.obs_normalization,
        }
    else:
        rnn = {
            "class_name": "ogmp.train.packed_rnn:PackedRNNModel" if cfg.packed_update else "RNNModel",
            "hidden_dims": [cfg.rnn_hidden],
            "activation": "elu",
            "rnn_type": "lstm",
            "rnn_hidden_dim": cfg.rnn_hidden,
            "rnn_num_layers": cfg.rnn_layers,
        }
    return {
        "num_steps_per_env": cfg.steps_per_env,
        "save_interval": cfg.save_interval,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": {
            "class_name": "ogmp.train.ppo:MirrorPPO",  # rsl_rl's PPO; its augmentation skips a logging pass
            "num_learning_epochs": cfg.epochs,
            "num_mini_batches": cfg.mini_batches,
            "clip_param": 0.2,
            "gamma": cfg.gamma,
            "lam": cfg.lam,
            "learning_rate": cfg.learning_rate,
            "entropy_coef": cfg.entropy_coef,
            "schedule": cfg.lr_schedule,
            "value_loss_coef": 1.0,
            "max_grad_norm": 1.0,
            "desired_kl": cfg.desired_kl,
            "symmetry_cfg": _symmetry_cfg(cfg),
        },
        "actor": {
            **rnn,
            "distribution_cfg": {
                "class_name": "GaussianDistribution",
                "init_std": cfg.init_std,
                "learn_std": True,
                "std_range": (cfg.min_std, 1e6),  # a floor keeps exploring if the learned std collapses
            },
        },
        "critic": dict(rnn),
        "logger": "tensorboard",
        "multi_gpu": None,
        "check_for_nan": True,
    }


class _Runner(OnPolicyRunner):
    """rsl_rl's runner with atomic checkpoints, a ``last.pt``, resume that continues the count, and an
    evaluation in the test environment at every checkpoint."""

    ogmp_cfg: TrainConfig | None = None
    _eval_env: TaskCore | None = None
    _last_eval: int = -1
    _started: float | None = None  # time.monotonic() when this process began training
    _wall_before: float = 0.0  # wall clock [s] of the run's earlier sessions (resumes)
    _average: dict[str, torch.Tensor] | None = None  # the actor's Polyak average (TrainConfig.weight_average)

    def wall_clock(self) -> float | None:
        """The run's wall clock [s] so far, earlier sessions included (None before training began)."""
        return None if self._started is None else self._wall_before + time.monotonic() - self._started

    def save(self, path: str, infos: dict | None = None) -> None:
        self._save_atomic(path, infos)
        cfg = self.ogmp_cfg
        it = self.current_learning_iteration
        wall = self.wall_clock()
        if cfg is not None and wall is not None:
            write_json(pathlib.Path(path).parent / "progress.json", {
                "iteration": it,
                "samples": cfg.samples(it),
                "wall_clock_s": round(wall, 3),  # ms: a resumed run of a few ms still adds to it
            })  # fmt: skip
        if cfg is not None and cfg.eval_episodes > 0 and self.logger.writer is not None and it != self._last_eval:
            self._last_eval = it
            self._evaluate_now(pathlib.Path(path).parent, it)

    def _evaluate_now(self, run_dir: pathlib.Path, it: int) -> None:
        cfg = self.ogmp_cfg
        assert cfg is not None
        if self._eval_env is None:
            self._eval_env = TaskCore(cfg.task_config().as_test(), min(cfg.eval_episodes, 10))
        policy = self.alg.get_policy()
        # the actor's memory belongs to the training rollout: set it aside and put it back afterwards
        saved = policy.get_hidden_state() if hasattr(policy, "get_hidden_state") else None
        self.alg.eval_mode()
        try:
            result = evaluate_policy(policy, self._eval_env, cfg.eval_episodes, cfg.task, seed=cfg.seed + 7919)
        finally:
            self.alg.train_mode()
            if hasattr(policy, "reset"):
                with torch.inference_mode():
                    policy.reset(hidden_state=saved)
        summary = result.summary()
        for key in ("return_mean", "length_mean", "displacement_mean", "flips_landed"):
            if key in summary and np.isfinite(summary[key]):
                self.logger.writer.add_scalar(f"Eval/{key}", summary[key], it)
        csv = run_dir / "eval_periodic.csv"
        keys = ["iteration", *summary]
        lines = csv.read_text().splitlines() if csv.is_file() else [",".join(keys)]
        lines.append(",".join(str(v) for v in [it, *summary.values()]))
        write_text(csv, "\n".join(lines) + "\n")

    def _save_atomic(self, path: str, infos: dict | None = None) -> None:
        path = pathlib.Path(path)
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        write_atomic(path, lambda tmp: torch.save(saved, tmp))
        write_atomic(path.with_name("last.pt"), lambda tmp: shutil.copyfile(path, tmp))
        if self._average is not None and path.name.startswith("model_"):
            twin = {"actor_state_dict": self._average, "critic_state_dict": saved["critic_state_dict"]}
            twin["iter"], twin["infos"] = saved["iter"], infos
            write_atomic(path.with_name("ema_" + path.name[len("model_") :]), lambda tmp: torch.save(twin, tmp))

    def start_weight_average(self, decay: float) -> None:
        """Keep a Polyak average of the actor's state (:attr:`TrainConfig.weight_average`): after every
        PPO update each floating-point entry ``a ← decay · a + (1 − decay) · w``; integer entries (counts)
        are copied."""
        actor = self.alg._raw_actor
        self._average = {k: v.detach().clone() for k, v in actor.state_dict().items()}
        run_update = self.alg.update

        def update_then_average(*args: Any, **kwargs: Any) -> Any:
            out = run_update(*args, **kwargs)
            average = self._average
            assert average is not None
            with torch.no_grad():
                for key, value in actor.state_dict().items():
                    if value.is_floating_point():
                        average[key].mul_(decay).add_(value.detach(), alpha=1.0 - decay)
                    else:
                        average[key].copy_(value)
            return out

        self.alg.update = update_then_average

    def resume(self, path: str | os.PathLike) -> int:
        """Load ``path`` and continue after its iteration; returns the next iteration index."""
        _load_checkpoint(self, pathlib.Path(path))
        self.current_learning_iteration += 1
        return self.current_learning_iteration


def _make_env(cfg: TrainConfig, *, test: bool = False, num_envs: int | None = None) -> BipedTaskVectorEnv:
    task = cfg.task_config()
    if test:
        task = task.as_test()
    return BipedTaskVectorEnv(task, num_envs or cfg.num_envs)


def _read_config(run_dir: pathlib.Path, **overrides: Any) -> TrainConfig:
    """The :class:`TrainConfig` a run wrote to ``config.json``, with ``overrides``; ``ValueError`` naming
    the file if it is missing, not JSON, or not a training configuration."""
    path = run_dir / "config.json"
    if not path.is_file():
        raise RunSetupError(f"run_dir: no config.json in {str(run_dir)!r} (not a training run directory)")
    try:
        saved = json.loads(path.read_text())
        if not isinstance(saved, dict):
            raise ValueError(f"expected a JSON object, got {type(saved).__name__}")
        # a run written before a field existed trained with that field's default of its day
        saved = {**{k: v for k, v in LEGACY_DEFAULTS.items() if k not in saved}, **saved, **overrides}
        encoder = (saved.get("env_overrides") or {}).get("encoder")
        if isinstance(encoder, str) and not pathlib.Path(encoder).is_absolute() and (run_dir / encoder).is_file():
            saved["env_overrides"] = {**saved["env_overrides"], "encoder": str(run_dir / encoder)}  # a shipped one
        for key in ("action_prior", "rsi_states"):  # the run's own copies
            name = saved.get(key)
            if isinstance(name, str) and not pathlib.Path(name).is_absolute() and (run_dir / name).is_file():
                saved[key] = str(run_dir / name)
        if saved.get("observations"):
            saved["observations"] = tuple(saved["observations"])  # JSON gave a list
        return TrainConfig(**saved)
    except (ValueError, TypeError, UnicodeDecodeError) as exc:
        raise RunSetupError(f"config: {str(path)!r} is not a readable training configuration: {exc}") from None


def write_run_setup(
    cfg: TrainConfig, run_dir: pathlib.Path, *, resume: bool = False, command: str | None = None
) -> None:
    """Create ``run_dir`` with the run's ``config.json`` (and its copies of the action prior, the recorded
    states and the mode encoder) unless ``resume``, and its ``command.txt`` (a resume appends its command)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    if not resume:
        saved = asdict(cfg)
        for key, name in (("action_prior", PRIOR_FILE), ("rsi_states", STATES_FILE)):  # the run keeps copies
            if getattr(cfg, key) is not None:
                saved[key] = _keep_copy(getattr(cfg, key), run_dir, name)
        encoder = cfg.env_overrides.get("encoder")
        if encoder is not None:  # the mode encoder too (a shipped policy's folder gets it the same way)
            saved["env_overrides"] = {**saved["env_overrides"], "encoder": _keep_copy(encoder, run_dir, ENCODER_FILE)}
        write_json(run_dir / "config.json", saved)
    if command:
        before = (run_dir / "command.txt").read_text() if resume and (run_dir / "command.txt").is_file() else ""
        write_text(run_dir / "command.txt", before + command + "\n")


def _keep_copy(source: str, run_dir: pathlib.Path, name: str) -> str:
    """Copy file ``source`` to ``run_dir / name`` (atomically; nothing if it is that file already) and
    return ``name``, the run's own reference to it in ``config.json``."""
    copy = run_dir / name
    if pathlib.Path(source).resolve() != copy.resolve():
        write_atomic(copy, lambda tmp: shutil.copyfile(source, tmp))
    return name


def _load_checkpoint(runner: OnPolicyRunner, path: pathlib.Path, **kwargs: Any) -> None:
    """``runner.load(path)``; ``ValueError`` naming the file if it is not a checkpoint of this run's model."""
    try:
        runner.load(str(path), **kwargs)
    except Exception as exc:  # torch/pickle raise many types for a corrupt or foreign file
        raise RunSetupError(
            f"checkpoint: {str(path)!r} is not a readable checkpoint of this run: {type(exc).__name__}: {exc}"
        ) from None


def train(
    cfg: TrainConfig, run_dir: str | os.PathLike, *, resume: bool = False, command: str | None = None
) -> pathlib.Path:
    """Train (or, with ``resume``, continue) a policy in ``run_dir``; returns the path of ``last.pt``.
    ``command`` (the command line that started it) goes to ``command.txt`` for the model card; a resume
    appends its own."""
    run_dir = pathlib.Path(run_dir)
    if resume:
        if not (run_dir / "last.pt").is_file():
            raise RunSetupError(f"resume: no checkpoint last.pt in {str(run_dir)!r}")
        budget = {} if cfg.time_budget is None else {"time_budget": cfg.time_budget}  # a new one, if given
        cfg = _read_config(run_dir, iterations=cfg.iterations, **budget)
    started = time.monotonic()
    torch.manual_seed(cfg.seed)  # the environments are seeded through RslVecEnv
    try:
        env = RslVecEnv(_make_env(cfg), seed=cfg.seed, device=cfg.device)  # before anything is written
    except ValueError as exc:
        raise RunSetupError(f"environment: {exc}") from exc
    write_run_setup(cfg, run_dir, resume=resume, command=command)
    runner = _Runner(env, ppo_config(cfg), log_dir=str(run_dir), device=cfg.device)
    runner.ogmp_cfg = cfg
    runner._started = started
    threads_before = torch.get_num_threads()
    try:
        _split_threads(runner, cfg.torch_threads)
        if cfg.init_from is not None and not resume:
            _load_checkpoint(runner, pathlib.Path(cfg.init_from), load_cfg={"actor": True, "critic": True})
        elif cfg.zero_init_actor and not resume:
            last = [m for m in runner.alg.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
            with torch.no_grad():
                last.weight.zero_()
                last.bias.zero_()
        if resume:
            runner.resume(run_dir / "last.pt")
            progress = run_dir / "progress.json"
            if progress.is_file():
                runner._wall_before = float(json.loads(progress.read_text()).get("wall_clock_s", 0.0))
        if cfg.weight_average > 0:
            runner.start_weight_average(float(cfg.weight_average))
        if cfg.time_budget is not None:
            _stop_at_budget(runner, cfg.time_budget)
        try:
            runner.learn(cfg.iterations)
        except _TimeBudgetReached:  # rsl_rl closed its writer; the checkpoint of the last iteration done
            it = runner.current_learning_iteration
            runner._last_eval = it  # no evaluation without the writer
            runner.save(str(run_dir / f"model_{it}.pt"))
            print(f"time_budget: {cfg.time_budget:g} s of wall clock reached after iteration {it}; saved model_{it}.pt")
    finally:  # the caller's thread count, as it was
        torch.set_num_threads(threads_before)
    return run_dir / "last.pt"


class _TimeBudgetReached(Exception):
    """Raised after an iteration's logging once the run's wall clock has reached its time budget."""


def _stop_at_budget(runner: _Runner, budget: float) -> None:
    """End ``runner``'s learning loop after the first iteration whose end passes ``budget`` [s] of the
    run's wall clock (earlier sessions' included)."""
    log = runner.logger.log

    def log_then_check(*args: Any, **kwargs: Any) -> Any:
        out = log(*args, **kwargs)
        wall = runner.wall_clock()
        if wall is not None and wall >= budget:
            raise _TimeBudgetReached
        return out

    runner.logger.log = log_then_check


def _threads(count: int) -> int:
    return count or (os.cpu_count() or 1)


def _split_threads(runner: OnPolicyRunner, threads: tuple[int, int]) -> None:
    """Run ``runner``'s rollouts with ``threads[0]`` torch threads and its PPO updates with ``threads[1]``
    (0: every CPU); the process's thread count is put back when an update ends, also on an error."""
    collect, update = _threads(threads[0]), _threads(threads[1])
    torch.set_num_threads(collect)
    run_update = runner.alg.update

    def update_with_threads(*args: Any, **kwargs: Any) -> Any:
        torch.set_num_threads(update)
        try:
            return run_update(*args, **kwargs)
        finally:
            torch.set_num_threads(collect)

    runner.alg.update = update_with_threads


def load_policy(run_dir: str | os.PathLike, checkpoint: str = "last.pt", num_envs: int = 1):
    """The inference policy of a run (and a test-environment batch to run it in)."""
    run_dir = pathlib.Path(run_dir)
    path = run_dir / checkpoint
    if not path.is_file():
        raise RunSetupError(f"checkpoint: no file {str(path)!r}")
    cfg = _read_config(run_dir, device="cpu")  # a run trained on a GPU is evaluated here on the CPU
    env = RslVecEnv(_make_env(cfg, test=True, num_envs=num_envs), seed=cfg.seed + 1)
    runner = _Runner(env, ppo_config(cfg), log_dir=None, device="cpu")
    # inference needs the networks only (a shipped policy has no optimiser state)
    _load_checkpoint(runner, path, map_location="cpu", load_cfg={"actor": True, "critic": True, "iteration": True})
    return runner.get_inference_policy(), env, cfg


#: platform-height bins [m] of the dive's flips-landed report (the training domain is [1.0, 1.75])
HEIGHT_BINS: tuple[float, ...] = (1.0, 1.25, 1.5, 1.75)


@dataclass
class EvalResult:
    """Per-episode returns, lengths and displacements over ``n`` test episodes, and (dive) the fraction
    of flips landed: episodes that reached the time limit standing upright (trunk tilt below 30°) on the
    ground below the platform, having turned 2π ± π/4 about the commanded axis (stepping off the edge and
    landing upright is not a flip); ``landed_by_direction`` and ``landed_by_height`` break it down (the
    fraction of the episodes of each direction, and of each platform-height bin of :data:`HEIGHT_BINS`);
    ``max_heading_speeds`` each episode's largest speed along the base's heading [m/s] (their mean is the
    paper's M.H.S.) and (parkour) ``completed`` the fraction of episodes whose base travelled the track's
    length; (dive) ``flip_turns`` each episode's turn about the commanded axis at its end [rad] and
    ``landed_upright`` the fraction that reached the time limit upright on the ground below the platform,
    flip or not (a graded view of a dive policy that lands no flip yet). A summary holds only its task's
    figures (no dive keys for parkour, no parkour keys for the dive)."""

    returns: list[float]
    lengths: list[int]
    displacements: list[float]
    landed: float
    landed_by_direction: dict[str, float] = field(default_factory=dict)
    landed_by_height: dict[str, float] = field(default_factory=dict)
    max_heading_speeds: list[float] = field(default_factory=list)
    completed: float = float("nan")
    flip_turns: list[float] = field(default_factory=list)
    landed_upright: float = float("nan")

    def summary(self) -> dict[str, float]:
        out = {
            "episodes": len(self.returns),
            "return_mean": float(np.mean(self.returns)),
            "return_std": float(np.std(self.returns)),
            "length_mean": float(np.mean(self.lengths)),
            "displacement_mean": float(np.mean(self.displacements)),
        }
        if not np.isnan(self.landed):
            out["flips_landed"] = self.landed
        if not np.isnan(self.landed_upright):
            out["landed_upright"] = self.landed_upright
        if self.flip_turns:
            out["flip_turn_mean"] = float(np.mean(self.flip_turns))
        if self.max_heading_speeds:  # M.H.S. (paper Table II): each episode's largest heading speed, averaged
            out["max_heading_speed_mean"] = float(np.mean(self.max_heading_speeds))
        if not np.isnan(self.completed):
            out["tracks_completed"] = self.completed
        out.update({f"flips_landed_{k}": v for k, v in self.landed_by_direction.items()})
        out.update({f"flips_landed_h{k}": v for k, v in self.landed_by_height.items()})
        return out


def flips_landed(episodes: list[Episode]) -> tuple[float, dict[str, float], dict[str, float]]:
    """The fraction of ``episodes`` that landed a flip, and by direction and platform-height bin."""
    flips = [e.truncated and e.flipped for e in episodes]
    by_direction: dict[str, list[bool]] = {}
    by_height: dict[str, list[bool]] = {}
    edges = np.asarray(HEIGHT_BINS)
    for e, f in zip(episodes, flips, strict=True):
        direction = getattr(e.variant, "direction", None)
        height = getattr(e.variant, "height", None)
        if direction is not None:
            by_direction.setdefault(str(direction), []).append(f)
        if height is not None:
            b = int(np.clip(np.searchsorted(edges, float(height), side="right") - 1, 0, len(edges) - 2))
            by_height.setdefault(f"{edges[b]:.2f}-{edges[b + 1]:.2f}", []).append(f)
    mean = float(np.mean(flips)) if flips else float("nan")
    bins = [f"{a:.2f}-{b:.2f}" for a, b in itertools.pairwise(edges)]
    # every direction and bin is reported (NaN where no episode ran it), so that rows line up
    return (
        mean,
        {k: float(np.mean(by_direction[k])) if k in by_direction else float("nan") for k in FLIP_DIRECTIONS},
        {k: float(np.mean(by_height[k])) if k in by_height else float("nan") for k in bins},
    )


def evaluate(
    run_dir: str | os.PathLike,
    episodes: int = 100,
    checkpoint: str = "last.pt",
    num_envs: int = 10,
    seed: int | None = None,
) -> EvalResult:
    """Run ``episodes`` episodes of the run's policy in the paper's test environment, their variants seeded
    by ``seed`` (default the run's seed + 1: the same test episodes as its periodic evaluations)."""
    for name, value in (("episodes", episodes), ("num_envs", num_envs)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name}: must be a positive integer, got {value!r}")
    if seed is not None and not isinstance(seed, int):
        raise ValueError(f"seed: must be an integer, got {seed!r}")
    policy, env, cfg = load_policy(run_dir, checkpoint, num_envs)
    return evaluate_policy(policy, env, episodes, cfg.task, seed=cfg.seed + 1 if seed is None else seed)


def checkpoint_iteration(checkpoint: str | os.PathLike) -> int:
    """The iteration in a checkpoint's name: ``model_<iteration>.pt`` or its twin ``ema_<iteration>.pt``."""
    return int(pathlib.Path(checkpoint).stem.split("_")[1])


def evaluate_checkpoints(run_dir: str | os.PathLike, episodes: int = 20, num_envs: int = 10) -> list[dict[str, Any]]:
    """:func:`evaluate` at every ``model_<iteration>.pt`` of a run, in iteration order: one summary row
    each, with its ``iteration``."""
    run_dir = pathlib.Path(run_dir)
    checkpoints = sorted(run_dir.glob("model_*.pt"), key=checkpoint_iteration)
    if not checkpoints:
        raise RunSetupError(f"run_dir: no model_<iteration>.pt checkpoints in {str(run_dir)!r}")
    return [
        {"iteration": checkpoint_iteration(path), **evaluate(run_dir, episodes, path.name, num_envs).summary()}
        for path in checkpoints
    ]


def evaluate_policy(
    policy: Any, env: TaskCore | BipedTaskVectorEnv | RslVecEnv, episodes: int, task: str, *, seed: int | None = None
) -> EvalResult:
    """Run ``episodes`` episodes of ``policy`` in ``env`` (test-environment worlds) from a reset with
    ``seed`` (the same seed gives the same task variants, so evaluations are comparable): a summary over
    :func:`ogmp.train.rollout.collect_episodes` of exactly the episodes it starts (every one run to its
    end, long ones included). Dive episodes are stratified: the k-th started flips in direction
    ``FLIP_DIRECTIONS[k % 4]`` (25 each of 100), its platform height drawn by its world."""
    return evaluate_controller(policy_controller(policy), env, episodes, task, seed=seed)


def evaluate_controller(
    controller: Controller, env: TaskCore | BipedTaskVectorEnv | RslVecEnv, episodes: int, task: str, *,
    seed: int | None = None,
) -> EvalResult:  # fmt: skip
    """:func:`evaluate_policy` for any :class:`~ogmp.train.rollout.Controller` (observations in, actions out),
    e.g. a scripted baseline."""
    core = env if isinstance(env, TaskCore) else env.core if isinstance(env, BipedTaskVectorEnv) else env.env.core
    stratify = (lambda k: {"direction": FLIP_DIRECTIONS[k % len(FLIP_DIRECTIONS)]}) if task == "dive" else None
    done = collect_episodes(core, controller, episodes, seed=seed, episode_options=stratify, every_started=True)
    dive = task == "dive"
    landed, by_direction, by_height = flips_landed(done) if dive else (float("nan"), {}, {})
    upright = float(np.mean([e.truncated and e.landed for e in done])) if dive and done else float("nan")
    # parkour: a track is completed when the base has travelled its length (the test env's 10 m)
    length = core.config.track_length
    completed = float(np.mean([e.displacement >= length - 0.05 for e in done])) if task == "parkour" else float("nan")
    return EvalResult(
        returns=[e.total_reward for e in done],
        lengths=[e.length for e in done],
        displacements=[e.displacement for e in done],
        landed=landed,
        landed_by_direction=by_direction,
        landed_by_height=by_height,
        max_heading_speeds=[e.max_heading_speed for e in done],
        completed=completed,
        flip_turns=[e.flip_turn for e in done] if dive else [],
        landed_upright=upright,
    )
