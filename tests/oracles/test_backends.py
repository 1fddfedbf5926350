"""Properties every oracle backend must have, checked on every mode of both tasks."""

from __future__ import annotations

import numpy as np
import pytest
from oracle_helpers import BACKENDS, PARKOUR_QUERIES, standing

from ogmp.oracles import FLIP_VECTORS, Reference
from ogmp.rotations import quat_conjugate, quat_multiply, rotvec_from_quat

FLIPS = ("front", "back", "left", "right")


def all_queries(robot):
    for mode, params in PARKOUR_QUERIES:
        yield standing(robot), mode, params
    for direction in FLIPS:
        yield standing(robot, 1.5), "flip", {"direction": direction, "h": 1.5}


@pytest.mark.parametrize("backend", BACKENDS)
def test_samples_at_the_control_period_and_finite(oracles, robot, backend):
    oracle = oracles[backend]
    for state, mode, params in all_queries(robot):
        ref = oracle.query(state, mode, params)
        assert isinstance(ref, Reference) and ref.oracle == backend and ref.mode.mode == mode
        n = ref.horizon
        assert n == (oracle.horizon if mode != "flip" else ref.horizon)
        np.testing.assert_allclose(ref.t, np.arange(n + 1) * 0.03, atol=1e-12)
        for name in (
            "position",
            "quaternion",
            "linear_velocity",
            "angular_velocity",
            "com_position",
            "rotation_vector",
            "foot_positions",
            "phase",
        ):
            value = getattr(ref, name)
            assert len(value) == n + 1, name
            assert np.all(np.isfinite(value)), f"{backend} {mode}: {name} not finite"
        np.testing.assert_allclose(np.linalg.norm(ref.quaternion, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(ref.state(0).as_array()[:3], state[:3], atol=1e-12)
        if backend != "li":
            assert ref.foot_forces.shape == (n, 2, 3) and ref.foot_moments.shape == (n, 2, 3)
            assert np.all(np.isfinite(ref.foot_forces)) and np.all(np.isfinite(ref.foot_moments))


@pytest.mark.parametrize("backend", ["lqr", "prev", "mpc"])
def test_zero_wrench_in_flight(oracles, robot, backend):
    for state, mode, params in all_queries(robot):
        ref = oracles[backend].query(state, mode, params)
        flight = ~ref.contact[:-1]
        if mode != "settle":
            assert flight.any(), f"{mode} has no flight phase"
        assert np.all(ref.foot_forces[flight] == 0.0) and np.all(ref.foot_moments[flight] == 0.0)
        # ballistic in flight: the CoM accelerates at -g exactly
        airborne = ~ref.contact[:-1].any(axis=1)
        acc = np.diff(ref.com_velocity, axis=0)[airborne] / ref.dt
        np.testing.assert_allclose(acc, np.broadcast_to([0, 0, -9.81], acc.shape), atol=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("direction", FLIPS)
@pytest.mark.parametrize("height", [1.0, 1.375, 1.75])
def test_flips_turn_two_pi_about_the_right_axis(oracles, robot, backend, direction, height):
    ref = oracles[backend].query(standing(robot, height), "flip", {"direction": direction, "h": height})
    dx, dy = FLIP_VECTORS[direction]
    axis = np.cross([0.0, 0.0, 1.0], [dx, dy, 0.0])
    # independent of the stored rotation vector: sum the incremental rotations between samples
    dq = quat_multiply(ref.quaternion[1:], quat_conjugate(ref.quaternion[:-1]))
    steps = rotvec_from_quat(dq)
    assert np.all(np.linalg.norm(steps, axis=1) < np.pi / 2), "a sample step turned too far to unwrap"
    turned = steps.sum(axis=0)
    # (the MPC's landing stance stops the spin within the legs' force bound and the line feet: on the
    # lowest platform it turns on by up to 0.17 rad before it stops)
    assert turned @ axis == pytest.approx(2 * np.pi, abs=0.2 if backend == "mpc" else 0.15)
    assert np.linalg.norm(turned - (turned @ axis) * axis) < 0.1
    np.testing.assert_allclose(ref.rotation_vector[-1] @ axis, turned @ axis, atol=1e-3)
    # it passes through ±90° and upside down on the way
    angles = ref.rotation_vector @ axis
    assert angles.min() < 0.1 and np.any(np.abs(angles - np.pi / 2) < 0.3) and np.any(np.abs(angles - np.pi) < 0.3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_flip_lands_on_the_ground_side(oracles, robot, backend):
    ref = oracles[backend].query(standing(robot, 1.5), "flip", {"direction": "left", "h": 1.5})
    assert ref.com_position[-1, 1] > 0.2  # a left flip travels to +y
    assert ref.com_position[-1, 2] < 0.6


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    ("state", "match"),
    [
        (np.full(13, np.nan), r"state\.position: must be finite"),
        (np.zeros(12), r"state: expected shape \(13,\).*got shape \(12,\)"),
        (np.r_[0, 0, 0.5, 0, 0, 0, 0, np.zeros(6)], r"state\.quaternion: zero-norm"),
        (np.r_[0, 0, 0.5, 1, 0, 0, 0, 0, np.inf, 0, 0, 0, 0], r"state\.linear_velocity: must be finite"),
    ],
)
def test_bad_state_raises_naming_the_field(oracles, backend, state, match):
    with pytest.raises(ValueError, match=match):
        oracles[backend].query(state, "pace", {"v": 1.0})


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_mode_and_params_raise(oracles, robot, backend):
    oracle = oracles[backend]
    with pytest.raises(ValueError, match="mode: unknown mode 'cartwheel'"):
        oracle.query(standing(robot), "cartwheel", {})
    with pytest.raises(ValueError, match="horizon"):
        oracle.query(standing(robot), "pace", {"v": 1.0}, horizon=0)
    strict = type(oracle)(robot, strict=True)
    with pytest.raises(ValueError, match=r"params\.h: 3\.0 m is outside the training domain \[1\.0, 1\.75\]"):
        strict.query(standing(robot, 3.0), "flip", {"direction": "back", "h": 3.0})
    assert oracle.query(standing(robot, 3.0), "flip", {"direction": "back", "h": 3.0}).horizon > 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_other_control_period_and_horizon(robot, backend):
    from ogmp.oracles import make_oracle

    oracle = make_oracle(backend, robot, dt=0.02, horizon=12)
    ref = oracle.query(standing(robot), "pace", {"v": 0.8})
    assert ref.horizon == 12
    np.testing.assert_allclose(np.diff(ref.t), 0.02)
    assert oracle.query(standing(robot), "pace", {"v": 0.8}, horizon=40).horizon == 40


def test_demand_moves_along_the_heading(oracles, robot):
    yaw = 0.7
    state = standing(robot)
    state[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    ref = oracles["li"].query(state, "pace", {"v": 1.0})
    step = ref.com_position[-1, :2] - ref.com_position[0, :2]
    assert np.arctan2(step[1], step[0]) == pytest.approx(yaw, abs=1e-9)
