"""Dynamic consistency and violation metrics on references whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest
from oracle_helpers import standing

from ogmp.oracles import make_oracle
from ogmp.oracles.consistency import constraint_violation, dynamic_consistency, implied_wrenches
from ogmp.oracles.plan import ModeTiming


def test_srb_backends_are_consistent_with_their_own_wrenches(oracles, robot):
    for name in ("lqr", "prev", "mpc"):
        for mode, params, z in [("jump", {"w": 0.5, "h": 0.3}, 0.0), ("flip", {"direction": "front", "h": 1.5}, 1.5)]:
            report = dynamic_consistency(oracles[name].query(standing(robot, z), mode, params), robot)
            assert report.planned
            assert report.max_position_error < 1e-6  # translation is exact under ZOH forces
            assert report.max_rotation_error < 0.15  # frozen inertia, gyroscopic terms neglected


def test_the_papers_linear_interpolation_is_not_ballistic_and_the_default_flies_its_arc(oracles, robot):
    """With the paper's schedule Ξ_li flies straight lines: no wrench that is zero in flight explains it
    (2.6 m off over a back flip, 1.2 m over a jump). The default plans fly the ballistic arc and push off
    and land at finite accelerations, so the wrenches implied in stance nearly explain them (0.08 and 0.06 m)."""
    paper = make_oracle("li", timing=ModeTiming(flip_schedule="fixed", hop_profile="linear"))
    for mode, params, z in [("flip", {"direction": "back", "h": 1.5}, 1.5), ("jump", {"w": 0.5, "h": 0.3}, 0.0)]:
        ref = paper.query(standing(robot, z), mode, params)
        report = dynamic_consistency(ref, robot)
        assert not report.planned and report.max_position_error > 0.3
        forces, _, planned = implied_wrenches(ref, robot)
        assert not planned and np.all(forces[~ref.contact[:-1]] == 0.0)
        default = oracles["li"].query(standing(robot, z), mode, params)
        assert dynamic_consistency(default, robot).max_position_error < 0.1


def test_standing_still_needs_exactly_the_weight(oracles, robot):
    ref = oracles["li"].query(standing(robot), "settle", {"v": 0.0})
    forces, _, _ = implied_wrenches(ref, robot)
    np.testing.assert_allclose(forces[..., 2].sum(axis=1), robot.mass * 9.81, rtol=1e-12)
    assert dynamic_consistency(ref, robot).max_position_error < 1e-9


def test_violation_report_flags_what_was_broken(oracles, robot):
    ref = oracles["mpc"].query(standing(robot), "jump", {"w": 0.5, "h": 0.3})
    assert constraint_violation(ref, robot).negative_normal < 1e-6
    ref.foot_forces = ref.foot_forces.copy()
    stance_k = int(np.flatnonzero(ref.contact[:-1, 0])[0])
    flight_k = int(np.flatnonzero(~ref.contact[:-1, 0])[0])
    ref.foot_forces[stance_k, 0] = [0.0, 0.0, -25.0]  # a foot that pulls on the ground
    ref.foot_forces[flight_k, 1] = [0.0, 3.0, 0.0]  # a wrench in flight
    report = constraint_violation(ref, robot)
    assert report.negative_normal == pytest.approx(25.0)
    assert report.flight_wrench == pytest.approx(3.0)


def test_ground_penetration_is_reported(oracles, robot):
    """The paper's LQR (its LTI law on the paper's straight-segment jump) lags the take-off, its ballistic
    arc falls short and sinks below the ground (0.43 m); the default plan and law stay above it."""
    paper = make_oracle("lqr", law="lti", timing=ModeTiming(flip_schedule="fixed", hop_profile="linear"))
    ref = paper.query(standing(robot), "jump", {"w": 0.5, "h": 0.3})
    assert constraint_violation(oracles["lqr"].query(standing(robot), "jump", {"w": 0.5, "h": 0.3}),
                                robot).ground_penetration == 0.0  # fmt: skip
    assert constraint_violation(ref, robot).ground_penetration == pytest.approx(max(0.0, -ref.position[:, 2].min()))
    assert constraint_violation(ref, robot).ground_penetration > 0.05
    standing_ref = oracles["li"].query(standing(robot), "settle", {"v": 0.0})
    assert constraint_violation(standing_ref, robot).ground_penetration == 0.0


def test_terrain_clearance_of_a_standing_and_a_sunk_reference(oracles, robot):
    """Standing: the lowest non-foot point (the calves' ends) a few cm above the ground, the envelope's own
    offset; sunk by 0.35 m: inside the ground by the same amount less; on a platform ahead the body is
    measured against the platform's top."""
    import dataclasses

    from ogmp.models.limits import body_envelope
    from ogmp.oracles import PlatformTerrain
    from ogmp.oracles.consistency import terrain_clearance

    envelope = body_envelope(robot)
    ref = oracles["li"].query(standing(robot), "settle", {"v": 0.0}, horizon=10)
    report = terrain_clearance(ref, robot, envelope=envelope)
    expected = ref.position[:, 2] + envelope.lower[2]
    np.testing.assert_allclose(report.per_sample, expected, atol=1e-3)  # level base: the lowest corner
    assert report.flight_minimum == np.inf
    sunk = dataclasses.replace(ref, position=ref.position - np.array([0.0, 0.0, 0.35]))
    assert terrain_clearance(sunk, robot, envelope=envelope).minimum == pytest.approx(report.minimum - 0.35)
    platform = PlatformTerrain(0.2, (1.0, 0.0), edge=1.0)  # the robot stands 0.2 m below its top
    assert terrain_clearance(ref, robot, platform, envelope).minimum == pytest.approx(report.minimum - 0.2)


def test_take_off_and_landing_wrenches_are_checked_against_the_cone_and_the_legs_bound(oracles, robot):
    """A jump's take-off and landing phases are the stance runs before and after its flight; a tangential
    force beyond μ f_z and a normal force beyond the legs' bound placed in the take-off are reported there."""
    from ogmp.models.limits import force_profile
    from ogmp.oracles.consistency import phase_wrenches

    ref = oracles["mpc"].query(standing(robot), "jump", {"w": 0.5, "h": 0.0})
    clean = phase_wrenches(ref, robot)
    assert clean.planned and clean.takeoff["friction"] < 1e-6 and clean.landing["friction"] < 1e-6
    stance = ref.contact[:-1].any(axis=1)
    k = int(np.flatnonzero(~stance)[0]) - 1  # the last take-off step
    ref.foot_forces = ref.foot_forces.copy()
    fz = ref.foot_forces[k, 0, 2]
    ref.foot_forces[k, 0, 0] = 0.5 * fz + 40.0  # 40 N outside the pyramid
    offset = 0.5 * (ref.com_position[k, 2] + ref.com_position[k + 1, 2]) - ref.foot_positions[k, 0, 2]
    bound = force_profile(robot).per_foot(np.full(2, offset - robot.nominal_com_height))[0]
    ref.foot_forces[k, 1, 2] = bound + 25.0
    report = phase_wrenches(ref, robot)
    assert report.takeoff["friction"] == pytest.approx(40.0, abs=1e-6)
    assert report.takeoff["normal_limit"] == pytest.approx(25.0, abs=1e-6)
    assert report.landing == clean.landing


def test_a_moment_no_split_over_the_soles_delivers_is_reported(oracles, robot):
    """The MPC keeps its foot moments on the soles, so every take-off and landing wrench of its jump is
    deliverable (within its SQP tolerance). With the two feet side by side (same x and z, heading +x), the
    pitch moment about the CoM that any split delivers is ``r_z F_x − r_x F_z ± foot_half_length F_z``
    (the forces' arms are common, each sole carries at most ``l f_z``): a total pitch moment 7 N·m beyond
    that is reported as 7 N·m undelivered, in the take-off only."""
    from ogmp.oracles.consistency import phase_wrenches, undeliverable_moment

    ref = oracles["mpc"].query(standing(robot), "jump", {"w": 0.5, "h": 0.0})
    clean = phase_wrenches(ref, robot)
    tol = 2 * oracles["mpc"].moment_tol
    assert clean.takeoff["foot_moment"] <= tol and clean.landing["foot_moment"] <= tol
    k = int(np.flatnonzero(~ref.contact[:-1].any(axis=1))[0]) - 1  # the last take-off step
    feet = ref.foot_positions[k]
    assert ref.contact[k].all() and abs(feet[0, 0] - feet[1, 0]) < 1e-9 and abs(feet[0, 2] - feet[1, 2]) < 1e-9
    com = 0.5 * (ref.com_position[k] + ref.com_position[k + 1])
    r = feet[0] - com
    F = ref.foot_forces[k].sum(axis=0)
    reach = r[2] * F[0] - r[0] * F[2] + robot.foot_half_length * F[2]
    ref.foot_moments = ref.foot_moments.copy()
    fixed = np.cross(r, ref.foot_forces[k]).sum(axis=0)[1]  # both feet's (r × f)_y: r_z F_x − r_x F_z
    ref.foot_moments[k, 0, 1] = reach + 7.0 - ref.foot_moments[k, 1, 1] - fixed
    report = phase_wrenches(ref, robot)
    assert report.takeoff["foot_moment"] == pytest.approx(7.0, abs=tol)
    assert report.takeoff["moment_steps"] >= 1
    assert report.landing == clean.landing
    # one foot alone under the CoM, standing: its weight is deliverable, a pitch moment 5 N·m past its toe not
    weight = np.array([0.0, 0.0, 140.0])
    arm = np.array([[0.0, 0.0, -0.5]])
    assert undeliverable_moment(weight, np.zeros(3), arm, np.eye(3), robot) == pytest.approx(0.0, abs=1e-9)
    past_toe = np.array([0.0, robot.foot_half_length * 140.0 + 5.0, 0.0])
    assert undeliverable_moment(weight, past_toe, arm, np.eye(3), robot) == pytest.approx(5.0, abs=1e-6)


def test_the_landing_spin_bound_is_the_cone_and_line_feet_under_the_com(oracles, robot):
    """With both feet under the CoM (a back flip's landing stance, heading +x), the largest moment about
    the pitch axis is each foot's bound times (μ h + l): friction at the CoM's height h plus the line foot's
    toe; the spin it stops within 10° is sqrt(2 α 10°)."""
    from ogmp.models.limits import force_profile
    from ogmp.oracles.consistency import landing_spin

    ref = oracles["li"].query(standing(robot, 1.5), "flip", {"direction": "back", "h": 1.5})
    spin = landing_spin(ref, robot)
    k = ref.touchdown_sample()
    h = ref.com_position[k, 2] - ref.foot_positions[k, 0, 2]
    assert np.allclose(ref.foot_positions[k, :, 0], ref.com_position[k, 0], atol=0.02)  # under the CoM
    bounds = force_profile(robot).per_foot(h - robot.nominal_com_height + np.zeros(2))
    inertia = np.diag(robot.inertia_com)[1]
    hand = np.sum(bounds * (0.5 * h + robot.foot_half_length)) / inertia
    assert spin.alpha_max == pytest.approx(hand, rel=0.05)  # (the feet within 2 cm of the CoM's x: ±4 %)
    assert spin.omega == pytest.approx(np.linalg.norm(ref.angular_velocity[k - 1]))
    assert spin.omega_max == pytest.approx(np.sqrt(2 * spin.alpha_max * np.radians(10.0)))
    # the plan touches down under-rotated by ½ ω T (the spin stopped over flip_spin_stop after touchdown)
    assert spin.stoppable
    assert spin.tilt == pytest.approx(0.5 * spin.omega * oracles["li"].timing.flip_spin_stop, abs=0.01)


@pytest.mark.parametrize("direction", ["front", "back", "left"])
def test_the_landing_momentum_is_mujocos_about_the_planned_feet(direction):
    """``landing_momentum`` at a flight sample against MuJoCo: the robot put on the reference's state there
    (``reference_sample``: nominal joints in flight, so the body is the locked composite), its angular
    momentum about the planned feet from MuJoCo's subtree CoM, CoM velocity and angular momentum
    (``mj_subtreeVel``), along the axis across the travel; and the foot shift it reports zeroes it."""
    import mujoco

    from ogmp.envs.core import TaskConfig, TaskCore
    from ogmp.oracles.consistency import landing_momentum

    core = TaskCore(TaskConfig.dive(platform_heights=(1.2, 1.2)), 1)
    core.reset_world(0, seed=2, options={"direction": direction})
    ref = core.worlds[0].ref
    k = int(np.flatnonzero(~ref.contact.any(axis=1))[-1])  # the last flight sample
    core.reset_world(0, seed=2, options={"direction": direction, "reference_sample": k})
    report = landing_momentum(ref, core.robot, sample=k)
    m, data = core.sim.models[0], core.sim.data(0)
    mujoco.mj_forward(m, data)
    mujoco.mj_subtreeVel(m, data)
    com, v, spin_l = data.subtree_com[1], data.subtree_linvel[1], data.subtree_angmom[1]
    u = np.array([v[0], v[1], 0.0]) / np.hypot(v[0], v[1])
    axis = np.cross([0.0, 0.0, 1.0], u)
    foot = ref.foot_positions[k].mean(axis=0)
    mass = float(m.body_subtreemass[1])
    about = axis @ (spin_l + mass * np.cross(com - foot, v))
    assert abs(about) > 1.0 and abs(axis @ spin_l) > 1.0  # a spinning, travelling flight
    assert report.spin == pytest.approx(axis @ spin_l, rel=1e-9)  # the same composite inertia, locked joints
    assert report.about_feet == pytest.approx(about, rel=1e-9)
    assert report.travel == pytest.approx(np.hypot(v[0], v[1]), rel=1e-9)
    shifted = foot + (report.feet_needed - report.feet_ahead) * u
    assert abs(axis @ (spin_l + mass * np.cross(com - shifted, v))) < 1e-9
    assert landing_momentum(ref, core.robot) == landing_momentum(ref, core.robot, sample=k + 1)  # the touchdown
    with pytest.raises(ValueError, match="sample"):
        landing_momentum(ref, core.robot, sample=len(ref.t))


@pytest.mark.parametrize("oracle", ["li", "prev", "mpc"])
def test_momentum_landing_feet_take_the_angular_momentum_about_the_feet_out(oracle):
    """``ModeTiming(flip_landing_feet="momentum")`` plans a flip's landing feet along the CoM's travel where
    the whole body's angular momentum about them vanishes at touchdown (by the plan's demand): for Ξ_li,
    which flies the demand, ``landing_momentum`` then reads 0; for the backends, which solve for their own
    touchdown state, it is cut to under 10 % of the CoM-placed feet's with the spin stopped over 0.09 s of
    the landing (measured 2026-12-18), under 25 % with the default upright touchdown (12 % prev, 23 % mpc);
    the take-off is unchanged."""
    from ogmp.envs.core import TaskConfig, TaskCore
    from ogmp.oracles.consistency import landing_momentum

    for spin_stop, share in ((0.09, 0.1), (0.0, 0.25)):
        refs = {}
        for feet in ("com", "momentum"):
            timing = {"flip_landing_feet": feet, "flip_spin_stop": spin_stop}
            core = TaskCore(TaskConfig.dive(oracle=oracle, timing=timing), 1)
            core.reset_world(0, seed=0, options={"direction": "back", "height": 1.3})
            refs[feet] = core.worlds[0].ref
        before, after = (landing_momentum(refs[f], core.robot) for f in ("com", "momentum"))
        assert before.about_feet > 5.0 and after.feet_ahead > before.feet_ahead + 0.08
        assert abs(after.about_feet) < (1e-9 if oracle == "li" else share * before.about_feet)
    takeoff = refs["com"].takeoff_sample()
    np.testing.assert_allclose(refs["momentum"].foot_positions[:takeoff], refs["com"].foot_positions[:takeoff])
    with pytest.raises(ValueError, match="flip_landing_feet"):
        TaskConfig.dive(timing={"flip_landing_feet": "ahead"})
    with pytest.raises(ValueError, match="unknown ModeTiming"):
        TaskConfig.dive(timing={"flip_feet": "momentum"})
