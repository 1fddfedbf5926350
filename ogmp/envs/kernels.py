"""Compiled (Numba) per-step readout of the batched worlds: base states, tracking errors, body-frame
velocities, in one pass over the state array (no per-world Python and no chain of small NumPy calls).

Shapes: ``state (N, nstate)`` is :attr:`ogmp.envs.BatchedSim.state` (MuJoCo's full physics state:
time, then ``qpos (nq)``, then ``qvel (nv)``); the base is a free joint, ``qpos[0:7]`` = position and
quaternion (w, x, y, z), ``qvel[0:6]`` = world-frame linear and body-frame angular velocity.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["base_readout"]


@numba.njit(cache=True, nogil=True)
def base_readout(
    state: np.ndarray, rows: np.ndarray, nq: int, ref_position: np.ndarray, ref_quaternion: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For the worlds ``rows (n,)`` of ``state``: the base states ``(n, 13)`` (position, unit quaternion,
    world linear and angular velocity, as :class:`~ogmp.oracles.BaseState` orders them), the base
    linear velocity in the body frame ``(n, 3)`` [m/s], and the errors to the reference samples
    ``ref_position (n, 3)``, ``ref_quaternion (n, 4)``: position ``‖p − p_ref‖`` [m] and orientation,
    the angle of ``q_ref⁻¹ ⊗ q`` [rad, in [0, π]]."""
    n = rows.shape[0]
    base = np.empty((n, 13))
    v_body = np.empty((n, 3))
    e_p = np.empty(n)
    e_o = np.empty(n)
    for k in range(n):
        s = state[rows[k]]
        px, py, pz = s[1], s[2], s[3]
        w, x, y, z = s[4], s[5], s[6], s[7]
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
        r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
        r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        vx, vy, vz = s[1 + nq], s[2 + nq], s[3 + nq]
        wx, wy, wz = s[4 + nq], s[5 + nq], s[6 + nq]  # body frame
        base[k, 0], base[k, 1], base[k, 2] = px, py, pz
        base[k, 3], base[k, 4], base[k, 5], base[k, 6] = w, x, y, z
        base[k, 7], base[k, 8], base[k, 9] = vx, vy, vz
        base[k, 10] = r00 * wx + r01 * wy + r02 * wz
        base[k, 11] = r10 * wx + r11 * wy + r12 * wz
        base[k, 12] = r20 * wx + r21 * wy + r22 * wz
        v_body[k, 0] = r00 * vx + r10 * vy + r20 * vz  # Rᵀ v
        v_body[k, 1] = r01 * vx + r11 * vy + r21 * vz
        v_body[k, 2] = r02 * vx + r12 * vy + r22 * vz
        dx, dy, dz = px - ref_position[k, 0], py - ref_position[k, 1], pz - ref_position[k, 2]
        e_p[k] = math.sqrt(dx * dx + dy * dy + dz * dz)
        # q_ref⁻¹ ⊗ q = (a, b): a = w_r w + r·v, b = w_r v − w r − r × v
        qw, qx, qy, qz = ref_quaternion[k, 0], ref_quaternion[k, 1], ref_quaternion[k, 2], ref_quaternion[k, 3]
        rn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / rn, qx / rn, qy / rn, qz / rn
        a = qw * w + qx * x + qy * y + qz * z
        bx = qw * x - w * qx - (qy * z - qz * y)
        by = qw * y - w * qy - (qz * x - qx * z)
        bz = qw * z - w * qz - (qx * y - qy * x)
        e_o[k] = 2.0 * math.atan2(math.sqrt(bx * bx + by * by + bz * bz), abs(a))
    return base, v_body, e_p, e_o
