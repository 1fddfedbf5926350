"""Kinematic replay: a standing reference touches nothing but the feet; one sunk into the ground does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ogmp.envs.replay import replay_reference
from ogmp.oracles import Track, TrackElement, make_oracle
from ogmp.tasks import Platform, standing_state

FLAT = Track((TrackElement("flat", 10.0),))


@pytest.fixture(scope="module")
def standing_ref():
    oracle = make_oracle("li")
    return oracle.query(standing_state(oracle.robot), "settle", {"v": 0.0}, horizon=10)


def test_a_standing_reference_touches_only_with_the_feet(standing_ref):
    report = replay_reference(standing_ref, "parkour", FLAT)
    assert report.contacts == 0 and report.flight_samples == 0


def test_a_reference_sunk_into_the_ground_touches_with_the_body(standing_ref):
    sunk = dataclasses.replace(standing_ref, position=standing_ref.position - np.array([0.0, 0.0, 0.35]))
    report = replay_reference(sunk, "parkour", FLAT)
    assert report.contacts == len(sunk.t)
    assert all(report.bodies)  # named


def test_a_body_inside_the_platform_is_found(standing_ref):
    # on a 1.2 m platform but placed at ground height: the trunk is inside the platform box
    inside = dataclasses.replace(standing_ref, position=standing_ref.position + np.array([0.0, 0.0, 0.6]))
    report = replay_reference(inside, "dive", Platform(1.2, "back"))
    assert report.contacts == len(inside.t)
    on_top = dataclasses.replace(standing_ref, position=standing_ref.position + np.array([0.0, 0.0, 1.2]))
    assert replay_reference(on_top, "dive", Platform(1.2, "back")).contacts == 0
    with pytest.raises(ValueError, match="joints"):
        replay_reference(standing_ref, "dive", Platform(1.2, "back"), joints=np.zeros(3))


def test_per_sample_joints_pose_each_sample(standing_ref):
    """``joints (n+1, nu)`` poses every sample on its own: a base lowered by 0.15 m touches the ground with
    the calves under straight legs, not with the knees bent to the leg pose that holds it there
    (:meth:`TaskCore.reference_joints` of the lowered reference)."""
    from ogmp.envs.core import TaskConfig, TaskCore

    lowered = dataclasses.replace(standing_ref, position=standing_ref.position - np.array([0.0, 0.0, 0.15]),
                                  com_position=standing_ref.com_position - np.array([0.0, 0.0, 0.15]))  # fmt: skip
    core = TaskCore(TaskConfig(task="parkour", action_offset="reference"), 1)
    bent = core.reference_joints(lowered, 0)
    assert replay_reference(lowered, "parkour", FLAT).contacts == len(lowered.t)
    assert replay_reference(lowered, "parkour", FLAT, joints=bent).contacts == 0
    mixed = bent.copy()
    mixed[3] = 0.0  # one sample back at the nominal pose
    report = replay_reference(lowered, "parkour", FLAT, joints=mixed)
    assert report.contact.tolist() == [k == 3 for k in range(len(lowered.t))]
    with pytest.raises(ValueError, match="joints"):
        replay_reference(lowered, "parkour", FLAT, joints=bent[:-1])
