"""The recorded observations, rewards and episode ends for fixed seeds and actions (see tests/env_golden.py):
episode ends exactly, numbers to 1e-10 relative (a NumPy or MuJoCo release may change the last bit of an
``exp``: seen with NumPy 2.4.6, rewards 1 ulp off)."""

from __future__ import annotations

import numpy as np
import pytest
from env_golden import CASES, GOLDEN, record


@pytest.mark.parametrize(("task", "oracle"), CASES)
def test_the_environments_reproduce_the_recorded_rollouts(task, oracle):
    recorded = np.load(GOLDEN)
    now = record(task, oracle)
    for key, value in now.items():
        expected = recorded[f"{task}_{oracle}_{key}"]
        if value.dtype == bool:
            np.testing.assert_array_equal(value, expected, err_msg=f"{task} {oracle} {key}")
        else:
            np.testing.assert_allclose(value, expected, rtol=1e-10, atol=1e-12, err_msg=f"{task} {oracle} {key}")
    assert now["terminated"].any() or now["truncated"].any(), "the recording should cover episode ends and resets"
