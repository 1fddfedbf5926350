"""The drop test behind the straight landing pose (``ogmp.analysis.landing``), in MuJoCo."""

from __future__ import annotations

import pytest

from ogmp.analysis.landing import drop_lowest_base, upright_leg_pose
from ogmp.envs.core import TaskConfig, TaskCore


@pytest.fixture(scope="module")
def core():
    core = TaskCore(TaskConfig.dive(), 1, nthread=0)
    core.reset_world(0, seed=0)
    return core


def test_straight_legs_stop_a_dive_landing_and_bent_ones_do_not(core):
    """Dropped upright at 4.5 and 5 m/s (a dive's landing speeds), the biped holding the straightest leg
    stops with its base above 0.6 m, well over the test env's 0.3 m fall; holding a leg 0.10 m over
    standing its base sinks under 0.3 m; at rest it stands where it touched down."""
    straight = upright_leg_pose(core, 0.18)
    bent = upright_leg_pose(core, 0.10)
    for speed in (4.5, 5.0):
        assert drop_lowest_base(core, straight, speed) > 0.6
        assert drop_lowest_base(core, bent, speed) < 0.3
    assert drop_lowest_base(core, straight, 0.0) > 0.6


def test_bad_drop_inputs_are_named(core):
    with pytest.raises(ValueError, match="speed"):
        drop_lowest_base(core, upright_leg_pose(core, 0.18), -1.0)
    with pytest.raises(ValueError, match="joints"):
        drop_lowest_base(core, upright_leg_pose(core, 0.18)[:3], 4.0)
    with pytest.raises(ValueError, match="extension"):
        upright_leg_pose(core, float("nan"))
