"""The batched task core shared by the single and the vector environments (paper Sec. III-A, III-B.2).

``TaskCore`` runs ``N`` worlds of one task (parkour or dive) with the oracle in the loop: every world
keeps its task variant (a track, or a platform height and flip direction), its current oracle
reference and the env step at which it was queried; the reference is indexed by env time exactly
(sample ``j`` of a reference queried at step ``k0`` is compared with the state after step ``k0 + j``).
Observation, reward and termination are computed here once for all worlds, over arrays (no per-world
Python in a step except for the worlds that re-plan or reset).
"""

from __future__ import annotations

import copy
import difflib
import inspect
import math
import pathlib
from dataclasses import dataclass, field, fields, replace
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ogmp.envs import kernels
from ogmp.envs.prior import MODE_SIZE_PARAMS, TASK_TRIGGERS, OpenLoopPrior
from ogmp.envs.scene import Scene
from ogmp.envs.sim import BatchedSim
from ogmp.models import RobotModel
from ogmp.models.limits import force_profile
from ogmp.oracles import FLIP_VECTORS, MODES, ModeTiming, Reference, Track, make_oracle
from ogmp.rotations import (
    heading_yaw,
    quat_conjugate,
    quat_from_rotvec,
    quat_from_yaw,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
    rotation_about,
    rotvec_from_quat,
)
from ogmp.tasks import get_task, task_names
from ogmp.tasks.dive import platform_bin_grid

Array = NDArray[np.float64]

__all__ = [
    "ACTION_OFFSETS",
    "DIRECTION_CODES",
    "LANDING_POSES",
    "OBSERVATION_PARTS",
    "TaskConfig",
    "TaskCore",
    "discrete_code",
    "observation_layout",
    "proprioception_size",
]

#: observation parts: proprioception is always there; the rest can be chosen (paper Table II)
OBSERVATION_PARTS = ("clock", "mode", "heightmap")
#: how an action becomes the joint targets (see :class:`TaskConfig`): as they are, or added to the reference's leg pose
ACTION_OFFSETS = ("none", "reference")
#: the leg pose of the action offset's landings (TaskConfig.landing_pose)
LANDING_POSES = ("stance", "straight")
#: samples over which a straight landing pose eases into the stance pose after its hold
LANDING_BLEND = 10
#: flight samples before a touchdown that take the touchdown's leg pose (the legs reach for the ground)
LANDING_REACH = 4
#: how the mode command codes a flip's direction (TaskConfig.direction_code)
DIRECTION_CODES = ("index", "vector")
#: the leg pose of the action offset in flight (TaskConfig.flight_pose)
FLIGHT_POSES = ("nominal", "tuck")
#: flight_pose "tuck": the joint targets [rad] by joint-name suffix (both legs; the others at 0): thighs up,
#: knees folded. On the packaged biped it cuts the composite inertia about the CoM from 0.366 / 0.334 to
#: 0.230 / 0.199 kg·m² about x / y (roll / pitch: the lateral and the front/back flips), so the same
#: take-off angular momentum turns the body 1.6-1.7 times as fast while tucked
TUCK_POSE = {"hip_pitch": 1.2, "knee": -2.2}
#: flight_pose "tuck": the tuck ends this many samples before the reach window (the legs unfold first)
TUCK_RELEASE = 2
#: TaskConfig.platform_height_step: the most grid steps it may put on the platform heights' range
MAX_PLATFORM_GRID = 10_000
#: the keys ``reset(options=...)`` understands for every task (see :meth:`TaskCore.reset_world`); each task
#: adds those that choose its variant (:attr:`ogmp.tasks.Task.reset_options`)
RESET_OPTIONS = ("qpos", "qvel", "mode", "params", "latent", "reference_sample", "momentum_scale", "record")


def _finite_real(value: Any) -> bool:
    """Whether ``value`` is a finite real number (an int, float or NumPy number; not a bool)."""
    return isinstance(value, int | float | np.number) and not isinstance(value, bool) and math.isfinite(value)


def _number_pair(value: Any) -> tuple[float, float] | None:
    """``value`` as ``(low, high)`` floats if it is a list or tuple of two finite real numbers (no bools), else
    None: the shape check of TaskConfig's range fields, each of which then checks its own bounds."""
    pair = tuple(value) if isinstance(value, list | tuple) else ()
    real = all(_finite_real(v) for v in pair)
    return (float(pair[0]), float(pair[1])) if len(pair) == 2 and real else None


def discrete_code(index: int, n_choices: int) -> float:
    """The mode command's code of a discrete parameter's ``index``-th of ``n_choices`` choices: spread
    evenly over [−1, 1]."""
    return index / max(n_choices - 1, 1) * 2 - 1


def proprioception_size(n_joints: int) -> int:
    """The proprioceptive part's size: base height, quaternion, joints, base velocities, joint velocities."""
    return 1 + 4 + n_joints + 3 + 3 + n_joints


def observation_layout(config: TaskConfig, n_joints: int, mode_size: int) -> list[tuple[str, slice]]:
    """The observation vector's parts in order, as ``(name, slice)``: proprioception (base height above the
    terrain 1, orientation quaternion 4, joint positions ``n_joints``, base linear and angular velocity in
    the body frame 3 + 3, joint velocities ``n_joints``), then the configured ``clock`` (2), ``mode``
    (``mode_size``) and ``heightmap`` (``heightmap_samples``) parts, then, with ``config.history`` = H > 0,
    ``history``: the proprioception and the joint targets (``n_joints``) of each of the H previous control
    steps, newest first (``H · (proprioception + n_joints)``)."""
    sizes = [
        ("base_height", 1),
        ("orientation", 4),
        ("joint_positions", n_joints),
        ("base_linear_velocity", 3),
        ("base_angular_velocity", 3),
        ("joint_velocities", n_joints),
    ]
    optional = {"clock": 2, "mode": mode_size, "heightmap": config.heightmap_samples}
    sizes += [(name, optional[name]) for name in OBSERVATION_PARTS if name in config.observations]
    if config.history:
        sizes.append(("history", config.history * (proprioception_size(n_joints) + n_joints)))
    layout, start = [], 0
    for name, size in sizes:
        layout.append((name, slice(start, start + size)))
        start += size
    return layout


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines a task environment. Defaults: the paper's training settings.

    ``task`` parkour or dive; ``oracle`` a :func:`~ogmp.oracles.make_oracle` name; ``horizon`` Δt in
    control steps; ``episode_steps`` the time limit; ``rho`` the exploration bound [m] on ``‖x − x_ref‖_W`` with
    diagonal ``weights`` over (x, y, z); ``observations`` a subset of :data:`OBSERVATION_PARTS`; ``kp``, ``kv``
    the joint PD gains [N·m/rad, N·m·s/rad]; ``test`` switches to the paper's test environment (only a fall, the
    base less than ``fall_height`` above the terrain, a parkour gap's floor counted at its rims, or the time
    limit ends an episode). ``track_options`` are passed to :meth:`Track.random` (element length, height and
    depth ranges); ``training_track_options`` change them for the training env only and ``pace_speeds`` ``(low,
    high)`` draws each training episode's commanded pace speed [m/s] (a curriculum: e.g. flat tracks at 0-1 m/s
    first; the test env keeps the paper's tracks at ``pace_speed``); ``encoder`` is the path of a
    :func:`~ogmp.encoder.save_encoder` file whose latent becomes the mode command (else the documented one-hot +
    parameters encoding). ``robot_file`` is the robot's MJCF for the simulation and the oracle's model (default:
    the packaged biped; another file must have its joints, actuators, feet and ``nominal`` keyframe, as a
    symmetrised variant does).

    ``history`` H appends the proprioception and joint targets of the H previous control steps to the
    observation (0: none, the paper's). Reference state initialisation (training env only; the test env
    always starts at the task's true start): ``rsi_fraction`` of the episodes start at a sample of the
    task's oracle reference drawn uniformly over its first ``rsi_steps`` control steps (``None``: over the
    first reference, a dive's whole flip), the reference chain continuing from there (see
    :meth:`TaskCore.reset_world`). 0 is the paper's. ``rsi_window`` ``(low, high)`` narrows the draw to
    that part of the span (fractions of it; ``(0, 1)`` the whole): ``(0.7, 1.0)`` starts a dive's
    episodes in the last flight samples and the landing, where a flip is lost, so that the landing is
    learnt before the take-off that leads to it. ``rsi_reuse`` R > 0: an RSI episode may start on the
    variant and first reference of its world's last freshly drawn episode, up to R times in a row, instead
    of drawing a variant and querying the oracle again (the true start, hence the reference, is the same:
    the reset then costs no query; the RSI coin is then flipped before the variant is drawn, so the draws
    differ from R = 0's). 0 (the default) queries at every reset.
    ``rsi_momentum_scale`` ``(low, high)``: an RSI start's base angular velocity and its CoM's horizontal
    velocity are scaled by a factor drawn uniformly from it (the fall's vertical velocity kept); a start in
    flight is turned back towards the orientation of its reference's next touchdown by the same factor.
    0: the start drops straight down to the touchdown, upright and without spin; ``(1, 1)`` (the default)
    is the reference's state. So a dive's landing can be learnt from easy drops up to the flip's own (the
    reference itself, and its planned landing feet, stay the flip's).

    ``transition_grace`` ``(before, after)`` [control steps]: within that window around every planned
    contact change of the reference (a take-off, a touchdown), Eq. 12's reward and ρ rules do not end a
    training episode; only a fall (base less than ``fall_height`` above the terrain) does. ``(0, 0)`` is
    the paper's. (A flip's reference spins up to about 9 rad/s in the last 0.1 s of its stance and stops
    the spin within 0.09 s of touchdown: with the paper's rule a policy that lags either ends its training
    episode there, within 1-3 steps.)

    ``action_offset``: ``"none"`` (the paper's) applies the action as the joint targets; ``"reference"``
    adds it to the reference's leg pose (:meth:`TaskCore.reference_joints`: in planned contact, each leg
    reaching from its hip at the sample's base pose to its planned foot point, soles level; in flight the
    nominal pose, the legs reaching for the touchdown in its last 4 samples), so a zero action already
    pushes along the plan's path and turns the trunk on the hips, and the policy learns the correction.
    ``action_lead`` takes that pose ``action_lead`` samples further along the reference (the PD joints lag
    their targets: with 2, the zero action's take-off lags the reference's trunk by 0.08-0.32 rad instead
    of 0.2-0.5).

    ``landing_pose``: the leg pose of that offset around a touchdown. ``"stance"`` reaches for the
    touchdown's stance pose (a crouch that follows the planned landing stroke); ``"straight"`` aims
    straight legs (the force profile's straightest) at the touchdown points from 4 samples before the
    touchdown, holds them ``landing_hold`` samples into the landing and eases into the stance pose over
    the next :data:`LANDING_BLEND`. Dropped upright at 3.5-5 m/s, the packaged biped holding straight
    legs stops with its base at 0.63-0.65 m; holding the take-off's pose (0.15 m over standing) its base
    sinks to 0.19-0.53 m, holding 0.10 m to 0.10-0.38 m (``examples/landing_drop.py``): a dive's landing
    at 4-6 m/s is stopped by straight legs and the contact, not by the knees' 50 N·m.
    ``flight_pose``: the offset's leg pose in flight before the reach for a touchdown: ``"nominal"`` (the
    default) or ``"tuck"`` (:data:`TUCK_POSE`, from the sample after the take-off to :data:`TUCK_RELEASE`
    samples before the reach window, where the legs unfold): the body turns faster on the same take-off
    momentum.

    ``action_prior``: the path of an open-loop prior (:class:`~ogmp.envs.prior.OpenLoopPrior`: a dive's
    joint-target offsets per direction and platform height from the true start, or parkour's per hop mode
    and its height change or gap length from the first step of each reference of that mode), added to the action
    on top of ``action_offset``, so that a zero action replays the prior (a direction it does not hold
    gets none); ``None`` (the paper's) adds none. With ``prior_exclusive`` the prior drives alone while it
    runs (its ``span`` control steps from the true start: the policy's action is taken as 0 there, and
    the observation's action history records the 0), and the policy from then on: an open-loop take-off
    (e.g. searched by ``objective="takeoff"``, :mod:`ogmp.train.open_loop`) with a learnt flight and landing.

    ``end_on_platform`` (dive, training env only): an episode whose flip reference is used up with the
    base still over the platform ends there (``False``, the paper's: Eq. 12 alone; with a long
    ``transition_grace`` after the take-off a robot that never jumped would otherwise go on to a settle
    re-planned where it stands, and earn it).

    ``rsi_states`` (dive and parkour, training env only): the path of recorded robot states (an ``.npz`` of
    :func:`ogmp.train.open_loop.record_states`: per record the platform ``height`` and ``direction``, the
    control ``step`` since the true start, MuJoCo's ``qpos`` and ``qvel`` and the ``turn`` made so far). An
    RSI episode (``rsi_fraction``) then starts at a record drawn uniformly, on its variant: the whole robot
    in that state, the reference (and an ``action_prior``) continuing from that step, so that a landing is
    practised from the states a take-off actually produces rather than from the reference's (no reference
    sample is drawn then, and ``rsi_reuse`` does not apply). Parkour (training env only): an ``.npz`` of
    :func:`ogmp.train.open_loop.record_track_states` (per record the ``step``, ``qpos``, ``qvel`` and its
    track, :func:`ogmp.tasks.parkour.track_record`); an RSI episode then starts in that state on that
    track and re-plans from it, as the test env does there: the hops after the first are practised from
    where the policy's own landings leave it.
    """

    task: str = "dive"
    oracle: str = "prev"
    oracle_options: dict[str, Any] = field(default_factory=dict)
    # ModeTiming fields to change by name, e.g. {"flip_landing_feet": "momentum"} (over oracle_options' timing)
    timing: dict[str, Any] = field(default_factory=dict)
    control_dt: float = 0.03
    timestep: float = 0.002
    horizon: int = 30
    # None: the task's own (ogmp.tasks.Task.config_defaults: dive 100 steps, ρ 0.1 on z, clock + mode)
    episode_steps: int | None = None
    rho: float | None = None
    weights: tuple[float, float, float] | None = None
    observations: tuple[str, ...] | None = None
    heightmap_samples: int = 13
    heightmap_length: float = 0.48
    kp: float = 200.0
    kv: float = 4.0
    track_length: float = 3.0
    track_options: dict[str, Any] = field(default_factory=dict)
    encoder: str | None = None
    pace_speed: float = 1.0
    # parkour curriculum (training env only; the test env runs the paper's tracks at ``pace_speed``):
    # each training episode commands a pace speed drawn uniformly from ``pace_speeds`` [m/s] (None:
    # ``pace_speed``) on a track drawn with ``training_track_options`` over ``track_options``
    pace_speeds: tuple[float, float] | None = None
    training_track_options: dict[str, Any] = field(default_factory=dict)
    platform_heights: tuple[float, float] = (1.0, 1.75)
    # dive, training env only: relative weights of the flip directions (front, back, left, right) a
    # training episode draws (None: uniform); the test env draws them uniformly (its episodes stratified)
    flip_direction_weights: tuple[float, float, float, float] | None = None
    # dive, training env only: draw the platform heights on a grid of this step [m] from the low end of
    # ``platform_heights`` (0: uniform over the range, the paper's; the test env keeps that). The true start,
    # hence the first reference, is then one of a few hundred, and each env keeps the references it has
    # queried from the true start by variant: a reset on a variant seen before costs no oracle query
    platform_height_step: float = 0.0
    # dive, training env only: relative weights of K equal bins of ``platform_heights`` (low to high) a
    # training episode's height is drawn from (uniform within its bin, on the grid where
    # ``platform_height_step`` > 0; None: the whole range uniform, the paper's); the test env keeps them uniform
    platform_height_weights: tuple[float, ...] | None = None
    # the mode command's code of a flip's direction: "index" (one number, the documented encoding: front,
    # back, left, right spread over [-1, 1]) or "vector" (that slot 0, and two more columns holding the
    # direction's heading-frame vector (dx, dy), zero in other modes: the turn a flip needs, about
    # z × (dx, dy), is then linear in the command, and mirroring flips the sign of dy)
    direction_code: str = "index"
    platform_edge: float = 0.15
    fall_height: float = 0.3
    test: bool = False
    # reward (paper Eq. 11, the paper's code weights): w_o e^{-k_o e_o} + w_p e^{-k_p e_p} + w_τ e^{-k_τ ‖τ‖}
    # − contact_penalty · [a non-foot body touches the terrain]
    orientation_weight: float = 0.475
    orientation_scale: float = 5.0  # 1/rad
    position_weight: float = 0.475
    position_scale: float = 5.0  # 1/m
    torque_weight: float = 0.05
    torque_scale: float = 0.01  # 1/(N·m)
    contact_penalty: float = 0.3
    # + w_ω e^{-k_ω ‖ω − ω_ref‖} (world-frame base angular velocity [rad/s]); 0, the paper's, leaves it out.
    # A flip's outcome is set by the spin at its take-off, which the paper's terms see only through the
    # orientation error that follows; with w_ω > 0 the reward's maximum is 1 + w_ω (Eq. 12's reward rule
    # applies to the sum)
    angular_velocity_weight: float = 0.0
    angular_velocity_scale: float = 0.1  # 1/(rad/s)
    # + w_L e^{-k_L ‖L − L_ref‖}: the whole body's angular momentum about its CoM (world frame [N·m·s],
    # MuJoCo's subtree sensor) against the SRB reference's I ω_ref (its inertia turned to the sample's
    # orientation); 0, the paper's, leaves it out. Unlike the trunk's rate, which the legs move, L is the
    # flip's spin itself and is conserved in flight: every flight step rewards the take-off that set it
    angular_momentum_weight: float = 0.0
    angular_momentum_scale: float = 1.0  # 1/(N·m·s)
    # + upright_bonus · [trunk tilted less than landed_tilt] per control step (0, the paper's, leaves it out):
    # survival on the feet, whatever the oracle's reference does there. Eq. 12's reward rule applies to the
    # reward without it
    upright_bonus: float = 0.0
    # − stance_air_penalty · [the reference plans a foot on the ground and no foot of the robot touches it at
    # the state after the step] (0, the paper's, leaves it out): a landing that bounces, or hops, off the
    # planned stance. Eq. 12's reward rule applies to the sum
    stance_air_penalty: float = 0.0
    # episode end (Eq. 12) in training: a reward below this, or ‖x − x_ref‖_W > ρ
    min_reward: float = 0.5
    # parkour, training env only: an episode also ends when the base is more than this [m] behind its
    # reference sample along the track (x), within transition_grace too (None, the paper's: Eq. 12 alone;
    # with a grace window over a hop's take-off and touchdown a robot that stands before a block is never
    # more than ρ off for long enough to end, and learns to stand)
    lag_limit: float | None = None
    # a dive has landed when the trunk is tilted less than this [deg] on the ground below the platform
    landed_tilt: float = 30.0
    # a landed dive is a flip when the base turned 2π ± this [rad] about the commanded axis over the episode
    flip_turn_tolerance: float = math.pi / 4
    robot_file: str | None = None
    history: int = 0
    rsi_fraction: float = 0.0
    rsi_steps: int | None = None
    rsi_window: tuple[float, float] = (0.0, 1.0)
    rsi_reuse: int = 0
    rsi_momentum_scale: tuple[float, float] = (1.0, 1.0)
    transition_grace: tuple[int, int] = (0, 0)
    action_offset: str = "none"
    action_lead: int = 0
    landing_pose: str = "stance"
    landing_hold: int = 4
    flight_pose: str = "nominal"
    action_prior: str | None = None
    prior_exclusive: bool = False
    end_on_platform: bool = False
    rsi_states: str | None = None

    def __post_init__(self) -> None:
        defaults = get_task(self.task).config_defaults()  # ValueError naming an unknown task
        for name in ("episode_steps", "rho", "weights", "observations"):
            if getattr(self, name) is None:  # the task's default (frozen: set through object.__setattr__)
                object.__setattr__(self, name, defaults[name])
        weights = tuple(float(w) for w in self.weights)
        if len(weights) != 3 or not all(math.isfinite(w) and w >= 0 for w in weights):
            raise ValueError(f"weights: expected 3 finite non-negative weights over (x, y, z), got {self.weights!r}")
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "observations", tuple(self.observations))
        if not isinstance(self.timing, dict):
            raise ValueError(f"timing: expected a dict of ModeTiming fields, got {self.timing!r}")
        unknown_timing = sorted(set(self.timing) - {f.name for f in fields(ModeTiming)})
        if unknown_timing:
            raise ValueError(f"timing: unknown ModeTiming field(s) {unknown_timing}")
        try:
            ModeTiming(**self.timing)  # its own checks, naming the field
        except (TypeError, ValueError) as exc:
            raise ValueError(f"timing: {exc}") from exc
        unknown = set(self.observations) - set(OBSERVATION_PARTS)
        if unknown:
            raise ValueError(f"observations: unknown part(s) {sorted(unknown)}; choose from {OBSERVATION_PARTS}")
        for name in ("horizon", "episode_steps", "heightmap_samples"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {getattr(self, name)!r}")
        for name in ("rho", "kp", "kv", "control_dt", "timestep", "track_length", "fall_height", "landed_tilt",
                     "flip_turn_tolerance"):  # fmt: skip
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name}: must be a positive number, got {getattr(self, name)!r}")
        for name in (
            "orientation_weight", "orientation_scale", "position_weight", "position_scale", "torque_weight",
            "torque_scale", "contact_penalty", "angular_velocity_weight", "angular_velocity_scale",
            "angular_momentum_weight", "angular_momentum_scale", "upright_bonus", "stance_air_penalty",
        ):  # fmt: skip
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name}: must be a finite non-negative number, got {getattr(self, name)!r}")
        if not (isinstance(self.history, int) and not isinstance(self.history, bool) and self.history >= 0):
            raise ValueError(f"history: must be a non-negative integer of control steps, got {self.history!r}")
        if not (isinstance(self.rsi_fraction, int | float) and 0.0 <= self.rsi_fraction <= 1.0):
            raise ValueError(f"rsi_fraction: must lie in [0, 1], got {self.rsi_fraction!r}")
        if self.rsi_steps is not None and not (
            isinstance(self.rsi_steps, int) and not isinstance(self.rsi_steps, bool) and self.rsi_steps >= 1
        ):
            raise ValueError(f"rsi_steps: must be a positive integer of control steps or None, got {self.rsi_steps!r}")
        window = _number_pair(self.rsi_window)
        if window is None or not (0.0 <= window[0] < window[1] <= 1.0):
            raise ValueError(
                f"rsi_window: expected (low, high) fractions of the RSI span with 0 <= low < high <= 1, "
                f"got {self.rsi_window!r}"
            )
        object.__setattr__(self, "rsi_window", window)
        scale = _number_pair(self.rsi_momentum_scale)
        if scale is None or not (0.0 <= scale[0] <= scale[1]):
            raise ValueError(
                f"rsi_momentum_scale: expected (low, high) with 0 <= low <= high, got {self.rsi_momentum_scale!r}"
            )
        object.__setattr__(self, "rsi_momentum_scale", scale)
        reuse = self.rsi_reuse
        if not (isinstance(reuse, int) and not isinstance(reuse, bool) and reuse >= 0):
            raise ValueError(f"rsi_reuse: must be a non-negative integer of episodes, got {self.rsi_reuse!r}")
        grace = tuple(self.transition_grace) if isinstance(self.transition_grace, list | tuple) else ()
        if len(grace) != 2 or not all(isinstance(g, int) and not isinstance(g, bool) and g >= 0 for g in grace):
            raise ValueError(
                f"transition_grace: expected (before, after) non-negative control steps, got {self.transition_grace!r}"
            )
        object.__setattr__(self, "transition_grace", grace)
        if self.encoder is not None and not pathlib.Path(self.encoder).is_file():
            raise ValueError(f"encoder: no mode encoder file (ogmp-encoder's encoder.pt) at {self.encoder!r}")
        if self.robot_file is not None and not pathlib.Path(self.robot_file).is_file():
            raise ValueError(f"robot_file: no MJCF file at {self.robot_file!r}")
        lag = self.lag_limit
        if lag is not None and not (isinstance(lag, int | float) and not isinstance(lag, bool) and 0 < lag < math.inf):
            raise ValueError(f"lag_limit: expected a positive finite distance [m] or None, got {lag!r}")
        if lag is not None and self.task != "parkour":
            raise ValueError(f"lag_limit: a parkour option (the lag along its track), got task {self.task!r}")
        if not math.isfinite(self.min_reward):
            raise ValueError(f"min_reward: must be finite, got {self.min_reward!r}")
        heights = _number_pair(self.platform_heights)
        if heights is None or not (0.0 < heights[0] <= heights[1]):
            raise ValueError(
                f"platform_heights: expected (low, high) [m] with 0 < low <= high, got {self.platform_heights!r}"
            )
        object.__setattr__(self, "platform_heights", heights)
        if self.flip_direction_weights is not None:
            given = self.flip_direction_weights
            weights = tuple(given) if isinstance(given, list | tuple) else ()
            if (len(weights) != 4 or not all(_finite_real(w) and w >= 0 for w in weights)
                    or sum(weights) <= 0 or self.task != "dive"):  # fmt: skip
                raise ValueError(
                    "flip_direction_weights: expected 4 finite non-negative weights (front, back, left, right) "
                    f"with a positive sum, for dive (task {self.task!r}), got {self.flip_direction_weights!r}"
                )
            object.__setattr__(self, "flip_direction_weights", tuple(float(w) for w in weights))
        step = self.platform_height_step
        if not (_finite_real(step) and step >= 0 and (step == 0 or self.task == "dive")):
            raise ValueError(
                f"platform_height_step: expected a finite non-negative step [m] (0: continuous heights), for dive "
                f"(task {self.task!r}), got {self.platform_height_step!r}"
            )
        if step > 0 and (heights[1] - heights[0]) / step > MAX_PLATFORM_GRID:
            raise ValueError(
                f"platform_height_step: {step!r} m puts more than {MAX_PLATFORM_GRID} heights on platform_heights "
                f"{heights}; choose a coarser step"
            )
        object.__setattr__(self, "platform_height_step", float(step))
        if self.platform_height_weights is not None:
            given = self.platform_height_weights
            weights = tuple(given) if isinstance(given, list | tuple) else ()
            if (not weights or not all(_finite_real(w) and w >= 0 for w in weights) or sum(weights) <= 0
                    or self.task != "dive"):  # fmt: skip
                raise ValueError(
                    "platform_height_weights: expected one or more finite non-negative weights (equal bins of "
                    f"platform_heights, low to high) with a positive sum, for dive (task {self.task!r}), got "
                    f"{self.platform_height_weights!r}"
                )
            weights = tuple(float(w) for w in weights)
            for k, w in enumerate(weights):
                if w > 0 and step > 0 and not len(platform_bin_grid(heights, step, len(weights), k)):
                    raise ValueError(
                        f"platform_height_weights: bin {k} of {len(weights)} over platform_heights {heights} holds "
                        f"no height of the grid step {step!r} m; give it weight 0, fewer bins or a finer step"
                    )
            object.__setattr__(self, "platform_height_weights", weights)
        if self.direction_code not in DIRECTION_CODES:
            raise ValueError(f"direction_code: expected one of {DIRECTION_CODES}, got {self.direction_code!r}")
        if self.direction_code == "vector" and (self.task != "dive" or self.encoder is not None):
            raise ValueError(
                f"direction_code: 'vector' codes a flip's direction in the documented mode command: for dive "
                f"without an encoder (task {self.task!r}, encoder {self.encoder!r})"
            )
        if self.pace_speeds is not None:
            speeds = _number_pair(self.pace_speeds)
            if speeds is None or not (0.0 <= speeds[0] <= speeds[1]) or self.task != "parkour":
                raise ValueError(
                    f"pace_speeds: expected (low, high) [m/s] with 0 <= low <= high, for parkour "
                    f"(task {self.task!r}), got {self.pace_speeds!r}"
                )
            object.__setattr__(self, "pace_speeds", speeds)
        if not isinstance(self.training_track_options, dict):
            raise ValueError(
                "training_track_options: expected a dict of Track.random's options, "
                f"got {self.training_track_options!r}"
            )
        if self.training_track_options:
            if self.task != "parkour":
                raise ValueError(f"training_track_options: tracks are parkour's; task is {self.task!r}")
            _check_track_options("training_track_options", {**self.track_options, **self.training_track_options})
        if not (isinstance(self.action_lead, int) and not isinstance(self.action_lead, bool) and self.action_lead >= 0):
            raise ValueError(f"action_lead: must be a non-negative integer of samples, got {self.action_lead!r}")
        if self.landing_pose not in LANDING_POSES:
            raise ValueError(f"landing_pose: expected one of {LANDING_POSES}, got {self.landing_pose!r}")
        if self.flight_pose not in FLIGHT_POSES:
            raise ValueError(f"flight_pose: expected one of {FLIGHT_POSES}, got {self.flight_pose!r}")
        hold = self.landing_hold
        if not (isinstance(hold, int) and not isinstance(hold, bool) and hold >= 0):
            raise ValueError(f"landing_hold: must be a non-negative integer of samples, got {self.landing_hold!r}")
        if self.action_offset not in ACTION_OFFSETS:
            raise ValueError(f"action_offset: expected one of {ACTION_OFFSETS}, got {self.action_offset!r}")
        if self.rsi_states is not None:
            if not get_task(self.task).record_keys:
                raise ValueError(f"rsi_states: the {self.task} task takes no recorded states")
            if not pathlib.Path(self.rsi_states).is_file():
                raise ValueError(f"rsi_states: no file of recorded states at {self.rsi_states!r}")
        if not isinstance(self.end_on_platform, bool) or (self.end_on_platform and self.task != "dive"):
            raise ValueError(f"end_on_platform: a dive's option (True or False), got {self.end_on_platform!r}")
        if self.action_prior is not None:
            if self.task not in TASK_TRIGGERS:
                raise ValueError(
                    f"action_prior: open-loop priors are for {sorted(TASK_TRIGGERS)}; task is {self.task!r}"
                )
            if not pathlib.Path(self.action_prior).is_file():
                raise ValueError(f"action_prior: no prior file at {self.action_prior!r}")
        if not isinstance(self.prior_exclusive, bool) or (self.prior_exclusive and self.action_prior is None):
            raise ValueError(
                f"prior_exclusive: True needs an action_prior (True or False), got {self.prior_exclusive!r}"
            )

    @classmethod
    def for_task(cls, task: str, **overrides: Any) -> TaskConfig:
        """The training defaults of ``task`` (:meth:`ogmp.tasks.Task.config_defaults`) with ``overrides``."""
        return cls(task=task, **overrides)  # __post_init__ fills the task's own defaults

    @classmethod
    def parkour(cls, **overrides: Any) -> TaskConfig:
        """Parkour training defaults (paper's code: ρ 0.3 on x, 200-step episodes, 3 m tracks)."""
        return cls.for_task("parkour", **overrides)

    @classmethod
    def dive(cls, **overrides: Any) -> TaskConfig:
        """Dive training defaults (ρ 0.1 on z, 100-step episodes)."""
        return cls.for_task("dive", **overrides)

    def as_test(self) -> TaskConfig:
        """The paper's test environment (:meth:`ogmp.tasks.Task.test_overrides`: 10 m tracks, 400 parkour
        / 150 dive steps), ended by falls only."""
        return replace(self, test=True, **get_task(self.task).test_overrides())


def _check_track_options(name: str, options: dict[str, Any]) -> None:
    """``ValueError`` naming ``name`` unless ``options`` are keyword options of :meth:`Track.random` that
    draw a track (e.g. ``kinds=("flat",)``, ``block_height=(0.1, 0.2)``)."""
    accepted = set(inspect.signature(Track.random).parameters) - {"cls", "rng", "length"}
    unknown = sorted(set(options) - accepted)
    if unknown:
        raise ValueError(f"{name}: unknown track options {unknown}; expected some of {sorted(accepted)}")
    try:
        Track.random(np.random.default_rng(0), 1.0, **options)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: these track options draw no track ({err}): {options!r}") from err


def _load_states(path: str, sim: BatchedSim, variant_keys: tuple[str, ...]) -> dict[str, Any]:
    """The recorded states of ``TaskConfig.rsi_states`` (``step``, ``qpos``, ``qvel`` and the task's
    ``variant_keys``, :attr:`~ogmp.tasks.Task.record_keys`); ``ValueError`` naming the file if malformed."""
    try:
        with np.load(path, allow_pickle=False) as data:
            states = {key: data[key] for key in ("step", "qpos", "qvel", *variant_keys)}
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"rsi_states: cannot read recorded states from {path!r}: {exc}") from exc
    n = len(states["step"])
    shapes = {"qpos": (n, sim.nq), "qvel": (n, sim.nv)}
    if n == 0 or any(states[k].shape != shape for k, shape in shapes.items()):
        raise ValueError(f"rsi_states: {path!r} holds no states of this robot (qpos {states['qpos'].shape})")
    return states


@dataclass
class _World:
    """Per-world task state that is not an array (the arrays live in :class:`TaskCore`)."""

    rng: np.random.Generator
    variant: Any = None  # the task variant (a Track, a Platform, ...)
    ref: Reference | None = None
    command: tuple[str, dict[str, Any]] | None = None
    latent: Array | None = None
    # rsi_reuse: the last freshly drawn variant, its first reference and that reference's leg pose
    first: tuple[Any, Reference, Array] | None = None
    reused: int = 0  # RSI episodes started on ``first`` since it was drawn
    pace_speed: float | None = None  # parkour: the episode's commanded pace speed (None: the config's)


class TaskCore:
    """``n_worlds`` worlds of one task with the oracle in the loop (see the module docstring).

    Per-world quantities that the step needs are kept as arrays over the worlds, so that reward,
    termination and observation are computed with no per-world Python loop: ``steps`` and
    ``ref_starts`` (env steps since the reset, and the step of the current reference's query),
    the current reference's base positions, quaternions and phases padded to a common length, the
    mode commands, and the terrain (platform heights and directions, or the tracks' element edges
    and heights). A world's entries change only when it resets or re-plans.
    """

    def __init__(self, config: TaskConfig, n_worlds: int = 1, *, nthread: int | None = None) -> None:
        self.config = config
        self.task = get_task(config.task)
        scene = Scene(max_boxes=self.task.max_boxes, timestep=config.timestep, robot_file=config.robot_file)
        scene.set_servo_gains(config.kp, config.kv)
        self.sim = BatchedSim(n_worlds, scene, control_dt=config.control_dt, nthread=nthread)
        self.n_worlds = n_worlds
        robot = None if config.robot_file is None else RobotModel.from_file(config.robot_file)
        options = dict(config.oracle_options)
        if config.timing:  # the plan's timing fields changed by name (JSON-able, unlike a ModeTiming)
            options["timing"] = replace(options.get("timing") or ModeTiming(), **config.timing)
        self.oracle = make_oracle(config.oracle, robot, dt=config.control_dt, horizon=config.horizon, **options)
        self.robot = self.oracle.robot
        self.modes = self.task.modes
        self.worlds = [_World(np.random.default_rng()) for _ in range(n_worlds)]
        #: platform_height_step: the first references queried from the true start, by variant (height,
        #: direction), with their leg poses (None without the reference action offset)
        self._start_references: dict[tuple[float, str], tuple[Reference, Array | None]] = {}
        m0 = self.sim.models[0]
        self.nominal_q = m0.key("nominal").qpos.copy()
        self.encoder = None
        if config.encoder is not None:
            from ogmp.encoder import load_encoder

            self.encoder = load_encoder(config.encoder)
        #: the observation's parts in order: (name, slice of the observation vector)
        self.layout = observation_layout(config, self.sim.nu, self._mode_size())
        self.obs_size = self.layout[-1][1].stop
        N = n_worlds
        #: (N,) env steps since each world's reset
        self.steps = np.zeros(N, dtype=np.int64)
        #: (N,) the env step at which each world's current reference was queried
        self.ref_starts = np.zeros(N, dtype=np.int64)
        self._ref_horizon = np.zeros(N, dtype=np.int64)
        self._ref_position = np.zeros((N, 1, 3))
        self._ref_quaternion = np.zeros((N, 1, 4))
        self._ref_angular_velocity = np.zeros((N, 1, 3))  # world frame [rad/s]
        self._ref_angular_momentum = np.zeros((N, 1, 3))  # SRB, world frame [N·m·s]
        self._ref_phase = np.zeros((N, 1))
        self._ref_grace = np.zeros((N, 1), dtype=bool)  # samples within transition_grace of a contact change
        self._ref_planted = np.zeros((N, 1), dtype=bool)  # samples with a planned foot contact
        self._ref_joints = np.zeros((N, 1, self.sim.nu))  # the reference's leg pose (action_offset "reference")
        self._mode_codes = np.zeros((N, self._mode_size()))
        self._start_x = np.zeros(N)
        # the rotation about each world's commanded axis since its episode began [rad] (sum of the
        # sample-to-sample increments), the axis (zero: none) and the last orientation
        self._turned = np.zeros(N)
        self._turn_axis = np.zeros((N, 3))
        self._last_quaternion = np.tile([1.0, 0.0, 0.0, 0.0], (N, 1))
        #: every world's terrain as arrays (the task's :class:`~ogmp.tasks.TerrainBatch`)
        self.terrain = self.task.terrain_batch(N, config)
        self._heightmap_ahead = np.linspace(0.0, config.heightmap_length, config.heightmap_samples)
        self._rows = np.arange(N)
        self._last_ref: tuple[Array, Array] = (np.zeros((N, 3)), np.zeros((N, 4)))
        # the observation history: (N, H, proprioception + nu), newest first; the last proprioception seen
        n_prop = proprioception_size(self.sim.nu)
        self._history = np.zeros((N, config.history, n_prop + self.sim.nu), dtype=np.float32)
        self._last_proprio = np.zeros((N, n_prop), dtype=np.float32)
        self._stance_pose = None  # joint positions over the legs' extension, for RSI in stance (lazy)
        # the open-loop prior: each world's offsets per step from its true start, and that start's step
        self.prior = None if config.action_prior is None else OpenLoopPrior.load(config.action_prior)
        if self.prior is not None:
            wanted = TASK_TRIGGERS[config.task]
            if self.prior.trigger != wanted:
                raise ValueError(
                    f"action_prior: a {config.task} prior runs with trigger {wanted!r}; {config.action_prior!r} "
                    f"has trigger {self.prior.trigger!r}"
                )
        if self.prior is not None and self.prior.n_actions != self.sim.nu:
            raise ValueError(
                f"action_prior: the prior has {self.prior.n_actions} joint targets, the robot {self.sim.nu}"
            )
        span = 0 if self.prior is None else self.prior.span
        self._rsi_records = None
        if config.rsi_states is not None:
            self._rsi_records = _load_states(config.rsi_states, self.sim, self.task.record_keys)
        self._prior_actions = np.zeros((N, span + 1, self.sim.nu))
        self._prior_origin = np.zeros(N, dtype=np.int64)
        self._prior_active = np.zeros(N, dtype=bool)  # the world runs a prior sequence (a variant it holds)
        self._legs = None  # each leg's actuators and geometry at the nominal pose, the control ranges (lazy)
        self._tuck: Array | None = None  # flight_pose "tuck": its joint targets, clipped (lazy)

    def _mode_size(self) -> int:
        if self.encoder is not None:
            return self.encoder.model.latent
        return len(self.modes) + 2 + (2 if self.config.direction_code == "vector" else 0)

    # ------------------------------------------------------------------ reset
    def reset_world(self, i: int, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Draw world ``i``'s task variant (or take it from ``options``), place the robot, query the oracle.

        ``options``: ``track`` (a :class:`Track`, parkour), ``height`` and ``direction`` (dive),
        ``qpos`` / ``qvel`` (the initial state), ``mode`` and ``params`` (command this mode at every
        re-plan instead of the task's mode sequence, as the analyses do), ``latent`` (a fixed mode
        command ``(mode_size,)`` given to the policy instead of the encoded reference: the latent-space
        analyses), ``reference_sample`` (an int: start at that sample of the first reference, as an RSI
        start does, in any env, the test env included: where a skill is lost, e.g. a dive's landing),
        ``record`` (an int: start in that recorded state of ``TaskConfig.rsi_states``, on its variant, in
        any env holding them, the test env included: how a policy does from the states RSI trains on).
        """
        options = self._check_options(options)
        world = self.worlds[i]
        if seed is not None:
            world.rng = np.random.default_rng(seed)
        cfg = self.config
        record = options.get("record")  # a recorded state asked for (checked by _check_options), or an RSI draw
        if record is None and self._rsi_records is not None and not cfg.test and not options:
            if world.rng.random() < cfg.rsi_fraction:
                record = int(world.rng.integers(len(self._rsi_records["step"])))
        if record is not None:  # on its variant (and, where the task re-plans from it, in its state)
            assert self._rsi_records is not None
            record = int(record)
            options = self.task.record_options(self._rsi_records, record)
        # with rsi_reuse, an unconstrained reset (no option given) flips the RSI coin before the draw
        # (recorded states, if any, replace the reference's samples: no reuse then)
        rsi_first = cfg.rsi_reuse > 0 and not cfg.test and cfg.rsi_fraction > 0 and not options
        rsi_first = rsi_first and self._rsi_records is None
        rsi_now = rsi_first and world.rng.random() < cfg.rsi_fraction
        reuse = rsi_now and seed is None and world.first is not None and world.reused < cfg.rsi_reuse
        if reuse:
            world.variant = world.first[0]
            world.reused += 1
        else:
            world.variant = self.task.draw_variant(world.rng, self.config, options)
            speeds = None if cfg.test else cfg.pace_speeds
            world.pace_speed = None if speeds is None else float(world.rng.uniform(*speeds))
        self.sim.set_terrain(i, *self.task.scene_boxes(world.variant, self.config))
        self.terrain.set(i, world.variant)
        qpos = self.task.start_qpos(self.nominal_q, world.variant)
        qpos = options.get("qpos", qpos)
        self.sim.reset(i, qpos=qpos, qvel=options.get("qvel"))
        self.steps[i] = 0
        self._prior_origin[i] = 0
        if self.prior is not None:  # a "start" prior from here; a "mode" one at each reference of its modes
            start = self.prior.trigger == "start"
            self._load_prior(i, world.variant.direction if start else None, world.variant.height if start else 0.0)
        self._start_x[i] = self.sim.state[i, self.sim.qpos_columns][0]
        axis = self.task.commanded_turn_axis(world.variant)
        self._turn_axis[i] = 0.0 if axis is None else axis
        self._turned[i] = 0.0
        self._last_quaternion[i] = self.sim.state[i, self.sim.qpos_columns][3:7]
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
        if reuse:
            assert world.first is not None
            self._install_reference(i, world.first[1], joints=world.first[2])
        else:
            self._first_reference(i, options)
            if rsi_first:
                world.first = (world.variant, world.ref, self._ref_joints[i, : len(world.ref.t)].copy())
                world.reused = 0
        if options.get("reference_sample") is not None:
            j = options["reference_sample"]
            horizon = world.ref.horizon
            if not (isinstance(j, int | np.integer) and not isinstance(j, bool) and 0 <= j < horizon):
                raise ValueError(f"options.reference_sample: expected an int in [0, {horizon}), got {j!r}")
            scale = options.get("momentum_scale")
            self._start_on_reference(i, int(j), None if scale is None else float(scale))
        elif record is not None:
            if "qpos" not in options:  # else the record's state is the start, its reference queried there
                self._start_on_record(i, record)
        else:
            if not rsi_first:  # the coin after the draw (rsi_reuse 0)
                rsi_now = self._rsi_records is None and not cfg.test and cfg.rsi_fraction > 0 and "qpos" not in options
                rsi_now = rsi_now and world.rng.random() < cfg.rsi_fraction
            if rsi_now:
                self._start_on_reference(i)
        if cfg.history:  # the past before the episode: its first state, held with its joint targets
            self._last_proprio[i] = self._proprioception(np.array([i]))[0]
            self._history[i] = np.concatenate([self._last_proprio[i], self.sim.ctrl[i]])[None, :]

    #: per-world arrays of the task state, copied whole by :meth:`copy_world` (padded reference arrays too)
    _WORLD_ARRAYS = (
        "steps", "ref_starts", "_ref_horizon", "_ref_position", "_ref_quaternion", "_ref_angular_velocity",
        "_ref_angular_momentum", "_ref_phase", "_ref_grace", "_ref_planted", "_ref_joints", "_mode_codes",
        "_start_x", "_turned", "_turn_axis", "_last_quaternion", "_history", "_last_proprio", "_prior_actions",
        "_prior_origin", "_prior_active",
    )  # fmt: skip

    def copy_world(self, source: TaskCore, world: int, targets: Any) -> None:
        """Make worlds ``targets`` of this core exact copies of world ``world`` of ``source`` (a core of the
        same config): its physical state, task variant, reference, step counts, turn, observation history
        and random generator. Stepping a copy with the same actions then reproduces the source bitwise
        (rewards, observations, re-plans), which is what a sampling-based planner needs to branch from a
        state mid-episode."""
        if source.config != self.config:
            raise ValueError("source: a core of another config cannot be copied from")
        if not (isinstance(world, int | np.integer) and 0 <= world < source.n_worlds):
            raise ValueError(f"world: expected an index in [0, {source.n_worlds}), got {world!r}")
        rows = np.atleast_1d(np.asarray(targets, dtype=np.int64))
        if rows.size and (rows.min() < 0 or rows.max() >= self.n_worlds):
            raise ValueError(f"targets: world indices must lie in [0, {self.n_worlds}), got {rows.tolist()}")
        src = source.worlds[world]
        for j in rows:
            dst = self.worlds[j]
            if dst.variant is not src.variant:  # the terrain is the variant's
                self.sim.set_terrain(int(j), *self.task.scene_boxes(src.variant, self.config))
                self.terrain.set(int(j), src.variant)
            dst.variant, dst.ref, dst.command, dst.latent = src.variant, src.ref, src.command, src.latent
            dst.first, dst.reused, dst.pace_speed = src.first, src.reused, src.pace_speed
            dst.rng = copy.deepcopy(src.rng)
        self.sim.copy_world(source.sim, int(world), rows)
        for name in self._WORLD_ARRAYS:
            mine, theirs = getattr(self, name), getattr(source, name)
            if mine.ndim >= 2 and name.startswith("_ref_") and mine.shape[1] != theirs.shape[1]:
                width = max(mine.shape[1], theirs.shape[1])  # padded over the samples: widen to the longer
                if mine.shape[1] < width:
                    mine = np.pad(mine, ((0, 0), (0, width - mine.shape[1]), *[(0, 0)] * (mine.ndim - 2)))
                    setattr(self, name, mine)
                row = np.zeros(mine.shape[1:], dtype=mine.dtype)
                row[: theirs.shape[1]] = theirs[world]
                mine[rows] = row
            else:
                mine[rows] = theirs[world]
        for mine, theirs in zip(self._last_ref, source._last_ref, strict=True):
            mine[rows] = theirs[world]

    def _start_on_reference(self, i: int, sample: int | None = None, momentum_scale: float | None = None) -> None:
        """Reference state initialisation of world ``i`` (just reset at its true start, its first reference
        queried): draw a step ``j`` uniformly over the config's ``rsi_window`` of the first ``rsi_steps`` of
        the task's reference chain (the next reference queried from the end of the one before, as the env
        would re-plan on it), put the base at that sample's pose and velocity, the joints at the nominal pose
        in flight (with ``action_offset`` "reference", at that offset's pose, so the legs already reach for a
        touchdown where it does: no swing at the start) or, with a foot in planned contact, at the leg pose
        that holds the base at its height over the terrain (:func:`~ogmp.models.limits.force_profile`'s
        inverse kinematics; the robot then lowered until its lowest sole is on the terrain, which a tilted
        trunk lifts by up to about 2 cm), raise the robot out of any penetration, and continue the reference
        from sample ``j`` (``sample``: that ``j``, no draw). The spin and horizontal velocity are scaled by
        ``momentum_scale`` (``None``: drawn from the config's ``rsi_momentum_scale``; see :class:`TaskConfig`)."""
        world = self.worlds[i]
        ref = world.ref
        assert ref is not None
        span = ref.horizon if self.config.rsi_steps is None else self.config.rsi_steps
        low, high = self.config.rsi_window
        first = min(math.floor(low * span), span - 1)
        j = int(world.rng.integers(first, max(math.ceil(high * span), first + 1))) if sample is None else sample
        self._prior_origin[i] = -j  # the open-loop prior runs on as from the true start
        while j >= ref.horizon:  # further along the chain: query from the reference's end, as a re-plan would
            j -= ref.horizon
            self._replan(i, state=ref.states()[-1])
            ref = world.ref
        if self.prior is not None and self.prior.trigger == "mode":  # the mode's sequence from sample j on
            self._prior_origin[i] = -j
        pos, quat = ref.position[j], ref.quaternion[j]
        omega, velocity = ref.angular_velocity[j], ref.linear_velocity[j]
        low_s, high_s = self.config.rsi_momentum_scale
        if momentum_scale is None:
            momentum_scale = low_s if low_s == high_s else float(world.rng.uniform(low_s, high_s))
        if momentum_scale != 1.0:
            quat, omega, velocity = self._scaled_momentum(ref, j, momentum_scale)
        qpos = self.nominal_q.copy()
        qpos[:3], qpos[3:7] = pos, quat
        offset = self.config.action_offset == "reference"  # the leg pose is kept per query only then
        if offset:  # the joints where the zero action holds them (in flight too: no swing at the start)
            qpos[7:] = self._ref_joints[i, j]
        elif ref.contact[j].any():
            qpos[7:] = self.reference_joints(ref, i)[j]
        if self.prior is not None:  # with the prior's offset at that step
            qpos[7:] += self._prior_actions[i, min(j, self._prior_actions.shape[1] - 1)]
        qvel = np.zeros(self.sim.nv)
        qvel[:3] = velocity
        qvel[3:6] = quat_to_matrix(quat).T @ omega  # MuJoCo's free joint: body-frame ω
        self.sim.reset(i, qpos=qpos, qvel=qvel)
        data = self.sim.data(i)
        if ref.contact[j].any():  # a tilted trunk lifts the soles: lower the robot onto the terrain
            soles = np.array([data.site_xpos[data.model.site(name).id] for name in self.robot.foot_names])
            under = self.terrain_height(soles[None, :, 0], soles[None, :, 1], np.array([i]))[0]
            gap = float(np.min(soles[:, 2] - under))
            if gap > 0:
                qpos[2] -= gap
                self.sim.reset(i, qpos=qpos, qvel=qvel)
                data = self.sim.data(i)
        depth = max((-data.contact[k].dist for k in range(data.ncon)), default=0.0)
        if depth > 0:  # the sample's pose puts a geom into the terrain: lift the robot clear of it
            qpos[2] += depth + 1e-3
            self.sim.reset(i, qpos=qpos, qvel=qvel)
        self.ref_starts[i] = -j  # sample j is compared with the state now: steps - ref_starts = j
        axis = self._turn_axis[i]
        self._turned[i] = float(np.sum(rotation_about(ref.quaternion[:j], ref.quaternion[1 : j + 1], axis)))
        if momentum_scale != 1.0:  # and the turn the scaled start has made beyond the sample's
            self._turned[i] += float(rotation_about(ref.quaternion[j][None], quat[None], axis)[0])
        self._last_quaternion[i] = self.sim.state[i, self.sim.qpos_columns][3:7]

    def _start_on_record(self, i: int, record: int) -> None:
        """Put world ``i`` (just reset on the record's variant) in recorded state ``record`` of
        ``rsi_states``, its reference and prior continuing from the record's step."""
        states = self._rsi_records
        assert states is not None
        j = int(states["step"][record])
        self.sim.reset(i, qpos=states["qpos"][record], qvel=states["qvel"][record])
        self.ref_starts[i] = -j
        self._prior_origin[i] = -j
        self._turned[i] = float(states["turn"][record])
        self._last_quaternion[i] = self.sim.state[i, self.sim.qpos_columns][3:7]

    def _scaled_momentum(self, ref: Reference, j: int, scale: float) -> tuple[Array, Array, Array]:
        """Sample ``j`` of ``ref`` with its spin and its CoM's horizontal velocity scaled by ``scale``: the
        base quaternion ``(4,)`` (in flight, the rotation still to come before the next touchdown scaled:
        ``q_td · exp(scale · log(q_td⁻¹ q_j))``), the world-frame base angular velocity ``(3,)`` [rad/s]
        × ``scale``, and the base's linear velocity ``(3,)`` [m/s] that gives the CoM the sample's vertical
        velocity and ``scale`` × its horizontal one with that spin."""
        quat = ref.quaternion[j]
        airborne = ~ref.contact.any(axis=1)
        ahead = np.flatnonzero(~airborne[j:])
        if airborne[j] and len(ahead):  # in flight before a touchdown
            q_td = ref.quaternion[j + int(ahead[0])]
            back = rotvec_from_quat(quat_multiply(quat_conjugate(q_td), quat))  # touchdown → sample, body frame
            quat = quat_normalize(quat_multiply(q_td, quat_from_rotvec(scale * back)))
        omega = scale * ref.angular_velocity[j]
        com_velocity = np.array([scale, scale, 1.0]) * ref.com_velocity[j]
        # the base origin moves with the CoM plus ω × (base − CoM)
        to_base = -quat_to_matrix(quat) @ np.asarray(self.robot.com_offset_base, dtype=float)
        return quat, omega, com_velocity + np.cross(omega, to_base)

    def reference_angular_momentum(self, ref: Reference) -> Array:
        """The SRB reference's angular momentum ``(n+1, 3)`` [N·m·s] about its CoM, world frame, at each
        sample: ``R I_body Rᵀ ω``, the oracle's single-rigid-body inertia turned to the sample's orientation."""
        R = quat_to_matrix(ref.quaternion)
        body_rate = np.einsum("kji,kj->ki", R, ref.angular_velocity)
        return np.einsum("kij,jl,kl->ki", R, self.oracle.srb.inertia_body, body_rate)

    def _load_prior(self, i: int, variant: str | None, size: float) -> None:
        """World ``i`` runs the prior's sequence of ``variant`` and ``size`` (a direction and platform height,
        or a mode and its parameter); none (zero offsets, not active) if the prior does not hold ``variant``
        or it is None."""
        assert self.prior is not None
        held = variant is not None and variant in self.prior.directions
        self._prior_active[i] = held
        self._prior_actions[i] = self.prior.sequence(variant, size) if held else 0.0

    def reference_joints(self, ref: Reference, i: int) -> Array:
        """The leg pose ``(n+1, nu)`` [rad] of world ``i``'s reference ``ref`` at each sample.

        Where the reference plans the feet in contact, each leg reaches from its hip (the hip-pitch joint,
        placed by the sample's base pose) to its planned foot point: the force profile's upright leg pose
        (:func:`~ogmp.models.limits.force_profile`, feet under their nominal points) of the length that
        reaches it, swung by the hip's pitch and roll towards the point, the ankle turned back by the swing's
        pitch so the sole stays level, and both hips turned against the trunk's tilt from its heading frame
        (the legs then point as they would under an upright trunk). In flight the nominal pose (zeros; with
        ``flight_pose`` "tuck" the tuck), but for the last ``reach_steps`` = 4 samples before a touchdown,
        which take the touchdown's pose (the legs reach for the ground). Clipped to the joints' control
        ranges."""
        n1 = len(ref.t)
        out = np.zeros((n1, self.sim.nu))
        stance = np.flatnonzero(ref.contact.any(axis=1))
        if len(stance) == 0:
            return out
        if self._legs is None:
            self._legs = self._leg_geometry()
        legs, low, high = self._legs
        q = ref.quaternion[stance]
        yaw = heading_yaw(q)
        tilt = rotvec_from_quat(quat_multiply(quat_conjugate(quat_from_yaw(yaw)), q))  # (k, 3) heading frame
        R = quat_to_matrix(q)  # (k, 3, 3)
        c, s_ = np.cos(yaw), np.sin(yaw)
        contact = ref.contact.any(axis=1)
        touchdowns = np.flatnonzero(contact[1:] & ~contact[:-1]) + 1
        straight = self.config.landing_pose == "straight"
        out_straight = np.zeros_like(out)
        aimed = np.isin(stance, touchdowns) if straight else np.zeros(len(stance), dtype=bool)
        top = float(self.stance_table()[0].max())  # the straightest tabulated leg [m above standing]
        for foot, (joints, pitch, roll, ankle, hip_body, v_nom) in enumerate(legs):
            hip = ref.position[stance] + np.einsum("kij,j->ki", R, hip_body)
            d = ref.foot_positions[stance, foot] - hip  # world
            t = np.stack([c * d[:, 0] + s_ * d[:, 1], -s_ * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)  # heading frame
            reach = np.sqrt(np.maximum(np.einsum("ki,ki->k", t, t) - v_nom[0] ** 2 - v_nom[1] ** 2, 1e-6))
            offset = v_nom[2] + reach  # the upright pose whose leg is as long as the reach
            # the stance pose at every stance sample; the straight leg at the touchdowns (landing_pose)
            for target, rows, length in ((out, slice(None), offset), (out_straight, aimed, np.full(aimed.sum(), top))):
                if len(length) == 0:
                    continue
                pose = self.stance_joints(length)  # (k, nu)
                t_k, tilt_k = t[rows], tilt[rows]
                v_o = np.broadcast_to(v_nom, t_k.shape).copy()
                v_o[:, 2] -= length
                swing_pitch = np.arctan2(v_o[:, 0], -v_o[:, 2]) - np.arctan2(t_k[:, 0], -t_k[:, 2])
                swing_roll = np.arctan2(t_k[:, 1], -t_k[:, 2]) - np.arctan2(v_o[:, 1], -v_o[:, 2])
                pose[:, pitch] += swing_pitch - tilt_k[:, 1]
                pose[:, ankle] -= swing_pitch
                pose[:, roll] += swing_roll - tilt_k[:, 0]
                target[np.ix_(stance[rows], joints)] = pose[:, joints]
        out[stance] = np.clip(out[stance], low, high)
        out_straight[stance] = np.clip(out_straight[stance], low, high)
        hold, blend = self.config.landing_hold, LANDING_BLEND
        for k in touchdowns:  # the flight's last samples reach for the touchdown
            if straight:  # straight legs aimed at the touchdown points, held, then eased into the stance pose
                first, end = max(k - LANDING_REACH, 0), min(k + hold, n1)
                out[first:end] = out_straight[k]
                ease = np.arange(1, min(blend, max(n1 - end, 0)) + 1) / (blend + 1)
                rows = slice(end, end + len(ease))
                out[rows] = (1.0 - ease[:, None]) * out_straight[k] + ease[:, None] * out[rows]
            else:
                before = slice(max(k - LANDING_REACH, 0), k)
                out[before] = np.where(contact[before, None], out[before], out[k])
        if self.config.flight_pose == "tuck":
            if self._tuck is None:
                self._tuck = np.clip(self._tuck_pose(), low, high)
            for k in touchdowns:  # each flight that ends in a touchdown: tucked after its take-off sample
                first = k - 1  # the flight's first sample (every sample from it to k - 1 is airborne)
                while first > 0 and not contact[first - 1]:
                    first -= 1
                out[first + 1 : max(k - LANDING_REACH - TUCK_RELEASE, first + 1)] = self._tuck
        return out

    def _tuck_pose(self) -> Array:
        """:data:`TUCK_POSE` as joint targets ``(nu,)`` [rad], by each actuator's joint name."""
        m = self.sim.models[0]
        pose = np.zeros(m.nu)
        for k in range(m.nu):
            name = m.joint(int(m.actuator_trnid[k, 0])).name
            for suffix, value in TUCK_POSE.items():
                if name.endswith(suffix):
                    pose[k] = value
        return pose

    def _leg_geometry(self) -> tuple[list[tuple[Any, ...]], Array, Array]:
        """Per foot (``robot.foot_names`` order): its leg's actuators, the actuators of its hip pitch, hip
        roll and ankle (MJCF joint names ``<side>hip_pitch``, ``<side>hip_roll``, ``<side>ankle``, the side
        the foot name's prefix up to its first ``_``), the hip-pitch joint's position in the trunk frame
        and the vector from it to the foot site at the nominal pose [m]; and every actuator's control range."""
        m = self.sim.models[0]
        data = mujoco.MjData(m)
        data.qpos[:] = self.nominal_q
        data.qpos[:7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        mujoco.mj_kinematics(m, data)
        names = [m.joint(int(m.actuator_trnid[k, 0])).name for k in range(m.nu)]
        legs = []
        for foot in self.robot.foot_names:
            side = foot.split("_")[0] + "_"
            joints = np.array([k for k, n in enumerate(names) if n.startswith(side)], dtype=np.int64)
            found = {key: [k for k in joints if names[k] == side + key] for key in ("hip_pitch", "hip_roll", "ankle")}
            if not all(len(v) == 1 for v in found.values()):
                raise ValueError(
                    f"action_offset / rsi: foot {foot!r} needs actuated joints {side}hip_pitch, {side}hip_roll and "
                    f"{side}ankle; the robot has {names}"
                )
            hip_body = data.xanchor[m.joint(side + "hip_pitch").id].copy()
            v_nom = data.site_xpos[m.site(foot).id] - hip_body
            legs.append((joints, found["hip_pitch"][0], found["hip_roll"][0], found["ankle"][0], hip_body, v_nom))
        return legs, m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()

    def stance_table(self) -> tuple[Array, Array]:
        """The legs' tabulated upright poses: offsets ``(K,)`` [m above nominal standing, increasing] and
        joint positions ``(K, nu)`` [rad] (:func:`~ogmp.models.limits.force_profile`'s, computed once)."""
        if self._stance_pose is None:
            profile = force_profile(self.robot)
            self._stance_pose = (profile.offsets, profile.configurations[:, 7:])  # Pinocchio order = MuJoCo's
        return self._stance_pose

    def stance_joints(self, offset: float | Array) -> Array:
        """Joint positions ``(nu,)`` (``(k, nu)`` for ``k`` offsets) that hold the base ``offset`` [m] above its
        nominal standing height with the feet under their nominal points (interpolated over the legs'
        tabulated extensions, clamped at their ends)."""
        offsets, joints = self.stance_table()
        return np.stack([np.interp(offset, offsets, joints[:, k]) for k in range(joints.shape[1])], axis=-1)

    def _check_options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        """``options`` as a dict of known keys with values of the right kind; ``ValueError`` naming the key."""
        if options is None:
            return {}
        if not isinstance(options, dict):
            raise ValueError(f"options: expected a dict with keys from {list(RESET_OPTIONS)}, got {options!r}")
        known = (*self.task.reset_options, *RESET_OPTIONS)
        unknown = sorted(set(options) - set(known), key=str)
        if unknown:
            for key in unknown:  # another task's variant option
                owner = next((t for t in task_names() if key in get_task(t).reset_options), None)
                if owner is not None:
                    raise ValueError(f"options.{key}: only the {owner} task takes it (this is {self.config.task})")
            hints = {k: difflib.get_close_matches(str(k), known, n=1) for k in unknown}
            said = ", ".join(f"{k!r}" + (f" (did you mean {h[0]!r}?)" if h else "") for k, h in hints.items())
            raise ValueError(f"options: unknown key(s) {said}; {self.config.task} takes {list(known)}")
        self.task.check_options(options)
        if "params" in options and options["params"] is not None and not isinstance(options["params"], dict):
            raise ValueError(f"options.params: expected a dict of mode parameters, got {options['params']!r}")
        if "params" in options and "mode" not in options:
            raise ValueError("options.params: given without options.mode (the mode it parameterises)")
        record = options.get("record")
        if record is not None:
            if self._rsi_records is None:
                raise ValueError("options.record: this env holds no recorded states (TaskConfig.rsi_states is None)")
            n = len(self._rsi_records["step"])
            if not (isinstance(record, int | np.integer) and not isinstance(record, bool) and 0 <= record < n):
                raise ValueError(f"options.record: expected an int in [0, {n}) (a recorded state), got {record!r}")
            others = sorted(set(options) - {"record"})
            if others:
                raise ValueError(f"options.record: sets the variant and the state; not with options {others}")
        scale = options.get("momentum_scale")
        if scale is not None:
            if not (isinstance(scale, int | float | np.number) and not isinstance(scale, bool) and 0 <= scale < np.inf):
                raise ValueError(f"options.momentum_scale: expected a non-negative finite factor, got {scale!r}")
            if options.get("reference_sample") is None:
                raise ValueError("options.momentum_scale: given without options.reference_sample (the start it scales)")
        return dict(options)

    def terrain_height(self, x: Array, y: Array, worlds: NDArray[np.int64] | None = None) -> Array:
        """Terrain height [m] under the points ``x, y (n, P)`` [m, world] of ``worlds`` (default all), from
        the task's terrain arrays (a track's elements, the platform, ...)."""
        idx = self._rows if worlds is None else np.asarray(worlds, dtype=np.int64)
        return self.terrain.height(x, y, idx)

    def _first_reference(self, i: int, options: dict[str, Any]) -> None:
        """Install world ``i``'s first reference from its true start (just reset): with
        ``platform_height_step`` the one kept for its variant if this env has queried it before (the true
        start, hence the query, is the variant's), else a fresh query, kept for the next reset on that
        variant."""
        world = self.worlds[i]
        keep = self.config.platform_height_step > 0 and world.command is None
        keep = keep and "qpos" not in options and "qvel" not in options
        if not keep:
            self._replan(i)
            return
        key = (float(world.variant.height), str(world.variant.direction))
        kept = self._start_references.get(key)
        if kept is not None:
            self._install_reference(i, kept[0], joints=kept[1])
            return
        self._replan(i)
        assert world.ref is not None
        joints = self._ref_joints[i, : len(world.ref.t)].copy() if self.config.action_offset == "reference" else None
        self._start_references[key] = (world.ref, joints)

    def _replan(self, i: int, state: Array | None = None) -> None:
        """Query world ``i``'s next reference from its base state (or ``state (13,)``); from the world's own
        state the oracle is told whether the feet touch the ground (a robot landed on straight legs stands
        higher than the oracle's airborne threshold)."""
        world = self.worlds[i]
        feet_down = state is None and self.sim.feet_on_ground(i)
        state = self.sim.base_state(i) if state is None else state
        terrain = self.task.oracle_terrain(world.variant, self.config)
        if world.command is not None:
            mode, params = world.command
        else:
            # a drawn pace speed only where a curriculum drew one (a task written before it need not take it)
            speed = {} if world.pace_speed is None else {"pace_speed": world.pace_speed}
            first = world.ref is None
            mode, params = self.task.next_command(world.variant, state, first, self.config, self.robot, **speed)
        self._install_reference(i, self.oracle.query(state, mode, params, terrain=terrain, feet_down=feet_down))

    def _install_reference(self, i: int, ref: Reference, joints: Array | None = None) -> None:
        """Make ``ref`` world ``i``'s current reference from this step on (``joints``: its leg pose
        :meth:`reference_joints`, if already computed)."""
        world = self.worlds[i]
        world.ref = ref
        self.ref_starts[i] = self.steps[i]
        n1 = len(ref.t)
        if n1 > self._ref_phase.shape[1]:
            grow = ((0, 0), (0, n1 - self._ref_phase.shape[1]))
            self._ref_position = np.pad(self._ref_position, (*grow, (0, 0)))
            self._ref_quaternion = np.pad(self._ref_quaternion, (*grow, (0, 0)))
            self._ref_angular_velocity = np.pad(self._ref_angular_velocity, (*grow, (0, 0)))
            self._ref_angular_momentum = np.pad(self._ref_angular_momentum, (*grow, (0, 0)))
            self._ref_phase = np.pad(self._ref_phase, grow)
            self._ref_grace = np.pad(self._ref_grace, grow)
            self._ref_planted = np.pad(self._ref_planted, grow)
            self._ref_joints = np.pad(self._ref_joints, (*grow, (0, 0)))
        self._ref_horizon[i] = ref.horizon
        self._ref_position[i, :n1] = ref.position
        self._ref_quaternion[i, :n1] = ref.quaternion
        self._ref_angular_velocity[i, :n1] = ref.angular_velocity
        if self.config.angular_momentum_weight > 0:
            self._ref_angular_momentum[i, :n1] = self.reference_angular_momentum(ref)
        self._ref_phase[i, :n1] = ref.phase
        self._ref_grace[i] = False
        self._ref_planted[i, :n1] = ref.contact.any(axis=1)
        if self.config.action_offset == "reference":
            self._ref_joints[i, :n1] = self.reference_joints(ref, i) if joints is None else joints
        if self.prior is not None and self.prior.trigger == "mode":  # the mode's sequence from this step
            mode = ref.mode.mode
            size = ref.mode.params.get(MODE_SIZE_PARAMS.get(mode, ""))
            self._prior_origin[i] = self.steps[i]
            self._load_prior(i, mode if size is not None else None, float(size or 0.0))
        before, after = self.config.transition_grace
        if before or after:
            contact = ref.contact.any(axis=1)
            for k in np.flatnonzero(contact[1:] != contact[:-1]) + 1:  # sample k is the first after a change
                self._ref_grace[i, max(k - before, 0) : min(k + after, n1 - 1) + 1] = True
        if world.latent is not None:
            self._mode_codes[i] = world.latent
        else:
            self._mode_codes[i] = self.encoder.encode(ref) if self.encoder is not None else self.mode_encoding(ref)

    # ------------------------------------------------------------------- step
    def step(self, actions: Array) -> tuple[Array, Array, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Apply joint targets ``actions (N, nu)`` [rad] (one per actuator) for one control period in every world.

        Returns observations, rewards, terminated, truncated and an info dict of ``(N,)`` arrays (the
        reward terms and errors, ``displacement``, ``landed``, ``flip_turn`` [rad] (the base's rotation about
        the commanded axis since the episode began), ``flipped`` (landed having turned 2π ± the config's
        ``flip_turn_tolerance``), ``mode`` and ``params`` per world, and the
        reference sample compared with: ``ref_position (N, 3)``, ``ref_quaternion (N, 4)``; ``heading_speed``
        [m/s], the base's velocity along its heading); finished
        worlds are *not* reset here (the caller decides).
        """
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.n_worlds, self.sim.nu):
            raise ValueError(
                f"action: expected shape ({self.n_worlds}, {self.sim.nu}) (worlds × joint targets), got {actions.shape}"
            )
        if not np.all(np.isfinite(actions)):
            raise ValueError("action: joint targets must be finite")
        if self.prior is not None:
            k = np.minimum(self.steps - self._prior_origin, self._prior_actions.shape[1] - 1)
            if self.config.prior_exclusive:  # the prior alone within its span
                actions = np.where(((k < self.prior.span) & self._prior_active)[:, None], 0.0, actions)
        if self.config.action_offset == "reference":  # the pose of the sample this step heads for
            j = np.minimum(self.steps + 1 + self.config.action_lead - self.ref_starts, self._ref_horizon)
            targets = actions + self._ref_joints[self._rows, j]
        else:
            targets = actions
        if self.prior is not None:
            targets = targets + self._prior_actions[self._rows, k]
        self.sim.step(targets)
        self.steps += 1
        rewards, terms = self.reward(actions)
        terminated = self.terminated(rewards, terms)
        truncated = (self.steps >= self.config.episode_steps) & ~terminated
        info: dict[str, Any] = dict(terms)
        qpos = self.sim.state[:, self.sim.qpos_columns]
        info["displacement"] = qpos[:, 0] - self._start_x
        # the base's speed along its heading (its x axis projected on the ground) [m/s]
        yaw = heading_yaw(qpos[:, 3:7])
        velocity = self.sim.state[:, self.sim.qvel_columns][:, 0:2]  # world frame (MuJoCo's free joint)
        info["heading_speed"] = velocity[:, 0] * np.cos(yaw) + velocity[:, 1] * np.sin(yaw)
        info["mode"] = [w.ref.mode.mode for w in self.worlds]
        info["params"] = [dict(w.ref.mode.params) for w in self.worlds]
        # a flip has landed when the robot stands upright (tilt < landed_tilt) on the ground below the platform
        heights = terms["base_height"]
        off_platform = np.abs(qpos[:, 2] - heights) <= 1e-9  # the terrain under it is the ground
        upright = 1 - 2 * (qpos[:, 4] ** 2 + qpos[:, 5] ** 2) > np.cos(np.radians(self.config.landed_tilt))
        info["landed"] = off_platform & upright & (heights > self.config.fall_height)
        # a flip: landed, having turned 2π ± flip_turn_tolerance about the commanded axis (stepping off the
        # edge and landing upright is not one)
        quaternion = qpos[:, 3:7]
        self._turned += rotation_about(self._last_quaternion, quaternion, self._turn_axis)
        self._last_quaternion = quaternion.copy()
        info["flip_turn"] = self._turned.copy()
        commanded = np.any(self._turn_axis != 0.0, axis=1)
        turned_once = np.abs(self._turned - 2.0 * math.pi) <= self.config.flip_turn_tolerance
        info["flipped"] = info["landed"] & commanded & turned_once
        info["ref_position"], info["ref_quaternion"] = self._last_ref
        if self.config.end_on_platform and not self.config.test:  # the flip is over and it never left
            flip_over = (self.steps - self.ref_starts >= self._ref_horizon) & (np.array(info["mode"]) == "flip")
            stayed = flip_over & ~off_platform & ~terminated
            terminated = terminated | stayed
            truncated = truncated & ~stayed
        # a new reference once the current one is used up (parkour every Δt; dive: flip, then settle)
        used_up = (self.steps - self.ref_starts >= self._ref_horizon) & ~(terminated | truncated)
        for i in np.flatnonzero(used_up):
            self._replan(int(i))
        if self.config.history:  # the step just taken becomes the newest past step
            self._history[:, 1:] = self._history[:, :-1]
            self._history[:, 0, : self._last_proprio.shape[1]] = self._last_proprio
            self._history[:, 0, self._last_proprio.shape[1] :] = actions
        return self.observations(), rewards, terminated, truncated, info

    def _ref_sample(self, i: int) -> int:
        return int(self._ref_samples(np.array([i]))[0])

    def _ref_samples(self, idx: NDArray[np.int64]) -> NDArray[np.int64]:
        return np.minimum(self.steps[idx] - self.ref_starts[idx], self._ref_horizon[idx])

    # ----------------------------------------------------------------- reward
    def reward(self, actions: Array) -> tuple[Array, dict[str, Array]]:
        """Paper Eq. 11 with the config's named weights (defaults the paper's code's: 0.475 e^{-5 e_o} +
        0.475 e^{-5 e_p} + 0.05 e^{-0.01 ‖τ‖} − 0.3 · [a non-foot body touches the ground]; maximum 1), plus
        ``angular_velocity_weight`` e^{-k_ω ‖ω − ω_ref‖} (world-frame base angular velocity; 0 by default)
        and ``angular_momentum_weight`` e^{-k_L ‖L − L_ref‖} (whole-body angular momentum; 0 by default),
        less ``stance_air_penalty`` where the reference plans a foot contact and no foot touches the ground.

        ``τ`` are the actuator forces at the state after the step; body contact counts if it happens at
        any physics substep of the control period (so a brief touch is not missed between samples)."""
        j = self._ref_samples(self._rows)
        ref_pos = self._ref_position[self._rows, j]
        ref_quat = self._ref_quaternion[self._rows, j]
        self._last_ref = (ref_pos, ref_quat)
        base, _ = kernels.base_readout(self.sim.state, self._rows, self.sim.nq)
        e_p, e_o = kernels.tracking_errors(base, ref_pos, ref_quat)
        dx = base[:, 0:3] - ref_pos
        forces = self.sim.actuator_forces()
        torque = np.sqrt(np.einsum("ij,ij->i", forces, forces))
        contact = self.sim.body_contact().astype(float)
        cfg = self.config
        terms = {
            "orientation": cfg.orientation_weight * np.exp(-cfg.orientation_scale * e_o),
            "position": cfg.position_weight * np.exp(-cfg.position_scale * e_p),
            "torque": cfg.torque_weight * np.exp(-cfg.torque_scale * torque),
            "contact": -cfg.contact_penalty * contact,
            "orientation_error": e_o,
            "position_error": e_p,
            "weighted_error": np.sqrt(dx**2 @ np.asarray(self.config.weights)),
            "base_height": self.base_height(),
            "fall_clearance": self.fall_clearance(),
        }
        reward = terms["orientation"] + terms["position"] + terms["torque"] + terms["contact"]
        if cfg.angular_velocity_weight > 0:
            e_w = np.linalg.norm(base[:, 10:13] - self._ref_angular_velocity[self._rows, j], axis=1)
            terms["angular_velocity"] = cfg.angular_velocity_weight * np.exp(-cfg.angular_velocity_scale * e_w)
            terms["angular_velocity_error"] = e_w
            reward = reward + terms["angular_velocity"]
        if cfg.angular_momentum_weight > 0:
            e_L = np.linalg.norm(self.sim.angular_momentum() - self._ref_angular_momentum[self._rows, j], axis=1)
            terms["angular_momentum"] = cfg.angular_momentum_weight * np.exp(-cfg.angular_momentum_scale * e_L)
            terms["angular_momentum_error"] = e_L
            reward = reward + terms["angular_momentum"]
        if cfg.stance_air_penalty > 0:
            off = self._ref_planted[self._rows, j].copy()  # a planned stance; then the feet read where it is
            for i in np.flatnonzero(off):
                off[i] = not self.sim.feet_on_ground(int(i))
            terms["stance_air"] = -cfg.stance_air_penalty * off.astype(float)
            reward = reward + terms["stance_air"]
        if cfg.upright_bonus > 0:
            quat = self.sim.state[:, self.sim.qpos_columns][:, 3:7]
            upright = 1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2) > np.cos(np.radians(cfg.landed_tilt))
            terms["upright"] = cfg.upright_bonus * upright.astype(float)
            reward = reward + terms["upright"]
        return reward, terms

    def terminated(self, rewards: Array, terms: dict[str, Array]) -> NDArray[np.bool_]:
        """Eq. 12 in training: reward < ``min_reward`` or ‖x − x_ref‖_W > ρ (within ``transition_grace`` of a
        planned contact change, a fall only), a lag behind the reference over ``lag_limit`` (parkour, if set)
        and a fall at any time (with the paper's bounds a fall breaks
        Eq. 12 anyway; with them relaxed, ``min_reward`` −100 and ρ 100, training ends at falls as the test
        does); in the test environment a fall only."""
        fall = terms["fall_clearance"] < self.config.fall_height
        if self.config.test:
            return fall
        tracking = rewards - terms["upright"] if "upright" in terms else rewards  # Eq. 12 sees Eq. 11's reward
        j = self._ref_samples(self._rows)
        always = fall  # what ends an episode inside a grace window too
        if self.config.lag_limit is not None:  # behind the reference along the track
            ref_x = self._ref_position[self._rows, j, 0]
            always = always | (ref_x - self.sim.state[:, self.sim.qpos_columns][:, 0] > self.config.lag_limit)
        eq12 = always | (tracking < self.config.min_reward) | (terms["weighted_error"] > self.config.rho)
        if self.config.transition_grace == (0, 0):
            return eq12
        grace = self._ref_grace[self._rows, j]
        return np.where(grace, always, eq12)

    def base_height(self) -> Array:
        """Base height above the terrain under it ``(N,)`` [m]."""
        pos = self.sim.state[:, self.sim.qpos_columns][:, 0:3]
        return pos[:, 2] - self.terrain_height(pos[:, :1], pos[:, 1:2])[:, 0]

    def fall_clearance(self) -> Array:
        """Base height ``(N,)`` [m] above the surface a fall is measured from: the terrain under it, a pit
        (a parkour gap) counted at its rims, so that a robot standing in a gap has fallen
        (:meth:`~ogmp.tasks.base.TerrainBatch.fall_surface`)."""
        pos = self.sim.state[:, self.sim.qpos_columns][:, 0:3]
        return pos[:, 2] - self.terrain.fall_surface(pos[:, :1], pos[:, 1:2], self._rows)[:, 0]

    # ------------------------------------------------------------ observation
    def observations(self, worlds: NDArray[np.int64] | None = None) -> NDArray[np.float32]:
        """``(n, obs_size)`` for ``worlds`` (default all): base height above terrain (1), quaternion (4),
        joint positions (10), base linear (3) and angular (3) velocity in the body frame, joint
        velocities (10); then, as configured, the clock (sin, cos of 2π·phase), the mode command, the
        height map ahead (terrain heights at the points ahead along x, relative to the terrain under
        the base)."""
        cfg = self.config
        idx = self._rows if worlds is None else np.asarray(worlds, dtype=np.int64)
        qpos = self.sim.state[idx][:, self.sim.qpos_columns]
        use_map = "heightmap" in cfg.observations
        ahead = self._heightmap_ahead if use_map else self._heightmap_ahead[:0]
        x = qpos[:, :1] + np.concatenate([[0.0], ahead])[None, :]  # under the base, then ahead
        h = self.terrain_height(x, np.broadcast_to(qpos[:, 1:2], x.shape), idx)
        out = np.empty((len(idx), self.obs_size), dtype=np.float32)
        part = dict(self.layout)
        proprio = self._proprioception(idx, h[:, 0])
        out[:, : proprio.shape[1]] = proprio
        if cfg.history:
            self._last_proprio[idx] = proprio
            out[:, part["history"]] = self._history[idx].reshape(len(idx), -1)
        if "clock" in cfg.observations:
            phase = self._ref_phase[idx, self._ref_samples(idx)]
            out[:, part["clock"]] = np.stack([np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], axis=1)
        if "mode" in cfg.observations:
            out[:, part["mode"]] = self._mode_codes[idx]
        if use_map:
            out[:, part["heightmap"]] = h[:, 1:] - h[:, :1]
        return out

    def _proprioception(self, idx: NDArray[np.int64], ground: Array | None = None) -> NDArray[np.float32]:
        """``(n, proprioception)`` of ``worlds``: base height above the terrain ``ground (n,)`` under it
        (default: looked up), quaternion, joint positions, body-frame base velocities, joint velocities."""
        state = self.sim.state[idx]
        qpos, qvel = state[:, self.sim.qpos_columns], state[:, self.sim.qvel_columns]
        if ground is None:
            ground = self.terrain_height(qpos[:, :1], qpos[:, 1:2], idx)[:, 0]
        _, v_body = kernels.base_readout(self.sim.state, idx, self.sim.nq)
        nj = qpos.shape[1] - 7
        out = np.empty((len(idx), proprioception_size(nj)), dtype=np.float32)
        out[:, 0] = qpos[:, 2] - ground
        out[:, 1:5] = qpos[:, 3:7]
        out[:, 5 : 5 + nj] = qpos[:, 7:]
        out[:, 5 + nj : 8 + nj] = v_body  # Rᵀ v: world to body
        out[:, 8 + nj : 11 + nj] = qvel[:, 3:6]  # MuJoCo's free-joint ω is already in the body frame
        out[:, 11 + nj :] = qvel[:, 6:]
        return out

    def mode_encoding(self, ref: Reference) -> Array:
        """The mode command without an encoder: one-hot of the task's modes (all zero for a commanded
        mode of another task), then the mode's parameters scaled to [−1, 1] over their training domains
        (a discrete one by its index), zero-padded to 2; with ``direction_code`` "vector" a flip's direction
        is 0 there and its heading-frame vector (dx, dy) in two more columns (zero in other modes)."""
        out = np.zeros(self._mode_size())
        if ref.mode.mode in self.modes:
            out[self.modes.index(ref.mode.mode)] = 1.0
        for k, spec in enumerate(MODES[ref.mode.mode].params[:2]):
            value = ref.mode.params[spec.name]
            if spec.name == "direction" and self.config.direction_code == "vector":
                out[len(self.modes) + 2 : len(self.modes) + 4] = FLIP_VECTORS[str(value)]
            elif spec.is_discrete:
                out[len(self.modes) + k] = discrete_code(spec.choices.index(value), len(spec.choices))
            else:
                out[len(self.modes) + k] = (2 * (float(value) - spec.low) / (spec.high - spec.low)) - 1
        return out
