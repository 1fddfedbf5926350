"""The SRB model: exact ZOH against SciPy's discretisation, gravity handling, nonlinear integrator."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.signal import cont2discrete

from ogmp.models import load_biped
from ogmp.models.srb import SRBModel
from ogmp.rotations import quat_from_rotvec, quat_to_matrix


@pytest.fixture(scope="module")
def srb() -> SRBModel:
    return SRBModel.from_robot(load_biped())


def test_mass_and_inertia_come_from_the_robot(srb):
    robot = load_biped()
    assert srb.mass == pytest.approx(robot.mass)
    np.testing.assert_allclose(srb.inertia_body, robot.inertia_com)


def test_zoh_matches_scipy_cont2discrete(srb):
    A, B, c = srb.continuous(n_feet=2)
    disc = srb.discretize(0.03, n_feet=2)
    # independent: SciPy's ZOH with gravity as an extra constant input
    Ad, Bd, *_ = cont2discrete((A, np.hstack([B, c[:, None]]), np.eye(12), np.zeros((12, 13))), 0.03, "zoh")
    np.testing.assert_allclose(disc.A, Ad, atol=1e-12)
    np.testing.assert_allclose(disc.B, Bd[:, :-1], atol=1e-12)
    np.testing.assert_allclose(disc.d, Bd[:, -1], atol=1e-12)


def test_gravity_compensation_cancels_drift_exactly(srb):
    for n_feet in (1, 2):
        disc = srb.discretize(0.03, n_feet=n_feet)
        u = srb.gravity_compensation(n_feet)
        np.testing.assert_allclose(disc.B @ u, -disc.d, atol=1e-14)
        assert u[2::3][:n_feet].sum() == pytest.approx(srb.mass * srb.gravity)


def test_gravity_as_a_state_makes_the_dare_ill_posed(srb):
    """The paper's 13-state form has an uncontrollable unit eigenvalue (why we treat g as an offset)."""
    A13, B13 = srb.continuous_augmented()
    Ad, Bd, *_ = cont2discrete((A13, B13, np.eye(13), np.zeros((13, 6))), 0.03, "zoh")
    ctrb = np.hstack([np.linalg.matrix_power(Ad, k) @ Bd for k in range(13)])
    assert np.linalg.matrix_rank(ctrb) < 13
    with pytest.raises((np.linalg.LinAlgError, ValueError)):
        solve_discrete_are(Ad, Bd, np.eye(13), np.eye(6))


def test_ballistic_flight_is_a_parabola_with_conserved_momentum(srb):
    omega0 = np.array([0.3, 8.0, -0.5])  # tumbling, not about a principal axis
    q0 = quat_from_rotvec([0.2, 0.1, 0.0])
    n, dt = 20, 0.03
    zero = np.zeros((n, 2, 3))
    traj = srb.simulate([0, 0, 2.0], q0, [1.0, 0.0, 2.0], omega0, zero, zero, zero, dt, substeps=20)
    t = np.arange(n + 1) * dt
    np.testing.assert_allclose(traj.position[:, 2], 2.0 + 2.0 * t - 0.5 * srb.gravity * t**2, atol=1e-10)
    np.testing.assert_allclose(traj.position[:, 0], t, atol=1e-10)
    L = [
        quat_to_matrix(q) @ srb.inertia_body @ quat_to_matrix(q).T @ w
        for q, w in zip(traj.quaternion, traj.angular_velocity, strict=True)
    ]
    energy = [
        0.5 * w @ (quat_to_matrix(q) @ srb.inertia_body @ quat_to_matrix(q).T @ w)
        for q, w in zip(traj.quaternion, traj.angular_velocity, strict=True)
    ]
    np.testing.assert_allclose(L, np.broadcast_to(L[0], (n + 1, 3)), atol=1e-9)
    np.testing.assert_allclose(energy, energy[0], rtol=1e-6)


def test_foot_wrench_moment_arm(srb):
    """A vertical force at a foot behind the CoM spins the body as r × f predicts."""
    f = np.zeros((1, 1, 3))
    f[0, 0, 2] = 10.0
    feet = np.array([[[-0.1, 0.0, 0.0]]])
    traj = srb.simulate([0, 0, 0.0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], f, np.zeros_like(f), feet, 1e-3, 10)
    torque = np.cross(feet[0, 0], f[0, 0])  # (0, 1, 0): about +y
    expected = np.linalg.solve(srb.inertia_body, torque) * 1e-3
    np.testing.assert_allclose(traj.angular_velocity[-1], expected, rtol=1e-3, atol=1e-9)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="mass"):
        SRBModel(mass=-1.0, inertia_body=np.eye(3))
    with pytest.raises(ValueError, match="inertia_body"):
        SRBModel(mass=1.0, inertia_body=np.eye(2))
    with pytest.raises(ValueError, match="dt"):
        SRBModel(mass=1.0, inertia_body=np.eye(3)).discretize(0.0)
