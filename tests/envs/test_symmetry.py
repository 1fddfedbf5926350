"""The left-right mirror of observations and actions (ogmp.envs.symmetry), checked against the simulation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.envs.symmetry import mirror_map
from ogmp.models import biped_mjcf_path, symmetrised_variant


@pytest.fixture(scope="module")
def symmetric_file(tmp_path_factory):
    return str(symmetrised_variant(biped_mjcf_path(), tmp_path_factory.mktemp("robot") / "symmetric.xml"))


def _mirrored_pair(robot_file, steps, seed=0, direction_code="index"):
    """A left flip driven by random joint targets and a right flip driven by their mirrors: the mirror of
    the first world's observations and the second's, per step."""
    config = TaskConfig.dive(oracle="prev", history=2, robot_file=robot_file, direction_code=direction_code)
    core = TaskCore(config.as_test(), 2)
    mirror = mirror_map(core)
    core.reset_world(0, seed=3, options={"height": 1.2, "direction": "left"})
    core.reset_world(1, seed=3, options={"height": 1.2, "direction": "right"})
    rng = np.random.default_rng(seed)
    pairs = [(mirror.observations(core.observations()[:1]), core.observations()[1:])]
    for _ in range(steps):
        a = rng.normal(0.0, 0.05, (1, core.sim.nu))
        obs, *_ = core.step(np.vstack([a, mirror.actions(a)]))
        pairs.append((mirror.observations(obs[:1]), obs[1:]))
    return pairs


@pytest.mark.parametrize("direction_code", ["index", "vector"])
def test_mirroring_twice_is_the_identity_and_swaps_left_and_right_flips(direction_code):
    core = TaskCore(TaskConfig.dive(history=3, direction_code=direction_code), 1)
    mirror = mirror_map(core)
    rng = np.random.default_rng(1)
    for direction in ("front", "back", "left", "right"):
        core.reset_world(0, seed=2, options={"direction": direction})
        obs = core.observations() + rng.normal(0, 1, (1, core.obs_size)).astype(np.float32) * (
            np.arange(core.obs_size) < dict(core.layout)["clock"].start
        )  # proprioception perturbed, the mode command kept a valid code
        np.testing.assert_array_equal(mirror.observations(mirror.observations(obs)), obs)
        tensor = torch.as_tensor(obs)
        torch.testing.assert_close(mirror.observations(tensor), torch.as_tensor(mirror.observations(obs)))
    a = rng.normal(size=(5, core.sim.nu))
    np.testing.assert_array_equal(mirror.actions(mirror.actions(a)), a)
    # the left flip's command mirrors into the right flip's, front and back into themselves
    codes = {}
    for direction in ("front", "back", "left", "right"):
        core.reset_world(0, seed=2, options={"direction": direction, "height": 1.3})
        codes[direction] = core.observations()[0, dict(core.layout)["mode"]]
    swap = {"front": "front", "back": "back", "left": "right", "right": "left"}
    mode = dict(core.layout)["mode"]
    for d, m in swap.items():
        full = np.zeros((1, core.obs_size), dtype=np.float32)
        full[0, mode] = codes[d]
        np.testing.assert_allclose(mirror.observations(full)[0, mode], codes[m], atol=1e-6)
    # hip yaw and roll change sign, pitch, knee and ankle do not; left and right swap
    assert mirror.action_sign.tolist() == [-1, -1, 1, 1, 1] * 2
    assert mirror.action_index.tolist() == [5, 6, 7, 8, 9, 0, 1, 2, 3, 4]


@pytest.mark.parametrize("direction_code", ["index", "vector"])
def test_a_mirrored_action_sequence_mirrors_the_rollout_exactly_on_the_symmetrised_biped(
    symmetric_file, direction_code
):
    for mirrored, other in _mirrored_pair(symmetric_file, steps=20, direction_code=direction_code):
        np.testing.assert_allclose(mirrored, other, rtol=0, atol=1e-9)


def test_on_the_packaged_biped_the_mirror_holds_within_its_legs_asymmetry():
    """Its right hip bodies are 1-8 % off the left's inertia: over the first 10 steps (the stance on the
    platform) the mirrored rollout stays within 0.15 of the other (measured: 0.105, one joint velocity of
    about 0.7 rad/s at step 4, then under 0.05; 0.011 before the joints had armature), and within 0.01 on
    average (a sign error in the map would be of the size of the values themselves)."""
    errors = [np.abs(m - o) for m, o in _mirrored_pair(None, steps=10)]
    assert max(e.max() for e in errors) < 0.15
    assert np.mean([e.mean() for e in errors]) < 0.01
    errors = [e.max() for e in errors]
    assert max(errors) > 1e-6  # the asymmetry is real: not the symmetrised variant by accident


def test_the_vector_code_holds_each_flip_direction_as_its_heading_vector():
    """With direction_code "vector" the mode command is the one-hot, the direction's slot at 0, the fall
    height's code, then the direction's (dx, dy); the settle after the flip has zeros there; the index code
    keeps the documented layout (one number per direction over [-1, 1])."""
    vector = TaskCore(TaskConfig.dive(direction_code="vector"), 1)
    index = TaskCore(TaskConfig.dive(), 1)
    assert vector.obs_size == index.obs_size + 2
    expected = {"front": (1.0, 0.0), "back": (-1.0, 0.0), "left": (0.0, 1.0), "right": (0.0, -1.0)}
    for k, (direction, (dx, dy)) in enumerate(expected.items()):
        for core in (vector, index):
            core.reset_world(0, seed=2, options={"direction": direction, "height": 1.375})
        got = vector.observations()[0, dict(vector.layout)["mode"]]
        np.testing.assert_allclose(got, [1.0, 0.0, 0.0, 0.0, dx, dy], atol=1e-6)  # h 1.375: the domain's middle
        np.testing.assert_allclose(
            index.observations()[0, dict(index.layout)["mode"]], [1, 0, k / 1.5 - 1, 0], atol=1e-6
        )
    settle = vector.mode_encoding(vector.oracle.query(vector.sim.base_state(0), "settle", {"v": 0.0}))
    np.testing.assert_array_equal(settle[2:], [0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("task", ["parkour"])
def test_the_vector_code_is_refused_where_no_flip_is_commanded(task):
    with pytest.raises(ValueError, match="direction_code"):
        TaskConfig.for_task(task, direction_code="vector")
    with pytest.raises(ValueError, match="direction_code"):
        TaskConfig.dive(direction_code="axis")
