"""Gymnasium environments: ``ogmp/Parkour-v0`` and ``ogmp/Dive-v0`` (single world over the batched core).

Both share :class:`~ogmp.envs.core.TaskCore`; only the task configuration differs.

Observation (``Box``, float32; sizes for the default observation sets)
======================================================================

=========================  ====  =================================================================
part                       size  meaning
=========================  ====  =================================================================
base height                1     base origin above the terrain under it [m]
orientation                4     base quaternion (w, x, y, z), world frame
joint positions            10    [rad], actuator order
base linear velocity       3     body frame [m/s]
base angular velocity      3     body frame [rad/s]
joint velocities           10    [rad/s]
clock (optional)           2     sin, cos of 2π · phase of the current mode (``"clock"``)
mode command (optional)    m+2   one-hot mode, parameters scaled to [−1, 1] (``"mode"``); parkour 5, dive 4
height map (optional)      13    terrain height ahead minus under the base, 0 … 0.48 m (``"heightmap"``)
=========================  ====  =================================================================

Parkour default: all parts (51; 48 with a 2-D encoder latent as the paper). Dive default: no height map (37).

Action (``Box(-π, π, (10,))``): joint PD set points [rad] (position actuators inside MuJoCo, torque
limits ±30 N·m, ±50 at the knees; targets are clipped to the joint ranges by the actuators).

Reward (paper Eq. 11)
=====================

``0.475 e^{-5 e_o} + 0.475 e^{-5 e_p} + 0.05 e^{-0.01 ‖τ‖} − 0.3 [a non-foot geom touches the terrain]``,
``e_o`` the rotation angle [rad] and ``e_p`` the distance [m] of the base from the oracle reference
at the same env step, ``τ`` the actuator torques [N·m]. Maximum 1. ``info`` carries every term, the
errors, the mode and its parameters, and ``displacement`` (base x travelled, the parkour task objective).

Episode end
===========

*terminated*: reward < 0.5, or ``‖x − x_ref‖_W > ρ`` (training; parkour W = x, ρ = 0.3; dive W = z,
ρ = 0.1); in the test environment (``test=True``) only a fall (base below 0.3 m above the terrain).
*truncated*: the time limit (training 200 parkour / 100 dive steps; test 400 / 150), never terminal.

``reset(seed=...)`` is deterministic; ``options`` may fix the task variant (``track``, or ``height`` and
``direction``), the initial ``qpos`` / ``qvel``, and a commanded ``mode`` with its ``params``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from ogmp.envs.core import TaskConfig, TaskCore

__all__ = ["BipedTaskEnv", "DiveEnv", "ParkourEnv"]


class BipedTaskEnv(gym.Env):
    """One world of a :class:`TaskConfig` task (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, config: TaskConfig, **overrides: Any) -> None:
        super().__init__()
        self.config = TaskConfig(**{**config.__dict__, **overrides}) if overrides else config
        self.core = TaskCore(self.config, 1, nthread=0)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.core.obs_size,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-np.pi, np.pi, (10,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.core.reset_world(0, seed=int(self.np_random.integers(2**31)), options=options)
        world = self.core.worlds[0]
        info = {"mode": world.ref.mode.mode, "params": dict(world.ref.mode.params)}
        return self.core.observations()[0], info

    def step(self, action):
        action = np.asarray(action, dtype=float).reshape(1, 10)
        obs, reward, terminated, truncated, infos = self.core.step(action)
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), infos[0]

    @property
    def reference(self):
        """The oracle reference the current step is compared with."""
        return self.core.worlds[0].ref


class ParkourEnv(BipedTaskEnv):
    """``ogmp/Parkour-v0``: advance along a random track of flat ground, blocks and gaps."""

    def __init__(self, test: bool = False, **overrides: Any) -> None:
        config = TaskConfig.parkour()
        super().__init__(config.as_test() if test else config, **overrides)


class DiveEnv(BipedTaskEnv):
    """``ogmp/Dive-v0``: flip off a platform (front, back, left or right), then settle."""

    def __init__(self, test: bool = False, **overrides: Any) -> None:
        config = TaskConfig.dive()
        super().__init__(config.as_test() if test else config, **overrides)
