"""MPCOracle: constraints hold, a second solver agrees, failures degrade, robots swap."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from oracle_helpers import PARKOUR_QUERIES, standing

from ogmp.models import RobotModel, load_biped, scaled_variant
from ogmp.models.robot import biped_mjcf_path
from ogmp.oracles import MPCOracle, OracleWarning, make_oracle
from ogmp.oracles.consistency import constraint_violation, dynamic_consistency

QUERIES = [*PARKOUR_QUERIES, *[("flip", {"direction": d, "h": 1.5}) for d in ("front", "back", "left", "right")]]


def start(robot, mode):
    return standing(robot, 1.5 if mode == "flip" else 0.0)


@pytest.fixture(scope="module")
def hard_mpc(robot):
    """The MPC with a fixed normal-force limit (four times the weight per foot): a hard bound."""
    return MPCOracle(robot, f_max=4.0 * robot.mass * 9.81)


@pytest.mark.parametrize(("mode", "params"), QUERIES)
def test_wrenches_inside_friction_pyramid_and_bounds(hard_mpc, robot, mode, params):
    oracle = hard_mpc
    ref = oracle.query(start(robot, mode), mode, params)
    f = ref.foot_forces
    stance = ref.contact[:-1]
    tol = 1e-6 * oracle.f_max
    assert np.all(f[..., 2] >= -tol) and np.all(f[..., 2] <= oracle.f_max + tol)
    assert np.all(np.abs(f[..., 0]) <= oracle.mu * f[..., 2] + tol)  # heading is +x here
    assert np.all(np.abs(f[..., 1]) <= oracle.mu * f[..., 2] + tol)
    assert np.all(f[~stance] == 0.0)
    report = constraint_violation(ref, robot, mu=oracle.mu, f_max=oracle.f_max)
    assert report.friction <= tol and report.negative_normal <= tol and report.normal_limit <= tol
    # moment limits hold up to the residual of the Gauss-Newton linearisation of r × f
    assert report.line_moment < 1.0
    assert dynamic_consistency(ref, robot).max_position_error < 1e-6


@pytest.mark.parametrize(("mode", "params"), QUERIES)
def test_the_legs_force_bound_is_kept_but_where_no_plan_within_reach_can(oracles, robot, mode, params):
    """The default MPC bounds each foot's normal force by the legs' actuator-derived bound at the extension
    the plan asks (266 N at the standing crouch, 485 N 14 cm higher), softly: the friction pyramid holds
    exactly, the normal forces exceed the bound by at most the reported ``force_excess``, and a leap and a
    settle need no excess. (The excess is a landing's that no trajectory within the legs' reach avoids; a
    flip from 1.5 m needs about 120 N more per foot than the legs give.)"""
    oracle = oracles["mpc"]
    state = start(robot, mode)
    ref = oracle.query(state, mode, params)
    plan = oracle.plan(state, mode, params, None, horizon=None if mode == "flip" else oracle.horizon)
    limit = oracle.normal_limits(plan)
    f = ref.foot_forces
    stance = ref.contact[:-1]
    excess = ref.info["force_excess"]
    assert np.all(f[..., 2] >= -1e-6) and np.all(f[..., 2][stance] <= limit[stance] + excess + 1e-3)
    assert np.all(np.abs(f[..., 0]) <= oracle.mu * f[..., 2] + 1e-6)
    assert np.all(np.abs(f[..., 1]) <= oracle.mu * f[..., 2] + 1e-6)
    if mode in ("leap", "settle"):
        assert excess < 1e-3
    assert 200.0 < limit[stance].min() and limit[stance].max() < 900.0


def test_mpc_is_more_physical_than_unconstrained_backends(oracles, robot):
    """On a jump, of the paper's formulations only the MPC keeps the normal forces non-negative and within
    limits (the time-varying laws over the schedule violate far less: prev none on this jump)."""
    jump = ("jump", {"w": 0.5, "h": 0.3})
    for name in ("lqr", "prev"):
        v = constraint_violation(make_oracle(name, robot, law="lti").query(standing(robot), *jump), robot)
        assert v.negative_normal > 1.0 or v.normal_limit > 1.0 or v.friction > 1.0
        schedule = constraint_violation(oracles[name].query(standing(robot), *jump), robot)
        assert schedule.normal_limit < v.normal_limit and schedule.friction < v.friction
    v = constraint_violation(oracles["mpc"].query(standing(robot), *jump), robot)
    assert v.negative_normal < 1e-3 and v.normal_limit < 1e-3 and v.friction < 1e-3


FLIP = ("flip", {"direction": "back", "h": 1.2})
JUMP = ("jump", {"w": 0.5, "h": 0.3})


@pytest.mark.parametrize(
    ("solver", "rel_tol", "queries", "settings"),
    [
        ("piqp", 2e-3, [JUMP, FLIP], {}),
        ("casadi", 2e-3, [JUMP, FLIP], {}),
        ("osqp", 2e-3, [JUMP], {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 20000}),
    ],
)
def test_a_second_solver_gives_the_same_plan(robot, solver, rel_tol, queries, settings):
    """The default DAQP against an interior-point method (PIQP), qpOASES through CasADi, and ADMM (OSQP,
    first-order: at its default tolerance (1e-3) its forces differ by 7 % of their scale with a wrench per
    step, so it is run to 1e-6 here; on the jump, as its inexact solves steer the SQP elsewhere on flips)."""
    reference, other = MPCOracle(robot), MPCOracle(robot, solver=solver, solver_settings=settings)
    for mode, params in queries:
        state = standing(robot, 1.2 if mode == "flip" else 0.0)
        with warnings.catch_warnings():
            warnings.simplefilter("error", OracleWarning)
            a, b = reference.query(state, mode, params), other.query(state, mode, params)
        scale = np.abs(a.foot_forces).max()
        np.testing.assert_allclose(b.foot_forces, a.foot_forces, atol=rel_tol * scale)
        np.testing.assert_allclose(b.com_position, a.com_position, atol=rel_tol * 0.1)


def test_solver_failure_degrades_with_a_warning(robot):
    oracle = MPCOracle(robot, solver_settings={"iter_limit": 1})
    with pytest.warns(OracleWarning, match="failed"):
        ref = oracle.query(standing(robot), "jump", {"w": 0.5, "h": 0.3})
    assert "fallback" in ref.info
    assert np.all(np.isfinite(ref.position)) and np.all(np.isfinite(ref.foot_forces))


def test_unknown_solver_is_named(robot):
    with pytest.raises(ValueError, match="solver: 'gurobi9' is not an installed qpsolvers backend"):
        MPCOracle(robot, solver="gurobi9")
    with pytest.raises(ValueError, match="input_block"):
        MPCOracle(robot, input_block=0)


def test_heavier_robot_scales_mass_and_vertical_forces(tmp_path):
    path = scaled_variant(biped_mjcf_path(), tmp_path / "biped_x1.5.xml", 1.5)
    base = load_biped()
    heavy = RobotModel.from_file(path, leg_length=base.leg_length)
    assert heavy.mass == pytest.approx(1.5 * base.mass, rel=1e-12)
    forces = {}
    for name, robot in (("base", base), ("heavy", heavy)):
        for backend in ("lqr", "prev", "mpc"):
            assert make_oracle(backend, robot).srb.mass == pytest.approx(robot.mass)
        ref = make_oracle("mpc", robot).query(standing(robot), "settle", {"v": 0.0})
        forces[name] = ref.foot_forces[..., 2].sum(axis=1)  # total vertical force per step
        assert forces[name].mean() == pytest.approx(robot.mass * 9.81, rel=2e-3)
    assert forces["heavy"].mean() / forces["base"].mean() == pytest.approx(1.5, rel=1e-3)


def _training_domain_cases(robot):
    """Every mode over its training domain (9 variants each), from the task's start state; pace and
    settle at horizons 10 and 30 as the benchmark times them."""
    from ogmp.oracles import discretize_mode

    for mode in ("pace", "jump", "leap", "flip", "settle"):
        for params in discretize_mode(mode, 9):
            state = standing(robot, params["h"] if mode == "flip" else 0.0)
            if mode == "settle":
                state[7:10] = (params["v"], 0.0, -1.0)  # just landed
            for horizon in [None] if mode == "flip" else [10, 30]:
                yield mode, params, state, horizon


def test_moment_limits_hold_on_the_training_domain_without_a_warning(oracles, robot):
    """The SQP runs until the line-foot moments are within ``moment_tol`` (it once stopped at 3 QPs and
    left 5 N·m on pace v = 1.5 and 3 N·m on flips); checked against the constraint report's own
    computation of the moment limits."""
    oracle = oracles["mpc"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", OracleWarning)
        for mode, params, state, horizon in _training_domain_cases(robot):
            ref = oracle.query(state, mode, params, horizon=horizon)
            assert ref.info["moment_excess"] <= oracle.moment_tol, (mode, params, horizon)
            report = constraint_violation(ref, robot, mu=oracle.mu, f_max=oracle.f_max)
            assert report.line_moment <= oracle.moment_tol + 1e-6, (mode, params, horizon, report.line_moment)


def test_an_sqp_that_stops_short_of_the_moment_limits_warns(robot):
    oracle = MPCOracle(robot, iterations=1)
    with pytest.warns(OracleWarning, match="exceed the line-foot limits"):
        ref = oracle.query(standing(robot), "pace", {"v": 1.5})
    assert ref.info["moment_excess"] > oracle.moment_tol


class _NonFiniteDAQP:
    """DAQP whose reported success comes with a non-finite solution (seen on finite but extreme inputs)."""

    def __init__(self, backend):
        self._backend = backend
        self.name, self.dense = backend.name, backend.dense

    def solve(self, *args, **kwargs):
        result = self._backend.solve(*args, **kwargs)
        result.x = None if result.x is None else np.full_like(result.x, np.nan)
        return result


def test_a_solved_status_with_a_non_finite_solution_degrades_with_a_warning(robot):
    oracle = MPCOracle(robot)
    oracle.backend = _NonFiniteDAQP(oracle.backend)
    with pytest.warns(OracleWarning, match="gravity compensation"):
        ref = oracle.query(standing(robot), "jump", {"w": 0.5, "h": 0.3})
    assert np.all(np.isfinite(ref.position)) and np.all(np.isfinite(ref.foot_forces))


def test_parkour_hops_track_with_their_own_weights_and_flips_keep_the_defaults(robot):
    """``mode_weights``: pace, jump and leap queries use :data:`DEFAULT_MODE_WEIGHTS` (the same plan as an
    MPC given those weights for every mode); chained over 50 seeded training tracks and replayed in MuJoCo
    they leave under 1 % of the samples with a body on the terrain, under half of what the flips' weights
    leave (measured: 0.12 % against 1.15 %); a flip's plan is the one without per-mode weights; bad entries
    are named."""
    from ogmp.envs.replay import replay_track_queries
    from ogmp.oracles.mpc import DEFAULT_MODE_WEIGHTS, HOP_MODE_WEIGHTS

    assert set(DEFAULT_MODE_WEIGHTS) == {"pace", "jump", "leap"}
    default, uniform = MPCOracle(robot), MPCOracle(robot, mode_weights={})
    custom = MPCOracle(robot, Q=2.0, force_slack_weight=1e-3)  # the hops' weights scale the given ones
    np.testing.assert_array_equal(custom.mode_weights["jump"][0], [2.0] * 3 + [16.0] * 3 + [2.0] * 3 + [16.0] * 3)
    assert custom.mode_weights["leap"][1] == pytest.approx(0.1)
    hop_everywhere = MPCOracle(robot, mode_weights={}, **HOP_MODE_WEIGHTS)
    params = {"w": 0.5, "h": 0.3}
    np.testing.assert_allclose(
        default.query(start(robot, "jump"), "jump", params).position,
        hop_everywhere.query(start(robot, "jump"), "jump", params).position,
    )
    flip = {"direction": "back", "h": 1.5}
    np.testing.assert_array_equal(
        default.query(start(robot, "flip"), "flip", flip).position,
        uniform.query(start(robot, "flip"), "flip", flip).position,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OracleWarning)
        touching = []
        for oracle in (default, uniform):
            rows = replay_track_queries(oracle, 50, seed=0).values()
            touching.append(sum(r[0] for r in rows) / sum(r[1] for r in rows))
    assert touching[0] < 0.01 and touching[0] < 0.5 * touching[1]
    with pytest.raises(ValueError, match=r"mode_weights\['jump'\]\['Q'\]: expected 12"):
        MPCOracle(robot, mode_weights={"jump": {"Q": [1.0, 2.0]}})
    with pytest.raises(ValueError, match=r"mode_weights\['pace'\]\['force_slack_weight'\]: must be a positive"):
        MPCOracle(robot, mode_weights={"pace": {"force_slack_weight": 0.0}})
    with pytest.raises(ValueError, match=r"mode_weights\['leap'\]: expected a mapping"):
        MPCOracle(robot, mode_weights={"leap": {"R": 1.0}})
