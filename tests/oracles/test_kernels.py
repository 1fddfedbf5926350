"""The compiled per-query kernels against the array implementations in :mod:`ogmp.rotations` and
against the defining identities of the wrench split."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ogmp.oracles import kernels
from ogmp.rotations import (
    cross,
    heading_yaw,
    quat_conjugate,
    quat_from_rotvec,
    quat_from_yaw,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
    rotvec_from_quat,
)

finite = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = arrays(np.float64, 3, elements=finite)
quats = arrays(np.float64, 4, elements=st.floats(-1.0, 1.0)).filter(lambda q: np.linalg.norm(q) > 0.1)


@settings(max_examples=60, deadline=None)
@given(quats, vec3, vec3, vec3, vec3)
def test_query_frame_equals_the_array_rotations(q, position, velocity, omega, offset):
    q = quat_normalize(q)
    R0, com0, vcom0, yaw, level = kernels.query_frame(q, position, velocity, omega, offset)
    np.testing.assert_allclose(R0, quat_to_matrix(q), atol=1e-12)
    world_offset = quat_rotate(q, offset)
    np.testing.assert_allclose(com0, position + world_offset, atol=1e-12)
    np.testing.assert_allclose(vcom0, velocity + cross(omega, world_offset), atol=1e-12)
    assert abs(np.angle(np.exp(1j * (yaw - heading_yaw(q))))) < 1e-9
    # levelling: q_yaw ⊗ q⁻¹, as the shortest rotation vector
    expected = rotvec_from_quat(quat_multiply(quat_from_yaw(yaw), quat_conjugate(q)))
    np.testing.assert_allclose(level, expected, atol=1e-9)
    upright = quat_multiply(quat_from_rotvec(level), q)
    np.testing.assert_allclose(quat_to_matrix(upright)[2, 2], 1.0, atol=1e-9)  # body z is world z


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), quats, vec3, st.integers(0, 2**31 - 1))
def test_base_trajectory_equals_the_array_rotations(n1, q0, offset, seed):
    rng = np.random.default_rng(seed)
    q0 = quat_normalize(q0)
    com, vel, omega = rng.normal(size=(3, n1, 3))
    rotvec = rng.normal(0.0, 3.0, (n1, 3))  # angles up to ~3π: no wrapping anywhere
    rotvec[0] = 0.0
    quat, position, linear_velocity = kernels.base_trajectory(com, vel, rotvec, omega, q0, offset)
    expected = quat_multiply(quat_from_rotvec(rotvec), q0)
    np.testing.assert_allclose(quat, expected, atol=1e-12)
    world_offset = quat_rotate(expected, offset)
    np.testing.assert_allclose(position, com - world_offset, atol=1e-12)
    np.testing.assert_allclose(linear_velocity, vel - cross(omega, world_offset), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 30), st.integers(1, 3), st.integers(0, 2**31 - 1))
def test_split_wrench_reproduces_the_total_wrench(n, n_feet, seed):
    """Forces sum to the total force; moments plus moment arms give the planned moment about the CoM
    at the interval midpoints; feet out of contact carry nothing."""
    rng = np.random.default_rng(seed)
    U = rng.normal(0.0, 50.0, (n, 6))
    R_bar = quat_to_matrix(quat_normalize(rng.normal(size=4)))
    contact = rng.random((n + 1, n_feet)) < 0.6
    feet = rng.normal(size=(n + 1, n_feet, 3))
    com = rng.normal(size=(n + 1, 3))
    forces, moments = kernels.split_wrench(U, R_bar, contact, feet, com)
    stance = contact[:n].any(axis=1)
    np.testing.assert_allclose(forces.sum(axis=1)[stance], U[stance, :3], atol=1e-9)
    arms = feet[:n] - 0.5 * (com[1:] + com[:-1])[:, None, :]
    about_com = (moments + cross(arms, forces)).sum(axis=1)
    np.testing.assert_allclose(about_com[stance], (U[:, 3:] @ R_bar.T)[stance], atol=1e-9)
    off = ~contact[:n]
    assert not forces[off].any() and not moments[off].any()
    assert not forces[~stance].any()
