"""Rotations without Euler angles: unit quaternions, rotation vectors and matrices.

Conventions
-----------
* Quaternions are ``(w, x, y, z)`` (MuJoCo's order), Hamilton product, unit norm.
  ``q`` maps body-frame vectors to world-frame vectors: ``v_world = R(q) @ v_body``.
* Rotation vectors (exponential coordinates) ``theta = angle * axis`` in radians; a world-frame
  angular velocity ``omega`` held for ``dt`` seconds rotates by ``exp(omega * dt)`` applied on the left:
  ``q_next = quat_from_rotvec(omega * dt) ⊗ q``.
* Every function accepts arrays with leading batch dimensions (``(..., 4)``, ``(..., 3)``).

Nothing here is singular at ±90° pitch: flips pass through every orientation.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

__all__ = [
    "cross",
    "heading_yaw",
    "quat_average",
    "quat_conjugate",
    "quat_from_matrix",
    "quat_from_rotvec",
    "quat_from_yaw",
    "quat_matrix",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_to_matrix",
    "rotate_by_rotvec",
    "rotation_about",
    "rotvec_from_quat",
    "skew",
]


def quat_normalize(q: ArrayLike) -> Array:
    """Return ``q / |q|`` with shape ``(..., 4)``; raises ``ValueError`` for a zero quaternion."""
    q = np.asarray(q, dtype=float)
    scale = np.abs(q).max(axis=-1, keepdims=True, initial=0.0)  # scaled first: no overflow for huge entries
    if scale.min(initial=1.0) < 1e-12:
        raise ValueError(f"quaternion: zero-norm quaternion {q.tolist()} cannot be normalised")
    q = q / scale
    return q / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))


def quat_conjugate(q: ArrayLike) -> Array:
    """Inverse of a unit quaternion, shape ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_multiply(q1: ArrayLike, q2: ArrayLike) -> Array:
    """Hamilton product ``q1 ⊗ q2`` (apply ``q2`` first, then ``q1``), shapes broadcast to ``(..., 4)``."""
    q1 = np.asarray(q1, dtype=float)
    q2 = np.asarray(q2, dtype=float)
    w1, x1, y1, z1 = q1[..., 0], q1[..., 1], q1[..., 2], q1[..., 3]
    w2, x2, y2, z2 = q2[..., 0], q2[..., 1], q2[..., 2], q2[..., 3]
    out = np.empty(np.broadcast_shapes(q1.shape, q2.shape))
    out[..., 0] = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    out[..., 1] = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    out[..., 2] = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    out[..., 3] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    return out


def quat_from_rotvec(theta: ArrayLike) -> Array:
    """Exponential map: rotation vector ``(..., 3)`` [rad] to unit quaternion ``(..., 4)``.

    Exact for every angle (a 2π rotation gives ``-identity``, the same rotation).
    """
    theta = np.asarray(theta, dtype=float)
    angle = np.sqrt(np.sum(theta * theta, axis=-1, keepdims=True))
    half = 0.5 * angle
    # sin(half)/angle, with its Taylor series near zero.
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    scale = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half), scale * theta], axis=-1)


def rotvec_from_quat(q: ArrayLike) -> Array:
    """Logarithm map: unit quaternion ``(..., 4)`` to the rotation vector ``(..., 3)`` of angle in [0, π]."""
    q = quat_normalize(q)
    q = np.where(q[..., :1] < 0.0, -q, q)  # shortest rotation
    w = np.clip(q[..., :1], -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    safe = np.where(small, 1.0, s)
    scale = np.where(small, 2.0 / np.where(small, w, 1.0), angle / safe)  # small: w ≈ 1 (shortest rotation)
    return scale * v


def cross(a: ArrayLike, b: ArrayLike) -> Array:
    """``a × b`` for vectors ``(..., 3)`` (broadcasting); a faster ``np.cross`` for small arrays."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.empty(a.shape if a.shape == b.shape or b.ndim == 1 else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def rotate_by_rotvec(theta: ArrayLike, v: ArrayLike) -> Array:
    """Rodrigues: rotate ``v`` ``(..., 3)`` by the rotation vectors ``theta`` ``(..., 3)``."""
    theta = np.asarray(theta, dtype=float)
    v = np.asarray(v, dtype=float)
    angle = np.sqrt(np.sum(theta * theta, axis=-1, keepdims=True))
    small = angle < 1e-9
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.0, theta / safe)
    cos, sin = np.cos(angle), np.sin(angle)
    kxv = cross(k, v)
    return v * cos + kxv * sin + k * (np.sum(k * v, axis=-1, keepdims=True) * (1.0 - cos))


def skew(v: ArrayLike) -> Array:
    """Cross-product matrix ``[v]×`` of shape ``(..., 3, 3)`` with ``skew(a) @ b == cross(a, b)``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -z, y
    out[..., 1, 0], out[..., 1, 2] = z, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


def quat_to_matrix(q: ArrayLike) -> Array:
    """Rotation matrix ``(..., 3, 3)`` of a quaternion ``(..., 4)`` (normalised first)."""
    q = quat_normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (yy + zz)
    R[..., 0, 1] = 2 * (xy - wz)
    R[..., 0, 2] = 2 * (xz + wy)
    R[..., 1, 0] = 2 * (xy + wz)
    R[..., 1, 1] = 1 - 2 * (xx + zz)
    R[..., 1, 2] = 2 * (yz - wx)
    R[..., 2, 0] = 2 * (xz - wy)
    R[..., 2, 1] = 2 * (yz + wx)
    R[..., 2, 2] = 1 - 2 * (xx + yy)
    return R


def quat_from_matrix(R: ArrayLike) -> Array:
    """Unit quaternion ``(4,)`` with non-negative ``w`` of a single rotation matrix ``(3, 3)``."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R: expected shape (3, 3), got {R.shape}")
    # Eigenvector method (Bar-Itzhack): robust for every rotation.
    K = np.array(
        [
            [R[0, 0] + R[1, 1] + R[2, 2], R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]],
            [R[2, 1] - R[1, 2], R[0, 0] - R[1, 1] - R[2, 2], R[0, 1] + R[1, 0], R[0, 2] + R[2, 0]],
            [R[0, 2] - R[2, 0], R[0, 1] + R[1, 0], R[1, 1] - R[0, 0] - R[2, 2], R[1, 2] + R[2, 1]],
            [R[1, 0] - R[0, 1], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1], R[2, 2] - R[0, 0] - R[1, 1]],
        ]
    )
    _, vecs = np.linalg.eigh(K / 3.0)
    q = vecs[:, -1]
    return q if q[0] >= 0 else -q


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors ``v`` ``(..., 3)`` by quaternions ``q`` ``(..., 4)``: ``R(q) @ v``."""
    return np.einsum("...ij,...j->...i", quat_to_matrix(q), np.asarray(v, dtype=float))


def heading_yaw(q: ArrayLike) -> Array:
    """Heading angle [rad] of the body x axis projected on the world xy plane.

    Well defined unless the body x axis is vertical; then the body z axis decides
    (pitched ±90°, the heading is where the back faces).
    """
    R = quat_to_matrix(q)
    fx, fy = R[..., 0, 0], R[..., 1, 0]
    gx, gy = R[..., 0, 2], R[..., 1, 2]
    degenerate = np.hypot(fx, fy) < 1e-6
    return np.where(degenerate, np.arctan2(gy, gx), np.arctan2(fy, fx))


def quat_from_yaw(yaw: ArrayLike) -> Array:
    """Quaternion ``(..., 4)`` of a rotation by ``yaw`` [rad] about world z."""
    yaw = np.asarray(yaw, dtype=float)
    zero = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), zero, zero, np.sin(yaw / 2)], axis=-1)


def quat_average(q: ArrayLike, weights: ArrayLike | None = None, *, method: str = "markley") -> Array:
    """Weighted average rotation of quaternions ``(n, 4)``; returns ``(4,)`` with non-negative ``w``.

    ``method="markley"`` (Markley et al. 2007): the eigenvector of the largest eigenvalue of
    ``Σ w_i q_i q_iᵀ``, insensitive to the sign of each ``q_i``. ``method="aligned"``: the normalised
    mean after flipping every ``q_i`` into the hemisphere of ``q_0``; it equals Markley's to second
    order in the spread and is several times cheaper (used in the oracles' hot path).
    """
    q = quat_normalize(np.atleast_2d(q))
    w = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(q),):
        raise ValueError(f"weights: expected shape ({len(q)},), got {w.shape}")
    if method == "aligned":
        signs = np.where(q @ q[0] < 0.0, -1.0, 1.0)
        avg = (w * signs) @ q
        norm = math.sqrt(float(avg @ avg))
        if norm > 1e-9:
            avg = avg / norm
            return avg if avg[0] >= 0 else -avg
        method = "markley"  # antipodal spread: fall back to the exact average
    if method != "markley":
        raise ValueError(f"method: expected 'markley' or 'aligned', got {method!r}")
    M = np.einsum("n,ni,nj->ij", w, q, q)
    _, vecs = np.linalg.eigh(M)
    avg = vecs[:, -1]
    return avg if avg[0] >= 0 else -avg


@numba.njit(cache=True, nogil=True)
def quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """Rotation matrix (3, 3) of the unit quaternion (w, x, y, z): compiled (Numba), for use inside other
    compiled kernels (the oracles' and the environments')."""
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return R


def rotation_about(q_from: ArrayLike, q_to: ArrayLike, axis: ArrayLike) -> Array:
    """The rotation [rad] about the world-frame ``axis (..., 3)`` (unit, or zero: none) from orientations
    ``q_from`` to ``q_to (..., 4)`` (w, x, y, z): the world-frame rotation vector of ``q_to q_from⁻¹``
    projected on the axis. Summed over the samples of a path it is the turn about the axis (a flip's 2π),
    each step's rotation being less than π."""
    increment = rotvec_from_quat(quat_multiply(np.asarray(q_to, dtype=float), quat_conjugate(q_from)))
    return np.sum(increment * np.asarray(axis, dtype=float), axis=-1)
