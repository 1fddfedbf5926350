"""The batched task core shared by the single and the vector environments (paper Sec. III-A, III-B.2).

``TaskCore`` runs ``N`` worlds of one task (parkour or dive) with the oracle in the loop: every world
keeps its task variant (a track, or a platform height and flip direction), its current oracle
reference and the env step at which it was queried; the reference is indexed by env time exactly
(sample ``j`` of a reference queried at step ``k0`` is compared with the state after step ``k0 + j``).
Observation, reward and termination are computed here once for all worlds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ogmp.envs.scene import Scene, platform_boxes, track_boxes
from ogmp.envs.sim import BatchedSim
from ogmp.oracles import MODES, TASK_MODES, Reference, Track, make_oracle, select_mode
from ogmp.oracles.plan import FLIP_VECTORS
from ogmp.rotations import quat_conjugate, quat_multiply, quat_to_matrix, rotvec_from_quat

Array = NDArray[np.float64]

__all__ = ["OBSERVATION_PARTS", "TaskConfig", "TaskCore"]

#: observation parts: proprioception is always there; the rest can be chosen (paper Table II)
OBSERVATION_PARTS = ("clock", "mode", "heightmap")


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines a task environment. Defaults: the paper's training settings.

    ``task`` parkour or dive; ``oracle`` a :func:`~ogmp.oracles.make_oracle` name; ``horizon`` Δt in
    control steps; ``episode_steps`` the time limit; ``rho`` the exploration bound [m] on
    ``‖x − x_ref‖_W`` with diagonal ``weights`` over (x, y, z); ``observations`` a subset of
    :data:`OBSERVATION_PARTS`; ``kp``, ``kv`` the joint PD gains [N·m/rad, N·m·s/rad]; ``test``
    switches to the paper's test environment (only a fall, terrain-relative base height below
    ``fall_height``, or the time limit ends an episode). ``track_options`` are passed to
    :meth:`Track.random` (element length, height and depth ranges); ``encoder`` is the path of a
    :func:`~ogmp.encoder.save_encoder` file whose latent becomes the mode command (else the documented
    one-hot + parameters encoding).
    """

    task: str = "dive"
    oracle: str = "prev"
    oracle_options: dict[str, Any] = field(default_factory=dict)
    control_dt: float = 0.03
    timestep: float = 0.002
    horizon: int = 30
    episode_steps: int = 100
    rho: float = 0.1
    weights: tuple[float, float, float] = (0.0, 0.0, 1.0)
    observations: tuple[str, ...] = ("clock", "mode")
    heightmap_samples: int = 13
    heightmap_length: float = 0.48
    kp: float = 200.0
    kv: float = 4.0
    track_length: float = 3.0
    track_options: dict[str, Any] = field(default_factory=dict)
    encoder: str | None = None
    pace_speed: float = 1.0
    platform_heights: tuple[float, float] = (1.0, 1.75)
    platform_edge: float = 0.15
    fall_height: float = 0.3
    test: bool = False

    def __post_init__(self) -> None:
        if self.task not in TASK_MODES:
            raise ValueError(f"task: unknown task {self.task!r}; expected one of {sorted(TASK_MODES)}")
        unknown = set(self.observations) - set(OBSERVATION_PARTS)
        if unknown:
            raise ValueError(f"observations: unknown part(s) {sorted(unknown)}; choose from {OBSERVATION_PARTS}")
        for name in ("horizon", "episode_steps", "heightmap_samples"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {getattr(self, name)!r}")
        for name in ("rho", "kp", "kv", "control_dt", "timestep", "track_length", "fall_height"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name}: must be a positive number, got {getattr(self, name)!r}")

    @classmethod
    def parkour(cls, **overrides: Any) -> TaskConfig:
        """Parkour training defaults (paper's code: ρ 0.3 on x, 200-step episodes, 3 m tracks)."""
        base = {
            "task": "parkour",
            "episode_steps": 200,
            "rho": 0.3,
            "weights": (1.0, 0.0, 0.0),
            "observations": ("clock", "mode", "heightmap"),
        }
        return cls(**{**base, **overrides})

    @classmethod
    def dive(cls, **overrides: Any) -> TaskConfig:
        """Dive training defaults (ρ 0.1 on z, 100-step episodes)."""
        return cls(**overrides)

    def as_test(self) -> TaskConfig:
        """The paper's test environment: 10 m tracks, 400 parkour / 150 dive steps, falls only."""
        steps = 400 if self.task == "parkour" else 150
        return replace(self, test=True, episode_steps=steps, track_length=10.0)


@dataclass
class _World:
    rng: np.random.Generator
    track: Track | None = None
    height: float = 0.0
    direction: str = "front"
    step: int = 0
    ref: Reference | None = None
    ref_start: int = 0
    start_x: float = 0.0
    command: tuple[str, dict[str, Any]] | None = None
    mode_code: Array | None = None
    latent: Array | None = None


class TaskCore:
    """``n_worlds`` worlds of one task with the oracle in the loop (see the module docstring)."""

    def __init__(self, config: TaskConfig, n_worlds: int = 1, *, nthread: int | None = None) -> None:
        self.config = config
        scene = Scene(max_boxes=64 if config.task == "parkour" else 2, timestep=config.timestep)
        model = scene.template
        model.actuator_gainprm[:, 0] = config.kp
        model.actuator_biasprm[:, 1] = -config.kp
        model.actuator_biasprm[:, 2] = -config.kv
        self.sim = BatchedSim(n_worlds, scene, control_dt=config.control_dt, nthread=nthread)
        self.n_worlds = n_worlds
        self.oracle = make_oracle(config.oracle, dt=config.control_dt, horizon=config.horizon, **config.oracle_options)
        self.robot = self.oracle.robot
        self.modes = TASK_MODES[config.task]
        self.worlds = [_World(np.random.default_rng()) for _ in range(n_worlds)]
        m0 = self.sim.models[0]
        self._foot_geom_ids = np.array(
            [mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("L_foot", "R_foot")]
        )
        self.nominal_q = m0.key("nominal").qpos.copy()
        self.encoder = None
        if config.encoder is not None:
            from ogmp.encoder import load_encoder

            self.encoder = load_encoder(config.encoder)
        self.obs_size = 31 + 2 * ("clock" in config.observations) + self._mode_size() * ("mode" in config.observations)
        self.obs_size += config.heightmap_samples * ("heightmap" in config.observations)

    def _mode_size(self) -> int:
        return self.encoder.model.latent if self.encoder is not None else len(self.modes) + 2

    # ------------------------------------------------------------------ reset
    def reset_world(self, i: int, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Draw world ``i``'s task variant (or take it from ``options``), place the robot, query the oracle.

        ``options``: ``track`` (a :class:`Track`, parkour), ``height`` and ``direction`` (dive),
        ``qpos`` / ``qvel`` (the initial state), ``mode`` and ``params`` (command this mode at every
        re-plan instead of the task's mode sequence, as the analyses do), ``latent`` (a fixed mode command
``(mode_size,)`` given to the policy instead of the encoded reference: the latent-space analyses).
        """
        options = dict(options or {})
        world = self.worlds[i]
        if seed is not None:
            world.rng = np.random.default_rng(seed)
        cfg = self.config
        qpos = self.nominal_q.copy()
        if cfg.task == "parkour":
            world.track = options.get("track") or Track.random(world.rng, cfg.track_length, **cfg.track_options)
            self.sim.set_terrain(i, *track_boxes(world.track))
            qpos[0] = world.track.x0
        else:
            low, high = cfg.platform_heights
            world.height = float(options.get("height", world.rng.uniform(low, high)))
            world.direction = str(options.get("direction", world.rng.choice(list(FLIP_VECTORS))))
            if world.direction not in FLIP_VECTORS:
                raise ValueError(f"direction: {world.direction!r} is not one of {list(FLIP_VECTORS)}")
            self.sim.set_terrain(
                i, *platform_boxes(world.height, edge=cfg.platform_edge, direction=FLIP_VECTORS[world.direction])
            )
            qpos[2] += world.height
        qpos = options.get("qpos", qpos)
        self.sim.reset(i, qpos=qpos, qvel=options.get("qvel"))
        world.step = 0
        world.start_x = float(self.sim.datas[i].qpos[0])
        world.ref = None
        world.command = (str(options["mode"]), dict(options.get("params") or {})) if "mode" in options else None
        world.latent = None
        if options.get("latent") is not None:
            latent = np.asarray(options["latent"], dtype=float)
            if latent.shape != (self._mode_size(),) or not np.all(np.isfinite(latent)):
                raise ValueError(
                    f"latent: expected {self._mode_size()} finite values (the mode command), got {options['latent']!r}"
                )
            world.latent = latent
        self._replan(i)

    def _terrain_height(self, i: int, x: Array, y: Array | None = None) -> Array:
        """Terrain height [m] under world ``i``'s points ``x`` (and ``y``, for the dive platform)."""
        world = self.worlds[i]
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if world.track is not None:
            return world.track.height_at(x)
        y = np.zeros_like(x) if y is None else np.atleast_1d(np.asarray(y, dtype=float))
        d = np.array(FLIP_VECTORS[world.direction])
        along = x * d[0] + y * d[1]  # distance ahead along the flip direction
        return np.where(along <= self.config.platform_edge, world.height, 0.0)

    def _replan(self, i: int) -> None:
        world = self.worlds[i]
        state = self.sim.base_state(i)
        if world.command is not None:
            ref = self.oracle.query(state, world.command[0], world.command[1], terrain=world.track)
        elif self.config.task == "parkour":
            com_x = state[0] + self.robot.com_offset_base[0]
            mode, params = select_mode(
                world.track,
                com_x,
                pace_speed=self.config.pace_speed,
                horizon_time=self.config.horizon * self.config.control_dt,
            )
            ref = self.oracle.query(state, mode, params, terrain=world.track)
        elif world.ref is None:
            ref = self.oracle.query(state, "flip", {"direction": world.direction, "h": world.height})
        else:
            ref = self.oracle.query(state, "settle", {})
        world.ref, world.ref_start = ref, world.step
        if world.latent is not None:
            world.mode_code = world.latent
        else:
            world.mode_code = self.encoder.encode(ref) if self.encoder is not None else self.mode_encoding(ref)

    # ------------------------------------------------------------------- step
    def step(self, actions: Array) -> tuple[Array, Array, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Apply joint targets ``actions (N, 10)`` [rad] for one control period in every world.

        Returns observations, rewards, terminated, truncated and an info dict of ``(N,)`` arrays (the
        reward terms and errors, ``displacement``, ``mode`` and ``params`` per world, and the reference
        sample compared with: ``ref_position (N, 3)``, ``ref_quaternion (N, 4)``); finished worlds are
        *not* reset here (the caller decides).
        """
        self.sim.step(actions)
        for world in self.worlds:
            world.step += 1
        rewards, terms = self.reward(actions)
        terminated = self.terminated(rewards, terms)
        truncated = np.array([w.step >= self.config.episode_steps for w in self.worlds]) & ~terminated
        info: dict[str, Any] = dict(terms)
        info["displacement"] = np.array([d.qpos[0] for d in self.sim.datas]) - np.array(
            [w.start_x for w in self.worlds]
        )
        info["mode"] = [w.ref.mode.mode for w in self.worlds]
        info["params"] = [dict(w.ref.mode.params) for w in self.worlds]
        # a flip has landed when the robot stands upright (tilt < 30°) on the ground below the platform
        heights = terms["base_height"]
        off_platform = np.isclose(self.sim.qpos[:, 2] - heights, 0.0, atol=1e-9)  # the terrain under it is the ground
        upright = np.array([1 - 2 * (d.qpos[4] ** 2 + d.qpos[5] ** 2) for d in self.sim.datas]) > np.cos(np.radians(30))
        info["landed"] = off_platform & upright & (heights > self.config.fall_height)
        info["ref_position"] = self._last_ref[0]
        info["ref_quaternion"] = self._last_ref[1]
        # a new reference once the current one is used up (parkour every Δt; dive: flip, then settle)
        for i, world in enumerate(self.worlds):
            if world.step - world.ref_start >= world.ref.horizon and not (terminated[i] or truncated[i]):
                self._replan(i)
        return self.observations(), rewards, terminated, truncated, info

    def _ref_sample(self, i: int) -> int:
        world = self.worlds[i]
        return min(world.step - world.ref_start, world.ref.horizon)

    # ----------------------------------------------------------------- reward
    def reward(self, actions: Array) -> tuple[Array, dict[str, Array]]:
        """Paper Eq. 11 (code weights): 0.475 e^{-5 e_o} + 0.475 e^{-5 e_p} + 0.05 e^{-0.01 ‖τ‖} − 0.3 ·
        [a non-foot body touches the ground]; maximum 1."""
        states = self.sim.base_states()
        samples = [(w.ref, self._ref_sample(i)) for i, w in enumerate(self.worlds)]
        ref_pos = np.array([ref.position[j] for ref, j in samples])
        ref_quat = np.array([ref.quaternion[j] for ref, j in samples])
        self._last_ref = (ref_pos, ref_quat)
        dx = states[:, 0:3] - ref_pos
        e_p = np.sqrt(np.einsum("ij,ij->i", dx, dx))
        e_o = np.linalg.norm(rotvec_from_quat(quat_multiply(quat_conjugate(ref_quat), states[:, 3:7])), axis=1)
        torque = np.array([np.sqrt(d.actuator_force @ d.actuator_force) for d in self.sim.datas])
        contact = np.array([self._body_contact(m, d) for m, d in zip(self.sim.models, self.sim.datas, strict=True)])
        terms = {
            "orientation": 0.475 * np.exp(-5.0 * e_o),
            "position": 0.475 * np.exp(-5.0 * e_p),
            "torque": 0.05 * np.exp(-0.01 * torque),
            "contact": -0.3 * contact,
            "orientation_error": e_o,
            "position_error": e_p,
            "weighted_error": np.sqrt(dx**2 @ np.asarray(self.config.weights)),
            "base_height": self.base_height(),
        }
        reward = terms["orientation"] + terms["position"] + terms["torque"] + terms["contact"]
        return reward, terms

    def _body_contact(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        """1 if a robot geom other than a foot touches the terrain (a world-body geom), else 0."""
        if data.ncon == 0:
            return 0.0
        pairs = data.contact.geom[: data.ncon]
        on_terrain = model.geom_bodyid[pairs] == 0  # (ncon, 2)
        robot = np.where(on_terrain[:, 0], pairs[:, 1], pairs[:, 0])[on_terrain.any(axis=1)]
        feet = self._foot_geom_ids
        return float(((robot != feet[0]) & (robot != feet[1])).any())

    def terminated(self, rewards: Array, terms: dict[str, Array]) -> NDArray[np.bool_]:
        """Eq. 12 in training: reward < 0.5 or ‖x − x_ref‖_W > ρ; in the test environment a fall only."""
        if self.config.test:
            return terms["base_height"] < self.config.fall_height
        return (rewards < 0.5) | (terms["weighted_error"] > self.config.rho)

    def base_height(self) -> Array:
        """Base height above the terrain under it ``(N,)`` [m]."""
        pos = self.sim.qpos[:, 0:3]
        return np.array(
            [pos[i, 2] - float(self._terrain_height(i, pos[i, 0], pos[i, 1])[0]) for i in range(self.n_worlds)]
        )

    # ------------------------------------------------------------ observation
    def observations(self, worlds: NDArray[np.int64] | None = None) -> NDArray[np.float32]:
        """``(n, obs_size)`` for ``worlds`` (default all): base height above terrain (1), quaternion (4),
        joint positions (10), base linear (3) and angular (3) velocity in the body frame, joint
        velocities (10); then, as configured, the clock (sin, cos of 2π·phase), the mode command, the
        height map ahead."""
        cfg = self.config
        idx = np.arange(self.n_worlds) if worlds is None else np.asarray(worlds, dtype=int)
        qpos = np.stack([self.sim.datas[i].qpos for i in idx])
        qvel = np.stack([self.sim.datas[i].qvel for i in idx])
        R = quat_to_matrix(qpos[:, 3:7])
        use_map = "heightmap" in cfg.observations
        ahead = np.linspace(0.0, cfg.heightmap_length, cfg.heightmap_samples) if use_map else np.zeros(0)
        ground = np.empty(len(idx))
        maps = np.empty((len(idx), len(ahead)))
        for k, i in enumerate(idx):  # one terrain lookup per world: under the base, then ahead
            h = self._terrain_height(i, np.r_[qpos[k, 0], qpos[k, 0] + ahead], np.full(len(ahead) + 1, qpos[k, 1]))
            ground[k], maps[k] = h[0], h[1:] - h[0]
        parts = [
            (qpos[:, 2] - ground)[:, None],
            qpos[:, 3:7],
            qpos[:, 7:17],
            np.einsum("nji,nj->ni", R, qvel[:, 0:3]),  # Rᵀ v: world to body
            qvel[:, 3:6],  # MuJoCo's free-joint angular velocity is already in the body frame
            qvel[:, 6:16],
        ]
        if "clock" in cfg.observations:
            phase = np.array([self.worlds[i].ref.phase[self._ref_sample(i)] for i in idx])
            parts.append(np.stack([np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], axis=1))
        if "mode" in cfg.observations:
            parts.append(np.stack([self.worlds[i].mode_code for i in idx]))
        if use_map:
            parts.append(maps)
        return np.concatenate(parts, axis=1).astype(np.float32)

    def mode_encoding(self, ref: Reference) -> Array:
        """The mode command without an encoder: one-hot of the task's modes (all zero for a commanded
        mode of another task), then the mode's parameters scaled to [−1, 1] over their training domains
        (a discrete one by its index), zero-padded to 2."""
        out = np.zeros(self._mode_size())
        if ref.mode.mode in self.modes:
            out[self.modes.index(ref.mode.mode)] = 1.0
        for k, spec in enumerate(MODES[ref.mode.mode].params[:2]):
            value = ref.mode.params[spec.name]
            if spec.is_discrete:
                out[len(self.modes) + k] = spec.choices.index(value) / max(len(spec.choices) - 1, 1) * 2 - 1
            else:
                out[len(self.modes) + k] = (2 * (float(value) - spec.low) / (spec.high - spec.low)) - 1
        return out
