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
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.envs.biped_env import BipedTaskEnv
from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.train.policy import policy_actions, reset_policy

__all__ = ["InferencePipeline", "Rollout", "policy_actions", "reset_policy"]


@dataclass
class Rollout:
    """A closed-loop run of ``N`` worlds over ``T`` control steps.

    ``base_position (T+1, N, 3)`` [m], ``base_quaternion (T+1, N, 4)``, ``qpos (T+1, N, nq)``,
    ``qvel (T+1, N, nv)``; per step ``ref_position (T, N, 3)`` (the reference sample compared with),
    ``rewards``, ``weighted_error`` ``(T, N)``, ``modes (T, N)``; ``done (T, N)`` true from the step a
    world's episode ended (its later samples are held at the final state); ``frames`` the rendered
    images of world 0 when asked for.
    """

    base_position: NDArray[np.float64]
    base_quaternion: NDArray[np.float64]
    qpos: NDArray[np.float64]
    qvel: NDArray[np.float64]
    ref_position: NDArray[np.float64]
    rewards: NDArray[np.float64]
    weighted_error: NDArray[np.float64]
    modes: list[list[str]]
    done: NDArray[np.bool_]
    terminated: NDArray[np.bool_]
    frames: list[NDArray[np.uint8]] = field(default_factory=list)

    @property
    def returns(self) -> NDArray[np.float64]:
        """Episode return per world ``(N,)`` (rewards up to and including the final step)."""
        return self.rewards.sum(axis=0)  # rewards after a world's end are recorded as 0

    @property
    def lengths(self) -> NDArray[np.int64]:
        """Episode length per world ``(N,)`` [control steps]."""
        ended = self.done.any(axis=0)
        first = np.argmax(self.done, axis=0) + 1
        return np.where(ended, first, self.done.shape[0])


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
        episode has ended."""
        steps = self.config.episode_steps if steps is None else int(steps)
        if steps < 1:
            raise ValueError(f"steps: must be a positive number of control steps, got {steps}")
        self.reset(seed, options)
        sim = self.core.sim
        n = self.num_envs
        qpos, qvel = [sim.qpos.copy()], [sim.qvel.copy()]
        refs, rewards, errors, modes, dones, terms = [], [], [], [], [], []
        frames = [self._render_env.render()] if self._render_env is not None else []
        done = np.zeros(n, dtype=bool)
        for _ in range(steps):
            _, reward, terminated, truncated, info = self.step()
            qp, qv = sim.qpos.copy(), sim.qvel.copy()
            qp[done], qv[done] = qpos[-1][done], qvel[-1][done]  # hold finished worlds at their final state
            qpos.append(qp)
            qvel.append(qv)
            refs.append(np.asarray(info["ref_position"]).copy())
            rewards.append(np.where(done, 0.0, reward))
            errors.append(np.where(done, np.nan, info["weighted_error"]))
            modes.append(list(info["mode"]))
            terms.append(terminated & ~done)
            done = done | terminated | truncated
            dones.append(done.copy())
            if self._render_env is not None and not done[0]:
                frames.append(self._render_env.render())
            if done.all():
                break
        qpos_a, qvel_a = np.array(qpos), np.array(qvel)
        return Rollout(
            base_position=qpos_a[..., 0:3],
            base_quaternion=qpos_a[..., 3:7],
            qpos=qpos_a,
            qvel=qvel_a,
            ref_position=np.array(refs),
            rewards=np.array(rewards),
            weighted_error=np.array(errors),
            modes=modes,
            done=np.array(dones),
            terminated=np.array(terms),
            frames=frames,
        )

    def close(self) -> None:
        if self._render_env is not None:
            self._render_env.close()
