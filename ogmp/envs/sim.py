"""Batched physics: ``N`` worlds of the biped scene stepped together at the control period.

Each world has its own :class:`mujoco.MjModel` (its own terrain; every model has the scene's size
signature) and :class:`mujoco.MjData`. A control step holds the joint targets ``ctrl (N, 10)`` for
``substeps`` physics steps; the PD law runs inside MuJoCo's position actuators, so the substeps never
return to Python. Worlds are stepped by :func:`mujoco.rollout.rollout` on a thread pool (``nthread``),
or one after another with ``mj_step(..., nstep)`` when ``nthread=0``. Each path is deterministic
(bitwise); the two agree to the constraint solver's tolerance (they warm-start it differently).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from mujoco import rollout
from numpy.typing import ArrayLike, NDArray

from ogmp.envs.scene import Scene
from ogmp.rotations import quat_rotate, quat_to_matrix

Array = NDArray[np.float64]

__all__ = ["BatchedSim"]

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


class BatchedSim:
    """``n_worlds`` copies of the biped scene.

    Parameters
    ----------
    n_worlds : int
        Number of worlds ``N``.
    scene : Scene, optional
        The scene (terrain boxes, physics step); default ``Scene()``.
    control_dt : float
        Control period [s]; must be a whole number of physics steps.
    nthread : int, optional
        Threads for batched stepping; default the CPU count; 0 steps the worlds in a Python loop.
    """

    def __init__(
        self, n_worlds: int, scene: Scene | None = None, *, control_dt: float = 0.03, nthread: int | None = None
    ) -> None:
        if not (isinstance(n_worlds, int) and n_worlds >= 1):
            raise ValueError(f"n_worlds: must be a positive integer, got {n_worlds!r}")
        self.scene = scene if scene is not None else Scene()
        timestep = float(self.scene.template.opt.timestep)
        substeps = control_dt / timestep
        if not (np.isfinite(substeps) and substeps >= 1 and abs(substeps - round(substeps)) < 1e-9):
            raise ValueError(f"control_dt: {control_dt!r} s is not a whole number of physics steps of {timestep} s")
        self.substeps = round(substeps)
        self.control_dt = float(control_dt)
        self.n_worlds = n_worlds
        self.models = [self.scene.model() for _ in range(n_worlds)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.nthread = (os.cpu_count() or 1) if nthread is None else int(nthread)
        if self.nthread < 0:
            raise ValueError(f"nthread: must be >= 0, got {nthread!r}")
        self._thread_datas = [mujoco.MjData(self.models[0]) for _ in range(max(self.nthread, 1))]
        m0 = self.models[0]
        self.nu, self.nq, self.nv = m0.nu, m0.nq, m0.nv
        self._nstate = mujoco.mj_stateSize(m0, _STATE)
        self._key = m0.key("nominal").id
        for world in range(n_worlds):
            self.reset(world)

    # ----------------------------------------------------------------- worlds
    def set_terrain(self, world: int, boxes: ArrayLike, ground: float = 0.0) -> None:
        """Give ``world`` the terrain ``boxes (k, 6)`` and ground height (see :class:`Scene`)."""
        self.scene.set_terrain(self.models[self._check(world)], boxes, ground)

    def reset(self, world: int, qpos: ArrayLike | None = None, qvel: ArrayLike | None = None) -> None:
        """Reset ``world`` to the nominal keyframe, or to ``qpos (nq,)`` / ``qvel (nv,)``."""
        model, data = self.models[self._check(world)], self.datas[world]
        mujoco.mj_resetDataKeyframe(model, data, self._key)
        if qpos is not None:
            qpos = np.asarray(qpos, dtype=float)
            if qpos.shape != (self.nq,) or not np.all(np.isfinite(qpos)):
                raise ValueError(f"qpos: expected a finite array of shape ({self.nq},), got {qpos.shape}")
            data.qpos[:] = qpos
        if qvel is not None:
            qvel = np.asarray(qvel, dtype=float)
            if qvel.shape != (self.nv,) or not np.all(np.isfinite(qvel)):
                raise ValueError(f"qvel: expected a finite array of shape ({self.nv},), got {qvel.shape}")
            data.qvel[:] = qvel
        data.ctrl[:] = data.qpos[7:] if self.nu == self.nq - 7 else 0.0
        mujoco.mj_forward(model, data)

    def _check(self, world: int) -> int:
        if not (isinstance(world, int | np.integer) and 0 <= world < self.n_worlds):
            raise ValueError(f"world: expected an index in [0, {self.n_worlds}), got {world!r}")
        return int(world)

    # ------------------------------------------------------------------- step
    def step(self, ctrl: ArrayLike) -> None:
        """Hold joint targets ``ctrl (N, nu)`` [rad] for one control period in every world."""
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (self.n_worlds, self.nu):
            raise ValueError(f"ctrl: expected shape ({self.n_worlds}, {self.nu}), got {ctrl.shape}")
        if not np.all(np.isfinite(ctrl)):
            raise ValueError("ctrl: joint targets must be finite")
        if self.nthread == 0:
            for model, data, target in zip(self.models, self.datas, ctrl, strict=True):
                data.ctrl[:] = target
                mujoco.mj_step(model, data, nstep=self.substeps)
            return
        start = np.empty((self.n_worlds, self._nstate))
        for i, (model, data) in enumerate(zip(self.models, self.datas, strict=True)):
            mujoco.mj_getState(model, data, start[i], _STATE)
        controls = np.broadcast_to(ctrl[:, None, :], (self.n_worlds, self.substeps, self.nu))
        states, _ = rollout.rollout(
            self.models,
            self._thread_datas,
            start,
            np.ascontiguousarray(controls),
            initial_warmstart=np.stack([d.qacc_warmstart for d in self.datas]),
        )
        for model, data, state, target in zip(self.models, self.datas, states[:, -1], ctrl, strict=True):
            mujoco.mj_setState(model, data, state, _STATE)
            data.ctrl[:] = target
            mujoco.mj_forward(model, data)

    # ---------------------------------------------------------------- readout
    @property
    def qpos(self) -> Array:
        """``(N, nq)`` generalised positions (copy)."""
        return np.stack([d.qpos for d in self.datas])

    @property
    def qvel(self) -> Array:
        """``(N, nv)`` generalised velocities (copy)."""
        return np.stack([d.qvel for d in self.datas])

    def base_state(self, world: int) -> Array:
        """``(13,)`` base state of one world (see :meth:`base_states`)."""
        data = self.datas[self._check(world)]
        out = np.empty(13)
        out[0:7] = data.qpos[0:7]
        out[7:10] = data.qvel[0:3]
        out[10:13] = quat_to_matrix(data.qpos[3:7]) @ data.qvel[3:6]
        return out

    def base_states(self) -> Array:
        """``(N, 13)`` base states as :class:`~ogmp.oracles.BaseState` orders them: position,
        quaternion (w, x, y, z), linear and angular velocity, all in the world frame."""
        qpos, qvel = self.qpos, self.qvel
        out = np.empty((self.n_worlds, 13))
        out[:, 0:7] = qpos[:, 0:7]
        out[:, 7:10] = qvel[:, 0:3]  # a free joint's linear velocity is in the world frame
        out[:, 10:13] = quat_rotate(qpos[:, 3:7], qvel[:, 3:6])  # its angular velocity in the body frame
        return out
