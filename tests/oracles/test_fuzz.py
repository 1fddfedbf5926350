"""Fuzzing the public oracle query: a finite reference, or ``ValueError``/``TypeError`` naming the field.

Every backend is queried with states, modes, parameters, terrains and horizons drawn from wide ranges
(huge but finite numbers, wrong types, NaN terrains, airborne and tilted states). No other exception
type may escape, no reference may carry a NaN or an infinity, and an error message must name the
argument at fault.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ogmp.oracles import MODES, FlatTerrain, OracleWarning, Reference, Track, make_oracle

ORACLES = {name: make_oracle(name) for name in ("li", "lqr", "prev", "mpc")}
#: an error must name one of these (the query's arguments and their fields)
FIELDS = ("state", "mode", "params", "terrain", "horizon")
ARRAYS = (
    "t", "position", "quaternion", "linear_velocity", "angular_velocity", "com_position", "com_velocity",
    "rotation_vector", "foot_positions", "phase",
)  # fmt: skip


class NaNTerrain:
    def height_at(self, x):
        return np.full(np.shape(x), np.nan)


class WrongShapeTerrain:
    def height_at(self, x):
        return np.zeros(3)


class RaisingTerrain:
    def height_at(self, x):
        raise RuntimeError("the map server is down")


def numbers(scale: float = 1e3) -> st.SearchStrategy[float]:
    """Mostly plausible values, sometimes huge (but finite) ones."""
    return st.one_of(
        st.floats(-scale, scale, allow_nan=False),
        st.floats(allow_nan=False, allow_infinity=False),
        st.sampled_from([0.0, -0.0, 1e-300, 1e200, -1e200, 1e308]),
    )


@st.composite
def states(draw) -> np.ndarray:
    position = [draw(numbers(3.0)) for _ in range(2)] + [draw(st.one_of(st.floats(-1.0, 6.0), numbers()))]
    quaternion = draw(
        st.one_of(
            st.just([1.0, 0.0, 0.0, 0.0]),
            st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
            st.lists(numbers(), min_size=4, max_size=4),
        )
    )
    velocity = [draw(st.one_of(st.floats(-5.0, 5.0), numbers())) for _ in range(6)]
    return np.array(position + quaternion + velocity, dtype=float)


@st.composite
def params(draw, mode: str):
    spec = MODES.get(mode)
    kind = draw(st.sampled_from(["valid", "valid", "valid", "wide", "wrong"]))
    if spec is None or kind == "wrong":
        wrong = ["v", 5, None, {"v": "fast"}, {"nope": 1.0}, {"direction": "up", "h": 1.0}, [("v", 1.0)]]
        return draw(st.sampled_from([*wrong, {"v": float("nan")}]))
    out = {}
    for p in spec.params:
        if p.is_discrete:
            out[p.name] = draw(st.sampled_from(p.choices))
        elif kind == "valid":
            out[p.name] = draw(st.floats(p.low, p.high))
        else:
            out[p.name] = draw(numbers())
    return out


@st.composite
def terrains(draw):
    kind = draw(st.sampled_from(["none", "flat", "track", "nan", "shape", "raises", "object"]))
    if kind == "flat":
        return FlatTerrain(draw(st.floats(-2.0, 2.0)))
    if kind == "track":
        seed = draw(st.integers(0, 2**16))
        return Track.random(np.random.default_rng(seed), 3.0)
    if kind == "nan":
        return NaNTerrain()
    if kind == "shape":
        return WrongShapeTerrain()
    if kind == "raises":
        return RaisingTerrain()
    if kind == "object":
        return object()
    return None


def check_finite(ref: Reference) -> None:
    assert isinstance(ref, Reference)
    for name in ARRAYS:
        value = np.asarray(getattr(ref, name))
        assert np.all(np.isfinite(value)), f"reference.{name} is not finite"
    for name in ("foot_forces", "foot_moments"):
        value = getattr(ref, name)
        assert value is None or np.all(np.isfinite(value)), f"reference.{name} is not finite"
    assert np.allclose(np.linalg.norm(ref.quaternion, axis=1), 1.0)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_a_query_returns_a_finite_reference_or_names_the_bad_field(data):
    oracle = ORACLES[data.draw(st.sampled_from(sorted(ORACLES)), label="oracle")]
    mode = data.draw(st.sampled_from([*MODES, "hop", 3]), label="mode")
    query_params = data.draw(params(mode if isinstance(mode, str) else ""), label="params")
    state = data.draw(states(), label="state")
    terrain = data.draw(terrains(), label="terrain")
    horizon = data.draw(st.one_of(st.none(), st.integers(1, 40), st.sampled_from([0, -3, 2.5, "30"])), label="horizon")
    if mode == "flip" and horizon is None and data.draw(st.booleans(), label="short flip"):
        horizon = 12
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OracleWarning)
        try:
            ref = oracle.query(state, mode, query_params, terrain, horizon=horizon)
        except (ValueError, TypeError) as err:
            message = str(err)
            assert any(field in message for field in FIELDS), message
            return
    check_finite(ref)


@pytest.mark.parametrize("name", sorted(ORACLES))
@pytest.mark.parametrize(
    ("mode", "params", "field"),
    [
        ("pace", {"v": 1e200}, "params.v"),
        ("leap", {"w": 0.5, "d": 1e308}, "params.d"),
        ("flip", {"direction": "back", "h": -0.2}, "params.h"),
        ("pace", "v", "params"),
        ("pace", 5, "params"),
    ],
)
def test_the_reported_cases_name_their_field(name, mode, params, field):
    state = np.array([0, 0, 0.4956, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0.0])
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        ORACLES[name].query(state, mode, params)


@pytest.mark.parametrize("name", sorted(ORACLES))
def test_a_nan_terrain_and_a_huge_velocity_are_named(name):
    state = np.array([0, 0, 0.4956, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0.0])
    with pytest.raises(ValueError, match="terrain"):
        ORACLES[name].query(state, "jump", {"w": 0.5, "h": 0.3}, NaNTerrain())
    fast = state.copy()
    fast[7] = 1e200
    with pytest.raises(ValueError, match=r"state\.linear_velocity"):
        ORACLES[name].query(fast, "pace", {"v": 1.0})
    assert math.isfinite(ORACLES[name].query(state, "pace", {"v": 1.0}).position.sum())
