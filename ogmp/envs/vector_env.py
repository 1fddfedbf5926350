"""Batched environments: ``gym.make_vec("ogmp/Dive-v0", num_envs=N)`` steps ``N`` worlds in one process.

The worlds share one :class:`~ogmp.envs.core.TaskCore` (the same observation, reward and termination
code as the single environment) and are stepped by MuJoCo's thread pool. Episodes reset in the step
that ends them (``AutoresetMode.SAME_STEP``): the returned observation is the new episode's first,
the last one of the finished episode is in ``info["final_obs"]`` (masked by ``info["_final_obs"]``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from ogmp.envs.core import TaskConfig, TaskCore

__all__ = ["BipedTaskVectorEnv", "DiveVectorEnv", "ParkourVectorEnv", "task_vector_env"]


class BipedTaskVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` worlds of a :class:`TaskConfig` task; spaces as :class:`~ogmp.envs.BipedTaskEnv`."""

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, config: TaskConfig, num_envs: int = 1, *, nthread: int | None = None, **overrides: Any):
        self.config = TaskConfig(**{**config.__dict__, **overrides}) if overrides else config
        self.core = TaskCore(self.config, num_envs, nthread=nthread)
        self.num_envs = num_envs
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (self.core.obs_size,), dtype=np.float32)
        self.single_action_space = gym.spaces.Box(-np.pi, np.pi, (self.core.sim.nu,), dtype=np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._seeds = np.random.SeedSequence()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._seeds = np.random.SeedSequence(seed)
        seeds = self._seeds.spawn(self.num_envs)
        for i, child in enumerate(seeds):
            self.core.reset_world(i, seed=int(child.generate_state(1)[0]), options=options)
        return self.core.observations(), {}

    def step(self, actions):
        actions = np.asarray(actions, dtype=float)
        if actions.shape != self.action_space.shape:
            raise ValueError(
                f"actions: expected shape {self.action_space.shape} (worlds × joint targets), got {actions.shape}"
            )
        obs, rewards, terminated, truncated, info = self.core.step(actions)
        done = terminated | truncated
        if done.any():
            info["final_obs"] = np.where(done[:, None], obs, 0.0).astype(np.float32)
            info["_final_obs"] = done
            ended = np.flatnonzero(done)
            for i in ended:  # each world draws its next episode from its own generator (seeded at reset)
                self.core.reset_world(int(i))
            obs = obs.copy()
            obs[ended] = self.core.observations(ended)
        return obs, rewards, terminated, truncated, info


def task_vector_env(task: str, num_envs: int = 1, test: bool = False, **overrides: Any) -> BipedTaskVectorEnv:
    """``num_envs`` worlds of the registered ``task``; what ``gym.make_vec(task.gym_id, ...)`` calls."""
    config = TaskConfig.for_task(task)
    return BipedTaskVectorEnv(config.as_test() if test else config, num_envs, **overrides)


class ParkourVectorEnv(BipedTaskVectorEnv):
    def __init__(self, num_envs: int = 1, test: bool = False, **overrides: Any):
        config = TaskConfig.parkour()
        super().__init__(config.as_test() if test else config, num_envs, **overrides)


class DiveVectorEnv(BipedTaskVectorEnv):
    def __init__(self, num_envs: int = 1, test: bool = False, **overrides: Any):
        config = TaskConfig.dive()
        super().__init__(config.as_test() if test else config, num_envs, **overrides)
