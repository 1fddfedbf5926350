"""The nearest dynamically feasible trajectory to a reference: the model-based ε estimate.

Paper Sec. II-A bounds an oracle's quality by ε, the largest W-weighted distance between its reference
x^Ξ and an optimal trajectory x*. The optimal trajectory is unknown, but it is feasible, so the
distance from x^Ξ to the *nearest* feasible trajectory is a lower bound on ε:

    ε̂ = min over feasible x of max_k ‖x_k − x^Ξ_k‖_W  ≤  max_k ‖x*_k − x^Ξ_k‖_W = ε.

"Feasible" is judged by a model of higher fidelity than the oracles' linear SRB (see
:class:`FeasibilityModel`): the nonlinear single rigid body (rotating inertia, gyroscopic terms, moment
arms from the moving CoM) driven by a force and a line-foot moment per stance foot, with the friction
cone, unilateral contact, a normal-force limit, the line-foot moment limits, zero wrench in flight and
a foot-reach limit. Footholds are decision variables (one per foot and stance phase, on the surface
height the reference plans, within ``foothold_slack`` of the planned point). The contact *schedule* is
the reference's own: the bound holds for optimal trajectories that share it (a different gait is not
searched). IPOPT finds a local minimum of a non-convex problem; the bound is exact only where that is the
global one (a local minimum over-estimates the distance).

The problem is solved by CasADi + IPOPT in epigraph form, multiple shooting over the reference's
samples (RK4 with ``substeps`` per control period). The max-norm problem has local minima (a flight
that leaves the reference early and crosses it later is one), so it is solved from several starts
(:data:`DEFAULT_STARTS`, any of :data:`STARTS`) and the smallest distance found is kept: the reference
and its wrenches; the reference translated so that its first sample is the start state; the
reference's wrenches replayed from the start state through the model (a dynamically consistent guess);
the nearest feasible trajectory in the mean-square sense (a smoother problem, solved first). The
transcription is built once per structure (contact schedule, robot, model, weights, solver settings)
and re-solved with each reference's numbers as parameters.
"""

from __future__ import annotations

import math
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.models.limits import force_profile
from ogmp.models.robot import RobotModel
from ogmp.models.srb import SRBModel
from ogmp.oracles.base import BaseState, OracleWarning, Reference
from ogmp.oracles.consistency import implied_wrenches
from ogmp.oracles.plan import reference_keep_out
from ogmp.oracles.terrain import Terrain
from ogmp.rotations import cross, heading_yaw, quat_to_matrix

Array = NDArray[np.float64]
#: weight of the faint pull towards the whole reference (and of the wrench regulariser) that picks one
#: trajectory among those with the same W-distance; small against the epigraph objective
PULL = 1e-4
#: IPOPT settings tried in turn until one converges (monotone barrier first: the adaptive one stalled on
#: preview flips with free footholds; it rescues some of the cases where monotone fails)
IPOPT_ATTEMPTS: tuple[dict[str, object], ...] = ({"mu_strategy": "monotone"}, {"mu_strategy": "adaptive"})

#: facet normals (cos, sin) of the friction pyramid inscribed in the cone
FACETS: tuple[tuple[float, float], ...] = tuple(
    (math.cos(2 * math.pi * j / 8), math.sin(2 * math.pi * j / 8)) for j in range(8)
)

#: the warm starts :func:`nearest_feasible` can solve from (see the module docstring)
STARTS: tuple[str, ...] = ("reference", "shifted", "replay", "mean_square")
#: the starts :func:`nearest_feasible` tries by default (``"mean_square"`` costs two solves; ask for it)
DEFAULT_STARTS: tuple[str, ...] = ("reference", "shifted", "replay")

__all__ = [
    "DEFAULT_STARTS",
    "STARTS",
    "FeasibilityModel",
    "NearestFeasible",
    "check_reference",
    "nearest_feasible",
    "weighted_distance",
]


@dataclass(frozen=True)
class FeasibilityModel:
    """Contact and integration settings of the higher-fidelity model.

    ``mu`` friction coefficient; ``f_max_factor`` the normal-force limit per foot as a multiple of the
    robot's weight (default 4), or None for the legs' own bound: the actuator-derived
    :func:`~ogmp.models.limits.force_profile` at each stance leg's extension (its length along the base's
    vertical, against the nominal). The legs' bound is not the default: the packaged biped's legs cannot
    stop a dive's fall within their stroke (the whole stroke absorbs a fall of at most 1.59 m, a flip from
    the 1.75 m platform falls about 1.95 m), so with it the dive's ε̂ measures mostly that (0.34 m for a
    li flip against 0.04 m) and IPOPT often stops at its iteration limit on it; ``reach_margin`` [m] how
    much farther than at the nominal stance a stance foot may be from the point of the base above it
    (default None: the legs' own reach, the straightest leg of :func:`~ogmp.models.limits.force_profile`,
    0.18 m for the packaged biped, where the plans touch down with the legs extended 0.10-0.15 m; 0.05 m
    before the references issue); ``foothold_slack`` [m] how far (in x and y) a foothold may
    move from the planned point; ``min_leg_fraction`` the shortest a stance leg may fold, as a fraction of
    its nominal length (the stance foot stays at least that far *below* the base, in the base frame);
    ``substeps`` RK4 steps per control period.
    """

    mu: float = 0.5
    f_max_factor: float | None = 4.0
    reach_margin: float | None = None
    foothold_slack: float = 0.25
    min_leg_fraction: float = 0.4
    substeps: int = 2

    def __post_init__(self) -> None:
        for name in ("mu", "f_max_factor", "reach_margin", "foothold_slack", "min_leg_fraction"):
            value = getattr(self, name)
            if name in ("f_max_factor", "reach_margin") and value is None:
                continue
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive number, got {value!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"substeps: must be a positive integer, got {self.substeps!r}")


@dataclass
class NearestFeasible:
    """The nearest feasible trajectory to a reference and its distance.

        ``epsilon`` [m] = max of ``distances (n+1,)``, the W-weighted distance per sample. Trajectory
        (world frame): ``position (n+1, 3)`` base origin, ``com_position``, ``com_velocity``,
        ``quaternion (n+1, 4)``, ``angular_velocity (n+1, 3)``; wrenches ``forces``, ``moments``
        ``(n, n_feet, 3)`` held over each period; ``footholds (n, n_feet, 3)``. ``success`` and ``status``
        report IPOPT; ``resimulation_error`` [m] is the largest CoM drift when the wrenches are replayed
        through :meth:`SRBModel.simulate` (an independent integrator), ``resimulation_rotation_error`` [rad]
    the same for the orientation: checks on the transcription. ``start`` names the warm start that
    gave the result and ``start_epsilons`` the distance reached from each start tried (``nan`` where
    IPOPT failed from it).
    """

    epsilon: float
    distances: Array
    position: Array
    com_position: Array
    com_velocity: Array
    quaternion: Array
    angular_velocity: Array
    forces: Array
    moments: Array
    footholds: Array
    success: bool
    status: str
    iterations: int
    solve_seconds: float
    resimulation_error: float
    resimulation_rotation_error: float
    start: str = "reference"
    start_epsilons: dict[str, float] = field(default_factory=dict)


def check_reference(ref: object, oracle: str, horizon: int | None = None) -> Reference:
    """Raise ``ValueError`` naming ``oracle`` unless ``ref`` is a well-formed, finite :class:`Reference`."""
    if not isinstance(ref, Reference):
        raise ValueError(f"oracle {oracle!r}: query returned {type(ref).__name__}, expected a Reference")
    n1 = len(np.atleast_1d(ref.t))
    if n1 < 2:
        raise ValueError(f"oracle {oracle!r}: reference has {n1} sample(s); at least 2 are needed")
    if horizon is not None and n1 != horizon + 1:
        raise ValueError(f"oracle {oracle!r}: reference has {n1} samples, expected horizon + 1 = {horizon + 1}")
    n_feet = np.asarray(ref.contact).shape[-1] if np.ndim(ref.contact) == 2 else None
    shapes = {
        "t": (n1,),
        "position": (n1, 3),
        "quaternion": (n1, 4),
        "linear_velocity": (n1, 3),
        "angular_velocity": (n1, 3),
        "com_position": (n1, 3),
        "com_velocity": (n1, 3),
        "contact": (n1, n_feet),
        "foot_positions": (n1, n_feet, 3),
    }
    if ref.foot_forces is not None:
        shapes["foot_forces"] = (n1 - 1, n_feet, 3)
    if ref.foot_moments is not None:
        shapes["foot_moments"] = (n1 - 1, n_feet, 3)
    for name, shape in shapes.items():
        value = np.asarray(getattr(ref, name))
        if value.shape != shape:
            raise ValueError(f"oracle {oracle!r}: reference.{name} has shape {value.shape}, expected {shape}")
        if name != "contact" and not np.all(np.isfinite(value)):
            bad = np.argwhere(~np.isfinite(value))[0].tolist()
            raise ValueError(f"oracle {oracle!r}: reference.{name} is not finite (first at index {bad})")
    if not (math.isfinite(ref.dt) and ref.dt > 0):
        raise ValueError(f"oracle {oracle!r}: reference.dt must be a positive number of seconds, got {ref.dt!r}")
    norms = np.linalg.norm(ref.quaternion, axis=1)
    if np.abs(norms - 1.0).max() > 1e-6:
        raise ValueError(f"oracle {oracle!r}: reference.quaternion is not unit (norms {norms.min()}..{norms.max()})")
    return ref


def _as_weights(weights: ArrayLike) -> Array:
    w = np.asarray(weights, dtype=float)
    if w.shape != (3,) or not np.all(np.isfinite(w)) or (w < 0).any() or not (w > 0).any():
        raise ValueError(f"weights: expected 3 non-negative finite weights over (x, y, z), not all 0; got {weights!r}")
    return w


def _rotation_angle(q: ArrayLike, q_ref: ArrayLike) -> Array:
    """Angle [rad] between unit quaternions ``(n, 4)`` per sample: ``2 acos |q · q_ref|``."""
    dot = np.abs(np.einsum("ij,ij->i", np.asarray(q, dtype=float), np.asarray(q_ref, dtype=float)))
    return 2.0 * np.arccos(np.clip(dot, -1.0, 1.0))


def weighted_distance(
    position: ArrayLike,
    ref_position: ArrayLike,
    weights: ArrayLike,
    quaternion: ArrayLike | None = None,
    ref_quaternion: ArrayLike | None = None,
    orientation_weight: float = 0.0,
) -> Array:
    """``‖x − x_ref‖_W`` per sample: ``sqrt(Σ w_i Δp_i² + w_o θ²)`` with θ the rotation angle between
    the orientations (``2 acos |q · q_ref|``); positions ``(n, 3)``."""
    w = _as_weights(weights)
    dp = np.asarray(position, dtype=float) - np.asarray(ref_position, dtype=float)
    d2 = dp**2 @ w
    if orientation_weight > 0:
        if quaternion is None or ref_quaternion is None:
            raise ValueError("orientation_weight > 0 needs quaternion and ref_quaternion")
        d2 = d2 + orientation_weight * _rotation_angle(quaternion, ref_quaternion) ** 2
    return np.sqrt(d2)


# ----------------------------------------------------------------------------- casadi model
def _quat_matrix(q: ca.SX | ca.MX) -> ca.SX | ca.MX:
    """Rotation matrix of a (w, x, y, z) quaternion expression."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def _step_function(srb: SRBModel, n_feet: int, dt: float, substeps: int) -> ca.Function:
    """``x⁺ = F(x, u, feet)``: one control period of the nonlinear SRB (RK4), state
    ``[p_com 3, q 4, v 3, ω_body 3]``, input ``[f_i 3, τ_i 3] per foot`` (world), ``feet (3 n_feet,)``."""
    x = ca.SX.sym("x", 13)
    u = ca.SX.sym("u", 6 * n_feet)
    feet = ca.SX.sym("feet", 3 * n_feet)
    inertia = ca.DM(srb.inertia_body)
    inertia_inv = ca.DM(np.linalg.inv(srb.inertia_body))
    gravity = ca.DM([0.0, 0.0, -srb.gravity])

    def deriv(s: ca.SX) -> ca.SX:
        p, q, v, w = s[0:3], s[3:7], s[7:10], s[10:13]
        R = _quat_matrix(q)
        force = ca.SX.zeros(3)
        torque = ca.SX.zeros(3)
        for i in range(n_feet):
            f_i, tau_i = u[6 * i : 6 * i + 3], u[6 * i + 3 : 6 * i + 6]
            force += f_i
            torque += ca.cross(feet[3 * i : 3 * i + 3] - p, f_i) + tau_i
        qw, qv = q[0], q[1:4]
        qdot = 0.5 * ca.vertcat(-ca.dot(qv, w), qw * w + ca.cross(qv, w))  # q ⊗ (0, ω_body) / 2
        wdot = inertia_inv @ (R.T @ torque - ca.cross(w, inertia @ w))
        return ca.vertcat(v, qdot, force / srb.mass + gravity, wdot)

    h = dt / substeps
    s = x
    for _ in range(substeps):
        k1 = deriv(s)
        k2 = deriv(s + h / 2 * k1)
        k3 = deriv(s + h / 2 * k2)
        k4 = deriv(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("srb_step", [x, u, feet], [s])


def _continuous_quaternions(q: Array) -> Array:
    q = np.array(q, dtype=float)
    for k in range(1, len(q)):
        if q[k] @ q[k - 1] < 0:
            q[k] = -q[k]
    return q


def _stance_runs(contact: NDArray[np.bool_]) -> list[tuple[int, int, int]]:
    """``(foot, k0, k1)``: maximal runs of intervals ``k0 ≤ k < k1`` in which ``foot`` is in contact."""
    runs = []
    for i in range(contact.shape[1]):
        k = 0
        while k < len(contact):
            if contact[k, i]:
                k0 = k
                while k < len(contact) and contact[k, i]:
                    k += 1
                runs.append((i, k0, k))
            else:
                k += 1
    return runs


@dataclass
class _Problem:
    """One transcription of the nearest-feasible NLP, built once per structure and re-solved with new
    numbers: the reference, the start state, the heading and the planned footholds are parameters."""

    opti: ca.Opti
    X: ca.MX  # (13, n+1) states [p_com, q, v, ω_body]
    t_eps: ca.MX  # epigraph variable: the largest squared W-distance
    footholds: list[ca.MX]  # (2,) per stance run
    wrenches: list[tuple[int, int, ca.MX]]  # (step, foot, (6,) wrench in units of the weight)
    runs: list[tuple[int, int, int]]  # (foot, k0, k1) of each stance run
    p_x0: ca.MX  # (13,)
    p_position: ca.MX  # (3, n+1) reference base positions
    p_quaternion: ca.MX  # (4, n+1) reference orientations (sign-continuous)
    p_heading: ca.MX  # (2,) cos, sin of the heading
    p_planned: ca.MX  # (3, n_runs) planned foothold of each run
    p_max_norm: ca.MX  # 1: the max-norm objective; 0: the mean-square one
    p_keep_normal: ca.MX | None = None  # (3, r) the clearance half-spaces' normals: normal · p_com,k ≥ bound
    p_keep_bound: ca.MX | None = None  # (r,)


#: built problems by structure (contact schedule, robot, model, weights, solver settings), most recent last
_PROBLEMS: OrderedDict[tuple, _Problem] = OrderedDict()
_PROBLEM_CACHE_SIZE = 32


def _build_problem(
    contact: NDArray[np.bool_],
    dt: float,
    srb: SRBModel,
    robot: RobotModel,
    model: FeasibilityModel,
    w_pos: Array,
    orientation_weight: float,
    ipopt: dict[str, object],
    keep_steps: tuple[int, ...] = (),
) -> _Problem:
    n, n_feet = contact.shape
    c_body = np.asarray(robot.com_offset_base, dtype=float)
    step = _step_function(srb, n_feet, dt, model.substeps)
    runs = _stance_runs(contact)

    opti = ca.Opti()
    X = opti.variable(13, n + 1)
    t_eps = opti.variable()
    p_x0 = opti.parameter(13)
    p_position = opti.parameter(3, n + 1)
    p_quaternion = opti.parameter(4, n + 1)
    p_heading = opti.parameter(2)
    p_planned = opti.parameter(3, max(len(runs), 1))
    p_max_norm = opti.parameter()
    cy, sy = p_heading[0], p_heading[1]
    weight = srb.mass * srb.gravity
    if model.f_max_factor is None:  # the legs' own bound over their extension (a smooth interpolant)
        profile = force_profile(robot)
        bound = ca.interpolant("leg_force", "bspline", [profile.offsets.tolist()],
                               profile.bounds.min(axis=1).tolist())  # fmt: skip
        lowest, highest = float(profile.offsets.min()), float(profile.offsets.max())
    else:
        bound = None
        f_max = model.f_max_factor * weight
    l, w_half, mu = float(robot.foot_half_length), float(robot.foot_half_width), model.mu
    mu_inner = mu * math.cos(math.pi / len(FACETS))
    anchor_body = c_body + np.asarray(robot.foot_offsets_com, dtype=float)  # nominal feet, base frame
    nominal_leg = np.abs(anchor_body[:, 2])
    margin = float(force_profile(robot).offsets.max()) if model.reach_margin is None else model.reach_margin
    reach = nominal_leg + margin
    anchor_body[:, 2] = 0.0  # the point of the base above each nominal foot

    # footholds: one variable point per stance run, on the planned surface height
    objective_track = 0
    footholds: list[ca.MX] = []
    foot_at: list[list[ca.MX | None]] = [[None] * n_feet for _ in range(n)]
    for j, (i, k0, k1) in enumerate(runs):
        xy = opti.variable(2)
        planned = p_planned[:, j]
        opti.subject_to(opti.bounded(planned[0:2] - model.foothold_slack, xy, planned[0:2] + model.foothold_slack))
        objective_track += PULL * ca.sumsqr(xy - planned[0:2])
        point = ca.vertcat(xy, planned[2])
        footholds.append(xy)
        for k in range(k0, k1):
            foot_at[k][i] = point

    wrenches: list[tuple[int, int, ca.MX]] = []
    normal_limits: list[tuple[int, int, ca.MX]] = []  # (step, foot, f_z) bounded by the leg's extension
    for k in range(n):
        parts, feet_k = [], []
        for i in range(n_feet):
            if contact[k, i]:
                u_scaled = opti.variable(6)  # wrench in units of the weight (N and N·m per m·g)
                wrenches.append((k, i, u_scaled))
                u = weight * u_scaled
                f, tau = u[0:3], u[3:6]
                fz = f[2]
                # foot (heading) frame: x forward, y left
                fx, fy = cy * f[0] + sy * f[1], -sy * f[0] + cy * f[1]
                tx, ty = cy * tau[0] + sy * tau[1], -sy * tau[0] + cy * tau[1]
                if bound is None:
                    opti.subject_to(opti.bounded(0.0, fz, f_max))
                else:
                    opti.subject_to(fz >= 0.0)
                    normal_limits.append((k, i, fz))
                for c_j, s_j in FACETS:  # the cone, by an inscribed 8-sided pyramid
                    opti.subject_to(c_j * fx + s_j * fy <= mu_inner * fz)
                opti.subject_to(opti.bounded(-w_half * fz, tx, w_half * fz))
                opti.subject_to(opti.bounded(-l * fz, ty, l * fz))
                opti.subject_to(opti.bounded(-mu * l / 2 * fz, tau[2], mu * l / 2 * fz))
                parts.append(u)
                feet_k.append(foot_at[k][i])
                objective_track += PULL * 1e-2 * (ca.sumsqr(u_scaled[0:3]) + ca.sumsqr(u_scaled[3:6]))
            else:
                parts.append(ca.MX.zeros(6))
                feet_k.append(ca.MX.zeros(3))
        opti.subject_to(X[:, k + 1] == step(X[:, k], ca.vertcat(*parts), ca.vertcat(*feet_k)))

    opti.subject_to(X[:, 0] == p_x0)
    p_keep_normal = p_keep_bound = None
    if keep_steps:  # the terrain clearance: the CoM within the half-spaces that keep the body out of it
        p_keep_normal = opti.parameter(3, len(keep_steps))
        p_keep_bound = opti.parameter(len(keep_steps))
        for j, k in enumerate(keep_steps):
            opti.subject_to(ca.dot(p_keep_normal[:, j], X[0:3, k]) >= p_keep_bound[j])
    distances_sq = []
    for k in range(n + 1):
        p, q = X[0:3, k], X[3:7, k]
        R = _quat_matrix(q)
        p_base = p - R @ c_body
        dp = p_base - p_position[:, k]
        d2 = ca.sum1(ca.DM(w_pos) * dp**2)
        if orientation_weight > 0:
            d2 = d2 + orientation_weight * 4.0 * (1.0 - ca.dot(q, p_quaternion[:, k]) ** 2)
        distances_sq.append(d2)
        opti.subject_to(d2 <= t_eps)
        # a faint pull on the full state picks one trajectory among the W-equivalent ones
        objective_track += PULL / (n + 1) * (ca.sumsqr(dp) + 0.1 * ca.sumsqr(q - p_quaternion[:, k]))
        if k < n:
            for i in range(n_feet):
                if contact[k, i]:
                    leg = foot_at[k][i] - (p_base + R @ anchor_body[i])  # anchor to foot, world
                    opti.subject_to(ca.sumsqr(leg) <= reach[i] ** 2)
                    opti.subject_to(ca.dot(R[:, 2], leg) <= -model.min_leg_fraction * nominal_leg[i])
                    if bound is not None:  # the force bound at this extension (held at the profile's ends)
                        extension = -ca.dot(R[:, 2], leg) - nominal_leg[i]
                        clipped = ca.fmin(ca.fmax(extension, lowest), highest)
                        fz = next(f for kk, ii, f in normal_limits if kk == k and ii == i)
                        opti.subject_to(fz <= bound(clipped))
    opti.subject_to(t_eps >= 0)
    mean_sq = sum(distances_sq) / (n + 1)
    # max norm (p_max_norm = 1): the epigraph variable, a little of the mean to pick among equals;
    # mean square (0): the mean alone (a faint weight keeps the epigraph variable at its bound)
    opti.minimize((p_max_norm + 1e-6) * t_eps + (1e-2 * p_max_norm + (1.0 - p_max_norm)) * mean_sq + objective_track)
    opti.solver("ipopt", {"expand": True, "print_time": False}, {"print_level": 0, "sb": "yes", **ipopt})
    return _Problem(
        opti, X, t_eps, footholds, wrenches, runs, p_x0, p_position, p_quaternion, p_heading, p_planned, p_max_norm,
        p_keep_normal, p_keep_bound,
    )  # fmt: skip


def _problem(
    contact: NDArray[np.bool_],
    dt: float,
    srb: SRBModel,
    robot: RobotModel,
    model: FeasibilityModel,
    w_pos: Array,
    orientation_weight: float,
    ipopt: dict[str, object],
    keep_steps: tuple[int, ...] = (),
) -> _Problem:
    """The cached :class:`_Problem` of this structure (built on first use)."""
    key = (
        keep_steps,
        contact.shape, contact.tobytes(), float(dt), float(srb.mass), srb.inertia_body.tobytes(),
        np.asarray(robot.com_offset_base, dtype=float).tobytes(),
        np.asarray(robot.foot_offsets_com, dtype=float).tobytes(),
        float(robot.foot_half_length), float(robot.foot_half_width), model, w_pos.tobytes(),
        float(orientation_weight), tuple(sorted(ipopt.items())),
    )  # fmt: skip
    problem = _PROBLEMS.get(key)
    if problem is None:
        problem = _build_problem(contact, dt, srb, robot, model, w_pos, orientation_weight, ipopt, keep_steps)
        _PROBLEMS[key] = problem
        if len(_PROBLEMS) > _PROBLEM_CACHE_SIZE:
            _PROBLEMS.popitem(last=False)
    else:
        _PROBLEMS.move_to_end(key)
    return problem


def nearest_feasible(
    ref: Reference,
    robot: RobotModel,
    *,
    weights: ArrayLike = (1.0, 1.0, 1.0),
    orientation_weight: float = 0.0,
    start: BaseState | ArrayLike | None = None,
    model: FeasibilityModel | None = None,
    max_iter: int = 500,
    tol: float = 1e-7,
    starts: Sequence[str] = DEFAULT_STARTS,
    terrain: Terrain | None = None,
    clearance: bool = True,
) -> NearestFeasible:
    """The feasible trajectory nearest to ``ref`` in ``max_k ‖x_k − x^Ξ_k‖_W`` from ``start``.

    The NLP's transcription depends only on the contact schedule, the robot, ``model``, the weights and
    the solver settings; it is built once for each such structure and re-solved with new numbers for
    every reference that shares it (the per-call cost is then IPOPT's alone).

    Parameters
    ----------
    ref : Reference
        The oracle's reference (its samples, contact schedule and planned footholds are used).
    robot : RobotModel
        Mass, inertia, CoM offset, foot geometry.
    weights : (3,)
        Diagonal W over the base position (x, y, z) [-]; the environments' defaults are x for
        parkour, z for dive.
    orientation_weight : float
        Weight on the squared rotation angle [m²/rad²] (0: position only, as the environments' W).
    start : BaseState or (13,), optional
        The initial state (the query state); default the reference's sample 0.
    model : FeasibilityModel, optional
        Contact and integration settings.
    max_iter, tol : IPOPT's iteration limit and tolerance.
    starts : names from :data:`STARTS`
        The warm starts to solve from, in order; the smallest distance found is kept. A start that would
        repeat an earlier one (``"shifted"`` when the reference already begins at ``start``) is skipped,
        and the search stops once a solution reaches the distance of sample 0, which no trajectory from
        ``start`` can beat.
    terrain : the scene's terrain (a platform, a track), optional
    clearance : bool
        Keep the feasible trajectory's body out of the terrain as the oracles plan it
        (:func:`ogmp.oracles.plan.reference_keep_out`): a flip's CoM far enough along its direction that
        the body envelope, turned and raised as the reference has it, is beyond the platform's edge
        wherever it is below its top; a hop's CoM, in flight, within the shifts along the heading that
        keep the level envelope above the terrain. (Linear in the CoM: the envelope's pose is the
        reference's, so the feasible trajectory is held to the reference's clearance, not a body of its own.)
    """
    check_reference(ref, ref.oracle)
    starts = tuple(starts)
    unknown = [name for name in starts if name not in STARTS]
    if not starts or unknown:
        raise ValueError(f"starts: expected a non-empty sequence of {list(STARTS)}, got {list(starts)!r}")
    w_pos = _as_weights(weights)
    if not (math.isfinite(orientation_weight) and orientation_weight >= 0):
        raise ValueError(f"orientation_weight: must be a non-negative number, got {orientation_weight!r}")
    if not (isinstance(max_iter, int) and max_iter >= 0):
        raise ValueError(f"max_iter: must be a non-negative integer, got {max_iter!r}")
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol: must be a positive number, got {tol!r}")
    model = model or FeasibilityModel()
    srb = SRBModel.from_robot(robot)
    n, n_feet = ref.horizon, ref.contact.shape[1]
    dt = float(ref.dt)
    c_body = np.asarray(robot.com_offset_base, dtype=float)
    weight = srb.mass * srb.gravity

    base = BaseState.coerce(ref.state(0) if start is None else start, name="start")
    R0 = quat_to_matrix(base.quaternion)
    x0 = np.concatenate(
        [
            base.position + R0 @ c_body,
            base.quaternion,
            base.linear_velocity + cross(base.angular_velocity, R0 @ c_body),
            R0.T @ base.angular_velocity,
        ]
    )
    ref_q = _continuous_quaternions(ref.quaternion)
    if ref_q[0] @ x0[3:7] < 0:
        ref_q = -ref_q
    contact = np.ascontiguousarray(ref.contact[:n], dtype=bool)
    yaw = float(heading_yaw(ref.quaternion[0]))
    runs = _stance_runs(contact)
    half_spaces = reference_keep_out(ref, robot, terrain) if clearance else None
    keep_steps: tuple[int, ...] = ()
    if half_spaces is not None and len(half_spaces[0]):
        keep_steps = tuple(int(k) for k in half_spaces[0])
    planned = np.zeros((3, max(len(runs), 1)))
    for j, (i, k0, _) in enumerate(runs):
        planned[:, j] = np.asarray(ref.foot_positions[k0, i], dtype=float)

    def numbers(problem: _Problem, max_norm: float) -> None:
        opti = problem.opti
        opti.set_value(problem.p_x0, x0)
        opti.set_value(problem.p_position, np.asarray(ref.position, dtype=float).T)
        opti.set_value(problem.p_quaternion, ref_q.T)
        opti.set_value(problem.p_heading, [math.cos(yaw), math.sin(yaw)])
        opti.set_value(problem.p_planned, planned)
        opti.set_value(problem.p_max_norm, max_norm)
        if keep_steps:
            opti.set_value(problem.p_keep_normal, half_spaces[1].T)
            opti.set_value(problem.p_keep_bound, half_spaces[2])

    # the warm starts: states (n+1, 13) and wrenches (n, n_feet, 6) in N and N·m
    init_f, init_m, _ = implied_wrenches(ref, robot)
    R_ref = quat_to_matrix(ref_q)
    X_ref = np.concatenate(
        [ref.com_position, ref_q, ref.com_velocity, np.einsum("kji,kj->ki", R_ref, ref.angular_velocity)], axis=1
    )
    wrench_ref = np.concatenate([init_f, init_m], axis=2)

    def reference_start() -> Array:
        X_init = X_ref.copy()
        X_init[0] = x0
        return X_init

    def shifted_start() -> Array | None:
        shift = x0[0:3] - X_ref[0, 0:3]
        if np.abs(shift).max() < 1e-9:
            return None  # the same as the reference start
        X_init = X_ref.copy()
        X_init[:, 0:3] += shift
        X_init[0] = x0
        return X_init

    def replay_start() -> Array:
        feet = np.asarray(ref.foot_positions[:n], dtype=float)
        sim = srb.simulate(
            x0[0:3], x0[3:7], x0[7:10], R0 @ x0[10:13], init_f, init_m, feet, dt, substeps=model.substeps
        )
        R_sim = quat_to_matrix(sim.quaternion)
        omega_body = np.einsum("kji,kj->ki", R_sim, sim.angular_velocity)
        X_init = np.concatenate([sim.position, sim.quaternion, sim.linear_velocity, omega_body], axis=1)
        return X_init if np.all(np.isfinite(X_init)) else reference_start()

    def distances_of(X_vals: Array) -> Array:
        quat = X_vals[:, 3:7] / np.linalg.norm(X_vals[:, 3:7], axis=1, keepdims=True)
        position = X_vals[:, 0:3] - quat_to_matrix(quat) @ c_body
        return weighted_distance(position, ref.position, w_pos, quat, ref_q, orientation_weight)

    def warm_start(problem: _Problem, X_init: Array) -> None:
        opti = problem.opti
        opti.set_initial(problem.X, X_init.T)
        for j, xy in enumerate(problem.footholds):
            opti.set_initial(xy, planned[0:2, j])
        for k, i, u_scaled in problem.wrenches:
            opti.set_initial(u_scaled, wrench_ref[k, i] / weight)
        opti.set_initial(problem.t_eps, max(float(np.max(distances_of(X_init) ** 2)), 1e-4))

    def solve(initial: Callable[[_Problem], None], max_norm: float) -> tuple[_Problem, Any, bool, str, int]:
        """IPOPT from ``initial``'s values, each barrier strategy in turn until one converges."""
        iterations = 0
        for attempt, options in enumerate(IPOPT_ATTEMPTS):
            ipopt = {"max_iter": int(max_iter), "tol": float(tol), **options}
            problem = _problem(contact, dt, srb, robot, model, w_pos, orientation_weight, ipopt, keep_steps)
            numbers(problem, max_norm)
            initial(problem)
            try:
                sol = problem.opti.solve()
                value, success = sol.value, True
            except RuntimeError:
                value, success = problem.opti.debug.value, False
            stats = problem.opti.stats()
            status = str(stats.get("return_status", "unknown"))
            iterations += int(stats.get("iter_count", 0))
            if success or attempt == len(IPOPT_ATTEMPTS) - 1:
                return problem, value, success, status, iterations
        raise AssertionError("unreachable")  # pragma: no cover

    def values_of(problem: _Problem, value: Any) -> dict[str, Any]:
        return {
            "X": np.asarray(value(problem.X)).reshape(13, n + 1).T,
            "t_eps": float(value(problem.t_eps)),
            "footholds": [np.asarray(value(xy)).ravel() for xy in problem.footholds],
            "wrenches": [np.asarray(value(u)).ravel() for _, _, u in problem.wrenches],
        }

    def initial_from(values: dict[str, Any]) -> Callable[[_Problem], None]:
        def initial(problem: _Problem) -> None:
            opti = problem.opti
            opti.set_initial(problem.X, values["X"].T)
            opti.set_initial(problem.t_eps, max(float(np.max(distances_of(values["X"]) ** 2)), 1e-4))
            for xy, v in zip(problem.footholds, values["footholds"], strict=True):
                opti.set_initial(xy, v)
            for (_, _, u), v in zip(problem.wrenches, values["wrenches"], strict=True):
                opti.set_initial(u, v)

        return initial

    # no trajectory from x0 is nearer than sample 0 (fixed to the start state)
    floor = float(
        weighted_distance(
            base.position[None], ref.position[:1], w_pos, base.quaternion[None], ref_q[:1], orientation_weight
        )[0]
    )
    start_time = time.perf_counter()
    iterations = 0
    best: tuple[float, bool, str, str, dict[str, Any]] | None = None
    start_epsilons: dict[str, float] = {}
    builders = {"reference": reference_start, "shifted": shifted_start, "replay": replay_start}
    for name in starts:
        if name == "mean_square":  # first the smooth mean-square problem, then the max norm from its optimum
            X_init = reference_start()
            problem, value, _, _, its = solve(lambda p, X_init=X_init: warm_start(p, X_init), 0.0)
            iterations += its
            initial = initial_from(values_of(problem, value))
        else:
            X_init = builders[name]()
            if X_init is None:  # "shifted" with nothing to shift: the reference start, unless that runs too
                if "reference" in starts:
                    continue
                X_init = reference_start()
            initial = lambda p, X_init=X_init: warm_start(p, X_init)  # noqa: E731
        problem, value, success, status, its = solve(initial, 1.0)
        iterations += its
        values = values_of(problem, value)
        eps = float(distances_of(values["X"]).max())
        eps = eps if math.isfinite(eps) else math.inf
        start_epsilons[name] = eps if success else math.nan
        # a converged solution beats any failed one; among equals, the smaller distance
        if best is None or (success, -eps) > (best[1], -best[0]):
            best = (eps, success, status, name, {**values, "runs": problem.runs, "pairs": problem.wrenches})
        if best[1] and best[0] <= floor * (1.0 + 1e-6) + 1e-9:
            break  # no start can do better
    assert best is not None
    _, success, status, chosen, values = best
    seconds = time.perf_counter() - start_time
    if not success:
        warnings.warn(
            f"nearest_feasible: IPOPT did not converge for oracle {ref.oracle!r} mode {ref.mode.mode!r} "
            f"({status}, from {len(start_epsilons)} start(s)); the last iterate is reported",
            OracleWarning,
            stacklevel=2,
        )

    Xs = values["X"]
    forces = np.zeros((n, n_feet, 3))
    moments = np.zeros((n, n_feet, 3))
    footholds = np.zeros((n, n_feet, 3))
    for (k, i, _), u in zip(values["pairs"], values["wrenches"], strict=True):
        forces[k, i], moments[k, i] = weight * u[:3], weight * u[3:]
    for (i, k0, k1), xy, j in zip(values["runs"], values["footholds"], range(len(runs)), strict=True):
        footholds[k0:k1, i] = (*xy, planned[2, j])
    quat = Xs[:, 3:7] / np.linalg.norm(Xs[:, 3:7], axis=1, keepdims=True)
    R = quat_to_matrix(quat)
    com = Xs[:, 0:3]
    position = com - R @ c_body
    omega_world = np.einsum("kij,kj->ki", R, Xs[:, 10:13])
    distances = weighted_distance(position, ref.position, w_pos, quat, ref_q, orientation_weight)
    resim = srb.simulate(com[0], quat[0], Xs[0, 7:10], omega_world[0], forces, moments, footholds, dt, substeps=20)
    return NearestFeasible(
        epsilon=float(distances.max()),
        distances=distances,
        position=position,
        com_position=com,
        com_velocity=Xs[:, 7:10],
        quaternion=quat,
        angular_velocity=omega_world,
        forces=forces,
        moments=moments,
        footholds=footholds,
        success=success,
        status=status,
        iterations=iterations,
        solve_seconds=seconds,
        resimulation_error=float(np.linalg.norm(resim.position - com, axis=1).max()),
        resimulation_rotation_error=float(_rotation_angle(resim.quaternion, quat).max()),
        start=chosen,
        start_epsilons=start_epsilons,
    )
