"""Bitwise-identical observations, rewards and episode ends for fixed seeds and actions (see tests/env_golden.py)."""

from __future__ import annotations

import numpy as np
import pytest
from env_golden import CASES, GOLDEN, record


@pytest.mark.parametrize(("task", "oracle"), CASES)
def test_the_environments_reproduce_the_recorded_rollouts_bitwise(task, oracle):
    recorded = np.load(GOLDEN)
    now = record(task, oracle)
    for key, value in now.items():
        np.testing.assert_array_equal(value, recorded[f"{task}_{oracle}_{key}"], err_msg=f"{task} {oracle} {key}")
    assert now["terminated"].any() or now["truncated"].any(), "the recording should cover episode ends and resets"
