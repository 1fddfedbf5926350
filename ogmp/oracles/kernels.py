"""Compiled (Numba) kernels of the oracles' per-query path.

An oracle query works on arrays of a few dozen samples, where NumPy's per-call overhead (about a
microsecond per operation) dominates the arithmetic. These kernels do the array work of one query in
compiled loops: the Ξ_li demand and contact schedule of a plan, the LQR and preview closed loops over
the horizon, and the packaging of an SRB trajectory into base states and per-foot wrenches. The mode
logic (knots, contact phases) stays in Python in :mod:`ogmp.oracles.plan`; each backend's own
matrices (gains, discrete model) are passed in.

Each kernel is compiled on first use and cached on disk (``cache=True``), so a new process pays the
compilation once per installation. Shapes and units are in each docstring; all arrays are float64
and C-contiguous unless stated, ``n`` is the horizon (control steps), ``m ≥ n + 1`` the number of
demand samples, ``f`` the number of feet.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ogmp.rotations import quat_matrix

__all__ = [
    "all_finite",
    "base_trajectory",
    "lqr_rollout",
    "mpc_constraints",
    "plan_demand",
    "preview_rollout",
    "quat_matrix",
    "query_frame",
    "schedule_gains",
    "schedule_rollout",
    "split_wrench",
    "srb_trajectory",
]

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _rotvec_matrix(x: float, y: float, z: float) -> np.ndarray:
    """Rodrigues: the rotation matrix (3, 3) of the rotation vector (x, y, z) [rad]."""
    R = np.empty((3, 3))
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        R[0, 0], R[0, 1], R[0, 2] = 1.0, -z, y
        R[1, 0], R[1, 1], R[1, 2] = z, 1.0, -x
        R[2, 0], R[2, 1], R[2, 2] = -y, x, 1.0
        return R
    kx, ky, kz = x / angle, y / angle, z / angle
    c, s = math.cos(angle), math.sin(angle)
    v = 1.0 - c
    R[0, 0], R[0, 1], R[0, 2] = c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s
    R[1, 0], R[1, 1], R[1, 2] = ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s
    R[2, 0], R[2, 1], R[2, 2] = kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v
    return R


@_jit
def query_frame(
    quaternion: np.ndarray,
    position: np.ndarray,
    linear_velocity: np.ndarray,
    angular_velocity: np.ndarray,
    com_offset_body: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """The frame quantities of a query from the base state (world frame, ``quaternion`` w, x, y, z).

    Returns the orientation ``R0 (3, 3)``, the CoM ``com0 (3,)`` [m] and its velocity ``(3,)`` [m/s]
    (``com_offset_body`` is the CoM in the base frame), the heading ``yaw`` [rad] (body x projected on
    the ground; body z where x is vertical) and ``level (3,)`` [rad], the rotation vector that turns
    the orientation upright at that heading (``q_yaw ⊗ q0⁻¹``, angle in [0, π]).
    """
    w, x, y, z = quaternion[0], quaternion[1], quaternion[2], quaternion[3]
    R0 = quat_matrix(w, x, y, z)
    offset = R0 @ com_offset_body
    com0 = position + offset
    wx, wy, wz = angular_velocity[0], angular_velocity[1], angular_velocity[2]
    com_velocity0 = np.empty(3)
    com_velocity0[0] = linear_velocity[0] + wy * offset[2] - wz * offset[1]
    com_velocity0[1] = linear_velocity[1] + wz * offset[0] - wx * offset[2]
    com_velocity0[2] = linear_velocity[2] + wx * offset[1] - wy * offset[0]
    if math.hypot(R0[0, 0], R0[1, 0]) > 1e-6:
        yaw = math.atan2(R0[1, 0], R0[0, 0])
    else:
        yaw = math.atan2(R0[1, 2], R0[0, 2])
    cw, sw = math.cos(yaw / 2), math.sin(yaw / 2)
    lw, lx, ly, lz = cw * w + sw * z, -cw * x + sw * y, -cw * y - sw * x, -cw * z + sw * w
    if lw < 0:
        lw, lx, ly, lz = -lw, -lx, -ly, -lz
    s = math.sqrt(lx * lx + ly * ly + lz * lz)
    k = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, lw) / s
    level = np.empty(3)
    level[0], level[1], level[2] = k * lx, k * ly, k * lz
    return R0, com0, com_velocity0, yaw, level


@_jit
def _demand_pose(
    t: np.ndarray,
    com0: np.ndarray,
    yaw: float,
    knots: np.ndarray,
    level: np.ndarray,
    level_time: float,
    axis: np.ndarray,
    rotating: bool,
) -> np.ndarray:
    """The demand's pose ``(m, 6)`` = [CoM, rotation vector] at times ``t (m,)`` (see :func:`plan_demand`)."""
    m = t.shape[0]
    pose = np.zeros((m, 6))
    cy, sy = math.cos(yaw), math.sin(yaw)
    fwd = np.interp(t, knots[0, 0], knots[1, 0])
    lat = np.interp(t, knots[0, 1], knots[1, 1])
    height = np.interp(t, knots[0, 2], knots[1, 2])
    for k in range(m):
        pose[k, 0] = com0[0] + fwd[k] * cy - lat[k] * sy
        pose[k, 1] = com0[1] + fwd[k] * sy + lat[k] * cy
        pose[k, 2] = height[k]
    if rotating:
        angle = np.interp(t, knots[0, 3], knots[1, 3])
        for k in range(m):
            s = min(t[k] * (1.0 / level_time), 1.0)
            for i in range(3):
                pose[k, 3 + i] = s * level[i] + angle[k] * axis[i]
    return pose


@_jit
def plan_demand(
    t: np.ndarray,
    dt: float,
    n: int,
    com0: np.ndarray,
    com_velocity0: np.ndarray,
    angular_velocity0: np.ndarray,
    yaw: float,
    knots: np.ndarray,
    level: np.ndarray,
    level_time: float,
    axis: np.ndarray,
    phases: np.ndarray,
    stance_anchor: np.ndarray,
    foot_offsets_com: np.ndarray,
    duration: float,
    R0: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Ξ_li demand, contact schedule and frozen orientation of one plan.

    Inputs: sample times ``t (m,)`` [s] at ``dt``; the start CoM ``com0``, its velocity and the
    angular velocity (3,) (world); the heading ``yaw`` [rad] (x forward, y left of the heading frame);
    piecewise-linear knots ``knots (2, 4, K)`` = (times [s], values) of the forward and lateral travel
    [m], the CoM height [m] and the flip angle [rad] (times non-decreasing; a profile with fewer knots
    repeats its last one); the levelling rotation ``level (3,)`` [rad] reached at ``level_time`` [s] and
    the flip ``axis (3,)``; contact phases ``phases (3, P)`` = (start [s], increasing from 0; 1 in
    stance, 0 in flight; surface height [m]); ``stance_anchor (2,)`` where the feet of the first
    stance phase stand (NaN: under the CoM when it begins); ``foot_offsets_com (f, 3)`` the nominal
    foot offsets from the CoM in the base frame (turned to the heading); ``duration`` [s] of the mode
    (the clock); ``R0 (3, 3)`` the query orientation.

    Returns ``pose (m, 6)`` = [CoM, rotation vector], ``rates (m, 6)`` (central differences, sample 0
    the measured velocities), ``contact (m, f)`` bool (all feet share the schedule),
    ``feet (m, f, 3)`` planned foot points,
    ``R_bar (3, 3)`` the frozen orientation (mean of the demand's rotation, wrapped to (−π, π], over
    the stance samples of the horizon, applied to ``R0``) and ``phase (m,)`` in [0, 1].
    """
    m = t.shape[0]
    rotating = False
    for i in range(3):
        if level[i] != 0.0 or axis[i] != 0.0:
            rotating = True
    cy, sy = math.cos(yaw), math.sin(yaw)
    pose = _demand_pose(t, com0, yaw, knots, level, level_time, axis, rotating)
    # velocities: the slope of the profiles at each sample (a central difference over a tenth of a
    # step, so that a profile sampled finely, like a push or an arc, gives its own derivative rather
    # than an average over two steps); sample 0 is the measured state
    h = 0.05 * dt
    ahead = _demand_pose(t + h, com0, yaw, knots, level, level_time, axis, rotating)
    behind = _demand_pose(np.maximum(t - h, 0.0), com0, yaw, knots, level, level_time, axis, rotating)
    rates = np.zeros((m, 6))
    for k in range(m):
        span = h + min(t[k], h)
        for i in range(6):
            rates[k, i] = (ahead[k, i] - behind[k, i]) / span
    for i in range(3):
        rates[0, i] = com_velocity0[i]
        rates[0, 3 + i] = angular_velocity0[i]
    # contact schedule: the phase of each sample, and where each phase's feet stand
    phase_start, phase_contact, phase_height = phases[0], phases[1], phases[2]
    n_phases = phase_start.shape[0]
    phase_of = np.searchsorted(phase_start, t + 1e-9, side="right") - 1
    in_contact = np.empty(m, dtype=np.bool_)
    for k in range(m):
        in_contact[k] = phase_contact[phase_of[k]] != 0
    first = np.searchsorted(phase_of, np.arange(n_phases), side="left")
    anchors = np.empty((n_phases, 2))
    first_stance = -1
    for p in range(n_phases):
        if phase_contact[p] != 0:
            first_stance = p
            break
    for p in range(n_phases):
        if p == first_stance and not math.isnan(stance_anchor[0]):
            anchors[p, 0], anchors[p, 1] = stance_anchor[0], stance_anchor[1]
        elif phase_start[p] <= 0.0:
            anchors[p, 0], anchors[p, 1] = com0[0], com0[1]
        else:
            k = min(first[p], m - 1)
            anchors[p, 0], anchors[p, 1] = pose[k, 0], pose[k, 1]
    n_feet = foot_offsets_com.shape[0]
    foot_offsets = np.empty((n_feet, 2))  # heading-aligned
    for j in range(n_feet):
        foot_offsets[j, 0] = cy * foot_offsets_com[j, 0] - sy * foot_offsets_com[j, 1]
        foot_offsets[j, 1] = sy * foot_offsets_com[j, 0] + cy * foot_offsets_com[j, 1]
    feet = np.empty((m, n_feet, 3))
    for k in range(m):
        p = phase_of[k]
        ax, ay = (anchors[p, 0], anchors[p, 1]) if in_contact[k] else (pose[k, 0], pose[k, 1])
        for j in range(n_feet):
            feet[k, j, 0] = ax + foot_offsets[j, 0]
            feet[k, j, 1] = ay + foot_offsets[j, 1]
            feet[k, j, 2] = phase_height[p]
    # frozen orientation: wrapped mean of the demand's rotation where inputs act (stance samples)
    R_bar = R0.copy()
    if rotating:
        mean = np.zeros(3)
        count = 0
        for k in range(min(n + 1, m)):
            if not in_contact[k]:
                continue
            x, y, z = pose[k, 3], pose[k, 4], pose[k, 5]
            ang = math.sqrt(x * x + y * y + z * z)
            scale = 1.0
            if ang > 1e-12:
                turns = np.round(ang * (0.5 / math.pi))
                scale = 1.0 - 2.0 * math.pi * turns / ang
            mean[0] += scale * x
            mean[1] += scale * y
            mean[2] += scale * z
            count += 1
        if count > 0:
            R_bar = _rotvec_matrix(mean[0] / count, mean[1] / count, mean[2] / count) @ R0
    phase = np.ones(m)
    if duration > 0:
        for k in range(m):
            phase[k] = min(t[k] * (1.0 / duration), 1.0)
    contact = np.empty((m, n_feet), dtype=np.bool_)
    for k in range(m):
        contact[k, :] = in_contact[k]
    return pose, rates, contact, feet, R_bar, phase


@_jit
def _phase_frame_outputs(pose: np.ndarray, R_bar: np.ndarray) -> np.ndarray:
    """Demand outputs ``(m, 6)`` = [θ' = R̄ᵀθ, p] of ``pose (m, 6)`` = [CoM, rotation vector]."""
    m = pose.shape[0]
    r = np.empty((m, 6))
    for k in range(m):
        for i in range(3):
            r[k, i] = R_bar[0, i] * pose[k, 3] + R_bar[1, i] * pose[k, 4] + R_bar[2, i] * pose[k, 5]
            r[k, 3 + i] = pose[k, i]
    return r


@_jit
def _start_state(com0: np.ndarray, vcom0: np.ndarray, omega0: np.ndarray, R_bar: np.ndarray) -> np.ndarray:
    """The phase-frame LTI start state (12,) = [θ' = 0, p, ω' = R̄ᵀω, v]."""
    x0 = np.zeros(12)
    for i in range(3):
        x0[3 + i] = com0[i]
        x0[6 + i] = R_bar[0, i] * omega0[0] + R_bar[1, i] * omega0[1] + R_bar[2, i] * omega0[2]
        x0[9 + i] = vcom0[i]
    return x0


@_jit
def _stance(contact: np.ndarray, n: int) -> np.ndarray:
    """``(n,)`` True where any foot is in contact."""
    stance = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        for j in range(contact.shape[1]):
            if contact[k, j]:
                stance[k] = True
    return stance


@_jit
def lqr_rollout(
    pose: np.ndarray,
    rates: np.ndarray,
    R_bar: np.ndarray,
    com0: np.ndarray,
    vcom0: np.ndarray,
    omega0: np.ndarray,
    contact: np.ndarray,
    n: int,
    A: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
    K: np.ndarray,
    u_bar: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """LQR tracking ``u_k = ū − K (x_k − x_ref,k)`` in stance, ``u = 0`` in flight, over ``n`` steps.

    ``pose, rates (m, 6)`` the world demand, ``R_bar (3, 3)`` the phase frame, the start CoM, CoM
    velocity and angular velocity (3,), the contact schedule ``contact (≥n, f)`` bool (stance: any foot
    in contact) and the horizon ``n``, the phase-frame model ``A (12, 12)``, ``B (12, 6)``, ``d (12,)``,
    gain ``K (6, 12)`` and ``ū (6,)``. Returns phase-frame states ``(n+1, 12)`` = [θ', p, ω', v] and
    total wrenches ``(n, 6)`` = [F (N, world), τ̄' (N·m, phase frame)].
    """
    stance = _stance(contact, n)
    x = np.empty((n + 1, 12))
    U = np.zeros((n, 6))
    x[0] = _start_state(com0, vcom0, omega0, R_bar)
    rot = _phase_frame_outputs(pose, R_bar)
    omega_ref = _phase_frame_outputs(rates, R_bar)
    err = np.empty(12)
    for k in range(n):
        if stance[k]:
            for i in range(6):
                err[i] = x[k, i] - rot[k, i]
                err[6 + i] = x[k, 6 + i] - omega_ref[k, i]
            U[k] = u_bar - K @ err
        x[k + 1] = A @ x[k] + B @ U[k] + d
    return x, U


@_jit
def preview_rollout(
    pose: np.ndarray,
    R_bar: np.ndarray,
    com0: np.ndarray,
    vcom0: np.ndarray,
    omega0: np.ndarray,
    contact: np.ndarray,
    n: int,
    A: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
    A_inv: np.ndarray,
    K: np.ndarray,
    G: np.ndarray,
    u_bar: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Katayama's preview servo over ``n`` steps (see :mod:`ogmp.oracles.preview`).

    ``pose (m, 6)`` the world demand (``m ≥ n + N_L``), ``R_bar``, start CoM, velocity and angular
    velocity as in :func:`lqr_rollout`; the model ``A, B, d``, ``A⁻¹``, the augmented-state gain
    ``K (6, 18)``, preview gains ``G (N_L, 6, 6)`` and ``ū (6,)``. Each contact phase starts from the
    gravity-compensating input; in flight ``u = 0``. Returns states ``(n+1, 12)`` and wrenches ``(n, 6)``.
    """
    stance = _stance(contact, n)
    n_preview = G.shape[0]
    r = _phase_frame_outputs(pose, R_bar)
    m = r.shape[0]
    dr = np.zeros((m, 6))
    for k in range(1, m):
        for i in range(6):
            dr[k, i] = r[k, i] - r[k - 1, i]
    x = np.empty((n + 1, 12))
    U = np.zeros((n, 6))
    x[0] = _start_state(com0, vcom0, omega0, R_bar)
    u_prev = np.empty(6)
    x_prev = np.empty(12)
    X = np.empty(18)
    du = np.empty(6)
    drift = B @ u_bar + d
    for k in range(n):
        if stance[k]:
            if k == 0 or not stance[k - 1]:  # a contact phase begins: start from ū, as if it had acted
                u_prev[:] = u_bar
                for i in range(12):
                    acc = 0.0
                    for j in range(12):
                        acc += A_inv[i, j] * (x[k, j] - drift[j])
                    x_prev[i] = acc
            for i in range(6):
                X[i] = x[k, i] - r[k, i]
            for i in range(12):
                X[6 + i] = x[k, i] - x_prev[i]
            for a in range(6):
                acc = 0.0
                for b in range(18):
                    acc -= K[a, b] * X[b]
                for j in range(n_preview):
                    for b in range(6):
                        acc += G[j, a, b] * dr[k + 1 + j, b]
                du[a] = acc
            for a in range(6):
                U[k, a] = u_prev[a] + du[a]
                u_prev[a] = U[k, a]
            x_prev[:] = x[k]
        for i in range(12):
            acc = d[i]
            for j in range(12):
                acc += A[i, j] * x[k, j]
            for j in range(6):
                acc += B[i, j] * U[k, j]
            x[k + 1, i] = acc
    return x, U


@_jit
def base_trajectory(
    com: np.ndarray,
    com_velocity: np.ndarray,
    rotation_vector: np.ndarray,
    angular_velocity: np.ndarray,
    q0: np.ndarray,
    com_offset_body: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SRB trajectory ``(n+1, 3)`` arrays → base ``quaternion (n+1, 4)``, ``position`` and ``linear_velocity``.

    The orientation is ``exp(θ_k) ⊗ q0`` (``q0 (4,)`` w, x, y, z); the base origin sits at
    ``com − R_k c`` with ``c = com_offset_body (3,)`` the CoM in the base frame, and moves at
    ``v_com − ω × R_k c``.
    """
    n1 = com.shape[0]
    quat = np.empty((n1, 4))
    position = np.empty((n1, 3))
    velocity = np.empty((n1, 3))
    w2, x2, y2, z2 = q0[0], q0[1], q0[2], q0[3]
    cx, cy, cz = com_offset_body[0], com_offset_body[1], com_offset_body[2]
    for k in range(n1):
        tx, ty, tz = rotation_vector[k, 0], rotation_vector[k, 1], rotation_vector[k, 2]
        angle = math.sqrt(tx * tx + ty * ty + tz * tz)
        half = 0.5 * angle
        scale = 0.5 - angle * angle / 48.0 if angle < 1e-8 else math.sin(half) / angle
        w1, x1, y1, z1 = math.cos(half), tx * scale, ty * scale, tz * scale
        w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
        x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
        y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
        z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
        quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3] = w, x, y, z
        # offset = R_k c via v' = v + w t + u × t, t = 2 u × v
        ux, uy, uz = 2.0 * (y * cz - z * cy), 2.0 * (z * cx - x * cz), 2.0 * (x * cy - y * cx)
        ox = cx + w * ux + (y * uz - z * uy)
        oy = cy + w * uy + (z * ux - x * uz)
        oz = cz + w * uz + (x * uy - y * ux)
        position[k, 0], position[k, 1], position[k, 2] = com[k, 0] - ox, com[k, 1] - oy, com[k, 2] - oz
        wx, wy, wz = angular_velocity[k, 0], angular_velocity[k, 1], angular_velocity[k, 2]
        velocity[k, 0] = com_velocity[k, 0] - (wy * oz - wz * oy)
        velocity[k, 1] = com_velocity[k, 1] - (wz * ox - wx * oz)
        velocity[k, 2] = com_velocity[k, 2] - (wx * oy - wy * ox)
    return quat, position, velocity


@_jit
def split_wrench(
    U: np.ndarray, R_bar: np.ndarray, contact: np.ndarray, feet: np.ndarray, com: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Total wrenches ``U (n, 6)`` = [F world, τ̄' phase frame] → per-foot ``forces, moments (n, f, 3)``.

    The feet in contact at an interval (``contact (≥n, f)`` bool) share the total equally; a foot's
    moment is ``τ_i = τ̄_i − r_i × f_i``, ``r_i`` from the CoM at the interval's midpoint (``com
    (n+1, 3)``) to the planned foot point ``feet (≥n, f, 3)``.
    """
    n = U.shape[0]
    n_feet = contact.shape[1]
    forces = np.zeros((n, n_feet, 3))
    moments = np.zeros((n, n_feet, 3))
    for k in range(n):
        count = 0
        for j in range(n_feet):
            if contact[k, j]:
                count += 1
        if count == 0:
            continue
        share = 1.0 / count
        tau = R_bar @ U[k, 3:6]
        cx = 0.5 * (com[k, 0] + com[k + 1, 0])
        cy = 0.5 * (com[k, 1] + com[k + 1, 1])
        cz = 0.5 * (com[k, 2] + com[k + 1, 2])
        fx, fy, fz = share * U[k, 0], share * U[k, 1], share * U[k, 2]
        for j in range(n_feet):
            if not contact[k, j]:
                continue
            rx, ry, rz = feet[k, j, 0] - cx, feet[k, j, 1] - cy, feet[k, j, 2] - cz
            forces[k, j, 0], forces[k, j, 1], forces[k, j, 2] = fx, fy, fz
            moments[k, j, 0] = share * tau[0] - (ry * fz - rz * fy)
            moments[k, j, 1] = share * tau[1] - (rz * fx - rx * fz)
            moments[k, j, 2] = share * tau[2] - (rx * fy - ry * fx)
    return forces, moments


@_jit
def srb_trajectory(
    x: np.ndarray,
    U: np.ndarray,
    R_bar: np.ndarray,
    q0: np.ndarray,
    com_offset_body: np.ndarray,
    contact: np.ndarray,
    feet: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """Phase-frame states ``x (n+1, 12)`` and total wrenches ``U (n, 6)`` → the world arrays of a reference.

    Returns ``com, com_velocity, rotation_vector, angular_velocity (n+1, 3)``, the base ``quaternion
    (n+1, 4)``, ``position`` and ``linear_velocity (n+1, 3)`` (:func:`base_trajectory`) and the per-foot
    ``forces, moments (n, f, 3)`` (:func:`split_wrench`).
    """
    n1 = x.shape[0]
    com = np.empty((n1, 3))
    com_velocity = np.empty((n1, 3))
    rotation_vector = np.empty((n1, 3))
    angular_velocity = np.empty((n1, 3))
    for k in range(n1):
        for i in range(3):
            com[k, i] = x[k, 3 + i]
            com_velocity[k, i] = x[k, 9 + i]
            rotation_vector[k, i] = R_bar[i, 0] * x[k, 0] + R_bar[i, 1] * x[k, 1] + R_bar[i, 2] * x[k, 2]
            angular_velocity[k, i] = R_bar[i, 0] * x[k, 6] + R_bar[i, 1] * x[k, 7] + R_bar[i, 2] * x[k, 8]
    quat, position, velocity = base_trajectory(
        com, com_velocity, rotation_vector, angular_velocity, q0, com_offset_body
    )
    forces, moments = split_wrench(U, R_bar, contact, feet, com)
    return com, com_velocity, rotation_vector, angular_velocity, quat, position, velocity, forces, moments


@_jit
def mpc_constraints(
    yaw: float,
    R_bar: np.ndarray,
    feet: np.ndarray,
    c_bar: np.ndarray,
    f_bar: np.ndarray,
    c_free: np.ndarray,
    steps: np.ndarray,
    foot_index: np.ndarray,
    com_mid_w: np.ndarray,
    W_blocks: np.ndarray,
    W_pairs: np.ndarray,
    limits: np.ndarray,
    inf: float,
    f_max: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The MPC's constraint rows in the whitened variables (see :meth:`MPCOracle._constraints`).

    Per used wrench ``b``: 5 force rows (friction pyramid in heading-aligned axes, ``0 ≤ f_z ≤ f_max[b]``)
    ``rows_f @ W_blocks[b, :3]``. Per stance pair ``q = (step, foot)``: 6 foot-frame moment rows
    ``±τ_c − lim f_z ≤ 0`` with ``τ_F = M_t τ̄' + M_f f + M_c (c_mid − c̄)``, ``M_t = Rhᵀ R̄``,
    ``M_f = −Rhᵀ [r]×`` (``r`` from ``c̄`` to the foot point), ``M_c = −Rhᵀ [f̄]×`` and ``c_mid = c_free +
    com_mid_w z`` (linearised about ``c̄ (n, 3)``, ``f̄ (n, f, 3)``).

    ``limits`` = [μ, (unused), w_half, l_heel, l_toe, μ_torsion], ``f_max (n_used,)`` [N] the normal force
    limit of each used wrench; ``W_blocks (n_used, 6, nz)``,
    ``W_pairs (p, 6, nz)``, ``com_mid_w (n, 3, nz)``. Returns ``C (5 n_used + 6 p, nz)``, ``lo``, ``hi``.
    """
    mu = limits[0]
    lim = np.array([limits[2], limits[2], limits[3], limits[4], limits[5], limits[5]])
    sign = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    cy, sy = math.cos(yaw), math.sin(yaw)
    RhT = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])  # rows t1, t2, ez
    M_t = RhT @ R_bar
    n_used, nz = W_blocks.shape[0], W_blocks.shape[2]
    p = steps.shape[0]
    n_rows = 5 * n_used + 6 * p
    C = np.zeros((n_rows, nz))
    lo = np.empty(n_rows)
    hi = np.empty(n_rows)
    rows_f = np.array(
        [
            [cy, sy, -mu],
            [-cy, -sy, -mu],
            [-sy, cy, -mu],
            [sy, -cy, -mu],
            [0.0, 0.0, 1.0],
        ]
    )
    for b in range(n_used):
        for row in range(5):
            out = 5 * b + row
            for a in range(3):
                coef = rows_f[row, a]
                if coef != 0.0:
                    for j in range(nz):
                        C[out, j] += coef * W_blocks[b, a, j]
            lo[out] = -inf if row < 4 else 0.0
            hi[out] = 0.0 if row < 4 else f_max[b]
    skew_r = np.zeros((3, 3))
    skew_f = np.zeros((3, 3))
    own = np.empty((6, 6))
    for q in range(p):
        k, i = steps[q], foot_index[q]
        rx, ry, rz = feet[k, i, 0] - c_bar[k, 0], feet[k, i, 1] - c_bar[k, 1], feet[k, i, 2] - c_bar[k, 2]
        skew_r[0, 1], skew_r[0, 2], skew_r[1, 0], skew_r[1, 2], skew_r[2, 0], skew_r[2, 1] = -rz, ry, rz, -rx, -ry, rx
        fx, fy, fz = f_bar[k, i, 0], f_bar[k, i, 1], f_bar[k, i, 2]
        skew_f[0, 1], skew_f[0, 2], skew_f[1, 0], skew_f[1, 2], skew_f[2, 0], skew_f[2, 1] = -fz, fy, fz, -fx, -fy, fx
        M_f = -(RhT @ skew_r)
        M_c = -(RhT @ skew_f)
        dc = np.empty(3)
        for a in range(3):
            dc[a] = c_free[k, a] - c_bar[k, a]
        shift = M_c @ dc
        for row in range(6):
            c = row // 2
            for a in range(3):
                own[row, a] = sign[row] * M_f[c, a]
                own[row, 3 + a] = sign[row] * M_t[c, a]
            own[row, 2] -= lim[row]
        base = 5 * n_used + 6 * q
        for row in range(6):
            c = row // 2
            out = base + row
            for a in range(6):
                coef = own[row, a]
                for j in range(nz):
                    C[out, j] += coef * W_pairs[q, a, j]
            for a in range(3):
                coef = sign[row] * M_c[c, a]
                if coef != 0.0:
                    for j in range(nz):
                        C[out, j] += coef * com_mid_w[k, a, j]
            lo[out] = -inf
            hi[out] = -sign[row] * shift[c]
    return C, lo, hi


@_jit
def _finite(a: np.ndarray) -> bool:
    for v in a.flat:
        if not math.isfinite(v):
            return False
    return True


@_jit
def all_finite(
    t: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    linear_velocity: np.ndarray,
    angular_velocity: np.ndarray,
    com_position: np.ndarray,
    com_velocity: np.ndarray,
    rotation_vector: np.ndarray,
    foot_positions: np.ndarray,
    phase: np.ndarray,
    foot_forces: np.ndarray,
    foot_moments: np.ndarray,
) -> bool:
    """Whether every entry of a reference's arrays is finite (``foot_forces`` / ``foot_moments`` may be
    empty ``(0, 0, 0)`` arrays standing for none): one compiled pass instead of twelve NumPy checks."""
    return (
        _finite(t) and _finite(position) and _finite(quaternion) and _finite(linear_velocity)
        and _finite(angular_velocity) and _finite(com_position) and _finite(com_velocity)
        and _finite(rotation_vector) and _finite(foot_positions) and _finite(phase) and _finite(foot_forces)
        and _finite(foot_moments)
    )  # fmt: skip


@_jit
def schedule_gains(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, stance: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The time-varying Riccati recursion of ``min Σ_{k=1..N} (x_k − r_k)ᵀQ(x_k − r_k) + Σ_{stance k}
    (u_k − ū)ᵀR(u_k − ū)`` for ``x_{k+1} = A x_k + B_k u_k + d`` with ``B_k = B`` in stance and 0 in
    flight (``stance (N,)`` bool): the flights are uncontrollable, and the gains before a take-off know it.

    Returns ``P (N+1, 12, 12)`` (``P_N = Q``), the feedback ``K (N, 6, 12)`` (zero in flight) and
    ``S⁻¹ = (R + BᵀP_{k+1}B)⁻¹ (N, 6, 6)``."""
    N = stance.shape[0]
    nx, nu = B.shape
    P = np.zeros((N + 1, nx, nx))
    K = np.zeros((N, nu, nx))
    S_inv = np.zeros((N, nu, nu))
    P[N] = Q
    for k in range(N - 1, -1, -1):
        Pn = P[k + 1]
        if stance[k]:
            S = R + B.T @ Pn @ B
            Si = np.linalg.inv(S)
            Kk = Si @ (B.T @ Pn @ A)
            Ac = A - B @ Kk
            P[k] = Q + Kk.T @ R @ Kk + Ac.T @ Pn @ Ac
            K[k] = Kk
            S_inv[k] = Si
        else:
            P[k] = Q + A.T @ Pn @ A
        P[k] = 0.5 * (P[k] + P[k].T)
    return P, K, S_inv


@_jit
def schedule_rollout(
    X_ref: np.ndarray,
    x0: np.ndarray,
    stance: np.ndarray,
    n: int,
    A: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    u_bar: np.ndarray,
    P: np.ndarray,
    K: np.ndarray,
    S_inv: np.ndarray,
    look_ahead: bool,
    u_ff: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the time-varying law of :func:`schedule_gains` for ``n`` steps from ``x0`` (12,).

    With ``look_ahead`` the law is the finite-horizon optimum over the whole demand ``X_ref (N+1, 12)``
    (the affine term from a backward pass over it: the preview over the schedule); without, it regulates
    the error to the current demand sample about the demand's own wrench ``u_ff (N, 6)``,
    ``u_k = u_ff,k − K_k (x_k − r_k)`` (the LQR over the schedule; ``u_ff`` unused with ``look_ahead``).
    ``u = 0`` in flight. Returns states ``(n+1, 12)`` and total wrenches ``(n, 6)``."""
    N = stance.shape[0]
    nx, nu = B.shape
    k_ff = np.zeros((N, nu))
    if look_ahead:
        q = Q @ X_ref[N]
        for k in range(N - 1, -1, -1):
            Pn = P[k + 1]
            if stance[k]:
                k_ff[k] = S_inv[k] @ (R @ u_bar + B.T @ (q - Pn @ d))
                e = k_ff[k] - u_bar
                c = B @ k_ff[k] + d
                Ac = A - B @ K[k]
                q = Q @ X_ref[k] + K[k].T @ (R @ e) - Ac.T @ (Pn @ c - q)
            else:
                q = Q @ X_ref[k] - A.T @ (Pn @ d - q)
    x = np.empty((n + 1, nx))
    U = np.zeros((n, nu))
    x[0] = x0
    for k in range(n):
        if stance[k]:
            if look_ahead:
                U[k] = k_ff[k] - K[k] @ x[k]
            else:
                U[k] = u_ff[k] - K[k] @ (x[k] - X_ref[k])
        x[k + 1] = A @ x[k] + B @ U[k] + d
    return x, U
