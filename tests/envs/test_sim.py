"""Batched stepping: thread pool = sequential loop, determinism, per-world terrain, frames."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ogmp.envs import Scene, platform_boxes
from ogmp.envs.sim import BatchedSim
from ogmp.rotations import quat_from_rotvec, quat_to_matrix


@pytest.fixture(scope="module")
def scene():
    return Scene(max_boxes=4, timestep=0.002)


def run(sim, ctrls):
    for c in ctrls:
        sim.step(c)
    return sim.qpos, sim.qvel


def test_thread_pool_equals_the_calling_thread_and_plain_mj_step(scene):
    ctrls = np.random.default_rng(0).normal(0.0, 0.2, (15, 3, 10))
    q_pool, v_pool = run(BatchedSim(3, scene, nthread=2), ctrls)
    q_loop, v_loop = run(BatchedSim(3, scene, nthread=0), ctrls)
    np.testing.assert_array_equal(q_pool, q_loop)
    np.testing.assert_array_equal(v_pool, v_loop)
    # and both are what a plain mj_step loop does, to the constraint solver's tolerance (the batched
    # path warm-starts the solver from a finite-difference acceleration, mj_step from the exact one)
    model = scene.model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nominal").id)
    data.ctrl[:] = data.qpos[7:]
    for c in ctrls[:, 1]:
        data.ctrl[:] = c
        for _ in range(15):
            mujoco.mj_step(model, data)
    np.testing.assert_allclose(q_loop[1], data.qpos, atol=1e-6)
    np.testing.assert_allclose(v_loop[1], data.qvel, atol=1e-4)


def test_actuator_forces_and_body_contact_equal_mujocos_own(scene):
    """The array readouts against MuJoCo's ``actuator_force`` and its contact list at the same state."""
    sim = BatchedSim(4, scene, nthread=0)
    rng = np.random.default_rng(5)
    for _ in range(12):
        sim.step(rng.normal(0.0, 1.2, (4, 10)))  # large targets: some actuators saturate
    forces = sim.actuator_forces()
    for world, data in enumerate(sim.datas):
        np.testing.assert_allclose(forces[world], data.actuator_force, rtol=1e-12, atol=1e-12)
    assert np.any(np.abs(forces) >= 30.0 - 1e-9)  # the force range was hit (and matched)
    # a robot lying on its side touches the ground with non-foot bodies; standing, it does not
    qpos = sim.qpos[0]
    qpos[2] = 0.1
    qpos[3:7] = quat_from_rotvec([np.pi / 2, 0.0, 0.0])
    sim.reset(1, qpos=qpos)
    sim.reset(2)
    touching = sim.body_contact()
    for world in (1, 2):
        model, data = sim.models[world], sim.datas[world]
        feet = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("L_foot", "R_foot")}
        direct = any(
            (model.geom_bodyid[c.geom1] == 0) != (model.geom_bodyid[c.geom2] == 0)
            and (c.geom2 if model.geom_bodyid[c.geom1] == 0 else c.geom1) not in feet
            for c in data.contact[: data.ncon]
        )
        assert touching[world] == direct
    assert touching[1] and not touching[2]


@pytest.mark.parametrize("nthread", [0, 2])
def test_same_actions_give_bitwise_identical_states(scene, nthread):
    ctrls = np.random.default_rng(1).normal(0.0, 0.3, (10, 2, 10))
    a = run(BatchedSim(2, scene, nthread=nthread), ctrls)
    b = run(BatchedSim(2, scene, nthread=nthread), ctrls)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_each_world_has_its_own_terrain(scene):
    sim = BatchedSim(2, scene, nthread=2)
    sim.set_terrain(0, *platform_boxes(0.4, edge=1.0))
    for world in (0, 1):
        qpos = sim.qpos[world]
        qpos[2] += 0.45  # dropped from 0.45 m above the ground plane
        sim.reset(world, qpos=qpos)
    # world 0's robot touches its platform top, world 1's the ground plane: every contact with the world
    # over 0.6-1.2 s (both have landed, world 1 after a 0.43 s fall; the held crouch may tip over meanwhile)
    touching: list[list[float]] = [[], []]
    for step in range(40):
        sim.step(np.zeros((2, 10)))
        for world, (model, data) in enumerate(zip(sim.models, sim.datas, strict=True)):
            if step >= 20:
                touching[world] += [c.pos[2] for c in data.contact[: data.ncon] if model.geom_bodyid[c.geom1] == 0]
    assert all(touching), "the robot rests on its terrain"
    heights = [np.median(t) for t in touching]
    assert heights[0] == pytest.approx(0.4, abs=1e-3) and heights[1] == pytest.approx(0.0, abs=1e-3)


def test_base_state_angular_velocity_is_world_frame(scene):
    sim = BatchedSim(1, scene, nthread=0)
    q = quat_from_rotvec([0.3, -0.5, 1.1])
    qpos = sim.qpos[0]
    qpos[3:7] = q
    qvel = np.zeros(sim.nv)
    qvel[3:6] = [1.0, 2.0, -0.5]  # MuJoCo: body frame
    sim.reset(0, qpos=qpos, qvel=qvel)
    np.testing.assert_allclose(sim.base_states()[0, 10:13], quat_to_matrix(q) @ [1.0, 2.0, -0.5], atol=1e-12)


def test_bad_inputs_are_named(scene):
    with pytest.raises(ValueError, match="control_dt"):
        BatchedSim(1, scene, control_dt=0.031)
    sim = BatchedSim(2, scene, nthread=0)
    with pytest.raises(ValueError, match=r"ctrl: expected shape \(2, 10\)"):
        sim.step(np.zeros((3, 10)))
    with pytest.raises(ValueError, match="world"):
        sim.reset(5)
    with pytest.raises(ValueError, match="qpos"):
        sim.reset(0, qpos=np.zeros(3))


def test_one_base_state_equals_the_batch(scene):
    sim = BatchedSim(3, scene, nthread=0)
    sim.step(np.random.default_rng(3).normal(0, 0.3, (3, 10)))
    for world in range(3):
        np.testing.assert_allclose(sim.base_state(world), sim.base_states()[world], atol=1e-14)
