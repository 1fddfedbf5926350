"""Rollout-based ε̂: how far a controller's closed-loop motion in MuJoCo stays from the oracle's reference.

Given a trained policy (:func:`policy_controller`) or any controller, :func:`rollout_epsilon` runs
episodes in the task's test environment through the rollout engine
(:func:`ogmp.train.rollout.collect_episodes`; only a fall or the time limit ends an episode, so no ρ
bound cuts the deviation short) and reports the maximum and quantiles of ``‖x^π − x^Ξ‖_W`` (the base position
against the reference sample of the same env step, the environments' ``weighted_error``) over the
*successful* rollouts: those that reached the time limit without falling.
"""

from __future__ import annotations

import os
import pathlib
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.io import write_json
from ogmp.train.rollout import Controller, collect_episodes

__all__ = ["Controller", "NominalPoseController", "RolloutEpsilon", "policy_controller", "rollout_epsilon"]

QUANTILES: tuple[float, ...] = (0.5, 0.9, 0.95, 0.99)


class NominalPoseController:
    """Holds the robot's nominal joint angles (a baseline that needs no training)."""

    def __init__(self, nominal_joints: ArrayLike) -> None:
        self.nominal = np.asarray(nominal_joints, dtype=float).ravel()

    def __call__(self, observations: NDArray[np.float32]) -> NDArray[np.float64]:
        return np.repeat(self.nominal[None, :], len(observations), axis=0)


def policy_controller(run_dir: str | os.PathLike, checkpoint: str = "last.pt") -> Controller:
    """The inference policy of a training run as a :class:`Controller`."""
    from ogmp.train.rollout import policy_controller as controller_of
    from ogmp.train.trainer import load_policy

    policy, _, _ = load_policy(run_dir, checkpoint, num_envs=1)
    return controller_of(policy)


@dataclass
class RolloutEpsilon:
    """Rollout ε̂ [m]: ``epsilon`` the largest error over successful episodes, ``quantiles`` of the
    per-step errors pooled over them, ``per_mode`` the largest error per commanded mode;
    ``episode_max`` and ``success`` per episode."""

    task: str
    oracle: str
    weights: tuple[float, float, float]
    epsilon: float
    quantiles: dict[str, float]
    per_mode: dict[str, float]
    episode_max: list[float]
    success: list[bool]

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success)) if self.success else float("nan")

    def table(self) -> str:
        lines = [
            f"rollout ε̂, task {self.task!r}, oracle {self.oracle!r}, W = diag{self.weights} [m]",
            f"episodes {len(self.success)}, successful {sum(self.success)} ({self.success_rate:.0%})",
            f"max {self.epsilon:.4f}  " + "  ".join(f"q{k} {v:.4f}" for k, v in self.quantiles.items()),
        ]
        lines += [f"  {mode:>8}: max {value:.4f}" for mode, value in self.per_mode.items()]
        return "\n".join(lines)

    def save(self, path: str | os.PathLike) -> pathlib.Path:
        return write_json(path, asdict(self) | {"success_rate": self.success_rate})


def rollout_epsilon(
    task: TaskConfig,
    controller: Controller,
    *,
    episodes: int = 20,
    num_envs: int = 4,
    seed: int = 0,
    weights: ArrayLike | None = None,
    options: dict[str, Any] | None = None,
) -> RolloutEpsilon:
    """Run ``episodes`` episodes of ``controller`` in ``task``'s test environment (see the module docstring).

    ``weights`` replaces the task's W over the base position; ``options`` fixes the task variant of
    every episode (as ``reset(options=...)``).
    """
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes: must be a positive integer, got {episodes!r}")
    config = task if task.test else task.as_test()
    if weights is not None:
        w = np.asarray(weights, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)) or (w < 0).any():
            raise ValueError(f"weights: expected 3 non-negative finite weights over (x, y, z), got {weights!r}")
        config = replace(config, weights=tuple(float(v) for v in w))
    episodes_run = collect_episodes(TaskCore(config, num_envs), controller, episodes, seed=seed, options=options)
    done_errors = [(e.weighted_errors, e.modes, e.truncated) for e in episodes_run]
    ok = [e for e, _, s in done_errors if s]
    pooled = np.concatenate([np.asarray(e) for e in ok]) if ok else np.zeros(0)
    per_mode: dict[str, float] = {}
    for e, m, s in done_errors:
        if s:
            for value, mode in zip(e, m, strict=True):
                per_mode[mode] = max(per_mode.get(mode, 0.0), value)
    return RolloutEpsilon(
        task=config.task,
        oracle=config.oracle,
        weights=tuple(float(v) for v in config.weights),  # type: ignore[arg-type]
        epsilon=float(pooled.max()) if pooled.size else float("nan"),
        quantiles={f"{q:g}": float(np.quantile(pooled, q)) if pooled.size else float("nan") for q in QUANTILES},
        per_mode=per_mode,
        episode_max=[float(max(e)) if e else float("nan") for e, _, _ in done_errors],
        success=[s for _, _, s in done_errors],
    )
