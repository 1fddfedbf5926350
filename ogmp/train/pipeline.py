"""The inference pipeline of paper Fig. 2e as one object: oracle → encoder → latent command → policy → MuJoCo.

>>> pipe = InferencePipeline.from_run("runs/dive_prev", num_envs=4)        # doctest: +SKIP
>>> out = pipe.rollout(150, seed=0, options={"height": 1.5, "direction": "back"})   # doctest: +SKIP
>>> out.base_position.shape, out.done.any(axis=0)                         # doctest: +SKIP

Every Δt the task core queries the run's oracle from the current state, turns the reference into the
mode command (the run's encoder's latent, or the documented one-hot encoding) and the policy maps the
observation to joint PD targets. ``options={"latent": z}`` commands a fixed latent instead (the
latent-space analyses), ``options={"mode": ..., "params": ...}`` a fixed mode.
"""

from __future__ import annotations

import os
import pathlib
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.envs.biped_env import BipedTaskEnv
from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.train.policy import policy_actions, reset_policy
from ogmp.train.rollout import Rollout, policy_controller, run_steps

__all__ = ["InferencePipeline", "Rollout", "policy_actions", "reset_policy"]


class InferencePipeline:
    """A trained policy closed around its task's oracle (see the module docstring).

    ``policy`` maps a ``TensorDict({"policy": obs (N, obs_dim)})`` to actions ``(N, nu)`` and may
    have ``reset(dones)``; ``config`` is the task; ``render`` renders world 0 (``num_envs`` must be 1).
    """

    def __init__(self, policy: Any, config: TaskConfig, num_envs: int = 1, *, render: bool = False) -> None:
        if render and num_envs != 1:
            raise ValueError(f"num_envs: rendering needs a single world, got {num_envs}")
        self.policy = policy
        self.config = config
        self.num_envs = int(num_envs)
        self._render_env = BipedTaskEnv(config, render_mode="rgb_array") if render else None
        self.core: TaskCore = self._render_env.core if self._render_env is not None else TaskCore(config, num_envs)
        self._obs: NDArray[np.float32] | None = None

    @classmethod
    def from_run(
        cls,
        run_dir: str | os.PathLike,
        checkpoint: str = "last.pt",
        *,
        num_envs: int = 1,
        test: bool = True,
        render: bool = False,
        **overrides: Any,
    ) -> InferencePipeline:
        """The policy of a training run in its task (the paper's test environment unless ``test=False``);
        ``overrides`` change :class:`TaskConfig` fields (an oracle, ρ, ...)."""
        from ogmp.train.trainer import load_policy

        policy, _, cfg = load_policy(pathlib.Path(run_dir), checkpoint, num_envs=1)
        config = cfg.task_config()
        config = config.as_test() if test else config
        if overrides:
            config = TaskConfig(**{**config.__dict__, **overrides})
        return cls(policy, config, num_envs, render=render)

    @classmethod
    def from_policy(
        cls, name: str, *, num_envs: int = 1, test: bool = True, render: bool = False, **overrides: Any
    ) -> InferencePipeline:
        """A shipped policy (:mod:`ogmp.policies`, e.g. ``"dive"``) in its task, as :meth:`from_run`."""
        from ogmp.policies import policy_dir

        return cls.from_run(policy_dir(name), num_envs=num_envs, test=test, render=render, **overrides)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> NDArray[np.float32]:
        """Reset every world (world ``i`` seeded ``seed + i``) and the policy's memory; returns observations."""
        for i in range(self.num_envs):
            self.core.reset_world(i, seed=None if seed is None else seed + i, options=options)
        reset_policy(self.policy)
        self._obs = self.core.observations()
        return self._obs

    def act(self, observations: NDArray[np.float32]) -> NDArray[np.float64]:
        """Joint PD targets ``(N, nu)`` [rad] for observations ``(N, obs_dim)``."""
        return policy_actions(self.policy, observations)

    def step(self) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict]:
        """One control step of every world from the current observation (no automatic reset)."""
        if self._obs is None:
            raise RuntimeError("step: call reset() first")
        obs, rewards, terminated, truncated, info = self.core.step(self.act(self._obs))
        self._obs = obs
        return obs, rewards, terminated, truncated, info

    def rollout(
        self, steps: int | None = None, *, seed: int | None = 0, options: dict[str, Any] | None = None
    ) -> Rollout:
        """Reset, then run up to ``steps`` control steps (default the episode length) or until every world's
        episode has ended (:func:`ogmp.train.rollout.run_steps`)."""
        steps = self.config.episode_steps if steps is None else int(steps)
        render = self._render_env.render if self._render_env is not None else None
        out = run_steps(self.core, policy_controller(self.policy), steps, seed=seed, options=options, render=render)
        self._obs = self.core.observations()
        return out

    def close(self) -> None:
        if self._render_env is not None:
            self._render_env.close()
