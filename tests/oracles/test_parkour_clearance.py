"""Parkour references clear the tracks: kinematic replay in the parkour scene, queries chained along
seeded training tracks (each from the previous reference's end state), MuJoCo's contact sensors read."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ogmp.envs.replay import replay_track_queries
from ogmp.oracles import OracleWarning, make_oracle
from ogmp.oracles.plan import ModeTiming


def chained_contacts(oracle, tracks: int, seed: int = 0) -> tuple[int, int, int, int]:
    """(samples with a non-foot body in contact, samples, flight samples in contact, flight samples) over
    every mode of :func:`replay_track_queries`."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OracleWarning)
        rows = replay_track_queries(oracle, tracks, seed=seed)
    return tuple(int(sum(row[i] for row in rows.values())) for i in range(4))


@pytest.mark.parametrize("name", ["li", "prev"])
def test_the_plans_clear_blocks_gaps_and_ditches(name):
    """Ξ_li's hops (apex and landing moved until the body envelope clears, the feet on the planned surface)
    and Ξ_prev's tracking of them: no non-foot contact in flight and well under 1 % of all samples over 12
    tracks (the session-start plans: 9.9 % and 15.5 % over 50 tracks, mostly jumps)."""
    contacts, samples, flight_contacts, flight = chained_contacts(make_oracle(name), 12)
    assert flight > 500 and samples > 2000
    assert flight_contacts == 0
    assert contacts / samples < 0.005


def test_the_papers_straight_segment_hops_go_through_the_blocks():
    paper = make_oracle("li", timing=ModeTiming(flip_schedule="fixed", hop_profile="linear"))
    contacts, samples, flight_contacts, _ = chained_contacts(paper, 12)
    assert flight_contacts > 20 and contacts / samples > 0.03


CROUCHED = ModeTiming(hop_touchdown="crouched", jump_clearance=0.03)


def _block_jump(oracle, h: float):
    """``oracle``'s jump from the standing start onto a block ``h`` m high whose edge is 0.3 m ahead."""
    from ogmp.oracles import Track, TrackElement
    from ogmp.tasks import get_task

    track = Track((TrackElement("flat", 0.45), TrackElement("block", 0.6, h), TrackElement("flat", 2.0)), x0=-0.15)
    state = get_task("parkour").start_state(oracle.robot, "pace", {})
    return oracle.query(state, "jump", {"w": 0.45, "h": h}, terrain=track, horizon=45), track


@pytest.mark.parametrize("h", [0.2, 0.275, 0.35])
def test_a_crouched_touchdown_jumps_onto_a_block_with_a_lower_flight_that_still_clears_it(h):
    """``hop_touchdown="crouched"`` touches down on the block with the legs bent (0.1 m below standing)
    instead of extended 0.1 m above it, so the flight peaks lower and the take-off is slower; with the legs
    the policy env gives the reference (its stance legs bent to the planned CoM height) no non-foot body
    touches the block or the ground at any sample, and the CoM ends standing on the block (1.35 s on: the rise
    from the crouch takes long enough that the legs never pull on the ground)."""
    import numpy as np

    from ogmp.envs.core import TaskConfig, TaskCore
    from ogmp.envs.replay import replay_reference

    core = TaskCore(TaskConfig(task="parkour", action_offset="reference"), 1)
    standing = make_oracle("prev").robot.nominal_com_height
    peaks, speeds = {}, {}
    for name, timing in (("extended", ModeTiming()), ("crouched", CROUCHED)):
        ref, track = _block_jump(make_oracle("prev", timing=timing), h)
        flight = ~np.asarray(ref.contact).any(axis=1)
        z = ref.com_position[:, 2]
        peaks[name] = float(z[flight].max()) - standing
        speeds[name] = float(np.gradient(z, ref.dt).max())
        report = replay_reference(ref, "parkour", track, joints=core.reference_joints(ref, 0))
        assert report.flight_samples > 3 and report.contacts == 0, (name, report.bodies)
        assert z[-1] - standing == pytest.approx(h, abs=0.02)  # standing on the block at the end
    assert peaks["crouched"] < peaks["extended"] - 0.15  # the extended touchdown flies 0.2 m over the block
    assert speeds["crouched"] < speeds["extended"] - 0.5


@pytest.mark.parametrize("name", ["li", "prev"])
def test_crouched_touchdowns_clear_the_tracks_with_the_envs_leg_pose(name):
    """Over 12 tracks, with the policy env's reference leg pose: no non-foot contact at any sample. The
    nominal legs (straight under a lowered base) would put the calves into the blocks: the leg pose the
    check replays must be the one the plan's CoM height implies."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OracleWarning)
        posed = replay_track_queries(make_oracle(name, timing=CROUCHED), 12, leg_pose="reference")
        nominal = replay_track_queries(make_oracle(name, timing=CROUCHED), 12)
    assert sum(row[3] for row in posed.values()) > 500
    assert sum(row[0] for row in posed.values()) == 0
    assert nominal["jump"][0] > 50  # the same references with straight legs: calves in the block


def test_bad_hop_touchdown_is_named():
    with pytest.raises(ValueError, match="hop_touchdown"):
        ModeTiming(hop_touchdown="kneeling")
    with pytest.raises(ValueError, match="hop_touchdown_crouch"):
        ModeTiming(hop_touchdown_crouch=-0.1)
    with pytest.raises(ValueError, match="leg_pose"):
        replay_track_queries(make_oracle("li"), 1, leg_pose="tuck")


@pytest.mark.parametrize("h", [0.2, 0.35])
def test_a_crouched_touchdown_asks_a_push_within_the_legs_bound_and_never_pulls_on_landing(h):
    """Ξ_li's implied wrenches of a jump onto a block (``consistency.phase_wrenches``): with the crouched
    touchdown the take-off needs no force over the legs' actuator-derived bound (extended: up to 87 N over
    it) and the landing never pulls on the ground (the rise from the crouch's bottom is slow enough)."""
    from ogmp.oracles.consistency import phase_wrenches
    from ogmp.tasks import get_task

    oracle = make_oracle("li", timing=CROUCHED)
    start = get_task("parkour").start_state(oracle.robot, "pace", {})
    ref = oracle.query(start, "jump", {"w": 0.45, "h": h}, horizon=45)
    report = phase_wrenches(ref, oracle.robot)
    assert report.takeoff["normal_limit"] == 0.0 and report.takeoff["negative_normal"] == 0.0
    assert report.landing["negative_normal"] == 0.0
    extended = phase_wrenches(make_oracle("li").query(start, "jump", {"w": 0.45, "h": h}, horizon=45), oracle.robot)
    assert extended.takeoff["normal_limit"] > 0.0


def _approach_acceleration(oracle, mode: str, v: float) -> tuple[float, float, int]:
    """A hop from standing 0.45 m before its edge with the CoM moving at ``v`` m/s along the heading:
    (the reference's largest horizontal acceleration before the push, i.e. before the crouch's lowest
    sample, [m/s²] from its velocity samples, its first sample's speed change over one step [m/s²], its
    take-off sample)."""
    from ogmp.oracles.terrain import APPROACH, LANDING_MARGIN
    from ogmp.tasks.base import standing_state
    from ogmp.tasks.parkour import case_track

    params = {"w": APPROACH, "d": 0.275} if mode == "leap" else {"w": APPROACH + LANDING_MARGIN, "h": 0.275}
    state = standing_state(oracle.robot).copy()
    state[7] = v
    ref = oracle.query(state, mode, params, terrain=case_track(oracle.robot, mode, params), feet_down=True)
    k = ref.takeoff_sample()
    low = int(np.argmin(ref.position[: k + 1, 2]))  # the crouch's bottom: the push rises from there
    vx = ref.linear_velocity[: k + 1, 0]
    acc = np.abs(np.diff(vx)) / oracle.dt
    return float(acc[: max(low, 1)].max()), float(abs(vx[1] - v) / oracle.dt), k


def test_a_state_approach_starts_at_the_states_speed_within_the_friction_bound():
    """``hop_approach="state"``: a leap from standing and a jump from pacing at 1.2 m/s begin at the state's
    speed and change it at most ``hop_approach_accel`` (3.9 m/s²) per second before the push (Ξ_li, which
    the li oracle's reference follows exactly), the take-off later where the approach needs it; the
    default ("planned") asks for the whole change within the first sample (40 m/s², eight times μ g)."""
    state = make_oracle("li", timing=ModeTiming(hop_approach="state"))
    planned = make_oracle("li")
    bound = state.timing.hop_approach_accel
    for mode, v in (("leap", 0.0), ("jump", 1.2)):
        approach, first, k = _approach_acceleration(state, mode, v)
        assert approach <= bound * 1.05 and first <= bound * 1.05
        _, first_planned, k_planned = _approach_acceleration(planned, mode, v)
        assert first_planned > 8 * bound and k >= k_planned
    assert _approach_acceleration(state, "leap", 1.2) == _approach_acceleration(planned, "leap", 1.2)  # at speed
    with pytest.raises(ValueError, match="hop_approach"):
        ModeTiming(hop_approach="sprint")
    with pytest.raises(ValueError, match="hop_approach_accel"):
        ModeTiming(hop_approach_accel=0.0)


def test_state_approaches_clear_the_tracks():
    """With ``hop_approach="state"`` the chained track queries still clear the terrain: no flight sample in
    contact and well under 1 % of all samples over 12 tracks (li, Ξ_li itself)."""
    contacts, samples, flight_contacts, flight = chained_contacts(
        make_oracle("li", timing=ModeTiming(hop_approach="state")), 12
    )
    assert flight > 500 and samples > 2000
    assert flight_contacts == 0
    assert contacts / samples < 0.005


@pytest.mark.parametrize("stroke", [0.1, 0.22])
def test_a_hops_speed_ramp_keeps_its_bound_where_the_push_time_is_capped(stroke):
    """``ballistic_hop(..., v_start=...)``: over approach and start speeds, stances, landing heights and
    distances, the approach's constant acceleration (read off its first knot: x = v_start t + a t² / 2) stays
    within ``hop_approach_accel``, also where the push time is capped at 0.8 of a short stance (a stance
    lengthened only by the uncapped push time left that approach at 8.3 m/s² with a 0.22 m stroke)."""
    import itertools

    from ogmp.oracles.plan import ballistic_hop

    timing = ModeTiming(hop_approach="state", hop_push_stroke=stroke, hop_extension=0.15)
    cases = itertools.product([0.0, 1.2, 3.0], [0.0, 0.6, 1.5], [0.25, 0.45], [0.296, 0.496, 0.846], [0.4, 0.9])
    for v0, v_start, stance, z_land, w in cases:
        if v0 == v_start:
            continue
        hop = ballistic_hop(timing, stance, 0.496, z_land, max(0.496, z_land) + 0.1, w, v0, 0.03, v_start)
        (t1, x1) = hop.along[1]
        assert abs(2.0 * (x1 - v_start * t1) / t1**2) <= timing.hop_approach_accel * (1 + 1e-9)
