"""Queries from the air: the plan flies ballistically to touchdown before its mode begins."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracle_helpers import BACKENDS, standing

from ogmp.oracles import Track, TrackElement

G = 9.81


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("mode", "params"), [("settle", {}), ("pace", {"v": 1.0}), ("jump", {"w": 0.5, "h": 0.0})])
def test_a_state_high_above_the_ground_flies_to_touchdown_first(oracles, robot, backend, mode, params):
    """From 4.5 m above standing height, moving forward and up: no contact and no force until the CoM
    has fallen to where the legs touch down extended (standing height plus the timing's hop extension;
    the ballistic time, computed here by hand), then stance."""
    state = standing(robot, 4.5)
    state[7], state[9] = 0.5, 1.0
    ref = oracles[backend].query(state, mode, params, horizon=45)
    extension = oracles[backend].timing.hop_extension
    fall = state[2] + robot.com_offset_base[2] - robot.nominal_com_height - extension
    t_touchdown = (1.0 + math.sqrt(1.0 + 2 * G * fall)) / G
    k_touchdown = math.ceil(t_touchdown / ref.dt - 1e-9)
    assert not ref.contact[:k_touchdown].any()
    assert ref.contact[k_touchdown].all()
    if ref.foot_forces is not None:
        assert np.abs(ref.foot_forces[:k_touchdown]).max() == 0.0
    # the feet are planned where the body comes down, 0.5 m/s × t ahead, not under the start (settle: at
    # the capture point, v·sqrt(z/g) further)
    ahead = 0.5 * t_touchdown + robot.com_offset_base[0]
    if mode == "settle":
        ahead += 0.5 * math.sqrt(robot.nominal_com_height / G)
    assert ref.foot_positions[k_touchdown, :, 0].mean() == pytest.approx(ahead, abs=0.06)
    assert ref.foot_positions[k_touchdown, :, 2] == pytest.approx(0.0)


def test_the_touchdown_ground_is_the_terrain_under_the_landing_point(oracles, robot):
    track = Track((TrackElement("flat", 0.2), TrackElement("block", 2.0, 0.3)))
    state = standing(robot, 1.0)
    state[7] = 1.0
    ref = oracles["prev"].query(state, "settle", {}, track, horizon=40)
    k = int(np.argmax(ref.contact[:, 0]))
    assert k > 0 and ref.foot_positions[k, :, 2] == pytest.approx(0.3)


def test_a_flip_cannot_start_in_the_air(oracles, robot):
    with pytest.raises(ValueError, match=r"^state: .*airborne state cannot start a flip"):
        oracles["mpc"].query(standing(robot, 3.0), "flip", {"direction": "back", "h": 1.0})
    # on the platform it plans as before
    assert oracles["mpc"].query(standing(robot, 1.0), "flip", {"direction": "back", "h": 1.0}).contact[0].all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_standing_query_is_not_airborne(oracles, robot, backend):
    ref = oracles[backend].query(standing(robot, 0.04), "pace", {"v": 0.5})
    assert ref.contact[0].all()


@pytest.mark.parametrize("oracle", ["li", "lqr", "prev", "mpc"])
def test_a_start_airborne_through_the_whole_horizon_gives_the_ballistic_flight(oracle):
    """From 5 m up at rest no foot reaches the ground within the 0.9 s horizon: every backend returns the
    ballistic fall (z₀ − ½ g t²), finite, with no contact (the MPC has no wrench to optimise: it used to
    fail on its empty constraint pattern, found by the fuzz test)."""
    import numpy as np

    from ogmp.oracles import make_oracle

    start = np.array([0.0, 0.0, 5.0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    ref = make_oracle(oracle, None, dt=0.03, horizon=30).query(start, "pace", {"v": 0.0}, None)
    assert not ref.contact.any()
    t = np.asarray(ref.t)
    np.testing.assert_allclose(ref.com_position[:, 2] - ref.com_position[0, 2], -0.5 * 9.81 * t**2, atol=2e-3)
    assert np.all(np.isfinite(ref.states()))


@pytest.mark.parametrize("backend", BACKENDS)
def test_feet_down_makes_a_high_stance_a_stance(oracles, robot, backend):
    """A robot landed on straight legs stands 0.16-0.18 m above its standing height, over the airborne
    threshold: told that its feet touch the ground, every backend plans the settle from stance (feet
    in contact from the first sample, the CoM down to standing height); untold, it plans the fall."""
    state = standing(robot, 0.16)
    state[7] = 0.5
    told = oracles[backend].query(state, "settle", {}, horizon=20, feet_down=True)
    untold = oracles[backend].query(state, "settle", {}, horizon=20)
    assert told.contact.all()
    assert not untold.contact[0].any()
    # the told plan's CoM comes down to standing height, never below it
    assert told.com_position[-1, 2] == pytest.approx(robot.nominal_com_height, abs=0.02)
    assert told.com_position[:, 2].min() > robot.nominal_com_height - 0.02
    # a flip from the platform's top with the legs extended starts too, only when told
    high = standing(robot, 1.0 + 0.16)
    with pytest.raises(ValueError, match="airborne state cannot start a flip"):
        oracles[backend].query(high, "flip", {"direction": "back", "h": 1.0})
    assert oracles[backend].query(high, "flip", {"direction": "back", "h": 1.0}, feet_down=True).contact[0].all()
