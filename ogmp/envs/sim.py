"""Batched physics: ``N`` worlds of the biped scene stepped together at the control period.

Each world has its own :class:`mujoco.MjModel` (its own terrain; every model has the scene's size
signature). The physical state of all worlds lives in one array, ``state (N, nstate)`` (MuJoCo's
``mjSTATE_FULLPHYSICS``: time, qpos, qvel, ...). A control step holds the joint targets
``ctrl (N, nu)`` for ``substeps`` physics steps, with the PD law inside MuJoCo's position actuators,
through one call of a persistent :class:`mujoco.rollout.Rollout` (a thread pool of ``nthread``
threads, or the calling thread for ``nthread=0``); the step writes the final states and the sensor
data of every substep straight into arrays, so the hot path has no per-world Python loop at all.

What the tasks read after a step comes from those arrays:

* positions and velocities: :attr:`qpos`, :attr:`qvel`, :meth:`base_states`;
* the actuator forces at the current state, :meth:`actuator_forces` (the position-actuator law
  ``gain·ctrl + b0 + b1·length + b2·velocity`` clamped to the force range, as MuJoCo computes it);
* body contact, :meth:`body_contact`: the scene's contact sensors (a non-foot robot body touching
  the terrain) over the substeps of the last control period.

The per-world :class:`mujoco.MjData` (:attr:`datas`) are brought up to the state array on access
(``mj_setState`` + ``mj_forward``), so anything that needs MuJoCo's derived quantities (rendering,
contacts, tests) sees the current state. The constraint solver is warm-started at each control step
from the last substep's acceleration (a finite difference of the velocities). Stepping is
deterministic (bitwise) for any ``nthread``; the thread pool and ``nthread=0`` agree bitwise too.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from mujoco import rollout
from numpy.typing import ArrayLike, NDArray

from ogmp.envs import kernels
from ogmp.envs.scene import Scene

Array = NDArray[np.float64]

__all__ = ["BatchedSim"]

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CONTROL = int(mujoco.mjtState.mjSTATE_CTRL)


class BatchedSim:
    """``n_worlds`` copies of the biped scene.

    Parameters
    ----------
    n_worlds : int
        Number of worlds ``N``.
    scene : Scene, optional
        The scene (terrain boxes, physics step, contact sensors); default ``Scene()``.
    control_dt : float
        Control period [s]; must be a whole number of physics steps.
    nthread : int, optional
        Threads of the rollout pool; default the CPU count; 0 steps on the calling thread.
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
        self.timestep = timestep
        self.n_worlds = n_worlds
        self.nthread = (os.cpu_count() or 1) if nthread is None else int(nthread)
        if self.nthread < 0:
            raise ValueError(f"nthread: must be >= 0, got {nthread!r}")
        self.models = [self.scene.model() for _ in range(n_worlds)]
        self._datas = [mujoco.MjData(m) for m in self.models]
        self._thread_datas = [mujoco.MjData(self.models[0]) for _ in range(max(self.nthread, 1))]
        self._pool = rollout.Rollout(nthread=self.nthread)
        m0 = self.models[0]
        self.nu, self.nq, self.nv = m0.nu, m0.nq, m0.nv
        self._nstate = mujoco.mj_stateSize(m0, _STATE)
        self._key = m0.key("nominal").id
        #: (N, nstate) the physical state of every world (time, qpos, qvel, ...)
        self.state = np.zeros((n_worlds, self._nstate))
        #: (N, nu) the joint targets held in the last control step [rad]
        self.ctrl = np.zeros((n_worlds, self.nu))
        self._warmstart = np.zeros((n_worlds, self.nv))
        self._trajectory = np.zeros((n_worlds, self.substeps, self._nstate))
        self._controls = np.zeros((n_worlds, self.substeps, self.nu))
        #: (N, substeps, nsensordata) sensor data of every substep of the last control step
        self.sensordata = np.zeros((n_worlds, self.substeps, m0.nsensordata))
        self._stale = np.ones(n_worlds, dtype=bool)
        self._sensors_stale = np.zeros(n_worlds, dtype=bool)
        #: the columns of :attr:`state` holding qpos and qvel
        self.qpos_columns = slice(1, 1 + self.nq)
        self.qvel_columns = slice(1 + self.nq, 1 + self.nq + self.nv)
        self._touch = self.scene.touch_sensor_slice
        # the actuators' force law, per actuator (all worlds share the actuators)
        self._gain = m0.actuator_gainprm[:, 0].copy()
        self._bias = m0.actuator_biasprm[:, :3].copy()
        self._gear = m0.actuator_gear[:, 0].copy()
        joints = m0.actuator_trnid[:, 0]
        self._act_qpos = m0.jnt_qposadr[joints].copy()
        self._act_dof = m0.jnt_dofadr[joints].copy()
        self._ctrl_limited = m0.actuator_ctrllimited.astype(bool)
        self._ctrl_range = m0.actuator_ctrlrange.copy()
        self._force_limited = m0.actuator_forcelimited.astype(bool)
        self._force_range = m0.actuator_forcerange.copy()
        # the keyframe's state (time, qpos, qvel, ...), the start of every reset
        probe = self._datas[0]
        mujoco.mj_resetDataKeyframe(m0, probe, self._key)
        self._key_state = np.empty(self._nstate)
        mujoco.mj_getState(m0, probe, self._key_state, _STATE)
        for world in range(n_worlds):
            self.reset(world)

    # ----------------------------------------------------------------- worlds
    def set_terrain(self, world: int, boxes: ArrayLike, ground: float = 0.0) -> None:
        """Give ``world`` the terrain ``boxes (k, 6)`` and ground height (see :class:`Scene`)."""
        self.scene.set_terrain(self.models[self._check(world)], boxes, ground)
        self._stale[world] = True

    def reset(self, world: int, qpos: ArrayLike | None = None, qvel: ArrayLike | None = None) -> None:
        """Reset ``world`` to the nominal keyframe, or to ``qpos (nq,)`` / ``qvel (nv,)``.

        The joint targets become the joint positions (the robot holds its pose). Only the state array
        changes; the world's MjData and its sensors follow when they are read (:attr:`datas`,
        :meth:`body_contact` then reports contact at the reset state)."""
        world = self._check(world)
        qpos = None if qpos is None else self._check_vector("qpos", qpos, self.nq)
        qvel = None if qvel is None else self._check_vector("qvel", qvel, self.nv)
        if qpos is not None:
            quat = qpos[3:7]  # the free joint's orientation (w, x, y, z)
            scale = np.abs(quat).max()
            if not scale > 1e-9:
                raise ValueError(f"qpos[3:7]: the base quaternion must not be zero, got {quat.tolist()}")
            if abs(np.linalg.norm(quat / scale) * scale - 1.0) > 1e-12:  # MuJoCo expects a unit quaternion
                quat = quat / scale
                qpos = qpos.copy()
                qpos[3:7] = quat / np.sqrt(quat @ quat)
        self.state[world] = self._key_state
        if qpos is not None:
            self.state[world, self.qpos_columns] = qpos
        if qvel is not None:
            self.state[world, self.qvel_columns] = qvel
        self.ctrl[world] = self.state[world, self.qpos_columns][self._act_qpos]
        self._warmstart[world] = 0.0
        self._stale[world] = True
        self._sensors_stale[world] = True

    @staticmethod
    def _check_vector(name: str, value: ArrayLike, size: int) -> Array:
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected {size} numbers, got {value!r}") from None
        if array.shape != (size,):
            raise ValueError(f"{name}: expected shape ({size},), got {array.shape}")
        bad = np.flatnonzero(~np.isfinite(array))
        if len(bad):
            raise ValueError(f"{name}: must be finite, got {array[bad].tolist()} at index {bad.tolist()}")
        return array

    def _check(self, world: int) -> int:
        if not (isinstance(world, int | np.integer) and 0 <= world < self.n_worlds):
            raise ValueError(f"world: expected an index in [0, {self.n_worlds}), got {world!r}")
        return int(world)

    @property
    def datas(self) -> list[mujoco.MjData]:
        """The per-world :class:`mujoco.MjData`, brought up to the current state (``mj_forward``)."""
        for world in np.flatnonzero(self._stale):
            self._sync(int(world))
        return self._datas

    def data(self, world: int) -> mujoco.MjData:
        """World ``world``'s :class:`mujoco.MjData` at the current state."""
        if self._stale[self._check(world)]:
            self._sync(world)
        return self._datas[world]

    def _sync(self, world: int) -> None:
        model, data = self.models[world], self._datas[world]
        mujoco.mj_setState(model, data, self.state[world], _STATE)
        data.ctrl[:] = self.ctrl[world]
        data.qacc_warmstart[:] = self._warmstart[world]
        mujoco.mj_forward(model, data)
        self._stale[world] = False
        if self._sensors_stale[world]:  # a reset world: its sensors at the reset state
            self.sensordata[world] = data.sensordata
            self._sensors_stale[world] = False

    def copy_world(self, source: BatchedSim, world: int, targets: ArrayLike) -> None:
        """Give worlds ``targets`` of this batch the physical state of ``source``'s ``world``: its state
        array, held joint targets, solver warm start and last sensor data (the terrain is the caller's:
        :meth:`set_terrain`). Stepping the copies then reproduces the source bitwise."""
        world = source._check(world)
        rows = np.atleast_1d(np.asarray(targets, dtype=np.int64))
        if rows.size and (rows.min() < 0 or rows.max() >= self.n_worlds):
            raise ValueError(f"targets: world indices must lie in [0, {self.n_worlds}), got {rows.tolist()}")
        if source.state.shape[1] != self.state.shape[1] or source.substeps != self.substeps:
            raise ValueError("source: a batch of another scene or control period cannot be copied from")
        self.state[rows] = source.state[world]
        self.ctrl[rows] = source.ctrl[world]
        self._warmstart[rows] = source._warmstart[world]
        self.sensordata[rows] = source.sensordata[world]
        self._stale[rows] = True
        self._sensors_stale[rows] = source._sensors_stale[world]

    # ------------------------------------------------------------------- step
    def step(self, ctrl: ArrayLike) -> None:
        """Hold joint targets ``ctrl (N, nu)`` [rad] for one control period in every world."""
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (self.n_worlds, self.nu):
            raise ValueError(f"ctrl: expected shape ({self.n_worlds}, {self.nu}), got {ctrl.shape}")
        if not np.all(np.isfinite(ctrl)):
            raise ValueError("ctrl: joint targets must be finite")
        self.ctrl[:] = ctrl
        self._controls[:] = ctrl[:, None, :]
        self._pool.rollout(
            self.models,
            self._thread_datas,
            self.state,
            self._controls,
            control_spec=_CONTROL,
            skip_checks=True,  # shapes and types are fixed here; outputs are written in place
            nstep=self.substeps,
            initial_warmstart=self._warmstart,
            state=self._trajectory,
            sensordata=self.sensordata,
        )
        last = self._trajectory[:, -1]
        before = self._trajectory[:, -2] if self.substeps > 1 else self.state
        # warm start of the next step: the last substep's acceleration, from the velocity change
        np.subtract(last[:, self.qvel_columns], before[:, self.qvel_columns], out=self._warmstart)
        self._warmstart *= 1.0 / self.timestep
        self.state[:] = last
        self._stale[:] = True
        self._sensors_stale[:] = False

    # ---------------------------------------------------------------- readout
    @property
    def qpos(self) -> Array:
        """``(N, nq)`` generalised positions (copy)."""
        return self.state[:, self.qpos_columns].copy()

    @property
    def qvel(self) -> Array:
        """``(N, nv)`` generalised velocities (copy)."""
        return self.state[:, self.qvel_columns].copy()

    def actuator_forces(self) -> Array:
        """``(N, nu)`` actuator forces [N·m] at the current state and joint targets: MuJoCo's position
        actuator law ``gain·ctrl + b0 + b1·length + b2·velocity`` (length = gear·q), the targets and
        forces clamped to their ranges where the actuator is limited."""
        ctrl = self.ctrl
        if self._ctrl_limited.any():
            ctrl = np.where(self._ctrl_limited, np.clip(ctrl, self._ctrl_range[:, 0], self._ctrl_range[:, 1]), ctrl)
        q = self.state[:, self.qpos_columns][:, self._act_qpos]
        qd = self.state[:, self.qvel_columns][:, self._act_dof]
        force = self._gain * ctrl + self._bias[:, 0] + self._bias[:, 1] * (self._gear * q)
        force += self._bias[:, 2] * (self._gear * qd)
        if self._force_limited.any():
            clipped = np.clip(force, self._force_range[:, 0], self._force_range[:, 1])
            force = np.where(self._force_limited, clipped, force)
        return force

    def body_contact(self) -> NDArray[np.bool_]:
        """``(N,)`` whether a robot body other than the feet touched the terrain during the last control
        period (at any of its substeps' states; after a reset: at the reset state)."""
        for world in np.flatnonzero(self._sensors_stale):
            self._sync(int(world))
        return (self.sensordata[:, :, self._touch] > 0).any(axis=(1, 2))

    def angular_momentum(self) -> Array:
        """``(N, 3)`` whole-body angular momentum [N·m·s] about each robot's centre of mass, world frame, at
        the current state (the scene's subtree sensor as the last physics substep read it, i.e. at the state
        one substep before the current one; after a reset: at the reset state)."""
        for world in np.flatnonzero(self._sensors_stale):
            self._sync(int(world))
        return self.sensordata[:, -1, self.scene.angular_momentum_slice].copy()

    def feet_on_ground(self, world: int) -> bool:
        """Whether a foot geom of world ``world``'s robot touches the terrain at the current state."""
        data = self.data(world)
        feet = self.scene.foot_geom_ids
        return any(data.contact.geom1[c] in feet or data.contact.geom2[c] in feet for c in range(data.ncon))

    def base_state(self, world: int) -> Array:
        """``(13,)`` base state of one world (see :meth:`base_states`)."""
        return kernels.base_readout(self.state, np.array([self._check(world)]), self.nq)[0][0]

    def base_states(self) -> Array:
        """``(N, 13)`` base states as :class:`~ogmp.oracles.BaseState` orders them: position, unit
        quaternion (w, x, y, z), linear and angular velocity, all in the world frame (MuJoCo's free joint
        has its angular velocity in the body frame; it is rotated here)."""
        return kernels.base_readout(self.state, np.arange(self.n_worlds), self.nq)[0]
