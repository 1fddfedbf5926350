"""Compiled (Numba) per-step readout of the batched worlds: base states, body-frame velocities and
tracking errors, in one pass over the state array (no per-world Python and no chain of small NumPy calls).

Shapes: ``state (N, nstate)`` is :attr:`ogmp.envs.BatchedSim.state` (MuJoCo's full physics state:
time, then ``qpos (nq)``, then ``qvel (nv)``); the base is a free joint, ``qpos[0:7]`` = position and
quaternion (w, x, y, z), ``qvel[0:6]`` = world-frame linear and body-frame angular velocity.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ogmp.rotations import quat_matrix

__all__ = ["base_readout", "tracking_errors"]


@numba.njit(cache=True, nogil=True)
def base_readout(state: np.ndarray, rows: np.ndarray, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """For the worlds ``rows (n,)`` of ``state``: the base states ``(n, 13)`` (position, unit quaternion,
    world linear and angular velocity, as :class:`~ogmp.oracles.BaseState` orders them) and the base
    linear velocity in the body frame ``(n, 3)`` [m/s]."""
    n = rows.shape[0]
    base = np.empty((n, 13))
    v_body = np.empty((n, 3))
    for k in range(n):
        s = state[rows[k]]
        w, x, y, z = s[4], s[5], s[6], s[7]
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        R = quat_matrix(w, x, y, z)
        v = s[1 + nq : 4 + nq]
        omega_body = s[4 + nq : 7 + nq]
        base[k, 0:3] = s[1:4]
        base[k, 3], base[k, 4], base[k, 5], base[k, 6] = w, x, y, z
        base[k, 7:10] = v
        base[k, 10:13] = R @ omega_body
        v_body[k] = R.T @ v
    return base, v_body


@numba.njit(cache=True, nogil=True)
def tracking_errors(
    base: np.ndarray, ref_position: np.ndarray, ref_quaternion: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Errors of base states ``(n, 13)`` (unit quaternions, :func:`base_readout`) to reference samples
    ``ref_position (n, 3)``, ``ref_quaternion (n, 4)``: position ``‖p − p_ref‖`` [m] and orientation, the
    angle of ``q_ref⁻¹ ⊗ q`` [rad, in [0, π]]."""
    n = base.shape[0]
    e_p = np.empty(n)
    e_o = np.empty(n)
    for k in range(n):
        dx, dy, dz = base[k, 0] - ref_position[k, 0], base[k, 1] - ref_position[k, 1], base[k, 2] - ref_position[k, 2]
        e_p[k] = math.sqrt(dx * dx + dy * dy + dz * dz)
        w, x, y, z = base[k, 3], base[k, 4], base[k, 5], base[k, 6]
        # q_ref⁻¹ ⊗ q = (a, b): a = w_r w + r·v, b = w_r v − w r − r × v
        qw, qx, qy, qz = ref_quaternion[k, 0], ref_quaternion[k, 1], ref_quaternion[k, 2], ref_quaternion[k, 3]
        rn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / rn, qx / rn, qy / rn, qz / rn
        a = qw * w + qx * x + qy * y + qz * z
        bx = qw * x - w * qx - (qy * z - qz * y)
        by = qw * y - w * qy - (qz * x - qx * z)
        bz = qw * z - w * qz - (qx * y - qy * x)
        e_o[k] = 2.0 * math.atan2(math.sqrt(bx * bx + by * by + bz * bz), abs(a))
    return e_p, e_o
