"""Bad resets and actions: a one-line ValueError that names the field, never another exception."""

from __future__ import annotations

import numpy as np
import pytest

from ogmp.envs import DiveEnv, ParkourEnv
from ogmp.envs.vector_env import DiveVectorEnv


@pytest.fixture(scope="module")
def dive():
    env = DiveEnv()
    yield env
    env.close()


@pytest.fixture(scope="module")
def parkour():
    env = ParkourEnv()
    yield env
    env.close()


def _nominal(env) -> np.ndarray:
    return env.core.nominal_q.copy()


def _zero_quaternion(env):
    q = _nominal(env)
    q[3:7] = 0.0
    return {"qpos": q}


def _nan_qpos(env):
    q = _nominal(env)
    q[9] = np.nan
    return {"qpos": q}


@pytest.mark.parametrize(
    ("env_name", "options", "field"),
    [
        ("dive", _zero_quaternion, r"qpos\[3:7\]: the base quaternion must not be zero"),
        ("dive", _nan_qpos, r"qpos: must be finite, got \[nan\] at index \[9\]"),
        ("dive", {"qpos": np.zeros(5)}, r"qpos: expected shape \(17,\), got \(5,\)"),
        ("dive", {"qvel": "fast"}, r"qvel: expected 16 numbers"),
        ("dive", {"heigth": 1.2}, r"options: unknown key\(s\) 'heigth' \(did you mean 'height'\?\)"),
        ("dive", {"height": -1.0}, r"options\.height: expected a positive platform height"),
        ("dive", {"height": float("nan")}, r"options\.height"),
        ("dive", {"direction": "up"}, r"options\.direction: 'up' is not one of"),
        ("dive", {"track": None}, r"options\.track: only the parkour task takes it"),
        ("parkour", {"track": "flat"}, r"options\.track: expected an ogmp\.oracles\.Track"),
        ("parkour", {"height": 1.0}, r"options\.height: only the dive task takes it"),
        ("parkour", {"params": {"v": 1.0}}, r"options\.params: given without options\.mode"),
        ("dive", {"momentum_scale": 0.5}, r"options\.momentum_scale: given without options\.reference_sample"),
        ("dive", {"reference_sample": 3, "momentum_scale": -1.0}, r"options\.momentum_scale: expected a non-neg"),
        ("dive", {"reference_sample": 3, "momentum_scale": float("nan")}, r"options\.momentum_scale"),
        ("parkour", {"mode": "pace", "params": "v"}, r"options\.params: expected a dict"),
        ("parkour", {"mode": "run"}, r"mode: unknown mode 'run'"),
        ("parkour", {"mode": "pace", "params": {"v": float("nan")}}, r"params\.v: must be finite"),
    ],
)
def test_a_bad_reset_names_its_field(request, env_name, options, field):
    env = request.getfixturevalue(env_name)
    options = options(env) if callable(options) else options
    with pytest.raises(ValueError, match=field) as err:
        env.reset(seed=0, options=options)
    assert "\n" not in str(err.value)
    env.reset(seed=0)  # the environment is still usable


def test_an_unnormalised_quaternion_is_normalised(dive):
    q = _nominal(dive)
    q[3:7] = (2.0, 0.0, 0.0, 0.0)
    dive.reset(seed=0, options={"qpos": q})
    assert np.allclose(dive.core.sim.qpos[0, 3:7], (1.0, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("action", [np.zeros((2, 5)), np.zeros(9), np.zeros((1, 10)), np.full(10, np.nan)])
def test_a_wrong_action_is_refused(dive, action):
    dive.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action: "):
        dive.step(action)


def test_the_vector_env_refuses_a_reshaped_action():
    env = DiveVectorEnv(num_envs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions: expected shape \(2, 10\)"):
        env.step(np.zeros((4, 5)))
    env.step(np.zeros((2, 10)))
    env.close()
