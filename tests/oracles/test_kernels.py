"""The compiled per-query kernels against the array implementations in :mod:`ogmp.rotations` and
against the defining identities of the wrench split."""

from __future__ import annotations

import numpy as np
import pytest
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


def test_mpc_constraint_rows_evaluate_the_foot_frame_limits(robot):
    """For random wrenches, the compiled constraint rows give exactly the friction-pyramid, normal-force
    and linearised foot-moment margins computed directly from the forces, moments and CoM path."""
    from ogmp.oracles import MPCOracle
    from ogmp.oracles.srb_common import midpoints, start_state

    oracle = MPCOracle(robot)
    rng = np.random.default_rng(3)
    state = np.array([0.0, 0.0, robot.nominal_base_height, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    plan = oracle.plan(state, "jump", {"w": 0.5, "h": 0.2})
    S = oracle._structure(plan)
    n = plan.n
    yaw = 0.4  # any heading: the foot frame turns with it
    feet = plan.foot_positions[: n + 1] + rng.normal(0.0, 0.05, plan.foot_positions[: n + 1].shape)
    c_bar = midpoints(plan.com[: n + 1]) + rng.normal(0.0, 0.01, (n, 3))
    f_bar = rng.normal(0.0, 30.0, (n, oracle.n_feet, 3))
    x0 = start_state(plan)
    A_pow, drift = oracle._powers(n)
    c_free = midpoints(np.vstack([x0[3:6], (A_pow[1:] @ x0 + drift[1:])[:, 3:6]]))
    f_max = np.random.default_rng(3).uniform(200.0, 400.0, int(S.used.sum()))
    C, lo, hi = oracle._constraints(S, yaw, plan.R_bar, feet, c_bar, f_bar, c_free, f_max)
    y = rng.normal(0.0, 20.0, S.nz)
    z = S.W @ y
    wrench = z.reshape(-1, 6)  # (n_used, 6) = [f world, τ̄' phase frame]
    c_mid = c_free + S.com_mid @ z  # (n, 3)
    cy, sy = np.cos(yaw), np.sin(yaw)
    t1, t2, ez = np.array([cy, sy, 0.0]), np.array([-sy, cy, 0.0]), np.array([0.0, 0.0, 1.0])
    n_used = len(wrench)
    f = wrench[:, :3]
    mu = oracle.mu
    force_margins = np.stack(
        [f @ (t1 - mu * ez), f @ (-t1 - mu * ez), f @ (t2 - mu * ez), f @ (-t2 - mu * ez), f[:, 2]], axis=1
    )
    np.testing.assert_allclose((C @ y)[: 5 * n_used], force_margins.ravel(), atol=1e-8)
    np.testing.assert_array_equal(hi[: 5 * n_used].reshape(-1, 5)[:, 4], f_max)
    np.testing.assert_array_equal(lo[: 5 * n_used].reshape(-1, 5)[:, 4], 0.0)
    steps, feet_idx = S.pairs
    own = wrench[S.var_of_pair // 6]  # (p, 6) the wrench acting at each stance (step, foot)
    arm = feet[steps, feet_idx] - c_bar[steps]
    moment = (
        own[:, 3:] @ plan.R_bar.T - cross(arm, own[:, :3]) + cross(c_mid[steps] - c_bar[steps], f_bar[steps, feet_idx])
    )
    Rh = np.stack([t1, t2, ez], axis=1)
    tau_foot = moment @ Rh  # foot-frame components
    limits = np.array([oracle.w_half, oracle.l_heel, oracle.mu_torsion])
    margins = np.stack([s * tau_foot[:, c] - limits[c] * own[:, 2] for c in range(3) for s in (1.0, -1.0)], axis=1)
    if oracle.l_heel != oracle.l_toe:
        pytest.skip("asymmetric foot: the tau_y limits differ")
    np.testing.assert_allclose((C @ y - hi)[5 * n_used :], margins.ravel(), rtol=1e-9, atol=1e-7)
