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

Action (``Box(-π, π, (nu,))``, one per actuator: 10 for the packaged biped): joint PD set points [rad]
(position actuators inside MuJoCo, torque limits ±30 N·m, ±50 at the knees; targets are clipped to the
joint ranges by the actuators). With ``action_offset="reference"`` the action is an offset [rad] from the
reference's leg pose (:meth:`~ogmp.envs.core.TaskCore.reference_joints`) instead.

Reward (paper Eq. 11)
=====================

``w_o e^{-k_o e_o} + w_p e^{-k_p e_p} + w_τ e^{-k_τ ‖τ‖} − c [a non-foot geom touches the terrain]``,
``e_o`` the rotation angle [rad] and ``e_p`` the distance [m] of the base from the oracle reference
at the same env step, ``τ`` the actuator torques [N·m]. The weights are :class:`TaskConfig` fields
(defaults the paper's code's, maximum 1):

=====================  =======================  =========
term                   TaskConfig fields        default
=====================  =======================  =========
orientation            ``orientation_weight``,  0.475,
                       ``orientation_scale``    5 /rad
position               ``position_weight``,     0.475,
                       ``position_scale``       5 /m
torque                 ``torque_weight``,       0.05,
                       ``torque_scale``         0.01 /N·m
non-foot contact       ``contact_penalty``      0.3
=====================  =======================  =========

``info`` carries every term, the errors, the reference sample compared with (``ref_position``,
``ref_quaternion``), the mode and its parameters, and ``displacement`` (base x travelled, the parkour
task objective).

Episode end
===========

*terminated*: reward < ``min_reward`` (0.5), or ``‖x − x_ref‖_W > ρ`` (training; parkour W = x, ρ = 0.3; dive
W = z, ρ = 0.1); in the test environment (``test=True``) only a fall (base below ``fall_height``, 0.3 m, above
the terrain; a parkour gap counts at its rims, so a robot standing in a gap's pit has fallen). A dive has
``landed`` when its trunk tilts less than ``landed_tilt`` (30°) on the ground below the platform.
*truncated*: the time limit (training 200 parkour / 100 dive steps; test 400 / 150), never terminal.

``reset(seed=...)`` is deterministic; ``options`` may fix the task variant (``track``, or ``height`` and
``direction``), the initial ``qpos`` / ``qvel``, a commanded ``mode`` with its ``params``, a fixed
``latent`` mode command, and a ``reference_sample`` to start at (a sample of the first reference).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from ogmp.envs.core import TaskConfig, TaskCore

__all__ = ["BipedTaskEnv", "DiveEnv", "ParkourEnv", "task_env"]


class BipedTaskEnv(gym.Env):
    """One world of a :class:`TaskConfig` task (see the module docstring).

    ``render_mode="rgb_array"`` renders ``(height, width, 3)`` frames offscreen (set ``MUJOCO_GL=egl``
    on a machine without a display) from a camera that tracks the trunk, with a translucent ghost of
    the robot at the oracle reference's base pose when ``ghost=True``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 33}

    def __init__(
        self,
        config: TaskConfig,
        render_mode: str | None = None,
        *,
        width: int = 480,
        height: int = 360,
        ghost: bool = True,
        **overrides: Any,
    ) -> None:
        super().__init__()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.config = TaskConfig(**{**config.__dict__, **overrides}) if overrides else config
        self.core = TaskCore(self.config, 1, nthread=0)
        self._render_size = (height, width)
        self._ghost = ghost
        self._renderer = None
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.core.obs_size,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-np.pi, np.pi, (self.core.sim.nu,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.core.reset_world(0, seed=int(self.np_random.integers(2**31)), options=options)
        world = self.core.worlds[0]
        info = {"mode": world.ref.mode.mode, "params": dict(world.ref.mode.params)}
        return self.core.observations()[0], info

    def step(self, action):
        action = np.asarray(action, dtype=float)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action: expected shape {self.action_space.shape} (joint targets), got {action.shape}")
        action = action[None, :]
        obs, reward, terminated, truncated, info = self.core.step(action)
        single = {k: (v[0].item() if isinstance(v, np.ndarray) and v.ndim == 1 else v[0]) for k, v in info.items()}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), single

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        import mujoco

        model, data = self.core.sim.models[0], self.core.sim.datas[0]
        if self._renderer is None:
            self._renderer = mujoco.Renderer(model, *self._render_size)
            self._camera = mujoco.MjvCamera()
            self._camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self._camera.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
            self._camera.distance, self._camera.elevation, self._camera.azimuth = 2.5, -15.0, 90.0
            self._ghost_data = mujoco.MjData(model)
            self._options = mujoco.MjvOption()
        self._renderer.update_scene(data, self._camera)
        if self._ghost:
            world = self.core.worlds[0]
            j = self.core._ref_sample(0)
            ghost = self._ghost_data
            ghost.qpos[:] = data.qpos
            ghost.qpos[0:3] = world.ref.position[j]
            ghost.qpos[3:7] = world.ref.quaternion[j]
            mujoco.mj_kinematics(model, ghost)
            scene = self._renderer.scene
            first = scene.ngeom
            mujoco.mjv_addGeoms(model, ghost, self._options, mujoco.MjvPerturb(), mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)
            for k in range(first, scene.ngeom):
                scene.geoms[k].rgba[:] = (0.2, 0.8, 0.3, 0.35)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    @property
    def reference(self):
        """The oracle reference the current step is compared with."""
        return self.core.worlds[0].ref


def task_env(task: str, render_mode: str | None = None, test: bool = False, **overrides: Any) -> BipedTaskEnv:
    """One world of the registered ``task`` (its training environment, or the test one with ``test``);
    ``overrides`` change :class:`TaskConfig` fields. What ``gym.make(task.gym_id)`` calls."""
    config = TaskConfig.for_task(task)
    return BipedTaskEnv(config.as_test() if test else config, render_mode, **overrides)


class ParkourEnv(BipedTaskEnv):
    """``ogmp/Parkour-v0``: advance along a random track of flat ground, blocks and gaps."""

    def __init__(self, render_mode: str | None = None, test: bool = False, **overrides: Any) -> None:
        config = TaskConfig.parkour()
        super().__init__(config.as_test() if test else config, render_mode, **overrides)


class DiveEnv(BipedTaskEnv):
    """``ogmp/Dive-v0``: flip off a platform (front, back, left or right), then settle."""

    def __init__(self, render_mode: str | None = None, test: bool = False, **overrides: Any) -> None:
        config = TaskConfig.dive()
        super().__init__(config.as_test() if test else config, render_mode, **overrides)
