"""Flip schedules: the clearance schedule's flights keep the body off the platform; the paper's is kept."""

from __future__ import annotations

import numpy as np
import pytest

from ogmp.envs.replay import replay_reference
from ogmp.models.limits import force_profile
from ogmp.oracles import FLIP_DIRECTIONS, FLIP_VECTORS, PlatformTerrain, make_oracle
from ogmp.oracles.plan import ModeTiming, flip_flight
from ogmp.tasks import Platform, get_task


@pytest.mark.parametrize("name", ["li", "lqr", "prev", "mpc"])
@pytest.mark.parametrize("height", [1.0, 1.3, 1.75])
def test_flips_clear_the_platform_in_every_direction(name, height):
    """Ξ_li flies the planned arc exactly, Ξ_lqr and Ξ_prev's laws over the schedule deliver its take-off
    and Ξ_mpc keeps to the plan's clearance half-spaces: replayed in the dive scene (MuJoCo's contact
    sensors), no non-foot body touches the platform or the ground in flight (with the paper's schedule and
    laws, 177, 261, 239 and 221 of 348 flight samples did over the 4 directions × 4 heights), and the robot
    lands beyond the edge, upright but for the planned under-rotation, its base between standing and the
    straightest leg."""
    oracle = make_oracle(name)
    task = get_task("dive")
    straight = oracle.robot.nominal_base_height + force_profile(oracle.robot).offsets.max()
    for direction in FLIP_DIRECTIONS:
        params = {"direction": direction, "h": height}
        terrain = PlatformTerrain(height, FLIP_VECTORS[direction])
        ref = oracle.query(task.start_state(oracle.robot, "flip", params), "flip", params, terrain, horizon=None)
        report = replay_reference(ref, "dive", Platform(height, direction))
        assert report.flight_samples > 10
        assert report.flight_contacts == 0, (direction, [b for b in report.bodies if b])
        landed = ref.touchdown_sample()  # the first landing-contact sample
        assert np.all(ref.foot_positions[landed, :, 2] == 0.0)  # on the ground below the platform
        assert terrain.along(*ref.position[landed, :2]) > terrain.edge
        assert oracle.robot.nominal_base_height - 0.06 < ref.position[landed, 2] < straight + 0.01
        # upright but for the planned under-rotation ½ ω T (the landing stance stops the spin over
        # flip_spin_stop): within 8° of it (Ξ_lqr lags it by up to 7°)
        _, x, y, _ = ref.quaternion[landed]
        tilt = np.degrees(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0)))
        planned = np.degrees(0.5 * np.linalg.norm(ref.angular_velocity[landed - 1]) * oracle.timing.flip_spin_stop)
        assert abs(tilt - planned) < 8.0, (direction, tilt, planned)


def test_the_fixed_schedule_is_the_papers_and_the_clearance_one_flies_further():
    robot = make_oracle("li").robot
    fixed = ModeTiming(flip_schedule="fixed")
    assert flip_flight(robot, fixed, 1.4, (1.0, 0.0), 0.15) == (fixed.flip_takeoff_speed, fixed.flip_distance)
    v, D = flip_flight(robot, ModeTiming(), 1.4, (1.0, 0.0), 0.15)
    assert v >= fixed.flip_takeoff_speed and D > fixed.flip_distance
    # an edge further ahead needs a longer flight
    assert flip_flight(robot, ModeTiming(), 1.4, (1.0, 0.0), 0.6)[1] > D
    with pytest.raises(ValueError, match="flip_schedule"):
        ModeTiming(flip_schedule="bold")


def test_the_clearance_half_spaces_hold_on_the_plans_and_fail_on_the_papers():
    """:func:`reference_keep_out` (the MPC's and ε̂'s clearance rows): the default Ξ_li flip keeps its CoM
    inside every half-space; the paper's straight-segment flip, whose body passes through the platform,
    leaves them by up to tens of cm."""
    from ogmp.oracles.plan import reference_keep_out

    task = get_task("dive")
    params = {"direction": "back", "h": 1.4}
    terrain = PlatformTerrain(1.4, FLIP_VECTORS["back"])
    for timing, inside in ((ModeTiming(), True), (ModeTiming(flip_schedule="fixed"), False)):
        oracle = make_oracle("li", timing=timing)
        ref = oracle.query(task.start_state(oracle.robot, "flip", params), "flip", params, terrain, horizon=None)
        steps, normals, bounds = reference_keep_out(ref, oracle.robot, terrain, timing)
        assert len(steps) > 0
        slack = np.einsum("ri,ri->r", normals, ref.com_position[steps]) - bounds
        assert (slack.min() >= -1e-9) == inside
        if not inside:
            assert slack.min() < -0.1


def test_take_off_and_touchdown_samples_bound_the_flight():
    """``Reference.takeoff_sample`` / ``touchdown_sample`` against the contact flags: every sample between
    them is airborne, the samples either side are in contact; a settle on the ground has neither."""
    oracle = make_oracle("prev")
    task = get_task("dive")
    params = {"direction": "left", "h": 1.2}
    ref = oracle.query(task.start_state(oracle.robot, "flip", params), "flip", params, horizon=None)
    up, down = ref.takeoff_sample(), ref.touchdown_sample()
    assert up is not None and down is not None and 0 < up < down < ref.horizon
    in_contact = ref.contact.any(axis=1)
    assert in_contact[up - 1] and in_contact[down] and not in_contact[up:down].any()
    settle = oracle.query(task.start_state(oracle.robot, "settle", {}), "settle", {"v": 0.0}, horizon=20)
    assert settle.takeoff_sample() is None and settle.touchdown_sample() is None


@pytest.mark.parametrize("name", ["prev", "mpc"])
def test_a_take_off_that_travels_over_the_stance_is_one_the_soles_deliver(name):
    """With the CoM over the feet until the push (``flip_travel="push"``), the flip's spin-up asks a moment
    the soles cannot carry (Ξ_prev: 31 N·m undelivered); travelling from rest over a 0.5 s stance
    (``"stance"``) puts the CoM ahead of the feet as the flip spins up, and the take-off's wrenches are
    deliverable (within 1 N·m), still clear of the platform."""
    from ogmp.oracles.consistency import phase_wrenches

    task = get_task("dive")
    worst = {}
    for travel in ("push", "stance"):
        timing = ModeTiming(flip_travel=travel, flip_stance=0.5)
        oracle = make_oracle(name, timing=timing)
        worst[travel] = 0.0
        for direction in ("front", "left"):
            params = {"direction": direction, "h": 1.3}
            terrain = PlatformTerrain(1.3, FLIP_VECTORS[direction])
            ref = oracle.query(task.start_state(oracle.robot, "flip", params), "flip", params, terrain, horizon=None)
            worst[travel] = max(worst[travel], phase_wrenches(ref, oracle.robot).takeoff["foot_moment"])
            report = replay_reference(ref, "dive", Platform(1.3, direction))
            assert report.flight_contacts == 0
            if travel == "stance":  # the CoM ahead of the feet along the travel at the last stance sample
                j = ref.takeoff_sample() - 1
                ahead = (ref.com_position[j, :2] - ref.foot_positions[j].mean(axis=0)[:2]) @ FLIP_VECTORS[direction]
                assert ahead > 0.1
    assert worst["stance"] <= 1.0
    if name == "prev":
        assert worst["push"] > 20.0
    with pytest.raises(ValueError, match="flip_travel"):
        ModeTiming(flip_travel="lean")
