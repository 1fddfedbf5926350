"""The compiled per-step readout and tracking errors against the array rotations of :mod:`ogmp.rotations`."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ogmp.envs.kernels import base_readout, tracking_errors
from ogmp.rotations import quat_conjugate, quat_multiply, quat_normalize, quat_rotate, rotvec_from_quat


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.integers(0, 2**31 - 1))
def test_base_readout_equals_the_array_rotations(n, seed):
    rng = np.random.default_rng(seed)
    nq, nv = 17, 16
    state = rng.normal(size=(n, 1 + nq + nv))
    state[:, 4:8] *= rng.uniform(0.5, 2.0, (n, 1))  # quaternions off unit norm: normalised first
    rows = rng.permutation(n)[: max(1, n // 2)]
    ref_pos = rng.normal(size=(len(rows), 3))
    ref_quat = quat_normalize(rng.normal(size=(len(rows), 4)))
    base, v_body = base_readout(state, rows, nq)
    e_p, e_o = tracking_errors(base, ref_pos, ref_quat)
    qpos, qvel = state[rows, 1 : 1 + nq], state[rows, 1 + nq :]
    q = quat_normalize(qpos[:, 3:7])
    np.testing.assert_allclose(base[:, 0:3], qpos[:, 0:3], atol=1e-14)
    np.testing.assert_allclose(base[:, 3:7], q, atol=1e-14)
    np.testing.assert_allclose(base[:, 7:10], qvel[:, 0:3], atol=1e-14)
    np.testing.assert_allclose(base[:, 10:13], quat_rotate(q, qvel[:, 3:6]), atol=1e-12)
    np.testing.assert_allclose(v_body, quat_rotate(quat_conjugate(q), qvel[:, 0:3]), atol=1e-12)
    np.testing.assert_allclose(e_p, np.linalg.norm(qpos[:, 0:3] - ref_pos, axis=1), atol=1e-12)
    angle = np.linalg.norm(rotvec_from_quat(quat_multiply(quat_conjugate(ref_quat), q)), axis=1)
    np.testing.assert_allclose(e_o, angle, atol=1e-9)
