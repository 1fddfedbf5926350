"""Rotations against independent formulas (SciPy's Rotation) over random inputs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from ogmp.rotations import (
    cross,
    heading_yaw,
    quat_average,
    quat_from_matrix,
    quat_from_rotvec,
    quat_from_yaw,
    quat_multiply,
    quat_to_matrix,
    rotate_by_rotvec,
    rotvec_from_quat,
    skew,
)

vec3 = arrays(np.float64, 3, elements=st.floats(-7.0, 7.0, allow_nan=False))
unit_quat = arrays(np.float64, 4, elements=st.floats(-1.0, 1.0, allow_nan=False)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


def scipy_quat(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.asarray(q)[[1, 2, 3, 0]])  # scipy is (x, y, z, w)


@settings(max_examples=60, deadline=None)
@given(vec3)
def test_exp_map_matches_scipy(theta):
    R = quat_to_matrix(quat_from_rotvec(theta))
    np.testing.assert_allclose(R, Rotation.from_rotvec(theta).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rotate_by_rotvec(theta, [0.3, -0.2, 0.9]), R @ [0.3, -0.2, 0.9], atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(unit_quat, unit_quat)
def test_product_composes_rotations(a, b):
    prod = quat_to_matrix(quat_multiply(a, b))
    np.testing.assert_allclose(prod, quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12)
    np.testing.assert_allclose(prod, (scipy_quat(a) * scipy_quat(b)).as_matrix(), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(unit_quat)
def test_log_and_matrix_round_trips(q):
    R = quat_to_matrix(q)
    np.testing.assert_allclose(quat_to_matrix(quat_from_matrix(R)), R, atol=1e-10)
    theta = rotvec_from_quat(q)
    assert np.linalg.norm(theta) <= np.pi + 1e-12
    np.testing.assert_allclose(quat_to_matrix(quat_from_rotvec(theta)), R, atol=1e-10)


def test_rotations_through_pitch_90_are_regular():
    """No Euler singularity: every pitch angle of a full flip maps and round-trips."""
    for angle in np.linspace(0, 2 * np.pi, 73):
        q = quat_from_rotvec([0.0, angle, 0.0])
        assert np.all(np.isfinite(q))
        back = rotvec_from_quat(q)
        wrapped = (angle + np.pi) % (2 * np.pi) - np.pi
        assert abs(abs(back[1]) - abs(wrapped)) < 1e-9
    # heading stays defined at pitch ±90°
    assert np.isfinite(heading_yaw(quat_from_rotvec([0.0, np.pi / 2, 0.0])))


@settings(max_examples=40, deadline=None)
@given(vec3, vec3)
def test_cross_and_skew(a, b):
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), atol=1e-12)
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-12)


def test_yaw_helpers():
    for yaw in (-3.0, -0.5, 0.0, 1.2, 3.1):
        assert abs(heading_yaw(quat_from_yaw(yaw)) - yaw) < 1e-12


def test_average_is_sign_invariant_and_matches_small_spread():
    rng = np.random.default_rng(0)
    base = quat_from_rotvec([0.1, -0.4, 0.3])
    qs = np.array([quat_multiply(quat_from_rotvec(rng.normal(0, 0.05, 3)), base) for _ in range(20)])
    qs[::3] *= -1  # q and -q are the same rotation
    markley = quat_average(qs)
    aligned = quat_average(qs, method="aligned")
    assert np.linalg.norm(rotvec_from_quat(quat_multiply(markley, base * [1, -1, -1, -1]))) < 0.05
    assert np.linalg.norm(rotvec_from_quat(quat_multiply(aligned, markley * [1, -1, -1, -1]))) < 1e-3


def test_the_turn_about_an_axis_sums_to_a_flip_and_ignores_other_axes():
    """Summed over a path sampled at 40 steps, a 2π rotation about world +y with a 0.3 rad wobble about the
    body's own z on the way (always perpendicular to y) turns 2π about +y and nothing about x; a path that
    only tilts back and forth turns 0."""
    from ogmp.rotations import quat_from_rotvec, quat_multiply, rotation_about

    t = np.linspace(0.0, 1.0, 41)
    pitch = quat_from_rotvec(np.outer(2 * np.pi * t, [0.0, 1.0, 0.0]))
    yaw = quat_from_rotvec(np.outer(0.3 * np.sin(2 * np.pi * t), [0.0, 0.0, 1.0]))
    path = quat_multiply(pitch, yaw)
    for axis, expected in (([0.0, 1.0, 0.0], 2 * np.pi), ([1.0, 0.0, 0.0], 0.0)):
        turned = rotation_about(path[:-1], path[1:], np.tile(axis, (40, 1))).sum()
        assert turned == pytest.approx(expected, abs=0.05)
    tilt = quat_from_rotvec(np.outer(0.6 * np.sin(2 * np.pi * t), [0.0, 1.0, 0.0]))
    assert rotation_about(tilt[:-1], tilt[1:], [0.0, 1.0, 0.0]).sum() == pytest.approx(0.0, abs=1e-9)
