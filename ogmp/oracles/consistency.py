"""How physical is a reference? Dynamic consistency and contact-constraint violations.

* :func:`implied_wrenches`: a reference's own planned wrenches, or for a backend without any (Ξ_li) the
  inverse-dynamics wrenches of its motion, shared by the stance feet and zero in flight.
* :func:`dynamic_consistency`: re-integrate the reference through the *nonlinear* SRB (rotating
  inertia, gyroscopic terms, moment arms from the integrated CoM) under those wrenches and measure the
  drift from the reference: the dynamic-consistency residual.
* :func:`constraint_violation`: how far the wrenches leave the friction pyramid, the normal-force
  bounds, the line-foot moment limits and the zero-wrench-in-flight rule.
* :func:`phase_wrenches`: the take-off and landing wrenches against the friction cone and the legs'
  actuator-derived force bound at the planned extension.
* :func:`landing_spin`: the spin a reference lands with, against the largest one its landing stance can
  stop within the force bound.
* :func:`terrain_clearance`: the body envelope's clearance above the terrain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ogmp.models.limits import BodyEnvelope, body_envelope
from ogmp.models.robot import RobotModel
from ogmp.models.srb import SRBModel
from ogmp.oracles.base import Reference
from ogmp.oracles.plan import momentum_about_feet
from ogmp.oracles.terrain import FlatTerrain, Terrain, terrain_height
from ogmp.rotations import (
    cross,
    heading_yaw,
    quat_conjugate,
    quat_from_yaw,
    quat_multiply,
    quat_to_matrix,
    rotvec_from_quat,
    skew,
)

Array = NDArray[np.float64]

__all__ = [
    "ClearanceReport",
    "ConsistencyReport",
    "LandingMomentum",
    "LandingSpin",
    "PhaseWrenchReport",
    "ViolationReport",
    "constraint_violation",
    "dynamic_consistency",
    "implied_wrenches",
    "landing_momentum",
    "landing_spin",
    "phase_wrenches",
    "terrain_clearance",
    "undeliverable_moment",
]


def _heading_matrix(q: Array) -> Array:
    """The heading frame's rotation ``(3, 3)`` (x forward, y left, z up) of orientation ``q (4,)``."""
    return quat_to_matrix(quat_from_yaw(heading_yaw(q)))


def implied_wrenches(ref: Reference, robot: RobotModel) -> tuple[Array, Array, bool]:
    """``(forces, moments, planned)``: ``(n, n_feet, 3)`` world-frame foot forces [N] and moments [N·m].

    ``planned`` is True when the reference carries its own wrenches; otherwise they are computed by
    inverse dynamics of the reference (finite differences) in contact and set to zero in flight.
    """
    if ref.foot_forces is not None and ref.foot_moments is not None:
        return ref.foot_forces, ref.foot_moments, True
    srb = SRBModel.from_robot(robot)
    n = ref.horizon
    dv = np.diff(ref.com_velocity, axis=0) / ref.dt
    F = srb.mass * (dv + np.array([0.0, 0.0, srb.gravity]))
    R = quat_to_matrix(ref.quaternion)
    I_w = R @ srb.inertia_body @ np.swapaxes(R, 1, 2)
    L = np.einsum("kij,kj->ki", I_w, ref.angular_velocity)
    tau_bar = np.diff(L, axis=0) / ref.dt
    contact = ref.contact[:n].astype(float)
    count = contact.sum(axis=1, keepdims=True)
    share = np.divide(contact, count, out=np.zeros_like(contact), where=count > 0)
    forces = share[:, :, None] * F[:, None, :]
    r = ref.foot_positions[:n] - 0.5 * (ref.com_position[1:] + ref.com_position[:-1])[:, None, :]
    moments = share[:, :, None] * tau_bar[:, None, :] - cross(r, forces)
    return forces, moments, False


@dataclass(frozen=True)
class ConsistencyReport:
    """Drift of the nonlinear SRB from the reference under the reference's wrenches.

    ``position_error (n+1,)`` CoM distance [m], ``rotation_error (n+1,)`` angle [rad];
    ``max_position_error``, ``max_rotation_error`` their maxima; ``planned`` as in
    :func:`implied_wrenches`.
    """

    position_error: Array
    rotation_error: Array
    planned: bool

    @property
    def max_position_error(self) -> float:
        return float(self.position_error.max())

    @property
    def max_rotation_error(self) -> float:
        return float(self.rotation_error.max())


def dynamic_consistency(ref: Reference, robot: RobotModel, substeps: int = 10) -> ConsistencyReport:
    """Re-integrate ``ref`` through the nonlinear SRB of ``robot`` with its own wrenches."""
    forces, moments, planned = implied_wrenches(ref, robot)
    srb = SRBModel.from_robot(robot)
    sim = srb.simulate(
        ref.com_position[0],
        ref.quaternion[0],
        ref.com_velocity[0],
        ref.angular_velocity[0],
        forces,
        moments,
        ref.foot_positions[: ref.horizon],
        ref.dt,
        substeps=substeps,
    )
    pos_err = np.linalg.norm(sim.position - ref.com_position, axis=1)
    dq = quat_multiply(sim.quaternion, quat_conjugate(ref.quaternion))
    rot_err = np.linalg.norm(rotvec_from_quat(dq), axis=1)
    return ConsistencyReport(position_error=pos_err, rotation_error=rot_err, planned=planned)


@dataclass(frozen=True)
class ViolationReport:
    """Largest violation of each contact constraint over a reference (0 when satisfied).

    ``friction`` [N]: max over stance feet of ``|f_t| − μ f_z`` per pyramid axis;
    ``negative_normal`` [N]: max of ``−f_z``; ``normal_limit`` [N]: max of ``f_z − f_max``;
    ``line_moment`` [N·m]: max excess of the foot-frame moments over the line-foot limits
    (``|τ_x| ≤ w f_z``, ``−l f_z ≤ τ_y ≤ l f_z``, ``|τ_z| ≤ μ l f_z / 2``);
    ``flight_wrench`` [N or N·m]: the largest wrench component on a foot that is not in contact;
    ``ground_penetration`` [m]: how far the base origin dips below the terrain under it.
    """

    friction: float
    negative_normal: float
    normal_limit: float
    line_moment: float
    flight_wrench: float
    ground_penetration: float
    planned: bool

    def as_dict(self) -> dict[str, float]:
        return {
            k: getattr(self, k)
            for k in (
                "friction",
                "negative_normal",
                "normal_limit",
                "line_moment",
                "flight_wrench",
                "ground_penetration",
            )
        }


def constraint_violation(
    ref: Reference,
    robot: RobotModel,
    *,
    mu: float = 0.5,
    f_max: float | None = None,
    terrain: Terrain | None = None,
) -> ViolationReport:
    """Check ``ref``'s wrenches (or its implied ones) against the MPC's contact constraints, and its
    base against ``terrain`` (default flat ground at 0)."""
    forces, moments, planned = implied_wrenches(ref, robot)
    n = ref.horizon
    f_max = 4.0 * robot.mass * 9.81 if f_max is None else f_max
    contact = ref.contact[:n]
    Rh = _heading_matrix(ref.quaternion[0])
    fF = forces @ Rh  # foot-frame components (Rhᵀ f)
    tF = moments @ Rh
    l = float(robot.foot_half_length)
    fz = fF[..., 2]
    c = contact
    zero = 0.0

    def worst(values: Array) -> float:
        return float(max(zero, values[c].max(initial=zero)))

    friction = worst(np.maximum(np.abs(fF[..., 0]), np.abs(fF[..., 1])) - mu * fz)
    negative = worst(-fz)
    limit = worst(fz - f_max)
    w = float(robot.foot_half_width)
    line = worst(
        np.maximum.reduce(
            [np.abs(tF[..., 0]) - w * fz, np.abs(tF[..., 1]) - l * fz, np.abs(tF[..., 2]) - mu * l / 2 * fz]
        )
    )
    off = ~c
    flight = float(max(np.abs(forces[off]).max(initial=0.0), np.abs(moments[off]).max(initial=0.0)))
    terrain = terrain if terrain is not None else FlatTerrain(0.0)
    below = terrain_height(terrain, ref.position[:, 0], ref.position[:, 1]) - ref.position[:, 2]
    return ViolationReport(friction, negative, limit, line, flight, float(max(0.0, below.max())), planned)


@dataclass(frozen=True)
class ClearanceReport:
    """How far the robot's non-foot bodies stay above the terrain along a reference [m].

    ``per_sample (n+1,)``: the smallest height of an envelope point (:func:`ogmp.models.limits.body_envelope`)
    above the terrain under it, at each sample's base pose (negative: inside the terrain);
    ``minimum`` over all samples and ``flight_minimum`` over the samples with no foot in contact
    (``inf`` when there are none)."""

    per_sample: Array
    minimum: float
    flight_minimum: float


def terrain_clearance(
    ref: Reference, robot: RobotModel, terrain: Terrain | None = None, envelope: BodyEnvelope | None = None
) -> ClearanceReport:
    """The clearance of ``robot``'s body envelope above ``terrain`` (default flat ground at 0) along ``ref``,
    the joints at the nominal pose."""
    envelope = body_envelope(robot) if envelope is None else envelope
    terrain = terrain if terrain is not None else FlatTerrain(0.0)
    points = envelope.world_points(ref.position, quat_to_matrix(ref.quaternion))  # (n+1, k, 3)
    ground = terrain_height(terrain, points[..., 0], points[..., 1])
    per_sample = (points[..., 2] - ground).min(axis=1)
    flight = ~np.asarray(ref.contact, dtype=bool).any(axis=1)
    return ClearanceReport(
        per_sample=per_sample,
        minimum=float(per_sample.min()),
        flight_minimum=float(per_sample[flight].min()) if flight.any() else float("inf"),
    )


@dataclass(frozen=True)
class PhaseWrenchReport:
    """A reference's take-off and landing wrenches against the friction cone and the legs' force bound.

    Per phase (``"takeoff"``: the stance samples before each flight; ``"landing"``: those after it):
    ``friction`` [N] the largest excess of a foot's tangential force over ``μ f_z`` (pyramid axes),
    ``negative_normal`` [N] of ``−f_z``, ``normal_limit`` [N] of ``f_z`` over the legs' bound at the
    extension the reference plans (its CoM height above the foot point, against standing; the bound of
    :func:`ogmp.models.limits.force_profile`), and ``limit_steps`` how many (step, foot) pairs exceed it;
    ``foot_moment`` [N·m] the largest moment about the CoM, over the phase's steps, that no split of the
    step's total wrench over its stance feet delivers (:func:`undeliverable_moment`: the friction pyramid,
    and each line foot's moment within ``robot.foot_half_width · f_z`` about its length, ``robot.foot_half_length
    · f_z`` across it, so that its centre of pressure stays on the sole; how the backend itself split the
    wrench does not matter), and ``moment_steps`` how many steps leave more than 1 N·m undelivered.
    ``planned``: the reference's own wrenches (else those implied by its motion)."""

    takeoff: dict[str, float]
    landing: dict[str, float]
    planned: bool


def phase_wrenches(ref: Reference, robot: RobotModel, *, mu: float = 0.5) -> PhaseWrenchReport:
    """The :class:`PhaseWrenchReport` of ``ref``: its (or its implied) wrenches in the stance phases around
    its flights."""
    from ogmp.models.limits import force_profile

    forces, moments, planned = implied_wrenches(ref, robot)
    n = ref.horizon
    stance = np.asarray(ref.contact[:n], dtype=bool).any(axis=1)
    flights = np.flatnonzero(~stance)
    takeoff = np.zeros(n, dtype=bool)
    landing = np.zeros(n, dtype=bool)
    if len(flights):
        runs = np.flatnonzero(np.diff(np.r_[0, stance.astype(int), 0]) != 0).reshape(-1, 2)  # [start, end)
        # every stance run that ends where a flight begins is a take-off, every one that starts after a
        # flight a landing
        for a, b in runs:
            if b < n and not stance[b]:
                takeoff[a:b] = True
            if a > 0 and not stance[a - 1]:
                landing[a:b] = True
    Rh = _heading_matrix(ref.quaternion[0])
    fF = forces @ Rh
    com_mid = 0.5 * (ref.com_position[1:] + ref.com_position[:-1])
    offset = com_mid[:, None, 2] - ref.foot_positions[:n, :, 2] - float(robot.nominal_com_height)
    bound = force_profile(robot).per_foot(offset)
    contact = np.asarray(ref.contact[:n], dtype=bool)
    arms = ref.foot_positions[:n] - com_mid[:, None, :]  # (n, n_feet, 3) CoM → foot point
    undelivered = np.zeros(n)
    for k in np.flatnonzero((takeoff | landing) & contact.any(axis=1)):
        feet = contact[k]
        total_force = forces[k, feet].sum(axis=0)
        total_moment = (cross(arms[k, feet], forces[k, feet]) + moments[k, feet]).sum(axis=0)
        undelivered[k] = undeliverable_moment(total_force, total_moment, arms[k, feet], Rh, robot, mu=mu)

    def summary(phase: NDArray[np.bool_]) -> dict[str, float]:
        mask = contact & phase[:, None]
        fz = fF[..., 2]
        over = fz - bound
        tangential = np.maximum(np.abs(fF[..., 0]), np.abs(fF[..., 1])) - mu * fz
        steps = phase & contact.any(axis=1)
        return {
            "friction": float(max(0.0, tangential[mask].max(initial=0.0))),
            "negative_normal": float(max(0.0, (-fz)[mask].max(initial=0.0))),
            "normal_limit": float(max(0.0, over[mask].max(initial=0.0))),
            "limit_steps": float((over[mask] > 1e-6).sum()),
            "foot_moment": float(undelivered[steps].max(initial=0.0)),
            "moment_steps": float((undelivered[steps] > 1.0).sum()),
        }

    return PhaseWrenchReport(summary(takeoff), summary(landing), planned)


def _line_foot_rows(n_var: int, col: int, heading: Array, mu: float, robot: RobotModel) -> list[Array]:
    """Rows ``a`` of ``a · x ≤ 0`` (length ``n_var``) that keep one foot's wrench, variables ``x[col:col+3]``
    its force (world frame) and ``x[col+3:col+6]`` its moment (``heading``'s axes), in the friction pyramid
    along ``heading``'s x and y axes and its moment on the line foot: ``|τ_x| ≤ foot_half_width · f_z``,
    ``|τ_y| ≤ foot_half_length · f_z``, ``|τ_z| ≤ μ foot_half_length / 2 · f_z``."""
    l, w = float(robot.foot_half_length), float(robot.foot_half_width)
    z = np.array([0.0, 0.0, 1.0])
    rows = []
    for axis in (heading[:, 0], heading[:, 1]):
        for sign in (1.0, -1.0):
            row = np.zeros(n_var)
            row[col : col + 3] = sign * axis - mu * z
            rows.append(row)
    for j, lim in ((0, w), (1, l), (2, mu * l / 2)):
        for sign in (1.0, -1.0):
            row = np.zeros(n_var)
            row[col + 3 + j] = sign
            row[col + 2] = -lim
            rows.append(row)
    return rows


def undeliverable_moment(force: Array, moment: Array, arms: Array, heading: Array, robot: RobotModel, *,
                         mu: float = 0.5) -> float:  # fmt: skip
    """How much [N·m] of a total wrench on the body the stance feet cannot deliver: the smallest norm of
    the moment left over when ``force (3,)`` [N] (world frame) and ``moment (3,)`` [N·m] about the CoM
    are split over feet at ``arms (k, 3)`` [m] from the CoM, each foot's force in the friction pyramid
    (axes of ``heading (3, 3)``, the feet's yaw frame, columns x, y, z) with ``f_z ≥ 0`` and its moment
    (that frame) within ``foot_half_width · f_z`` about x, ``foot_half_length · f_z`` about y and
    ``μ foot_half_length / 2 · f_z`` about z. A linear programme (:func:`scipy.optimize.linprog`): the
    force is matched first (a force outside every split's reach is the friction report's business), the
    L1 norm of the moment's remainder is minimised. 0 when some split delivers the wrench."""
    from scipy.optimize import linprog

    arms = np.atleast_2d(np.asarray(arms, dtype=float))
    k = len(arms)
    if k == 0:
        return float(np.linalg.norm(moment))
    n_var = 6 * k + 12  # per foot f (world), τ (heading frame); force slack ±, moment slack ±
    A_eq = np.zeros((6, n_var))
    A_ub: list[Array] = []
    for i, r in enumerate(arms):
        c = 6 * i
        A_eq[:3, c : c + 3] = np.eye(3)
        A_eq[3:, c : c + 3] = skew(r)
        A_eq[3:, c + 3 : c + 6] = heading
        A_ub += _line_foot_rows(n_var, c, heading, mu, robot)
    s = 6 * k
    A_eq[:3, s : s + 3], A_eq[:3, s + 3 : s + 6] = np.eye(3), -np.eye(3)
    A_eq[3:, s + 6 : s + 9], A_eq[3:, s + 9 : s + 12] = np.eye(3), -np.eye(3)
    cost = np.zeros(n_var)
    cost[s : s + 6] = 1e3  # match the force first
    cost[s + 6 :] = 1.0
    bounds = [(None, None), (None, None), (0.0, None), (None, None), (None, None), (None, None)] * k
    bounds += [(0.0, None)] * 12
    b_eq = np.concatenate([np.asarray(force, dtype=float), np.asarray(moment, dtype=float)])
    result = linprog(cost, A_ub=np.array(A_ub), b_ub=np.zeros(len(A_ub)), A_eq=A_eq, b_eq=b_eq, bounds=bounds,
                     method="highs")  # fmt: skip
    if not result.success:  # cannot happen (the slacks make every wrench feasible); report it all undelivered
        return float(np.linalg.norm(moment))
    slack = result.x[s + 6 : s + 9] - result.x[s + 9 : s + 12]
    return float(np.linalg.norm(slack))


@dataclass(frozen=True)
class LandingSpin:
    """The spin a reference lands with and what its landing stance can stop: ``omega`` [rad/s] the angular
    speed at the last flight sample (the touchdown's), ``alpha_max`` [rad/s²] the largest angular
    deceleration about that spin's axis the landing stance can give within the friction pyramid, the legs'
    force bound and the line feet, ``omega_max`` [rad/s] the spin it can stop within ``tolerance`` [rad]
    of further turning (``sqrt(2 α_max tolerance)``), ``tilt`` [rad] of the first landing sample."""

    omega: float
    alpha_max: float
    omega_max: float
    tolerance: float
    tilt: float

    @property
    def stoppable(self) -> bool:
        return self.omega <= self.omega_max


def landing_spin(ref: Reference, robot: RobotModel, *, mu: float = 0.5, tolerance: float = np.radians(10.0)
                 ) -> LandingSpin | None:  # fmt: skip
    """The :class:`LandingSpin` of ``ref``'s last landing (None without a flight ending in contact): the
    largest moment about the spin axis is a linear programme over the stance feet's wrenches at their
    planned points, from the CoM at touchdown (:func:`scipy.optimize.linprog`)."""
    from scipy.optimize import linprog

    from ogmp.models.limits import force_profile

    stance = np.asarray(ref.contact, dtype=bool).any(axis=1)
    airborne = np.flatnonzero(~stance)
    if len(airborne) == 0 or airborne[-1] + 1 >= len(stance):
        return None
    k_td = int(airborne[-1] + 1)
    omega_vec = np.asarray(ref.angular_velocity[airborne[-1]], dtype=float)
    omega = float(np.linalg.norm(omega_vec))
    _, x, y, _ = ref.quaternion[k_td]
    tilt = float(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0)))
    if omega < 1e-9:
        return LandingSpin(0.0, float("inf"), float("inf"), float(tolerance), tilt)
    axis = omega_vec / omega
    com = np.asarray(ref.com_position[k_td], dtype=float)
    feet = np.asarray(ref.foot_positions[k_td], dtype=float)
    in_contact = np.asarray(ref.contact[k_td], dtype=bool)
    offset = com[2] - feet[:, 2] - float(robot.nominal_com_height)
    bounds_f = force_profile(robot).per_foot(offset)
    Rh = _heading_matrix(ref.quaternion[k_td])
    # variables per foot: [f (3, world), τ (3, foot frame)]; maximise −axis · Σ (r × f + Rh τ)
    cost, A_ub, bounds = [], [], []
    n_var = 6 * int(in_contact.sum())
    col = 0
    for i in np.flatnonzero(in_contact):
        r = feet[i] - com
        cost += list(axis @ skew(r)) + list(axis @ Rh)  # the moment about the axis; minimised: it opposes ω
        A_ub += _line_foot_rows(n_var, col, Rh, mu, robot)
        bounds += [(None, None), (None, None), (0.0, float(bounds_f[i])), (None, None), (None, None), (None, None)]
        col += 6
    if n_var == 0:
        return None
    result = linprog(np.array(cost), A_ub=np.array(A_ub), b_ub=np.zeros(len(A_ub)), bounds=bounds, method="highs")
    moment = -float(result.fun) if result.success else 0.0
    R = quat_to_matrix(ref.quaternion[k_td])
    inertia = float(axis @ (R @ SRBModel.from_robot(robot).inertia_body @ R.T) @ axis)
    alpha = max(moment, 0.0) / inertia
    return LandingSpin(omega, alpha, float(np.sqrt(2.0 * alpha * tolerance)), float(tolerance), tilt)


@dataclass(frozen=True)
class LandingMomentum:
    """The whole body's angular momentum about the feet at a reference sample (a landing's touchdown):
    ``about_feet`` [N·m·s] along the horizontal axis across the CoM's travel (positive: turning the body
    over its feet in the travel's sense), ``spin`` [N·m·s] its part from the rotation about the CoM,
    ``travel`` [m/s] the CoM's horizontal speed, ``feet_ahead`` [m] the feet's mean point ahead of the CoM
    along the travel, and ``feet_needed`` [m] where along the travel they would zero ``about_feet`` (the
    body then comes to rest over them, if the ground's impulse is all through the feet)."""

    about_feet: float
    spin: float
    travel: float
    feet_ahead: float
    feet_needed: float


def landing_momentum(ref: Reference, robot: RobotModel, sample: int | None = None) -> LandingMomentum | None:
    """The :class:`LandingMomentum` of ``ref`` at ``sample`` (default: its last touchdown; None without
    a flight ending in contact, or with no horizontal travel): the composite inertia about the CoM at the
    nominal pose (``robot.inertia_com``, rotated by the sample's base orientation), the reference's CoM
    position and velocity, its angular velocity and the mean of its planned foot points at the sample."""
    stance = np.asarray(ref.contact, dtype=bool).any(axis=1)
    airborne = np.flatnonzero(~stance)
    if sample is None:
        if len(airborne) == 0 or airborne[-1] + 1 >= len(stance):
            return None
        sample = int(airborne[-1] + 1)
    if not (isinstance(sample, int | np.integer) and 0 <= sample < len(ref.t)):
        raise ValueError(f"sample: expected a sample index in [0, {len(ref.t)}), got {sample!r}")
    k = int(sample)
    com = np.asarray(ref.com_position[k], dtype=float)
    R = quat_to_matrix(ref.quaternion[k])
    foot = np.asarray(ref.foot_positions[k], dtype=float).mean(axis=0)
    balance = momentum_about_feet(R @ np.asarray(robot.inertia_com) @ R.T, float(robot.mass), com,
                                  np.asarray(ref.com_velocity[k], dtype=float),
                                  np.asarray(ref.angular_velocity[k], dtype=float), foot)  # fmt: skip
    if balance is None:
        return None
    about, spin, rate, u = balance
    ahead = float((foot - com)[:2] @ u[:2])
    needed = ahead - about / rate if abs(rate) > 1e-12 else float("inf")
    speed = float(np.hypot(ref.com_velocity[k][0], ref.com_velocity[k][1]))
    return LandingMomentum(about, spin, speed, ahead, needed)
