"""The drop test behind the straight landing pose (``ogmp.analysis.landing``) and the standing check
(``ogmp.analysis.physics``), in MuJoCo."""

from __future__ import annotations

import numpy as np
import pytest

from ogmp.analysis.landing import drop_lowest_base, upright_leg_pose
from ogmp.envs.core import TaskConfig, TaskCore


@pytest.fixture(scope="module")
def core():
    core = TaskCore(TaskConfig.dive(), 1, nthread=0)
    core.reset_world(0, seed=0)
    return core


def test_straight_legs_stop_a_dive_landing_and_bent_ones_do_not(core):
    """Dropped upright at 4.5 and 5 m/s (a dive's landing speeds), the biped holding the straightest leg
    stops with its base above 0.6 m, well over the test env's 0.3 m fall; holding a leg 0.10 m over
    standing its base sinks at least 0.2 m deeper (since the joints' armature it no longer always sinks
    under 0.3 m: 0.33-0.40 m here); at rest it stands where it touched down."""
    straight = upright_leg_pose(core, 0.18)
    bent = upright_leg_pose(core, 0.10)
    for speed in (4.5, 5.0):
        stopped = drop_lowest_base(core, straight, speed)
        assert stopped > 0.6
        assert drop_lowest_base(core, bent, speed) < stopped - 0.2
    assert drop_lowest_base(core, straight, 0.0) > 0.6


def test_bad_drop_inputs_are_named(core):
    with pytest.raises(ValueError, match="speed"):
        drop_lowest_base(core, upright_leg_pose(core, 0.18), -1.0)
    with pytest.raises(ValueError, match="joints"):
        drop_lowest_base(core, upright_leg_pose(core, 0.18)[:3], 4.0)
    with pytest.raises(ValueError, match="extension"):
        upright_leg_pose(core, float("nan"))


def test_the_whole_body_momentum_of_a_rigid_spin_is_the_srb_inertia_times_the_rate(core):
    """Spun rigidly at the nominal pose (base angular velocity only, joints still), MuJoCo's whole-body
    angular momentum is the Pinocchio-derived SRB inertia times the rate (the same robot file, two
    libraries: to 1e-4), and a flip reference's own momentum is its inertia times its rate."""
    from ogmp.analysis.landing import body_angular_momentum, reference_angular_momentum
    from ogmp.models.srb import SRBModel

    inertia = SRBModel.from_robot(core.robot).inertia_body
    for omega in ([0.0, 9.0, 0.0], [-7.0, 0.0, 0.0], [2.0, -3.0, 1.0]):
        qpos = core.nominal_q.copy()
        qpos[:7] = [0.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0]
        qvel = np.zeros(core.sim.nv)
        qvel[3:6] = omega  # body frame = world frame at the identity orientation
        core.sim.reset(0, qpos=qpos, qvel=qvel)
        expected = inertia @ np.array(omega)
        np.testing.assert_allclose(body_angular_momentum(core, 0), expected, rtol=1e-4, atol=1e-6)
    core.reset_world(0, seed=0, options={"direction": "back", "height": 1.2})
    ref = core.worlds[0].ref
    k = ref.takeoff_sample() + 2
    L = reference_angular_momentum(ref, core, k)
    assert np.dot(L, ref.angular_velocity[k]) > 0 and np.linalg.norm(L) > 2.0  # about 0.33 kg·m² × 9-10 rad/s
    with pytest.raises(ValueError, match="sample"):
        reference_angular_momentum(ref, core, ref.horizon + 1)


def test_the_standing_robot_stands_still_at_the_envs_step_as_at_a_converged_one():
    """At the envs' 2 ms physics step the standing robot does what it does at 0.5 ms (the paper's step):
    it settles and stays. (Without the joints' armature the ankle servo chattered at 2 ms: the robot rocked
    by 15 degrees and walked 0.3 m backwards in 5 s.)"""
    from ogmp.analysis.physics import standing_still

    at_env_step = standing_still()  # the envs' step and servo gains
    assert at_env_step.timestep == TaskConfig.dive().timestep
    converged = standing_still(timestep=0.0005)
    assert at_env_step.pitch_range_deg < 0.5  # still over the last second
    np.testing.assert_allclose(at_env_step.base_position, converged.base_position, atol=0.01)
    assert abs(at_env_step.pitch_mean_deg - converged.pitch_mean_deg) < 1.0


def test_bad_standing_inputs_are_named():
    from ogmp.analysis.physics import standing_still

    for field, kwargs in (("timestep", {"timestep": 0.0}), ("kp", {"kp": float("nan")}), ("kv", {"kv": -1.0}),
                          ("seconds", {"seconds": 0.5})):  # fmt: skip
        with pytest.raises(ValueError, match=field):
            standing_still(**kwargs)
