"""Mode plans: the linear-interpolation demand Ξ_li, the contact schedule and the frozen orientation.

:func:`build_plan` turns ``(state, mode, params, terrain)`` into a :class:`ModePlan` that every backend
consumes. The demand is the paper's Ξ_li (Sec. III-B.1): piecewise-linear interpolation of the CoM
position along the heading, of the CoM height (raised for jumps, ramped up and down for leaps, falling
for dives) and of the rotation (levelled to upright; 0 → 2π about the flip axis for flips), with
velocities by finite differences. Rotations are rotation vectors relative to the query orientation, so
a flip's 2π never meets a singularity.

Flip axes follow the right-hand rule about the heading frame (x forward, y left, z up): the axis is
``z × direction``: front = +y, back = -y, left = -x, right = +x.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ogmp.models.limits import body_envelope, com_offset, foot_force_bounds, leg_configuration
from ogmp.models.srb import GRAVITY
from ogmp.oracles import kernels
from ogmp.oracles.modes import FLIP_VECTORS, ModeCommand
from ogmp.oracles.reference import BaseState, Reference
from ogmp.oracles.terrain import FlatTerrain, PlatformTerrain, Terrain, terrain_height
from ogmp.rotations import heading_yaw, quat_from_rotvec, quat_to_matrix

if TYPE_CHECKING:
    from ogmp.models.robot import RobotModel

Array = NDArray[np.float64]

__all__ = ["ModePlan", "ModeTiming", "build_plan", "momentum_about_feet"]


#: ModeTiming's fields that name a choice (strings), not a number
_CHOICE_FIELDS = (
    "flip_schedule", "hop_profile", "flip_landing_feet", "flip_travel", "hop_touchdown", "hop_approach",
)  # fmt: skip


@dataclass(frozen=True)
class ModeTiming:
    """Contact-schedule and interpolation constants of the modes (seconds, metres, m/s).

    The defaults follow the paper's code where it gives them (pace hops on a 0.25 s cycle, a dive's
    take-off stance and a nominal flip rate near 9 rad/s) and ballistics elsewhere: every flight time
    is the time a body needs to fly the planned arc under gravity.
    """

    level_time: float = 0.3  # s, time to level the trunk to upright
    pace_stance: float = 0.15  # s, double stance per hop
    pace_flight: float = 0.10  # s, flight per hop
    jump_stance: float = 0.25  # s, take-off stance
    jump_clearance: float = 0.10  # m, apex above the higher of take-off and landing heights
    leap_approach_speed: float = 1.2  # m/s, approach to the gap edge
    leap_min_stance: float = 0.2  # s
    leap_speed: float = 1.5  # m/s, horizontal speed over the gap
    leap_takeoff_margin: float = 0.05  # m, CoM take-off point before the gap edge
    leap_landing_margin: float = 0.15  # m, CoM landing point after the gap
    flip_stance: float = 0.3  # s, take-off stance on the platform
    flip_lead: float = 0.15  # s, rotation starts this long before take-off
    flip_takeoff_speed: float = 1.0  # m/s, vertical CoM speed at take-off
    flip_distance: float = 0.5  # m, horizontal travel during the flight
    flip_landing: float = 0.3  # s, landing stance included in the flip's natural length
    # "clearance": take-off speed and flight distance chosen so that the body envelope clears the
    # platform (at least flip_takeoff_speed and flip_distance); "fixed": exactly those two (the paper's)
    flip_schedule: str = "clearance"
    flip_clearance: float = 0.03  # m, the body envelope's margin above the platform top in flight
    flip_edge_distance: float = 0.15  # m, the platform's edge ahead of the start when the terrain does not say
    flip_max_takeoff_speed: float = 3.5  # m/s, the largest vertical take-off speed the search may choose
    flip_max_distance: float = 2.0  # m, the longest flight the search may choose
    # the clearance schedule's take-off and landing (the paper's schedule has neither): the push
    # accelerates the CoM at a constant rate to the take-off velocity over flip_push_stroke m of travel,
    # ending flip_extension m above standing (legs extended; a stroke longer than the extension starts
    # from a crouch, which a 0.3 s stance has no time for: lowering the CoM by c in time T asks a
    # downward acceleration of about 5 c / T², more than g for 2 cm in 0.14 s); the spin-up gives the
    # flip rate in the last flip_spinup s of the push; the landing touches down at the same extension and
    # stops the fall over flip_landing_stroke m, then rises back to standing
    flip_push_stroke: float = 0.15  # m
    flip_extension: float = 0.15  # m
    flip_spinup: float = 0.1  # s
    # s: the landing stance stops the flip's spin at a constant rate over this time after the touchdown, so
    # the feet touch down under-rotated by ½ ω T and the ground force, acting ahead of the CoM in the turn's
    # sense, ends the spin. 0 (the default): an upright touchdown, the spin stopped within the control step
    # of the touchdown, as a legged strut stops it in MuJoCo (zero residual, straight landing pose: 9.4 →
    # −3.6 rad/s over the touchdown's step) and within what the landing stance's wrenches can stop within
    # 10° (consistency.landing_spin: 13-23 rad/s against 8-10.4 at touchdown). 0.09 s (three control steps,
    # the third and fourth sessions' default) touched down 20-31° short of upright: front and back flips
    # then first touched 1.4-8.5 cm short of the planned landing point (upright: 0.6-2.1 cm; the zero-residual
    # prior, examples/landing_from_reference.py --contacts), and it landed no more flips
    flip_spin_stop: float = 0.0
    # m: the bottom of the landing base 0.35 m over the ground, 5 cm above the paper's test-env fall
    # line of 0.3 m and within the legs' inverse kinematics (0.45 went to 0.20 m, a "fall" if tracked)
    flip_landing_stroke: float = 0.27
    # s, from the bottom of the landing back up to standing (a cosine: 0.3 m in 0.6 s asks 0.4 g at most;
    # it may run on past the flip's natural length, where the next query takes over)
    flip_recovery: float = 0.6
    # jumps and leaps (hop_profile "ballistic", the default): a push like the flip's from a crouch to
    # the take-off velocity, the ballistic arc, a landing that stops the fall over a stroke and rises
    # back to standing; apex and landing point chosen so that the body envelope clears the terrain
    # (raised by up to hop_max_raise m, moved on by up to hop_max_shift m); "linear": the paper's
    # straight segments through the apex
    hop_profile: str = "ballistic"
    hop_push_stroke: float = 0.1  # m (no deeper than the extension: the stances never crouch below standing)
    hop_extension: float = 0.1  # m
    hop_landing_stroke: float = 0.1  # m
    hop_recovery: float = 0.15  # s, from the bottom of the landing back to standing
    hop_clearance: float = 0.03  # m, the envelope's margin above the terrain in flight and landing
    hop_max_raise: float = 0.3  # m
    hop_max_shift: float = 0.4  # m
    # where a hop touches down: "extended" (the default: the CoM hop_extension above standing on the
    # landing surface, legs extended, and the apex the jump's clearance above the higher of the take-off
    # and landing heights, both extended) or "crouched" (the CoM hop_touchdown_crouch below standing, the
    # legs bent, and the apex that clearance above the higher of the extended take-off and the crouched
    # touchdown: a jump onto a block need not lift the CoM to the block's standing height + extension;
    # the landing stroke then bends the legs further and the recovery stands them up). Only hops that land
    # higher than they take off crouch; the others touch down extended, to stop their fall over the stroke
    # (a leap's crouched touchdown left the next pace's calves in the ground)
    hop_touchdown: str = "extended"
    hop_touchdown_crouch: float = 0.1  # m
    # how a ballistic jump or leap starts its approach: "planned" (the default: at the plan's approach speed
    # from the first sample, whatever the state's: a jump stands, a leap runs at leap_approach_speed, so a
    # leap from standing asks 1.2 m/s within one sample, 40 m/s², and a jump from pacing stops as fast) or
    # "state": from the CoM's speed along the heading at the query, reaching the plan's approach speed at a
    # constant acceleration of at most hop_approach_accel [m/s²] (0.8 μ g at μ 0.5), the approach
    # lengthened where it is too short for that
    hop_approach: str = "planned"
    hop_approach_accel: float = 3.9
    # s: before a touchdown the legs reach for it (the envelope there is the touchdown's leg pose; a policy
    # env's leg pose reaches for a touchdown 4 control steps before it, TaskCore's LANDING_REACH)
    hop_reach_time: float = 0.12
    settle_time: float = 0.5  # s, time to stop and reach the nominal height
    # m, CoM above its standing height that makes a query state airborne (above the legs' extension at
    # take-off and touchdown, flip_extension and hop_extension, which are stance states)
    airborne_clearance: float = 0.13
    # where a flip's landing feet are planned: "com" (under the CoM, as the stance placement does) or
    # "momentum": moved along the CoM's travel to where the whole body's angular momentum about them is 0
    # at the touchdown (composite inertia at the nominal pose), so that the landing's impulse through the
    # feet stops the spin and the travel together (see consistency.landing_momentum: with "com" every
    # oracle's landing keeps 5.3-9.6 N·m·s about its feet, the feet 0.06-0.15 m short of that point)
    flip_landing_feet: str = "com"
    # how the clearance schedule's flip gains its travel along the direction before take-off: "push" (at a
    # constant rate within the push only, the CoM over the feet until the spin-up) or "stance" (at a
    # constant rate over the whole take-off stance from rest, so that the CoM is ahead of the feet when
    # the flip spins up and the normal force's arm about the CoM turns the body: the soles alone carry
    # about half the spin-up's moment, see consistency.undeliverable_moment)
    flip_travel: str = "push"

    def __post_init__(self) -> None:
        if self.flip_schedule not in ("clearance", "fixed"):
            raise ValueError(f"timing.flip_schedule: expected 'clearance' or 'fixed', got {self.flip_schedule!r}")
        if self.hop_profile not in ("ballistic", "linear"):
            raise ValueError(f"timing.hop_profile: expected 'ballistic' or 'linear', got {self.hop_profile!r}")
        if self.flip_landing_feet not in ("com", "momentum"):
            raise ValueError(f"timing.flip_landing_feet: expected 'com' or 'momentum', got {self.flip_landing_feet!r}")
        if self.flip_travel not in ("push", "stance"):
            raise ValueError(f"timing.flip_travel: expected 'push' or 'stance', got {self.flip_travel!r}")
        if self.hop_touchdown not in ("extended", "crouched"):
            raise ValueError(f"timing.hop_touchdown: expected 'extended' or 'crouched', got {self.hop_touchdown!r}")
        if self.hop_approach not in ("planned", "state"):
            raise ValueError(f"timing.hop_approach: expected 'planned' or 'state', got {self.hop_approach!r}")
        for name, value in self.__dict__.items():
            if name in _CHOICE_FIELDS:
                continue
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"timing.{name}: must be a finite non-negative number, got {value!r}")
        for name in ("level_time", "pace_stance", "jump_stance", "leap_approach_speed", "leap_speed", "settle_time",
                     "hop_approach_accel"):  # fmt: skip
            if getattr(self, name) <= 0:
                raise ValueError(f"timing.{name}: must be positive, got {getattr(self, name)!r}")

    def flip_flight_time(self, fall_height: float, takeoff_speed: float | None = None) -> float:
        """Ballistic flight time [s] of a take-off at ``takeoff_speed`` (default ``flip_takeoff_speed``)
        [m/s] falling ``fall_height`` m."""
        v = self.flip_takeoff_speed if takeoff_speed is None else takeoff_speed
        return (v + math.sqrt(v * v + 2.0 * GRAVITY * fall_height)) / GRAVITY

    def flip_duration(self, fall_height: float, takeoff_speed: float | None = None) -> float:
        """Natural length [s] of a flip: take-off stance, flight, landing."""
        return self.flip_stance + self.flip_flight_time(fall_height, takeoff_speed) + self.flip_landing


@dataclass
class ModePlan:
    """What a backend needs for one query; ``m = n + 1 + extra`` samples at ``dt`` from the query.

    Demand arrays (world frame): ``com (m, 3)``, ``com_velocity (m, 3)``, ``rotation_vector (m, 3)``
    (relative to ``quaternion0``), ``angular_velocity (m, 3)``; ``contact (m, n_feet)``,
    ``foot_positions (m, n_feet, 3)``, ``phase (m,)``. The start: ``com0``, ``com_velocity0``,
    ``angular_velocity0`` (3,), ``quaternion0`` (4,). ``R_bar (3, 3)`` is the frozen orientation
    (wrapped mean of the demand's rotation over its contact samples within the horizon), ``yaw`` the
    heading. ``pose (m, 6)`` = [com, rotation_vector] and ``rates (m, 6)`` = [com_velocity,
    angular_velocity] hold the demand; the four demand arrays are views of them.
    """

    mode: ModeCommand
    n: int
    dt: float
    t: Array
    com: Array
    com_velocity: Array
    rotation_vector: Array
    angular_velocity: Array
    contact: NDArray[np.bool_]
    foot_positions: Array
    phase: Array
    com0: Array
    com_velocity0: Array
    angular_velocity0: Array
    quaternion0: Array
    R_bar: Array
    yaw: float
    com_offset_base: Array
    duration: float
    pose: Array
    rates: Array
    #: half-spaces the CoM must keep to for the body envelope to clear the terrain: ``(steps (r,),
    #: normals (r, 3), bounds (r,))``, ``normals[i] · com[steps[i]] ≥ bounds[i]`` (None: no such rows)
    keep_out: tuple[NDArray[np.int64], Array, Array] | None = None
    _segments: list[tuple[int, int, bool]] | None = field(default=None, repr=False)

    def segments(self) -> list[tuple[int, int, bool]]:
        """Maximal runs ``(k0, k1, in_contact)`` of intervals ``k0 ≤ k < k1`` within the horizon."""
        if self._segments is None:
            stance = self.contact[: self.n].any(axis=1)
            edges = np.flatnonzero(stance[1:] != stance[:-1]) + 1
            bounds = [0, *edges.tolist(), self.n]
            self._segments = [(a, b, bool(stance[a])) for a, b in itertools.pairwise(bounds)]
        return self._segments

    def make_reference(
        self,
        oracle: str,
        com: Array,
        com_velocity: Array,
        rotation_vector: Array,
        angular_velocity: Array,
        foot_forces: Array | None = None,
        foot_moments: Array | None = None,
        info: Mapping[str, Any] | None = None,
        foot_positions: Array | None = None,
    ) -> Reference:
        """Package an SRB trajectory ``(n+1, 3)`` arrays into a :class:`Reference` of the base.

        The reference shares the plan's contact, foot and phase arrays (a plan belongs to one query)."""
        com, com_velocity = np.ascontiguousarray(com), np.ascontiguousarray(com_velocity)
        rotation_vector = np.ascontiguousarray(rotation_vector)
        angular_velocity = np.ascontiguousarray(angular_velocity)
        quat, position, linear_velocity = kernels.base_trajectory(
            com, com_velocity, rotation_vector, angular_velocity, self.quaternion0, self.com_offset_base
        )
        return self.package(
            oracle, com, com_velocity, rotation_vector, angular_velocity, quat, position, linear_velocity,
            foot_forces, foot_moments, info, foot_positions,
        )  # fmt: skip

    def package(
        self,
        oracle: str,
        com: Array,
        com_velocity: Array,
        rotation_vector: Array,
        angular_velocity: Array,
        quaternion: Array,
        position: Array,
        linear_velocity: Array,
        foot_forces: Array | None,
        foot_moments: Array | None,
        info: Mapping[str, Any] | None,
        foot_positions: Array | None = None,
    ) -> Reference:
        """A :class:`Reference` from its world arrays (no conversion; see :meth:`make_reference`)."""
        n1 = self.n + 1
        return Reference(
            t=self.t[:n1].copy(),
            dt=self.dt,
            position=position,
            quaternion=quaternion,
            linear_velocity=linear_velocity,
            angular_velocity=angular_velocity,
            com_position=com,
            com_velocity=com_velocity,
            rotation_vector=rotation_vector,
            contact=self.contact[:n1],
            foot_positions=self.foot_positions[:n1] if foot_positions is None else foot_positions,
            phase=self.phase[:n1],
            mode=self.mode,
            oracle=oracle,
            foot_forces=foot_forces,
            foot_moments=foot_moments,
            info=dict(info or {}),
        )


@functools.lru_cache(maxsize=64)
def _times(m: int, dt: float) -> Array:
    """``k dt`` for ``k < m`` (read-only, shared)."""
    t = np.arange(m) * dt
    t.flags.writeable = False
    return t


_FLAT = FlatTerrain(0.0)
_NO_ANCHOR = np.full(2, np.nan)  # plan_demand: the first stance's feet are under the CoM


def _height(terrain: Terrain, x: float, y: float) -> float:
    """Ground height [m] at world (``x``, ``y``) [m]; ``ValueError`` naming the terrain if it gives no
    finite one."""
    if type(terrain) is FlatTerrain:
        height = float(terrain.height)
    else:
        try:
            heights = terrain_height(terrain, np.array([x]), np.array([y]))
        except Exception as exc:  # a user's terrain: name it, whatever it raised
            raise ValueError(f"terrain: {type(terrain).__name__}.height_at([{x!r}], ...) raised {exc!r}") from exc
        if heights.shape != (1,):
            raise ValueError(
                f"terrain: {type(terrain).__name__}.height_at(x) must return the shape of x, (1,); got {heights.shape}"
            )
        height = float(heights[0])
    if not math.isfinite(height):
        raise ValueError(f"terrain: {type(terrain).__name__}.height_at([{x!r}], ...) gave {height!r}, not a height")
    return height


_FLIGHTS: dict[tuple, tuple[float, float]] = {}


@dataclass(frozen=True)
class FlipPush:
    """The clearance schedule's take-off push for a vertical take-off speed: ``time`` [s] (the last part of
    the take-off stance), ``stroke`` [m] the CoM travels up in it, ``extension`` [m] above standing at
    take-off (the rest of the stroke is the crouch below standing it starts from), ``spinup`` [s] the
    time of the angular acceleration (its end is the take-off)."""

    time: float
    stroke: float
    extension: float
    spinup: float

    @property
    def crouch(self) -> float:
        return self.stroke - self.extension


def flip_push(timing: ModeTiming, takeoff_speed: float) -> FlipPush:
    """The push that reaches ``takeoff_speed`` [m/s] at a constant acceleration over the timing's stroke
    (shorter if the take-off stance leaves no time for it: at most 80 % of ``flip_stance``)."""
    v = max(float(takeoff_speed), 1e-6)
    T = min(2.0 * timing.flip_push_stroke / v, 0.8 * timing.flip_stance)
    stroke = 0.5 * v * T
    extension = min(timing.flip_extension, stroke)
    return FlipPush(T, stroke, extension, min(timing.flip_spinup, T))


def flip_travel_time(timing: ModeTiming, push: FlipPush) -> float:
    """The time [s] before take-off over which the clearance schedule's flip accelerates along its
    direction from rest (``timing.flip_travel``): the push's, or the whole take-off stance's."""
    return push.time if timing.flip_travel == "push" else timing.flip_stance  # the push is within the stance


def flip_rate(timing: ModeTiming, push: FlipPush, flight_time: float) -> float:
    """The clearance schedule's flip rate [rad/s] in flight: spun up from rest over ``push.spinup`` before
    take-off, held through the ``flight_time`` [s], stopped over ``timing.flip_spin_stop`` after touchdown,
    2π in all."""
    return 2.0 * math.pi / (flight_time + 0.5 * push.spinup + 0.5 * max(timing.flip_spin_stop, 0.0))


_FORCES: dict[tuple, float] = {}


def _leg_force(robot: RobotModel) -> float:
    """The vertical force [N] all feet together can press at the nominal pose (the actuator-derived bound)."""
    key = (robot.source, robot.foot_names, robot.nominal_q.tobytes())
    if key not in _FORCES:
        _FORCES[key] = float(np.sum(foot_force_bounds(robot)))
    return _FORCES[key]


def flip_flight(
    robot: RobotModel, timing: ModeTiming, fall: float, direction: tuple[float, float], edge: float
) -> tuple[float, float]:
    """The vertical take-off speed [m/s] and horizontal flight distance [m] of a flip: with
    ``timing.flip_schedule == "fixed"`` the timing's own; else the take-off of least kinetic energy
    (``v² + (D/t_fl)²``, over a grid from the timing's values up to its limits) whose ballistic flight
    keeps every point of the body envelope at least ``flip_clearance`` above the platform's top while
    the point is over the platform (``edge`` m ahead of the start along the heading-frame
    ``direction``), the body turning as the plan turns it (spun up in the push, then at a constant
    rate to 2π at touchdown), from the take-off point and height the push (:func:`flip_push`) leaves.
    Only take-offs whose push the legs can deliver count: the push's vertical force ``m (g + v / T)``
    within the feet's actuator-derived bound (:func:`ogmp.models.limits.foot_force_bounds`). Without
    such a take-off within the limits, the one of largest clearance."""
    v0, D0 = timing.flip_takeoff_speed, timing.flip_distance
    if timing.flip_schedule == "fixed":
        return v0, D0
    fall, edge = math.ceil(fall * 100.0) / 100.0, math.ceil(edge * 100.0) / 100.0  # cm steps, cached
    key = (robot.source, fall, direction, edge, timing)
    if key in _FLIGHTS:
        return _FLIGHTS[key]
    g = GRAVITY
    points = body_envelope(robot).points  # (k, 3) base frame
    c_body = np.asarray(robot.com_offset_base, dtype=float)
    z_nom = float(robot.nominal_com_height)
    force = _leg_force(robot)
    d = np.array([direction[0], direction[1], 0.0])
    axis = np.array([-direction[1], direction[0], 0.0])  # ẑ × direction
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    speeds = np.arange(v0, max(timing.flip_max_takeoff_speed, v0) + 1e-9, 0.25)
    distances = np.arange(D0, max(timing.flip_max_distance, D0) + 1e-9, 0.05)
    tau = np.linspace(0.0, 1.0, 41)  # flight fraction
    feasible: list[tuple[float, float, float]] = []  # (energy, v, D)
    fallback: tuple[float, float, float] = (-np.inf, v0, D0)  # (margin, v, D)
    for v in speeds:
        push = flip_push(timing, v)
        deliverable = robot.mass * (g + v / push.time) <= force
        t_fl = (v + math.sqrt(v * v + 2.0 * g * fall)) / g
        t = tau * t_fl
        omega = flip_rate(timing, push, t_fl)
        theta = 0.5 * omega * push.spinup + omega * t
        # Rodrigues about the axis, per sample: (nt, 3, 3)
        R = np.eye(3) + np.sin(theta)[:, None, None] * K + (1 - np.cos(theta))[:, None, None] * (K @ K)
        rel = (points - c_body) @ np.swapaxes(R, 1, 2)  # (nt, k, 3) envelope points from the CoM, world axes
        height = z_nom + push.extension + v * t - 0.5 * g * t * t  # the CoM above the platform top
        travel = distances[:, None] * (0.5 * flip_travel_time(timing, push) / t_fl + tau[None, :])  # (nD, nt)
        along = travel[:, :, None] + (rel @ d)[None, :, :]  # (nD, nt, k)
        above = height[:, None] + rel[:, :, 2]  # (nt, k) each point above the top
        over = along <= edge + timing.flip_clearance  # over the platform, or within the margin of its edge
        margin = np.where(over, above[None] - timing.flip_clearance, np.inf).min(axis=(1, 2))  # (nD,)
        ok = np.flatnonzero(margin >= 0)
        if len(ok) and deliverable:
            D = round(float(distances[ok[0]]), 6)
            feasible.append((float(v * v + (D / t_fl) ** 2), float(v), D))
        elif margin.max() > fallback[0]:
            fallback = (float(margin.max()), float(v), round(float(distances[int(np.argmax(margin))]), 6))
    best = min(feasible)[1:] if feasible else fallback[1:]
    _FLIGHTS[key] = best
    return _FLIGHTS[key]


def keep_out(
    robot: RobotModel,
    timing: ModeTiming,
    pose: Array,
    contact: NDArray[np.bool_],
    n: int,
    R0: Array,
    flip_edge: tuple[float, tuple[float, float], float],
) -> tuple[NDArray[np.int64], Array, Array]:
    """The half-spaces of a flip's flight samples within the horizon: with the body turned and raised as
    the demand ``pose (m, 6)`` has it (rotation vectors relative to ``R0``), every envelope point below the
    platform's top (plus the clearance) must be beyond its edge (plus the clearance), which bounds the
    CoM's travel along the direction from below. ``flip_edge`` = (top [m], direction (2,), edge [m] along
    the direction, world)."""
    top, (dx, dy), edge = flip_edge
    normal = np.array([dx, dy, 0.0])
    points = body_envelope(robot).points - np.asarray(robot.com_offset_base, dtype=float)
    ks = np.array([k for k in range(1, min(n, len(pose) - 1) + 1) if not contact[k].any()], dtype=np.int64)
    if len(ks) == 0:
        return ks, np.zeros((0, 3)), np.zeros(0)
    R = quat_to_matrix(quat_from_rotvec(pose[ks, 3:6])) @ R0  # every flight sample's orientation at once
    rel = points @ np.swapaxes(R, 1, 2)  # (nk, p, 3) envelope points from the CoM, world axes
    low = pose[ks, 2][:, None] + rel[:, :, 2] < top + timing.flip_clearance
    reach = np.where(low, rel @ normal, np.inf).min(axis=1)
    keep = np.isfinite(reach)
    steps = ks[keep]
    return steps, np.tile(normal, (len(steps), 1)), edge + timing.flip_clearance - reach[keep]


def hop_keep_out(
    robot: RobotModel,
    timing: ModeTiming,
    terrain: Terrain,
    pose: Array,
    contact: NDArray[np.bool_],
    n: int,
    yaw: float,
    reach: float = 0.15,
    *,
    dt: float,
) -> tuple[NDArray[np.int64], Array, Array] | None:
    """The half-spaces of a level body's flight samples over ``terrain``: at each flight sample within the
    horizon, the CoM's shifts along the heading (within ``reach`` m either way, on a 1 cm grid) for which
    the body envelope (level, at the heading) stays ``hop_clearance`` above the terrain under it, as
    bounds on the CoM's travel along the heading; a sample where the demand itself does not clear, or
    where every shift clears, adds none. None without any."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    normal = np.array([cy, sy, 0.0])
    shifts = np.arange(-reach, reach + 1e-9, 0.01)
    flight = [k for k in range(1, min(n, len(pose) - 1) + 1) if not contact[k].any()]
    if not flight:
        return None
    ks = np.array(flight)
    margin = np.empty((len(ks), len(shifts)))
    reaching = _reaching_samples(contact, dt, timing, pose, terrain, robot)[ks]
    for profile, rows in ((_lower_profile(robot), ~reaching), (_touchdown_profile(robot, timing), reaching)):
        if not rows.any():
            continue
        # the profile as world offsets at the heading
        ax, ay, az = profile[:, 0] * cy - profile[:, 1] * sy, profile[:, 0] * sy + profile[:, 1] * cy, profile[:, 2]
        kr = ks[rows]
        px = pose[kr, 0][:, None, None] + shifts[None, :, None] * cy + ax[None, None, :]
        py = pose[kr, 1][:, None, None] + shifts[None, :, None] * sy + ay[None, None, :]
        ground = terrain_height(terrain, px.ravel(), py.ravel()).reshape(px.shape)
        margin[rows] = (pose[kr, 2][:, None, None] + az[None, None, :] - ground).min(axis=2)  # (nk, ns)
    ok = margin >= timing.hop_clearance
    centre = len(shifts) // 2
    ns = len(shifts)
    bad = ~ok
    rows = ok[:, centre] & bad.any(axis=1)  # the demand clears, some shift does not
    if not rows.any():
        return None
    along_now = pose[ks, 0] * cy + pose[ks, 1] * sy
    below = bad[:, :centre].any(axis=1) & rows
    above = bad[:, centre + 1 :].any(axis=1) & rows
    last_below = centre - 1 - np.argmax(bad[:, :centre][:, ::-1], axis=1)  # the nearest bad shift behind
    first_above = centre + 1 + np.argmax(bad[:, centre + 1 :], axis=1)  # and ahead
    lower = along_now + shifts[np.minimum(last_below + 1, ns - 1)]
    upper = along_now + shifts[np.maximum(first_above - 1, 0)]
    steps = np.concatenate([ks[below], ks[above]]).astype(np.int64)
    normals = np.concatenate([np.tile(normal, (int(below.sum()), 1)), np.tile(-normal, (int(above.sum()), 1))])
    bounds = np.concatenate([lower[below], -upper[above]])
    return steps, normals, bounds


def _reaching_samples(
    contact: NDArray[np.bool_], dt: float, timing: ModeTiming, pose: Array, terrain: Terrain, robot: RobotModel
) -> NDArray[np.bool_]:
    """Per sample of a contact schedule ``(m, n_feet)`` at ``dt`` [s]: whether it is a flight sample within
    ``timing.hop_reach_time`` of a crouched touchdown (the demand's CoM, ``pose (m, 6)``, more than half of
    ``hop_touchdown_crouch`` below standing over the terrain there), where the legs reach for it bent (a
    flight still going at the last sample is taken to touch down at the next). All False unless
    ``timing.hop_touchdown`` is "crouched"."""
    airborne = ~np.asarray(contact, dtype=bool).any(axis=1)
    m = len(airborne)
    if timing.hop_touchdown != "crouched":
        return np.zeros(m, dtype=bool)
    k = np.arange(m)
    touchdown = np.minimum.accumulate(np.where(airborne, m, k)[::-1])[::-1]  # the first contact sample from k on
    td = np.minimum(touchdown, m - 1)
    ground = terrain_height(terrain, pose[td, 0], pose[td, 1])
    crouched = pose[td, 2] - ground < robot.nominal_com_height - 0.5 * timing.hop_touchdown_crouch
    return airborne & crouched & ((touchdown - k) * dt < timing.hop_reach_time + 1e-9)


def reference_keep_out(
    ref: Reference, robot: RobotModel, terrain: Terrain | None, timing: ModeTiming | None = None
) -> tuple[NDArray[np.int64], Array, Array] | None:
    """The clearance half-spaces (:attr:`ModePlan.keep_out`) of a reference's own pose: for a flip, those
    of :func:`keep_out` against the platform of ``terrain`` (a :class:`PlatformTerrain`; otherwise the one
    the plan assumes: ``params.h`` high, its edge ``timing.flip_edge_distance`` ahead along the flip's
    direction); for the other modes on a terrain that is not flat, :func:`hop_keep_out`. None without any."""
    timing = timing if timing is not None else ModeTiming()
    pose = np.hstack([ref.com_position, ref.rotation_vector])
    R0 = quat_to_matrix(ref.quaternion[0])
    contact = np.asarray(ref.contact, dtype=bool)
    n = ref.horizon
    yaw = float(heading_yaw(ref.quaternion[0]))
    if ref.mode.mode == "flip":
        if isinstance(terrain, PlatformTerrain):
            dx, dy = terrain.direction
            edge = terrain.edge + terrain.origin[0] * dx + terrain.origin[1] * dy
            top = float(terrain.height)
        else:
            fdx, fdy = FLIP_VECTORS[str(ref.mode.params["direction"])]
            cy, sy = math.cos(yaw), math.sin(yaw)
            dx, dy = fdx * cy - fdy * sy, fdx * sy + fdy * cy
            com0 = ref.com_position[0]
            edge = float(com0[0] * dx + com0[1] * dy) + timing.flip_edge_distance
            top = float(ref.mode.params["h"])
        return keep_out(robot, timing, pose, contact, n, R0, (top, (dx, dy), float(edge)))
    if terrain is None or type(terrain) is FlatTerrain:
        return None
    return hop_keep_out(robot, timing, terrain, pose, contact, n, yaw, dt=ref.dt)


def _eased(t0: float, t1: float, x0: float, x1: float, kind: str, samples: int = 12) -> list[tuple[float, float]]:
    """Knots ``(t, x)`` from ``(t0, x0)`` to ``(t1, x1)`` (the first left out): ``"accelerate"`` from rest
    at a constant rate, ``"decelerate"`` to rest at a constant rate, ``"smooth"`` a cosine (rest at both)."""
    s = np.linspace(0.0, 1.0, samples + 1)[1:]
    if kind == "accelerate":
        f = s * s
    elif kind == "decelerate":
        f = s * (2.0 - s)
    else:
        f = 0.5 - 0.5 * np.cos(np.pi * s)
    return [(t0 + float(a) * (t1 - t0), x0 + float(b) * (x1 - x0)) for a, b in zip(s, f, strict=True)]


@dataclass(frozen=True)
class Hop:
    """A take-off stance, ballistic flight and landing along the heading: knots ``(t, x)`` of the travel
    ``along`` [m] and of the CoM height ``z`` [m] (absolute), the take-off time ``takeoff`` [s] and the
    flight time ``flight`` [s]; ``crouched`` whether it touches down crouched (``ModeTiming.hop_touchdown``)."""

    along: list[tuple[float, float]]
    z: list[tuple[float, float]]
    takeoff: float
    flight: float
    crouched: bool = False


def ballistic_hop(
    timing: ModeTiming, T_s: float, z_to: float, z_land: float, z_apex: float, w: float, v0: float = 0.0,
    dt: float = 0.0, v_start: float | None = None,
) -> Hop:  # fmt: skip
    """The hop that stands at height ``z_to`` [m] until the push, takes off at ``T_s`` [s] with the legs
    extended, flies ballistically through the CoM apex ``z_apex`` [m] and lands standing at ``z_land`` [m]
    after travelling ``w`` [m] from the start (approach, push, flight and landing together), approaching
    at ``v0`` [m/s] and flying at one horizontal speed (the push accelerates from one to the other). With
    a control step ``dt`` [s], the take-off and the touchdown fall on steps: both times round up to one,
    the take-off speed follows from the flight time. ``v_start`` [m/s]: the speed along the heading at the
    start, from which the approach (up to the push) reaches ``v0`` at a constant acceleration of at most
    ``timing.hop_approach_accel``, the take-off delayed where the approach is too short (None: ``v0``
    from the start)."""
    g = GRAVITY
    stroke, e = timing.hop_push_stroke, timing.hop_extension
    # a crouched touchdown only where the hop lands higher than it took off (onto a block: a short fall);
    # a level or downward landing touches down extended, to stop its fall over the whole stroke
    crouched = timing.hop_touchdown == "crouched" and z_land > z_to + 0.01
    # the apex is given for standing heights: the legs' extension at take-off and touchdown raises it (a
    # crouched touchdown: the apex clears the extended take-off and the crouched touchdown instead)
    clearance = max(z_apex - max(z_to, z_land), 1e-3)
    td_offset = -timing.hop_touchdown_crouch if crouched else e
    z_apex = max(z_to + e, z_land + td_offset) + clearance
    v_start = v0 if v_start is None else float(v_start)
    ramp_time = abs(v0 - v_start) / timing.hop_approach_accel  # the approach's speed change at the bound

    def stance_and_push(v_z: float, T_s: float, step: float) -> tuple[float, float]:
        """The stance and the push time at take-off speed ``v_z``: the stance lengthened (on steps of ``step``
        if positive) to the free push time plus ``ramp_time``, so that the approach before the push, T_s less
        min(free, 0.8 T_s), is at least ``ramp_time`` whether or not the cap binds."""
        free = 2.0 * stroke / max(v_z, 1e-6)
        if ramp_time > 0:
            need = free + ramp_time
            T_s = max(T_s, math.ceil(need / step - 1e-9) * step if step > 0 else need)
        return T_s, min(free, 0.8 * T_s)

    e_used = e
    for _ in range(8):  # the push's stroke and extension: a fixed point where the stance is too short
        v_z = math.sqrt(2.0 * g * max(z_apex - z_to - e_used, 1e-6))
        T_s, T_p = stance_and_push(v_z, T_s, 0.0)
        e_used = min(e, 0.5 * v_z * T_p)
    z_off, z_low = z_to + e_used, z_to + e_used - 0.5 * v_z * T_p
    z_td = z_land + (td_offset if crouched else e_used)
    t_fl = v_z / g + math.sqrt(2.0 * max(z_apex - z_td, 0.0) / g)
    if dt > 0:  # take-off and touchdown on control steps (a transition inside a step is no step's to make)
        T_s = math.ceil(T_s / dt - 1e-9) * dt
        t_fl = math.ceil(t_fl / dt - 1e-9) * dt
        for _ in range(8):  # the take-off speed that flies from the take-off to the touchdown height in t_fl
            z_td = z_land + (td_offset if crouched else e_used)
            v_z = (z_td - z_to - e_used + 0.5 * g * t_fl * t_fl) / t_fl
            T_s, T_p = stance_and_push(v_z, T_s, dt)
            e_used = min(e, 0.5 * v_z * T_p)
        z_off, z_low = z_to + e_used, z_to + e_used - 0.5 * v_z * T_p
        z_td = z_land + (td_offset if crouched else e_used)
    v_td = g * t_fl - v_z
    T_d = min(2.0 * timing.hop_landing_stroke / max(v_td, 1e-6), 0.2)
    T_app = T_s - T_p
    s_a = 0.5 * (v_start + v0) * T_app + 0.5 * v0 * T_p  # the approach's travel, and the push's at v0
    v_h = max(w - s_a, 0.0) / (0.5 * T_p + t_fl + 0.5 * T_d)
    t_td = T_s + t_fl
    z_bottom = z_td - 0.5 * v_td * T_d
    z = [(0.0, z_to), *_eased(0.0, T_s - T_p, z_to, z_low, "smooth", 6)]
    z += _eased(T_s - T_p, T_s, z_low, z_off, "accelerate")
    arc = np.linspace(0.0, t_fl, max(13, math.ceil(4.0 * t_fl / dt) + 1) if dt > 0 else 25)[1:]
    z += [(T_s + float(a), float(z_off + v_z * a - 0.5 * g * a * a)) for a in arc]
    z += _eased(t_td, t_td + T_d, z_td, z_bottom, "decelerate", 6)
    # the rise back to standing; from a crouched touchdown's deeper bottom it takes long enough that the
    # cosine's deceleration stays within g / 2 (the legs never pull on the ground): T >= π sqrt(Δz / g)
    T_r = (
        max(timing.hop_recovery, math.pi * math.sqrt(max(z_land - z_bottom, 0.0) / g))
        if crouched
        else timing.hop_recovery
    )
    z += _eased(t_td + T_d, t_td + T_d + T_r, z_bottom, z_land, "smooth", 12 if crouched else 6)
    x_p = 0.5 * (v_start + v0) * T_app  # where the push starts
    if v_start != v0 and T_app > 0:  # the approach's speed ramp from v_start to v0
        ramp = np.linspace(0.0, T_app, max(13, math.ceil(4.0 * T_app / dt) + 1) if dt > 0 else 25)[1:]
        approach = [(float(a), float(v_start * a + 0.5 * (v0 - v_start) / T_app * a * a)) for a in ramp]
    else:
        approach = [(T_app, x_p)]
    push = [(T_s - T_p + float(a), x_p + v0 * float(a) + 0.5 * (v_h - v0) / T_p * float(a) ** 2)
            for a in np.linspace(0.0, T_p, 13)[1:]]  # fmt: skip
    x_to = push[-1][1]
    along = [(0.0, 0.0), *approach, *push, (t_td, x_to + v_h * t_fl)]
    along += _eased(t_td, t_td + T_d, x_to + v_h * t_fl, x_to + v_h * t_fl + 0.5 * v_h * T_d, "decelerate", 6)
    return Hop(along, z, T_s, t_fl, crouched)


_PROFILES: dict[tuple, Array] = {}


def _lower_profile(robot: RobotModel, crouch: float = 0.0) -> Array:
    """The body envelope's lowest point per 1 cm of its length ``(k, 3)`` [m, from the CoM, base frame]: what
    a level body can touch first over a terrain that varies along the heading (a track's blocks and gaps).
    ``crouch`` > 0: with the legs bent to lower the base by that much [m], the feet in place
    (:func:`ogmp.models.limits.leg_configuration`), from that pose's own CoM; 0 the nominal pose."""
    key = (robot.source, robot.foot_names, np.asarray(robot.nominal_q).tobytes(), round(crouch, 4))
    if key not in _PROFILES:
        if crouch > 0:
            q = leg_configuration(robot, -crouch)[0]
            rel = body_envelope(robot, q).points - com_offset(robot, q)
        else:
            rel = body_envelope(robot).points - np.asarray(robot.com_offset_base, dtype=float)
        bins = np.round(rel[:, 0] / 0.01).astype(np.int64)
        order = np.lexsort((rel[:, 2], bins))
        _PROFILES[key] = rel[order[np.r_[True, bins[order][1:] != bins[order][:-1]]]]
    return _PROFILES[key]


def _touchdown_profile(robot: RobotModel, timing: ModeTiming) -> Array:
    """The envelope profile (:func:`_lower_profile`) of the legs reaching for a hop's touchdown: the nominal
    pose, or the crouched touchdown's bent legs."""
    return _lower_profile(robot, timing.hop_touchdown_crouch if timing.hop_touchdown == "crouched" else 0.0)


def _hop_margin(
    robot: RobotModel, timing: ModeTiming, terrain: Terrain, com0: Array, yaw: float, hop: Hop, dt: float
) -> float:
    """The least height [m] of the body envelope (level, at the heading) above the terrain under it, over
    the hop's flight and landing (from take-off to the end of its knots). For a crouched touchdown
    (``hop.crouched``), the legs reaching for the touchdown (its last ``hop_reach_time``) have the crouched pose and
    must only stay out of the terrain (their shins are a few cm over the soles: the margin counts
    ``hop_clearance`` more), and the stance after the touchdown, on the surface the feet were planned on
    (checked by :func:`clear_hop`), is not checked."""
    t1 = max(hop.along[-1][0], hop.z[-1][0])
    t = np.arange(hop.takeoff, t1 + 1e-9, 0.5 * dt)
    ta, xa = np.array(hop.along).T
    tz, za = np.array(hop.z).T
    a = np.interp(t, ta, xa)
    z = np.interp(t, tz, za)
    if not hop.crouched:
        return _profile_margin(_lower_profile(robot), terrain, com0, yaw, a, z)
    since = t - hop.takeoff
    reaching = (since > hop.flight - timing.hop_reach_time + 1e-9) & (since <= hop.flight + 1e-9)
    margin = np.inf
    rows_of = ((_lower_profile(robot), since < hop.flight - timing.hop_reach_time + 1e-9, 0.0),
               (_touchdown_profile(robot, timing), reaching, timing.hop_clearance))  # fmt: skip
    for profile, rows, extra in rows_of:
        if rows.any():
            margin = min(margin, _profile_margin(profile, terrain, com0, yaw, a[rows], z[rows]) + extra)
    return float(margin)


def _profile_margin(low: Array, terrain: Terrain, com0: Array, yaw: float, along: Array, z: Array) -> float:
    """The least height [m] of the envelope profile ``low (k, 3)`` above the terrain, for the CoM ``along``
    [m] the heading from ``com0`` at heights ``z`` [m] (both ``(t,)``)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    px = com0[0] + along[:, None] * cy + low[None, :, 0] * cy - low[None, :, 1] * sy
    py = com0[1] + along[:, None] * sy + low[None, :, 0] * sy + low[None, :, 1] * cy
    ground = terrain_height(terrain, px.ravel(), py.ravel()).reshape(px.shape)
    return float((z[:, None] + low[None, :, 2] - ground).min())


def clear_hop(
    robot: RobotModel, timing: ModeTiming, terrain: Terrain, com0: Array, yaw: float, dt: float,
    T_s: float, z_to: float, z_land: float, z_apex: float, w: float, v0: float = 0.0, v_start: float | None = None,
) -> tuple[Hop, float]:  # fmt: skip
    """The :func:`ballistic_hop` of least change whose body envelope clears the terrain by
    ``hop_clearance``: first the landing moved on (up to ``hop_max_shift``), then the apex raised (up to
    ``hop_max_raise``). Returns the hop and its margin [m] (negative if none within the limits clears).
    ``v_start``: the hop's speed at the start (``ballistic_hop``)."""
    best: tuple[float, Hop] | None = None
    shifts = np.arange(0.0, timing.hop_max_shift + 1e-9, 0.05)
    raises = np.arange(0.0, timing.hop_max_raise + 1e-9, 0.05)
    surface = z_land - float(robot.nominal_com_height)
    cy, sy = math.cos(yaw), math.sin(yaw)
    feet = np.asarray(robot.foot_offsets_com, dtype=float)
    # the landings on the planned surface (the hop ends w + shift along the heading; checked there first,
    # before any hop is built, so that a query whose terrain says otherwise costs little)
    ends = w + shifts
    ex = com0[0] + ends[:, None] * cy + feet[None, :, 0] * cy - feet[None, :, 1] * sy
    ey = com0[1] + ends[:, None] * sy + feet[None, :, 0] * sy + feet[None, :, 1] * cy
    on_surface = np.all(np.abs(terrain_height(terrain, ex.ravel(), ey.ravel()).reshape(ex.shape) - surface) <= 0.02,
                        axis=1)  # fmt: skip
    for raise_ in raises:
        for shift in shifts[on_surface]:
            hop = ballistic_hop(timing, T_s, z_to, z_land, z_apex + raise_, w + shift, v0, dt, v_start)
            # the feet must land on the surface the landing was planned on (not over a pit or on a block)
            t_td = hop.takeoff + hop.flight
            ta, xa = np.array(hop.along).T
            a = np.interp([t_td, ta[-1]], ta, xa)
            fx = com0[0] + a[:, None] * cy + feet[None, :, 0] * cy - feet[None, :, 1] * sy
            fy = com0[1] + a[:, None] * sy + feet[None, :, 0] * sy + feet[None, :, 1] * cy
            ground = terrain_height(terrain, fx.ravel(), fy.ravel())
            if np.any(np.abs(ground - surface) > 0.02):
                continue
            margin = _hop_margin(robot, timing, terrain, com0, yaw, hop, dt)
            if margin >= timing.hop_clearance:
                return hop, margin
            if best is None or margin > best[0]:
                best = (margin, hop)
    if best is None:  # no landing on the planned surface within the limits: the one asked for
        hop = ballistic_hop(timing, T_s, z_to, z_land, z_apex, w, v0, dt, v_start)
        return hop, _hop_margin(robot, timing, terrain, com0, yaw, hop, dt)
    return best[1], best[0]


def build_plan(
    robot: RobotModel,
    base: BaseState,
    mode: str,
    params: dict[str, Any],
    terrain: Terrain | None,
    *,
    dt: float,
    default_horizon: int,
    horizon: int | None,
    timing: ModeTiming,
    extra_steps: int = 0,
    feet_down: bool = False,
) -> ModePlan:
    """Build the Ξ_li demand and contact schedule of ``mode`` from ``base`` (validated inputs); with
    ``feet_down`` the start is a stance whatever the CoM's height (see :meth:`Oracle.query`)."""
    g = GRAVITY
    terrain = terrain if terrain is not None else _FLAT
    q0 = base.quaternion
    R0, com0, vcom0, yaw, level = kernels.query_frame(
        q0, base.position, base.linear_velocity, base.angular_velocity, robot.com_offset_base
    )
    cy, sy = math.cos(yaw), math.sin(yaw)
    z_nom = float(robot.nominal_com_height)
    z0 = float(com0[2])
    x_here, y_here = float(com0[0]), float(com0[1])  # where the mode starts (the touchdown point, if airborne)
    ground0 = _height(terrain, x_here, y_here)
    # an airborne start (the CoM above its standing height over the ground below): every mode but the
    # flip begins with the ballistic flight to touchdown, when the CoM falls to its standing height
    # (with the ballistic hop profile: touchdown with the legs extended, the fall stopped over the landing
    # stroke as a hop lands, and the mode starts at the bottom of that stroke)
    t_air, t_land, drift, z_air = 0.0, 0.0, np.zeros(2), [(0.0, z0)]
    if mode != "flip" and not feet_down and z0 - (ground0 + z_nom) > timing.airborne_clearance:
        vz = float(vcom0[2])
        e_td = timing.hop_extension if timing.hop_profile == "ballistic" else 0.0
        ground_td = ground0
        for _ in range(2):  # the ground under the touchdown point (once more where the flight ends)
            t_air = (vz + math.sqrt(vz * vz + 2.0 * g * max(z0 - ground_td - z_nom - e_td, 0.0))) / g
            drift = np.asarray(vcom0[:2], dtype=float) * t_air
            ground_td = _height(terrain, float(com0[0] + drift[0]), float(com0[1] + drift[1]))
        z_td = ground_td + z_nom + e_td
        arc = np.linspace(0.0, t_air, max(3, math.ceil(4.0 * t_air / dt) + 1))[1:-1]
        z_air += [(float(a), float(z0 + vz * a - 0.5 * g * a * a)) for a in arc]  # the ballistic fall
        z_air.append((t_air, z_td))
        t_land = t_air
        if timing.hop_profile == "ballistic":
            v_td = g * t_air - vz
            T_d = min(2.0 * timing.hop_landing_stroke / max(v_td, 1e-6), 0.2)
            z_air += _eased(t_air, t_air + T_d, z_td, z_td - 0.5 * v_td * T_d, "decelerate", 6)
            t_land = t_air + T_d
            drift = np.asarray(vcom0[:2], dtype=float) * t_land
        x_here, y_here = float(com0[0] + drift[0]), float(com0[1] + drift[1])
        ground0, z0 = ground_td, z_air[-1][1]
        vcom0_mode = np.array([vcom0[0], vcom0[1], 0.0 if t_land > t_air else vz - g * t_air])
    else:
        vcom0_mode = vcom0

    if mode == "flip":
        fall = float(params["h"])
        fdx, fdy = FLIP_VECTORS[str(params["direction"])]
        if isinstance(terrain, PlatformTerrain):  # the edge's distance ahead of the start
            edge = float(terrain.edge - terrain.along(float(com0[0]), float(com0[1])))
        else:
            edge = timing.flip_edge_distance
        flip_v, flip_D = flip_flight(robot, timing, fall, (fdx, fdy), edge)
        if timing.flip_schedule != "fixed":  # touchdown on a control step (see ballistic_hop)
            t_fl = math.ceil(timing.flip_flight_time(fall, flip_v) / dt - 1e-9) * dt
            flip_v = (0.5 * g * t_fl * t_fl - fall) / t_fl
        if horizon is None:
            horizon = math.ceil(timing.flip_duration(fall, flip_v) / dt - 1e-9)
    n = int(horizon if horizon is not None else default_horizon)
    m = n + 1 + int(extra_steps)
    t = _times(m, dt)
    t_far = t[-1] + 1.0
    T_h = n * dt

    # piecewise-linear profiles (time [s], value): forward and lateral travel along the heading [m],
    # CoM height [m], flip angle [rad]
    fwd: list[tuple[float, float]] = [(0.0, 0.0)]
    lat: list[tuple[float, float]] = [(0.0, 0.0)]
    z_knots: list[tuple[float, float]] = [(0.0, z0)]
    phi: list[tuple[float, float]] = [(0.0, 0.0)]
    axis = (0.0, 0.0, 0.0)
    # contact phases: start times [s], in contact, surface height [m]
    phase_start: list[float] = [0.0]
    phase_contact: list[bool] = [True]
    phase_height: list[float] = [ground0]
    duration = T_h
    stance_anchor = _NO_ANCHOR  # where the feet of the first stance are, if not under the CoM
    flip_edge = None  # a flip's platform edge: (top height [m], horizontal direction (2,), edge [m] along it)
    # a ballistic hop's speed along the heading at the query, where its approach starts from the state's
    v_start = float(vcom0_mode[0] * cy + vcom0_mode[1] * sy) if timing.hop_approach == "state" else None

    if mode == "pace":
        v = float(params["v"])
        fwd.append((t_far, v * t_far))
        z_knots.append((timing.level_time, ground0 + z_nom))
        cycle = timing.pace_stance + timing.pace_flight
        hops = range(math.floor(t_far / cycle) + 1)
        if timing.pace_flight > 0:
            phase_start = [k * cycle + s for k in hops for s in (0.0, timing.pace_stance)]
            phase_contact = [True, False] * len(hops)
            if timing.hop_profile == "ballistic":
                # each hop's flight a ballistic arc, each stance turning the fall into the next rise at a
                # constant rate: the CoM bounces between standing and g T_f (T_f + T_s) / 8 above it
                T_s, T_f = timing.pace_stance, timing.pace_flight
                v_z = 0.5 * g * T_f
                a_s = 2.0 * v_z / T_s
                lift = v_z * v_z / (2.0 * a_s)  # the stance's dip below its start height
                tau = np.linspace(0.0, 1.0, 13)[:-1]
                ts, tf = tau * T_s, tau * T_f
                start = np.arange(len(hops))[:, None] * cycle
                stance_bounce = np.tile(lift - v_z * ts + 0.5 * a_s * ts * ts, (len(hops), 1))
                # the first stance from rest at the query height to the bounce's take-off (a cubic)
                stance_bounce[0] = -v_z * ts * ts / (4.0 * T_s) + v_z * ts**3 / (2.0 * T_s * T_s)
                flight_bounce = np.tile(lift + v_z * tf - 0.5 * g * tf * tf, (len(hops), 1))
                times = np.hstack([start + ts, start + T_s + tf]).ravel()
                bounce = np.hstack([stance_bounce, flight_bounce]).ravel()
                zt, zv = np.array(z_knots).T
                z_knots = list(zip(times.tolist(), (np.interp(times, zt, zv) + bounce).tolist(), strict=True))
        else:
            phase_start, phase_contact = [k * cycle for k in hops], [True] * len(hops)
        phase_height = [ground0] * len(phase_start)
    elif mode == "jump":
        w, h = float(params["w"]), float(params["h"])
        z_to, z_land = ground0 + z_nom, ground0 + h + z_nom
        z_apex = max(z_to, z_land) + timing.jump_clearance
        T_s = timing.jump_stance
        if timing.hop_profile == "ballistic":
            if terrain is _FLAT:  # no terrain to clear: the hop asked for
                hop = ballistic_hop(timing, T_s, z_to, z_land, z_apex, w, 0.0, dt, v_start)
            else:
                hop, _ = clear_hop(robot, timing, terrain, np.array([x_here, y_here]), yaw, dt, T_s, z_to, z_land,
                                   z_apex, w, v_start=v_start)  # fmt: skip
            t_fl, T_s = hop.flight, hop.takeoff
            fwd, z_knots = hop.along, [(0.0, z0), *hop.z[1:]]
        else:
            t_up = math.sqrt(2.0 * (z_apex - z_to) / g)
            t_fl = t_up + math.sqrt(2.0 * (z_apex - z_land) / g)
            fwd += [(T_s, 0.0), (T_s + t_fl, w)]
            z_knots += [(T_s, z_to), (T_s + t_up, z_apex), (T_s + t_fl, z_land)]
        phase_start += [T_s, T_s + t_fl]
        phase_contact += [False, True]
        phase_height += [ground0, ground0 + h]
    elif mode == "leap":
        w, d = float(params["w"]), float(params["d"])
        x_to = max(0.0, w - timing.leap_takeoff_margin)
        T_a = max(timing.leap_min_stance, x_to / timing.leap_approach_speed)
        span = w + d + timing.leap_landing_margin - x_to
        t_fl = span / timing.leap_speed
        apex = g * t_fl**2 / 8.0
        z_lvl = ground0 + z_nom
        # land on whatever is there (a leap from block to block may land higher or lower)
        ground_land = _height(terrain, x_here + (x_to + span) * cy, y_here + (x_to + span) * sy)
        if ground_land < ground0 - 0.1:  # never plan a landing into the pit being leapt over
            ground_land = ground0
        z_land = ground_land + z_nom
        if timing.hop_profile == "ballistic":
            # the approach to the take-off point at its speed, pushing off in its end, then the hop
            if terrain is _FLAT:  # no terrain to clear: the hop asked for
                hop = ballistic_hop(timing, T_a, z_lvl, z_land, max(z_lvl, z_land) + apex, x_to + span, x_to / T_a, dt,
                                    v_start)  # fmt: skip
            else:
                hop, _ = clear_hop(robot, timing, terrain, np.array([x_here, y_here]), yaw, dt, T_a, z_lvl, z_land,
                                   max(z_lvl, z_land) + apex, x_to + span, x_to / T_a, v_start=v_start)  # fmt: skip
            t_fl, T_a = hop.flight, hop.takeoff
            fwd, z_knots = hop.along, [(0.0, z0), *hop.z[1:]]
        else:
            fwd += [(T_a, x_to), (T_a + t_fl, x_to + span)]
            z_knots += [(T_a, z_lvl), (T_a + t_fl / 2, max(z_lvl, z_land) + apex), (T_a + t_fl, z_land)]
        phase_start += [T_a, T_a + t_fl]
        phase_contact += [False, True]
        phase_height += [ground0, ground_land]
    elif mode == "flip":
        fall = float(params["h"])
        dx, dy = FLIP_VECTORS[str(params["direction"])]
        direction = (dx * cy - dy * sy, dx * sy + dy * cy)  # dx ex + dy ey (horizontal)
        axis = (-direction[1], direction[0], 0.0)  # ẑ × direction
        t_fl = timing.flip_flight_time(fall, flip_v)
        T_s = timing.flip_stance
        if timing.flip_schedule != "fixed":  # on control steps (above)
            T_s = math.ceil(T_s / dt - 1e-9) * dt
        v_up, D = flip_v, flip_D
        push = flip_push(timing, v_up)
        T_h = min(flip_travel_time(timing, push), T_s)  # the travel's acceleration before take-off (clearance)
        if timing.flip_schedule == "fixed":
            reach = D
        else:  # the take-off travels too
            reach = D + 0.5 * (D / t_fl) * T_h
        ground_land = _height(terrain, float(com0[0]) + reach * direction[0], float(com0[1]) + reach * direction[1])
        start_surface = ground_land + fall  # the platform top
        if not feet_down and z0 - (start_surface + z_nom) > timing.airborne_clearance:
            raise ValueError(
                f"state: a flip starts with its take-off stance on the platform (top {start_surface:.3f} m for "
                f"params.h = {fall!r}), but the CoM is {z0 - start_surface - z_nom:.3f} m above its standing "
                "height there: an airborne state cannot start a flip (query 'settle' to land)"
            )
        z_to = start_surface + z_nom
        if timing.flip_schedule != "fixed":  # the edge in world coordinates along the direction
            flip_edge = (start_surface, direction, float(com0[0] * direction[0] + com0[1] * direction[1]) + edge)
        if timing.flip_schedule == "fixed":  # the paper's: straight segments through the apex
            fwd += [(T_s, 0.0), (T_s + t_fl, dx * D)]
            lat += [(T_s, 0.0), (T_s + t_fl, dy * D)]
            z_knots += [(T_s, z_to), (T_s + v_up / g, z_to + v_up**2 / (2 * g)), (T_s + t_fl, ground_land + z_nom)]
            phi += [(max(T_s - timing.flip_lead, 0.0), 0.0), (T_s + t_fl, 2.0 * math.pi)]
        else:
            # the push (a crouch, then a constant acceleration to the take-off velocity, the flip rate
            # spun up at its end), the ballistic arc itself (so that Ξ_li flies it too), and the landing
            # (touchdown at the take-off extension, the fall stopped at a constant rate over the landing
            # stroke, then back up to standing)
            T_p, e = push.time, push.extension
            v_h = D / t_fl
            s_h = 0.5 * v_h * T_h  # travel along the direction before take-off
            z_low = z_to - push.crouch
            z_knots += _eased(0.0, T_s - T_p, z_to, z_low, "smooth")
            z_knots += _eased(T_s - T_p, T_s, z_low, z_to + e, "accelerate")
            along = [(T_s - T_h, 0.0), *_eased(T_s - T_h, T_s, 0.0, s_h, "accelerate")]
            arc = np.linspace(0.0, t_fl, max(13, math.ceil(4.0 * t_fl / dt) + 1))[1:]
            z_arc = z_to + e + v_up * arc - 0.5 * g * arc * arc
            z_knots += [(T_s + float(a), float(z)) for a, z in zip(arc, z_arc, strict=True)]
            along.append((T_s + t_fl, s_h + D))
            # the landing: the fall's vertical speed stopped over the stroke, the travel with it
            z_td = ground_land + z_nom + e
            v_td = math.sqrt(v_up * v_up + 2.0 * g * fall)
            stroke = max(timing.flip_landing_stroke, 1e-3)
            T_d = min(2.0 * stroke / v_td, 0.5 * timing.flip_landing)
            t_td = T_s + t_fl
            z_knots += _eased(t_td, t_td + T_d, z_td, z_td - 0.5 * v_td * T_d, "decelerate")
            z_knots += _eased(t_td + T_d, t_td + T_d + timing.flip_recovery, z_td - 0.5 * v_td * T_d,
                              ground_land + z_nom, "smooth")  # fmt: skip
            along += _eased(t_td, t_td + T_d, s_h + D, s_h + D + 0.5 * v_h * T_d, "decelerate")
            fwd += [(t, dx * a) for t, a in along]
            lat += [(t, dy * a) for t, a in along]
            omega = flip_rate(timing, push, t_fl)
            T_r, T_c = push.spinup, max(timing.flip_spin_stop, 0.0)
            phi += [(T_s - T_r, 0.0), *_eased(T_s - T_r, T_s, 0.0, 0.5 * omega * T_r, "accelerate"),
                    (t_td, 2.0 * math.pi - 0.5 * omega * T_c)]  # fmt: skip
            if T_c > 0:  # the landing stance stops the spin
                phi += _eased(t_td, t_td + T_c, 2.0 * math.pi - 0.5 * omega * T_c, 2.0 * math.pi, "decelerate")
        phase_start = [0.0, T_s, T_s + t_fl]
        phase_contact = [True, False, True]
        phase_height = [start_surface, start_surface, ground_land]
        duration = timing.flip_duration(fall, flip_v)
    elif mode == "settle":
        v = float(params["v"])
        v_fwd, v_lat = float(vcom0_mode[0] * cy + vcom0_mode[1] * sy), float(-vcom0_mode[0] * sy + vcom0_mode[1] * cy)
        if not math.isfinite(v):
            v = v_fwd
            params = {**params, "v": v}
        T = timing.settle_time
        # the feet land at the capture point v·sqrt(z/g) ahead and the CoM comes to rest above them
        reach = math.sqrt(z_nom / g)
        fwd.append((T, v * reach))
        lat.append((T, v_lat * reach))
        z_knots.append((T, ground0 + z_nom))
        stance_anchor = com0[:2] + drift + np.array([v * cy - v_lat * sy, v * sy + v_lat * cy]) * reach
    else:  # pragma: no cover - validated upstream
        raise ValueError(f"mode: unknown mode {mode!r}")

    if t_air > 0:  # the mode starts after the landing: its profiles and phases follow the flight
        fwd = [(0.0, 0.0), *((t + t_land, x + drift[0] * cy + drift[1] * sy) for t, x in fwd)]
        lat = [(0.0, 0.0), *((t + t_land, y - drift[0] * sy + drift[1] * cy) for t, y in lat)]
        z_knots = [*z_air, *((t + t_land, z) for t, z in z_knots[1:])]
        phi = [(0.0, 0.0), *((t + t_land, a) for t, a in phi)]
        if t_land > t_air and phase_contact[0]:  # the landing stance runs on into the mode's first stance
            phase_start = [0.0, t_air, *(t + t_land for t in phase_start[1:])]
        else:
            phase_start = [0.0, *(t + t_land for t in phase_start)]
        phase_contact = [False, *phase_contact]
        phase_height = [ground0, *phase_height]

    # --- the arrays (compiled): positions and rotation (level to upright heading, plus the flip angle
    # about its axis), velocities by central differences, the contact schedule and the planned foot
    # points (a stance foot stays where it touched down), and the frozen orientation: the average of
    # the demand where inputs act (inertia matters only there), taken as the mean of the rotation
    # vectors wrapped to angles in (-π, π] (exact for rotations about one axis: a flip's take-off near
    # 0 and landing near 2π average to near 0, not π).
    profiles = (fwd, lat, z_knots, phi)
    n_knots = max(len(p) for p in profiles)
    knots = np.empty((2, 4, n_knots))
    for i, p in enumerate(profiles):
        arr = np.asarray(p, dtype=float)  # (K_i, 2): times, values; a shorter profile repeats its last knot
        knots[:, i, : len(arr)] = arr.T
        knots[:, i, len(arr) :] = arr[-1][:, None]
    pose, rates, contact, feet, R_bar, phase = kernels.plan_demand(
        t,
        dt,
        n,
        com0,
        vcom0,
        base.angular_velocity,
        yaw,
        knots,
        level,
        timing.level_time,
        np.array(axis),
        np.array([phase_start, phase_contact, phase_height], dtype=float),
        stance_anchor,
        robot.foot_offsets_com,
        float(duration),
        R0,
    )

    if mode == "flip" and timing.flip_landing_feet == "momentum":
        feet = _momentum_landing_feet(robot, pose, rates, contact, feet, yaw)

    return ModePlan(
        mode=ModeCommand(mode, dict(params)),
        n=n,
        dt=dt,
        t=t,
        com=pose[:, 0:3],
        com_velocity=rates[:, 0:3],
        rotation_vector=pose[:, 3:6],
        angular_velocity=rates[:, 3:6],
        contact=contact,
        foot_positions=feet,
        phase=phase,
        com0=com0,
        com_velocity0=vcom0,
        angular_velocity0=base.angular_velocity,
        quaternion0=q0,
        R_bar=R_bar,
        yaw=yaw,
        com_offset_base=robot.com_offset_base,
        duration=float(duration),
        pose=pose,
        rates=rates,
        keep_out=(
            keep_out(robot, timing, pose, contact, n, R0, flip_edge)
            if flip_edge is not None
            else hop_keep_out(robot, timing, terrain, pose, contact, n, yaw, dt=dt)
            if timing.hop_profile == "ballistic" and type(terrain) is not FlatTerrain
            else None
        ),
    )


def momentum_about_feet(
    inertia: np.ndarray, mass: float, com: np.ndarray, velocity: np.ndarray, omega: np.ndarray, point: np.ndarray
) -> tuple[float, float, float, np.ndarray] | None:
    """The whole body's angular momentum about a foot ``point (3,)`` [m, world] along the horizontal axis
    across the CoM's travel (positive: turning the body over the point in the travel's sense), from its
    world-frame composite ``inertia (3, 3)`` about the CoM [kg·m²], ``mass`` [kg], CoM ``com`` and
    ``velocity`` and ``omega (3,)``: ``(about, spin, rate, u)``, ``spin`` the part of ``about`` from the
    rotation about the CoM [N·m·s], ``rate`` its change per metre the point moves along ``u``, the unit
    horizontal travel; None without horizontal travel."""
    speed = float(np.hypot(velocity[0], velocity[1]))
    if speed < 1e-9:
        return None
    u = np.array([velocity[0] / speed, velocity[1] / speed, 0.0])
    axis = np.cross([0.0, 0.0, 1.0], u)
    spin = float(axis @ inertia @ omega)
    about = spin + mass * float(axis @ np.cross(com - point, velocity))
    rate = -mass * float(axis @ np.cross(u, velocity))  # moving the point by s along u adds s · rate
    return about, spin, rate, u


def _momentum_landing_feet(robot: RobotModel, pose: np.ndarray, rates: np.ndarray, contact: np.ndarray,
                           feet: np.ndarray, yaw: float) -> np.ndarray:  # fmt: skip
    """``feet (m, n_feet, 3)`` with the landing stance's points (from the last touchdown to the end of that
    stance) moved along the CoM's horizontal travel at the touchdown to where the whole body's angular
    momentum about their mean point vanishes (:func:`momentum_about_feet`), with the composite inertia
    ``robot.inertia_com`` at the heading (a flip's own rotation is about that axis and leaves the inertia
    along it unchanged)."""
    stance = contact.any(axis=1)
    touchdowns = np.flatnonzero(stance[1:] & ~stance[:-1]) + 1
    if len(touchdowns) == 0:
        return feet
    k = int(touchdowns[-1])
    end = k + int(np.argmax(~stance[k:])) if not stance[k:].all() else len(stance)
    if np.hypot(rates[k, 0], rates[k, 1]) < 1e-6:  # no travel to move the feet along
        return feet
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    balance = momentum_about_feet(Rz @ np.asarray(robot.inertia_com) @ Rz.T, robot.mass, pose[k, 0:3],
                                  rates[k, 0:3], rates[k, 3:6], feet[k].mean(axis=0))  # fmt: skip
    if balance is None or abs(balance[2]) < 1e-9:
        return feet
    about, _, rate, u = balance
    out = feet.copy()
    out[k:end, :, :2] += (-about / rate) * u[:2]
    return out
