"""The batched task environment as an rsl_rl ``VecEnv`` (torch tensors, observation TensorDicts)."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from ogmp.envs.symmetry import MirrorMap, mirror_map
from ogmp.envs.vector_env import BipedTaskVectorEnv

#: reward terms logged (TensorBoard ``Episode/reward_*``) when the env reports them
REWARD_LOG = ("orientation", "position", "torque", "contact", "angular_velocity")

__all__ = ["RslVecEnv"]


class RslVecEnv(VecEnv):
    """Wraps :class:`~ogmp.envs.BipedTaskVectorEnv` for rsl_rl's ``OnPolicyRunner``.

    Observations go to the ``"policy"`` group (actor and critic read the same vector); ``dones`` are
    terminations or time limits, and ``extras["time_outs"]`` marks the time limits so that PPO
    bootstraps their value instead of treating them as terminal. Episode statistics of the reward terms
    and the task objective go to ``extras["log"]`` (TensorBoard).
    """

    def __init__(self, env: BipedTaskVectorEnv, seed: int = 0, device: str = "cpu") -> None:
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = int(env.single_action_space.shape[0])
        self.max_episode_length = int(env.config.episode_steps)
        self.device = device
        cfg = asdict(env.config)
        self.cfg = cfg
        obs, _ = env.reset(seed=seed)
        self._obs = self._tensor(obs)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self._mirror: MirrorMap | None = None

    @property
    def mirror(self) -> MirrorMap:
        """The left-right mirror of this env's observations and actions (rsl_rl's symmetry function uses it)."""
        if self._mirror is None:
            self._mirror = mirror_map(self.env.core)
        return self._mirror

    def reset(self, seed: int | None = None) -> TensorDict:
        """Reset every world (``seed`` restarts the seed sequence; ``None`` continues it)."""
        obs, _ = self.env.reset(seed=seed)
        self._obs = self._tensor(obs)
        self.episode_length_buf.zero_()
        return self._obs

    def _tensor(self, array: np.ndarray) -> TensorDict:
        return TensorDict(
            {"policy": torch.as_tensor(array, dtype=torch.float32, device=self.device)}, batch_size=[self.num_envs]
        )

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        obs, rewards, terminated, truncated, info = self.env.step(actions.detach().cpu().numpy().astype(float))
        self.last_info = info
        self._obs = self._tensor(obs)
        done = terminated | truncated
        self.episode_length_buf += 1
        self.episode_length_buf[torch.as_tensor(done, device=self.device)] = 0
        extras = {
            "time_outs": torch.as_tensor(truncated, device=self.device),
            "log": {f"/reward_{k}": float(np.mean(info[k])) for k in REWARD_LOG if k in info},
        }
        return (
            self._obs,
            torch.as_tensor(rewards, dtype=torch.float32, device=self.device),
            torch.as_tensor(done, dtype=torch.long, device=self.device),
            extras,
        )
