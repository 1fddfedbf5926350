"""Distilling the predictive-sampling expert into the trainer's policy (behaviour cloning and DAgger).

The expert (:mod:`ogmp.train.predictive`) lands flips in closed loop, but it needs the simulator and
about a tenth of a second per control step; the policy needs neither. :func:`fit_actor` fits the run's
actor (the feed-forward network of :func:`~ogmp.train.trainer.ppo_config`, its observation
normaliser included) to the expert's actions by least squares on the actions' mean, and
:func:`distill` runs the DAgger scheme (Ross et al. 2011): behaviour cloning on the expert's own episodes,
then rounds in which the current policy drives the robot and the expert labels every state it visits,
each round refitting on all the data so far. Every round's policy is written as an rsl_rl checkpoint
(``model_<round>.pt`` and ``last.pt``) in a run directory with its ``config.json``, so that
``ogmp-eval --run-dir`` evaluates it and ``ogmp-train --init-from`` fine-tunes it with PPO.
"""

from __future__ import annotations

import json
import pathlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from tensordict import TensorDict

from ogmp.envs.core import TaskCore
from ogmp.envs.symmetry import mirror_map
from ogmp.io import write_json
from ogmp.train.policy import policy_actions
from ogmp.train.predictive import ExpertEpisode, PredictiveSampling, expert_episodes, save_episodes
from ogmp.train.rsl_env import RslVecEnv
from ogmp.train.trainer import TrainConfig, _make_env, _Runner, evaluate, ppo_config, write_run_setup

__all__ = ["DistillSettings", "distill", "fit_actor", "stratified_variants"]


@dataclass(frozen=True)
class DistillSettings:
    """Behaviour-cloning and DAgger settings."""

    episodes: int = 48  # expert episodes of the first round (behaviour cloning; 0: only the data given)
    dagger_rounds: int = 2
    dagger_episodes: int = 32  # episodes per DAgger round
    only_flipped: bool = True  # fit the expert's own episodes only where they landed the flip
    continuation: bool = False  # the expert's own episodes warm-started height to height (expert_episodes)
    mirror: bool = True  # every sample also mirrored left-right (ogmp.envs.symmetry.mirror_map)
    # a round after the first: "dagger" (the policy drives, the expert labels) or "improve" (the expert plans
    # residuals on the policy and drives: its labels are the policy's actions improved near its behaviour)
    scheme: str = "dagger"
    expert_share: float = 0.0  # DAgger's β: the probability that a step of a policy-driven episode is the expert's
    action_noise: float = 0.0  # [rad] noise on the actions taken in the expert's own episodes (DART)
    policy_weight: int = 1  # how many times each policy-driven sample counts in the fit
    epochs: int = 300
    batch_size: int = 512
    learning_rate: float = 1e-3
    batch: int = 8  # episodes planned at once
    eval_episodes: int = 40  # test episodes after each round (0: none)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("dagger_episodes", "epochs", "batch_size", "batch"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        for name in ("episodes", "dagger_rounds", "eval_episodes"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
                raise ValueError(f"{name}: must be a non-negative integer, got {value!r}")
        if self.scheme not in ("dagger", "improve"):
            raise ValueError(f"scheme: 'dagger' or 'improve', got {self.scheme!r}")
        if not 0.0 <= self.expert_share <= 1.0:
            raise ValueError(f"expert_share: a probability in [0, 1], got {self.expert_share!r}")
        if not (np.isfinite(self.action_noise) and self.action_noise >= 0):
            raise ValueError(f"action_noise: must be a finite non-negative std [rad], got {self.action_noise!r}")
        if not (isinstance(self.policy_weight, int) and self.policy_weight >= 1):
            raise ValueError(f"policy_weight: must be a positive integer, got {self.policy_weight!r}")
        if not (np.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"learning_rate: must be a positive number, got {self.learning_rate!r}")


def stratified_variants(n: int, heights: tuple[float, float], rng: np.random.Generator) -> list[tuple[str, float]]:
    """``n`` dive variants, the directions in turn (front, back, left, right), heights uniform [m]."""
    directions = ("front", "back", "left", "right")
    return [(directions[k % 4], float(rng.uniform(*heights))) for k in range(n)]


def fit_actor(
    runner: _Runner,
    observations: NDArray[np.float32],
    actions: NDArray[np.float64],
    *,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    seed: int = 0,
) -> float:
    """Fit ``runner``'s actor (re-initialised normaliser statistics from ``observations (n, obs)``) to
    ``actions (n, nu)`` [rad] by mean squared error on its deterministic output; the critic's normaliser
    gets the same statistics. Returns the final epoch's mean loss [rad²]."""
    obs = torch.as_tensor(np.asarray(observations, dtype=np.float32))
    target = torch.as_tensor(np.asarray(actions, dtype=np.float32))
    if obs.ndim != 2 or target.ndim != 2 or len(obs) != len(target) or len(obs) == 0:
        raise ValueError(
            f"observations, actions: expected (n, obs) and (n, nu), got {tuple(obs.shape)}, {tuple(target.shape)}"
        )
    actor, critic = runner.alg.actor, runner.alg.critic
    for model in (actor, critic):
        normaliser = getattr(model, "obs_normalizer", None)
        if isinstance(normaliser, torch.nn.Module) and hasattr(normaliser, "update"):
            normaliser.train()
            normaliser.count.zero_()
            normaliser.update(obs)  # with the count at zero: exactly the data's mean and variance
            normaliser.eval()  # statistics fixed while the network fits
    generator = torch.Generator().manual_seed(seed)
    optimiser = torch.optim.Adam(actor.mlp.parameters(), lr=learning_rate)
    actor.train()
    loss_mean = float("nan")
    for _ in range(epochs):
        order = torch.randperm(len(obs), generator=generator)
        losses = []
        for start in range(0, len(obs), batch_size):
            rows = order[start : start + batch_size]
            predicted = actor(TensorDict({"policy": obs[rows]}, batch_size=[len(rows)]))
            loss = torch.mean((predicted - target[rows]) ** 2)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(loss.item())
        loss_mean = float(np.mean(losses))
    for model in (actor, critic):
        normaliser = getattr(model, "obs_normalizer", None)
        if isinstance(normaliser, torch.nn.Module):
            normaliser.train()
    return loss_mean


def _summary(episodes: Sequence[ExpertEpisode]) -> dict[str, Any]:
    return {
        "episodes": len(episodes),
        "flipped": int(sum(e.flipped for e in episodes)),
        "length_mean": float(np.mean([e.length for e in episodes])),
        "return_mean": float(np.mean([e.total_reward for e in episodes])),
    }


def distill(
    cfg: TrainConfig,
    run_dir: str | pathlib.Path,
    settings: DistillSettings | None = None,
    expert: PredictiveSampling | None = None,
    *,
    command: str | None = None,
    data: Sequence[ExpertEpisode] = (),
    log: Callable[[str], None] = print,
) -> pathlib.Path:
    """Behaviour cloning on ``settings.episodes`` expert episodes (plus any given ``data``), then
    ``dagger_rounds`` DAgger rounds, in ``run_dir``; returns the path of ``last.pt``. ``cfg`` must be a
    dive run with the feed-forward policy. Writes ``distill.json`` (per round: data, expert and policy
    figures, wall clock) beside the checkpoints."""
    settings = settings or DistillSettings()
    expert = expert or PredictiveSampling(seed=settings.seed)
    if cfg.task != "dive":
        raise ValueError(f"task: the expert lands dive flips, got {cfg.task!r}")
    if cfg.policy != "mlp":
        raise ValueError(f"policy: distillation fits the feed-forward policy, got {cfg.policy!r}")
    run_dir = pathlib.Path(run_dir)
    began = time.monotonic()
    torch.manual_seed(cfg.seed)
    env = RslVecEnv(_make_env(cfg, test=True, num_envs=1), seed=cfg.seed)
    write_run_setup(cfg, run_dir, command=command)
    runner = _Runner(env, ppo_config(cfg), log_dir=None, device="cpu")
    task = cfg.task_config()
    heights = task.platform_heights
    rng = np.random.default_rng(settings.seed)
    episodes = list(data)
    mirror = mirror_map(TaskCore(task.as_test(), 1)) if settings.mirror else None
    if settings.episodes:
        variants = stratified_variants(settings.episodes, heights, rng)
        fresh = expert_episodes(task, variants, expert, batch=settings.batch, action_noise=settings.action_noise,
                                continuation=settings.continuation)  # fmt: skip
        save_episodes(run_dir / "expert_0.npz", fresh)
        log(f"expert: {_summary(fresh)}")
        episodes += fresh
    if not episodes:
        raise ValueError("episodes: no expert episodes to start from (none given as data, none asked for)")
    policy = runner.get_inference_policy()
    rounds: list[dict[str, Any]] = []
    labelled: list[ExpertEpisode] = []
    for k in range(settings.dagger_rounds + 1):
        if k > 0:
            variants = stratified_variants(settings.dagger_episodes, heights, rng)
            act_now = lambda o: policy_actions(policy, o)  # noqa: E731
            if settings.scheme == "dagger":  # the policy drives, the expert labels
                runs = expert_episodes(task, variants, expert, batch=settings.batch, controller=act_now,
                                       expert_share=settings.expert_share)  # fmt: skip
            else:  # the expert drives, planning residuals on the policy
                runs = expert_episodes(task, variants, expert, batch=settings.batch, base=act_now,
                                       action_noise=settings.action_noise)  # fmt: skip
                for run in runs:
                    run.labelled = True
            labelled += runs
            save_episodes(run_dir / f"expert_{k}.npz", runs)
            log(f"round {k} ({settings.scheme}): episodes {_summary(runs)}")
        chosen = [e for e in episodes if e.flipped or not settings.only_flipped] + labelled * settings.policy_weight
        obs = np.concatenate([e.observations for e in chosen])
        act = np.concatenate([e.actions for e in chosen])
        if mirror is not None:
            obs = np.concatenate([obs, mirror.observations(obs).astype(np.float32)])
            act = np.concatenate([act, mirror.actions(act)])
        loss = fit_actor(runner, obs, act, epochs=settings.epochs, batch_size=settings.batch_size,
                         learning_rate=settings.learning_rate, seed=settings.seed + k)  # fmt: skip
        runner.current_learning_iteration = k
        runner.save(str(run_dir / f"model_{k}.pt"))
        row: dict[str, Any] = {
            "round": k,
            "samples": len(obs),
            "loss": loss,
            "expert": _summary(episodes),
            "wall_clock_s": round(time.monotonic() - began, 1),
        }
        if k > 0:
            row["policy_driven"] = _summary(labelled[-settings.dagger_episodes :])
        if settings.eval_episodes:
            result = evaluate(run_dir, episodes=settings.eval_episodes, checkpoint=f"model_{k}.pt", num_envs=10)
            row["eval"] = result.summary()
        rounds.append(row)
        log(json.dumps(row))
        report = {"settings": settings.__dict__, "expert": expert.__dict__, "rounds": rounds}
        write_json(run_dir / "distill.json", report)
    return run_dir / "last.pt"
