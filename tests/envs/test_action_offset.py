"""Actions as offsets from the reference's leg pose (``TaskConfig.action_offset = "reference"``)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ogmp.envs.core import TaskConfig, TaskCore


@pytest.fixture(scope="module")
def offset_core():
    core = TaskCore(TaskConfig.dive(action_offset="reference", platform_heights=(1.2, 1.2)), 1)
    core.reset_world(0, seed=3, options={"direction": "back"})
    return core


def _sole_axes(core: TaskCore, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World z axis of each foot geom and each foot's position relative to the trunk origin, by MuJoCo's
    forward kinematics of ``qpos``."""
    model = core.sim.models[0]
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    ids = [model.geom(name).id for name in ("L_foot", "R_foot")]
    z_axes = np.array([data.geom_xmat[g].reshape(3, 3)[:, 2] for g in ids])
    rel = np.array([data.geom_xpos[g] for g in ids]) - qpos[:3]
    return z_axes, rel


def test_the_leg_pose_keeps_the_feet_flat_and_under_the_hips_while_the_trunk_pitches(offset_core):
    """At the spin-up's and the landing's stance samples (the trunk pitched by up to ~20°), the reference's leg
    pose keeps the soles level and the feet where the upright leg pose for the same height puts them
    (forward kinematics in MuJoCo, independent of the hip-angle rule)."""
    core = offset_core
    ref = core.worlds[0].ref
    joints = core.reference_joints(ref, 0)
    stance = np.flatnonzero(ref.contact.any(axis=1))
    flight = np.flatnonzero(~ref.contact.any(axis=1))
    assert len(flight) > 10
    np.testing.assert_array_equal(joints[flight], 0.0)  # the nominal pose in flight
    checked = [*stance[stance < flight[0]][-4:], *stance[stance > flight[-1]][:3]]  # the spin-up, the landing
    tilts = []
    for k in checked:
        qpos = core.nominal_q.copy()
        qpos[:3], qpos[3:7], qpos[7:] = ref.position[k], ref.quaternion[k], joints[k]
        z_axes, rel = _sole_axes(core, qpos)
        upright = qpos.copy()
        upright[3:7] = [1.0, 0.0, 0.0, 0.0]
        _, rel_upright = _sole_axes(core, upright)
        _, x, y, _ = ref.quaternion[k]
        tilts.append(np.degrees(np.arccos(1 - 2 * (x * x + y * y))))
        assert np.degrees(np.arccos(np.clip(z_axes[:, 2], -1, 1))).max() < 1.0  # soles level
        # the feet stay where they are under the upright trunk, but for the hips' offset from the trunk origin
        assert np.abs(rel[:, 2] - rel_upright[:, 2]).max() < 0.03
    assert max(tilts) > 15.0  # the samples checked are tilted


def test_a_zero_action_applies_the_reference_leg_pose_of_the_next_sample(offset_core):
    core = offset_core
    core.reset_world(0, seed=3, options={"direction": "back"})
    ref = core.worlds[0].ref
    joints = core.reference_joints(ref, 0)
    for k in range(1, 4):
        core.step(np.zeros((1, core.sim.nu)))
        np.testing.assert_allclose(core.sim.ctrl[0], joints[k])
    action = np.full((1, core.sim.nu), 0.05)
    core.step(action)
    np.testing.assert_allclose(core.sim.ctrl[0], joints[4] + 0.05)


def test_the_paper_applies_the_action_as_the_targets():
    core = TaskCore(TaskConfig.dive(), 1)
    core.reset_world(0, seed=3)
    action = np.full((1, core.sim.nu), 0.05)
    core.step(action)
    np.testing.assert_allclose(core.sim.ctrl[0], action[0])


def test_the_test_env_keeps_the_papers_platforms_whatever_the_training_range():
    cfg = TaskConfig.dive(platform_heights=(1.0, 1.2))
    assert cfg.platform_heights == (1.0, 1.2)
    assert cfg.as_test().platform_heights == (1.0, 1.75)
    core = TaskCore(cfg, 1)
    for seed in range(5):
        core.reset_world(0, seed=seed)
        assert 1.0 <= core.worlds[0].variant.height <= 1.2


@pytest.mark.parametrize(
    ("field", "value"),
    [("action_offset", "residual"), ("platform_heights", (1.5, 1.0)), ("platform_heights", (0.0, 1.0)),
     ("platform_heights", (1.0,)), ("platform_heights", (1.0, float("nan")))],
)  # fmt: skip
def test_bad_offset_and_heights_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        TaskConfig.dive(**{field: value})
