"""Mode parameter validation and domains, tracks and the parkour mode selector."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ogmp.oracles import MODES, Track, TrackElement, discretize_mode, sample_params, select_mode
from ogmp.oracles.modes import validate_params


def test_table_one_modes_and_tasks():
    from ogmp.tasks import get_task, task_names

    modes = {t: get_task(t).modes for t in task_names()}
    assert modes == {"parkour": ("pace", "jump", "leap"), "dive": ("flip", "settle")}
    assert [p.name for p in MODES["jump"].params] == ["w", "h"]
    assert [p.name for p in MODES["leap"].params] == ["w", "d"]
    assert MODES["flip"].param("direction").choices == ("front", "back", "left", "right")
    assert (MODES["flip"].param("h").low, MODES["flip"].param("h").high) == (1.0, 1.75)


@pytest.mark.parametrize("mode", sorted(MODES))
def test_discretisation_is_balanced_and_in_domain(mode):
    variants = discretize_mode(mode, 9)
    expected = {"pace": 9, "jump": 9, "leap": 9, "flip": 9 * 4, "settle": 9}[mode]
    assert len(variants) == expected
    for v in variants:
        assert validate_params(mode, v, strict=True) == v


@settings(max_examples=50, deadline=None)
@given(st.floats(-5, 5, allow_nan=False), st.floats(-5, 5, allow_nan=False))
def test_strict_domain_check(w, h):
    spec_w, spec_h = MODES["jump"].param("w"), MODES["jump"].param("h")
    inside = spec_w.low <= w <= spec_w.high and spec_h.low <= h <= spec_h.high
    plannable = spec_w.limits[0] <= w <= spec_w.limits[1] and spec_h.limits[0] <= h <= spec_h.limits[1]
    if inside:
        assert validate_params("jump", {"w": w, "h": h}, strict=True) == {"w": w, "h": h}
    elif plannable:
        with pytest.raises(ValueError, match=r"params\.(w|h).*training domain"):
            validate_params("jump", {"w": w, "h": h}, strict=True)
    if plannable:
        assert validate_params("jump", {"w": w, "h": h}) == {"w": w, "h": h}  # non-strict allows OD
    else:  # beyond what the plan can mean: an error either way, naming the field and its limits
        for strict in (False, True):
            with pytest.raises(ValueError, match=r"params\.(w|h).*outside the limits"):
                validate_params("jump", {"w": w, "h": h}, strict=strict)


@pytest.mark.parametrize(
    ("mode", "params", "match"),
    [
        ("run", {}, r"mode: unknown mode 'run'"),
        ("jump", {"w": 0.4}, r"params\.h: missing"),
        ("jump", {"w": 0.4, "h": 0.1, "x": 1}, r"params: unknown parameter"),
        ("jump", {"w": "far", "h": 0.1}, r"params\.w: expected a number.*'far'"),
        ("pace", {"v": math.nan}, r"params\.v: must be finite"),
        ("flip", {"direction": "up", "h": 1.2}, r"params\.direction: 'up' is not one of"),
    ],
)
def test_bad_parameters_name_field_and_value(mode, params, match):
    with pytest.raises(ValueError, match=match):
        validate_params(mode, params)


def test_sampling_is_seeded_and_in_domain():
    a = [sample_params("leap", np.random.default_rng(3)) for _ in range(3)]
    b = [sample_params("leap", np.random.default_rng(3)) for _ in range(3)]
    assert a == b
    for p in a:
        validate_params("leap", p, strict=True)


def test_track_heights_and_validation():
    track = Track((TrackElement("flat", 1.0), TrackElement("block", 0.4, 0.3), TrackElement("gap", 0.3, -0.5)))
    np.testing.assert_allclose(track.height_at([-1.0, 0.5, 1.2, 1.5, 2.0]), [0.0, 0.0, 0.3, -0.5, 0.0])
    assert track.length == pytest.approx(1.7)
    with pytest.raises(ValueError, match="height"):
        TrackElement("block", 0.3, -0.1)
    with pytest.raises(ValueError, match="kind"):
        TrackElement("ramp", 0.3, 0.1)


def test_selector_turns_terrain_into_modes():
    gap = Track((TrackElement("flat", 0.5), TrackElement("gap", 0.3, -0.5), TrackElement("flat", 2.0)))
    mode, params = select_mode(gap, 0.05)
    assert mode == "leap"
    assert params["w"] == pytest.approx(0.45, abs=0.011) and params["d"] == pytest.approx(0.3, abs=0.011)
    block = Track((TrackElement("flat", 0.4), TrackElement("block", 0.5, 0.25), TrackElement("flat", 2.0)))
    mode, params = select_mode(block, 0.1)
    assert mode == "jump"
    assert params["h"] == pytest.approx(0.25) and params["w"] == pytest.approx(0.3 + 0.15, abs=0.011)
    mode, params = select_mode(block, 0.6)  # on the block, its far edge ahead: jump down
    assert mode == "jump" and params["h"] == pytest.approx(-0.25)
    assert select_mode(Track((TrackElement("flat", 5.0),)), 0.0, pace_speed=1.2) == ("pace", {"v": 1.2})


def test_random_track_is_seeded():
    a = Track.random(np.random.default_rng(1), 3.0)
    b = Track.random(np.random.default_rng(1), 3.0)
    assert a == b and a.length >= 3.0


def test_random_track_draws_only_the_kinds_asked_for_and_names_bad_options():
    """``kinds`` restricts the elements (a flat-only track has height 0 everywhere); an unknown kind, a range
    that is not (low, high) of real numbers (a bool is not one) or a non-positive depth is refused by name (an
    unknown kind used to become a block)."""
    for seed in range(5):
        track = Track.random(np.random.default_rng(seed), 4.0, kinds=("flat",))
        assert {e.kind for e in track.elements} == {"flat"} and track.length >= 4.0
        blocks = Track.random(np.random.default_rng(seed), 4.0, kinds=("flat", "block"), block_height=(0.1, 0.12))
        assert {e.kind for e in blocks.elements} <= {"flat", "block"}
        assert all(0.1 <= e.height <= 0.12 for e in blocks.elements if e.kind == "block")
    for bad, field in [({"kinds": ("wall",)}, "kinds"), ({"kinds": ()}, "kinds"), ({"kinds": "flat"}, "kinds"),
                       ({"block_height": (0.3,)}, "block_height"), ({"gap_length": (0.3, 0.2)}, "gap_length"),
                       ({"gap_depth": -0.5}, "gap_depth"), ({"block_height": (True, 0.3)}, "block_height"),
                       ({"gap_depth": True}, "gap_depth")]:  # fmt: skip
        with pytest.raises(ValueError, match=field):
            Track.random(np.random.default_rng(0), 3.0, **bad)


def test_selector_slows_down_before_an_edge_out_of_reach():
    block = Track((TrackElement("flat", 1.2), TrackElement("block", 0.5, 0.25), TrackElement("flat", 2.0)))
    mode, params = select_mode(block, 0.0, pace_speed=1.0, horizon_time=0.9)
    assert mode == "pace"
    # the horizon ends `approach` (0.45 m) before the edge at 1.2 m, never past it
    assert params["v"] * 0.9 == pytest.approx(1.2 - 0.45, abs=0.011)
