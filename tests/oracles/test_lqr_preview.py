"""LQR and preview control against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle_helpers import standing
from scipy.linalg import solve_discrete_are
from scipy.signal import cont2discrete

from ogmp.oracles import LQROracle, ModeTiming, PreviewOracle


def make_plan(oracle, state, mode, params, horizon=None):
    return oracle.plan(state, mode, params, horizon=horizon)


def test_lqr_gain_equals_scipy(robot):
    oracle = LQROracle(robot)
    # independent model: continuous SRB written out here, discretised by SciPy
    m, inv = robot.mass, np.linalg.inv(robot.inertia_com)
    A = np.zeros((12, 12))
    A[0:3, 6:9] = A[3:6, 9:12] = np.eye(3)
    B = np.zeros((12, 6))
    B[9:12, 0:3] = np.eye(3) / m
    B[6:9, 3:6] = inv
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(12), np.zeros((12, 6))), 0.03, "zoh")
    Q, R = np.diag(oracle.Q), np.diag(oracle.R)
    P = solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(oracle.gains.K, K, rtol=1e-8, atol=1e-8)
    assert oracle.gains.residual < 1e-10
    assert oracle.gains.spectral_radius < 1.0


def test_preview_dare_converged(robot):
    oracle = PreviewOracle(robot)
    g = oracle.gains
    A, B, Q, R, P = oracle.A_aug, oracle.B_aug, np.diag(np.r_[oracle.Qe, oracle.Qx]), oracle.R_mat, g.P
    res = A.T @ P @ A - P - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) + Q
    assert np.linalg.norm(res) / np.linalg.norm(P) < 1e-10
    assert g.residual < 1e-10 and g.spectral_radius < 1.0
    # the preview gains decay and were truncated where they fell below the tolerance
    norms = np.linalg.norm(oracle.preview_gains, axis=(1, 2))
    assert norms[-1] < 1e-3 * norms[0] and np.all(norms[:-1] >= 1e-3 * norms[0])
    assert 1 < oracle.preview_length < 200


def test_preview_law_is_the_infinite_horizon_optimum(robot):
    """First move of the preview law = batch least-squares optimum of the same cost over a long horizon
    with the DARE solution as terminal cost (exact when the demand is constant beyond the window)."""
    oracle = PreviewOracle(robot)
    At, Bt, It, K, P = oracle.A_aug, oracle.B_aug, oracle.I_aug, oracle.K, oracle.gains.P
    Qt = np.diag(np.r_[oracle.Qe, oracle.Qx])
    rng = np.random.default_rng(0)
    nX, nu, ny = 18, 6, 6
    X0 = rng.normal(0, 0.05, nX)
    N = 120
    dr = np.zeros((N + 1, ny))
    dr[1:8] = rng.normal(0, 0.02, (7, ny))  # demand changes only in the first steps
    # batch: X_k = At^k X0 + Σ At^(k-1-i) (Bt Δu_i − It dr_{i+1})
    Phi = np.zeros((N * nX, nX))
    Gam = np.zeros((N * nX, N * nu))
    W = np.zeros(N * nX)
    Ap = [np.eye(nX)]
    for _ in range(N):
        Ap.append(At @ Ap[-1])
    for k in range(1, N + 1):
        Phi[(k - 1) * nX : k * nX] = Ap[k]
        for i in range(k):
            Gam[(k - 1) * nX : k * nX, i * nu : (i + 1) * nu] = Ap[k - 1 - i] @ Bt
            W[(k - 1) * nX : k * nX] -= Ap[k - 1 - i] @ It @ dr[i + 1]
    Qbar = np.kron(np.eye(N), Qt)
    Qbar[-nX:, -nX:] = P  # terminal cost: the infinite tail
    H = Gam.T @ Qbar @ Gam + np.kron(np.eye(N), oracle.R_mat)
    du = -np.linalg.solve(H, Gam.T @ Qbar @ (Phi @ X0 + W))
    preview = -K @ X0 + sum(oracle.preview_gains[j - 1] @ dr[j] for j in range(1, oracle.preview_length + 1))
    np.testing.assert_allclose(preview, du[:nu], rtol=1e-6, atol=1e-6 * np.abs(du[:nu]).max())


def test_preview_reacts_before_a_step_and_lqr_does_not(robot):
    preview, lqr = PreviewOracle(robot), LQROracle(robot)
    plan = make_plan(preview, standing(robot), "settle", {"v": 0.0})
    k_step = 15
    plan.com[k_step:, 0] += 0.1  # the demand steps 10 cm forward at sample 15 (full stance)
    ref_p = preview._solve(plan)
    ref_l = lqr._solve(plan)
    x0 = ref_p.com_position[0, 0]
    # preview: already moving toward the step well before it arrives
    assert ref_p.com_position[k_step - 1, 0] - x0 > 0.005
    assert abs(ref_p.com_position[k_step - 5, 0] - x0) > 0.0005  # (a small preparatory dip first)
    # LQR: no look-ahead beyond the demand's next sample (its feed-forward is the wrench from one demand
    # sample to the next): it does not move before the step's sample
    np.testing.assert_allclose(ref_l.com_position[:k_step, 0], x0, atol=1e-12)
    assert ref_l.com_position[k_step + 3, 0] - x0 > 0.005


@settings(max_examples=15, deadline=None)
@given(st.sampled_from(["pace", "jump", "leap", "flip", "settle"]), st.floats(0.0, 1.0), st.integers(5, 45))
def test_fast_preview_equals_the_stepwise_loop(robot_and_preview, mode, u, horizon):
    robot, preview = robot_and_preview
    params = {
        "pace": {"v": 1.5 * u},
        "jump": {"w": 0.3 + 0.3 * u, "h": -0.35 + 0.7 * u},
        "leap": {"w": 0.3 + 0.3 * u, "d": 0.2 + 0.15 * u},
        "settle": {"v": 2 * u - 1},
        "flip": {"direction": ["front", "back", "left", "right"][int(3.99 * u)], "h": 1.0 + 0.75 * u},
    }[mode]
    state = standing(robot, 1.0 + 0.75 * u if mode == "flip" else 0.0)
    state[7:10] = [0.3 * u, -0.1, 0.2 * u - 0.1]
    state[10:13] = [0.5 * u, -0.2, 0.1]
    plan = make_plan(preview, state, mode, params, horizon=horizon)
    fast, loop = preview._solve(plan), preview.solve_stepwise(plan)
    np.testing.assert_allclose(fast.com_position, loop.com_position, atol=1e-10)
    np.testing.assert_allclose(fast.rotation_vector, loop.rotation_vector, atol=1e-10)
    np.testing.assert_allclose(fast.foot_forces, loop.foot_forces, atol=1e-7)


@pytest.fixture(scope="module")
def robot_and_preview(robot):
    """The paper's analytic LTI preview law (its compiled kernel against the per-step loop)."""
    return robot, PreviewOracle(robot, law="lti")


def test_bad_weights_are_named(robot):
    with pytest.raises(ValueError, match=r"Qe: expected 6 diagonal weights"):
        PreviewOracle(robot, Qe=[1.0, 2.0])
    with pytest.raises(ValueError, match="R: input weights must be positive"):
        LQROracle(robot, R=[0.0] * 6)
    with pytest.raises(ValueError, match="preview_tol"):
        PreviewOracle(robot, preview_tol=2.0)


def test_batched_queries_equal_single_queries(robot):
    preview = PreviewOracle(robot)
    rng = np.random.default_rng(7)
    states = np.repeat(standing(robot)[None], 6, axis=0)
    states[:, :3] += rng.normal(0, 0.02, (6, 3))
    states[:, 7:13] += rng.normal(0, 0.2, (6, 6))
    batch = preview.query_batch(states, "jump", {"w": 0.5, "h": 0.3})
    for state, ref in zip(states, batch, strict=True):
        single = PreviewOracle(robot).query(state, "jump", {"w": 0.5, "h": 0.3})
        np.testing.assert_allclose(ref.position, single.position, atol=1e-10)
        np.testing.assert_allclose(ref.foot_forces, single.foot_forces, atol=1e-7)
    with pytest.raises(ValueError, match=r"states: expected shape \(B, 13\)"):
        preview.query_batch(np.zeros(13), "pace", {"v": 1.0})


def _brute_force_tracking(A, B, d, Q, R, u_bar, X_ref, stance, x0):
    """The same finite-horizon problem solved as one least-squares problem over the stance inputs."""
    N, nx, nu = len(stance), A.shape[0], B.shape[1]
    free = [x0]
    for _ in range(N):
        free.append(A @ free[-1] + d)
    free = np.array(free)  # (N+1, nx) with no input
    steps = np.flatnonzero(stance)
    G = np.zeros((N + 1, nx, len(steps) * nu))  # x_k = free_k + G_k u
    for j, k in enumerate(steps):
        effect = B.copy()
        for i in range(k + 1, N + 1):
            G[i, :, j * nu : (j + 1) * nu] = effect
            effect = A @ effect
    Qh, Rh = np.sqrt(Q), np.sqrt(R)
    rows = [Qh @ G[i] for i in range(1, N + 1)]
    rhs = [Qh @ (X_ref[i] - free[i]) for i in range(1, N + 1)]
    for j in range(len(steps)):
        sel = np.zeros((nu, len(steps) * nu))
        sel[:, j * nu : (j + 1) * nu] = np.eye(nu)
        rows.append(Rh @ sel)
        rhs.append(Rh @ u_bar)
    u = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    U = np.zeros((N, nu))
    U[steps] = u.reshape(-1, nu)
    return U


def test_the_schedule_law_is_the_finite_horizon_optimum(robot):
    """Against an independent solution of the same problem (stacked least squares over the stance inputs):
    a schedule with a flight in the middle, a random demand."""
    from ogmp.oracles import kernels

    oracle = PreviewOracle(robot)
    law = oracle.schedule_law
    rng = np.random.default_rng(5)
    stance = np.array([True] * 6 + [False] * 5 + [True] * 4)
    X_ref = rng.normal(0.0, 0.1, (len(stance) + 1, 12))
    x0 = rng.normal(0.0, 0.1, 12)
    P, K, S_inv = kernels.schedule_gains(law.A, law.B, law.Q, law.R, stance)
    X, U = kernels.schedule_rollout(
        X_ref,
        x0,
        stance,
        len(stance),
        law.A,
        law.B,
        law.d,
        law.Q,
        law.R,
        law.u_bar,
        P,
        K,
        S_inv,
        True,
        np.zeros((0, 6)),
    )
    U_ref = _brute_force_tracking(law.A, law.B, law.d, law.Q, law.R, law.u_bar, X_ref, stance, x0)
    np.testing.assert_allclose(U, U_ref, rtol=1e-6, atol=1e-6 * np.abs(U_ref).max())
    assert np.all(U[~stance] == 0.0)
    stepped = [law.A @ a + law.B @ u + law.d for a, u in zip(X[:-1], U, strict=True)]
    np.testing.assert_allclose(X[1:], np.array(stepped))


def test_the_schedule_law_lands_a_preview_flip_as_planned_and_the_paper_law_stays_available(robot):
    state = standing(robot, 1.4)
    params = {"direction": "back", "h": 1.4}
    schedule = PreviewOracle(robot).query(state, "flip", params, horizon=None)
    paper = PreviewOracle(robot, law="lti").query(state, "flip", params, horizon=None)
    landed = schedule.touchdown_sample()  # the first landing-contact sample
    _, x, y, _ = schedule.quaternion[landed]
    # upright but for the plan's under-rotation ½ ω T (the landing stance stops the spin over flip_spin_stop)
    planned = 0.5 * np.linalg.norm(schedule.angular_velocity[landed - 1]) * ModeTiming().flip_spin_stop
    assert abs(np.arccos(1 - 2 * (x * x + y * y)) - planned) < np.radians(3.0)
    assert schedule.info["law"] == "schedule" and "law" not in paper.info
    with pytest.raises(ValueError, match="law"):
        PreviewOracle(robot, law="magic")
