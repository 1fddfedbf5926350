"""The model-based ε estimator: known answers on synthetic oracles, feasibility of what it returns, and
clear errors for broken oracles."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from oracle_helpers import standing

from ogmp.analysis import check_reference, nearest_feasible, weighted_distance
from ogmp.analysis.epsilon import Case, estimate_epsilon, oracle_name
from ogmp.analysis.feasible import STARTS
from ogmp.models.robot import load_biped
from ogmp.models.srb import SRBModel
from ogmp.oracles import Oracle, Reference, make_oracle
from ogmp.oracles.plan import ModePlan
from ogmp.rotations import quat_to_matrix, rotvec_from_quat

ROBOT = load_biped()
STANCE_STEPS, FLIGHT_STEPS = 6, 10


def push_off_and_fly(robot, state: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """A feasible hop: both feet push along the legs (through the CoM, so no rotation, inside the
    friction cone, legs within reach) with 1.2 m·g for ``STANCE_STEPS``, then a ballistic flight; integrated by the
    nonlinear SRB itself."""
    srb = SRBModel.from_robot(robot)
    R0 = quat_to_matrix(state[3:7])
    com = state[0:3] + R0 @ robot.com_offset_base
    feet = com + robot.foot_offsets_com @ R0.T  # (2, 3) nominal footholds
    p, q, v, w = com, state[3:7], state[7:10].copy(), state[10:13].copy()
    out = {"com": [p], "quat": [q], "vel": [v], "omega": [w], "forces": [], "feet": []}
    for k in range(STANCE_STEPS + FLIGHT_STEPS):
        if k < STANCE_STEPS:
            legs = p - feet
            forces = 0.6 * srb.mass * srb.gravity * legs / np.linalg.norm(legs, axis=1, keepdims=True)
        else:
            forces = np.zeros((2, 3))
        sim = srb.simulate(p, q, v, w, forces[None], np.zeros((1, 2, 3)), feet[None], dt, substeps=20)
        p, q, v, w = sim.position[1], sim.quaternion[1], sim.linear_velocity[1], sim.angular_velocity[1]
        for key, value in zip(("com", "quat", "vel", "omega"), (p, q, v, w), strict=True):
            out[key].append(value)
        out["forces"].append(forces)
        out["feet"].append(feet)
    return {k: np.array(v) for k, v in out.items()}


class ShiftedHopOracle(Oracle):
    """A user's oracle whose reference is a feasible hop shifted by ``offset`` [m, world]."""

    def __init__(self, offset=(0.0, 0.0, 0.0), **kwargs) -> None:
        super().__init__(**kwargs)
        self.offset = np.asarray(offset, dtype=float)

    def _solve(self, plan: ModePlan) -> Reference:
        n = STANCE_STEPS + FLIGHT_STEPS
        R0 = quat_to_matrix(plan.quaternion0)
        state = np.concatenate([plan.com0 - R0 @ self.robot.com_offset_base, plan.quaternion0, np.zeros(6)])
        hop = push_off_and_fly(self.robot, state, self.dt)
        R = quat_to_matrix(hop["quat"])
        position = hop["com"] - R @ self.robot.com_offset_base + self.offset
        contact = np.zeros((n + 1, 2), dtype=bool)
        contact[:STANCE_STEPS] = True
        feet = np.concatenate([hop["feet"], hop["feet"][-1:]])
        return Reference(
            t=np.arange(n + 1) * self.dt,
            dt=self.dt,
            position=position,
            quaternion=hop["quat"],
            linear_velocity=hop["vel"],
            angular_velocity=hop["omega"],
            com_position=hop["com"] + self.offset,
            com_velocity=hop["vel"],
            rotation_vector=rotvec_from_quat(hop["quat"]),
            contact=contact,
            foot_positions=feet,
            phase=np.linspace(0.0, 1.0, n + 1),
            mode=plan.mode,
            oracle="shifted-hop",
        )


def hop_case(robot) -> Case:
    return Case("settle", {"v": 0.0}, standing(robot), None, STANCE_STEPS + FLIGHT_STEPS)


def test_a_feasible_reference_is_at_distance_zero():
    est = estimate_epsilon(ShiftedHopOracle(), "dive", cases=[hop_case(ROBOT)], weights=(1.0, 1.0, 1.0))
    assert est.cases[0].success
    assert est.epsilon < 2e-3


#: the shifted-hop grid: δ ∈ [0.02, 0.2] m in steps of 0.005 on x and on z (74 inputs)
DELTAS = np.round(np.arange(0.02, 0.2 + 1e-9, 0.005), 3)


@pytest.mark.parametrize("axis", [0, 2], ids=["x", "z"])
def test_a_feasible_reference_shifted_by_delta_gives_delta(axis: int):
    """Sample 0 is the start state, so no trajectory is nearer than δ, and the unshifted hop is exactly δ
    away: ε̂ = δ. Over the whole grid (this once found 0.221 for δ = 0.146 and 0.189 for δ = 0.065 on z,
    local minima of a single start)."""
    weights = np.zeros(3)
    weights[axis] = 1.0
    misses = {}
    for delta in DELTAS:
        offset = np.zeros(3)
        offset[axis] = delta
        est = estimate_epsilon(ShiftedHopOracle(offset), "dive", cases=[hop_case(ROBOT)], weights=weights)
        if not (est.cases[0].success and est.epsilon == pytest.approx(delta, rel=0.10)):
            misses[float(delta)] = (est.epsilon, est.cases[0].status)
    assert len(DELTAS) == 37
    assert not misses


def test_an_mpc_flip_has_the_same_epsilon_from_every_start():
    """A real case: each warm start alone reaches the same nearest feasible trajectory's distance."""
    ref = make_oracle("mpc").query(standing(ROBOT, 1.25), "flip", {"direction": "back", "h": 1.25}, horizon=None)
    found = {}
    for start in STARTS:
        sol = nearest_feasible(ref, ROBOT, weights=(0.0, 0.0, 1.0), starts=(start,))
        assert sol.success and sol.start == start, (start, sol.status)
        found[start] = sol.epsilon
    assert max(found.values()) - min(found.values()) <= 0.02 * max(found.values()) + 1e-4, found
    with pytest.raises(ValueError, match="starts"):
        nearest_feasible(ref, ROBOT, starts=("nowhere",))


def test_the_nearest_feasible_trajectory_satisfies_the_model():
    """MPC flip: what the estimator returns replays through the independent SRB integrator and its
    wrenches lie in the friction cone and the normal-force bounds; flight wrenches are zero."""
    oracle = make_oracle("mpc")
    ref = oracle.query(standing(ROBOT, 1.25), "flip", {"direction": "left", "h": 1.25}, horizon=None)
    sol = nearest_feasible(ref, ROBOT, weights=(0.0, 0.0, 1.0))
    assert sol.success
    assert sol.resimulation_error < 1e-3
    assert sol.resimulation_rotation_error < 1e-2
    f = sol.forces
    fz = f[..., 2]
    mg = ROBOT.mass * 9.81
    assert fz.min() >= -1e-6 * mg and fz.max() <= 4 * mg * (1 + 1e-6)
    assert (np.hypot(f[..., 0], f[..., 1]) <= 0.5 * fz + 1e-6 * mg).all()
    flight = ~ref.contact[: ref.horizon]
    assert np.abs(f[flight]).max(initial=0.0) == 0.0
    assert sol.epsilon == pytest.approx(sol.distances.max())
    # the distance is the weighted one, computed independently
    assert np.allclose(sol.distances, np.abs(sol.position[:, 2] - ref.position[:, 2]), atol=1e-9)


def test_mpc_reference_is_closer_to_feasible_than_linear_interpolation():
    """With the paper's setup (its flip schedule, straight segments through the apex, and its MPC: 4-step
    input blocks, a normal force of 4 m·g, the ε̂ model's own); the clearance schedule's Ξ_li flies the
    ballistic arc itself and is far closer to feasible in flight."""
    from ogmp.oracles.plan import ModeTiming

    state = standing(ROBOT, 1.0)
    eps = {}
    paper_mpc = {"input_block": 4, "f_max": 4.0 * ROBOT.mass * 9.81}
    for name in ("li", "mpc"):
        oracle = make_oracle(name, timing=ModeTiming(flip_schedule="fixed"), **(paper_mpc if name == "mpc" else {}))
        ref = oracle.query(state, "flip", {"direction": "front", "h": 1.0}, horizon=None)
        eps[name] = nearest_feasible(ref, ROBOT, weights=(0.0, 0.0, 1.0)).epsilon
    assert eps["mpc"] < 0.3 * eps["li"]  # measured 0.029 against 0.124 m


def test_weighted_distance_matches_a_hand_computation():
    rng = np.random.default_rng(3)
    p, p_ref = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q_ref = rng.normal(size=(5, 4))
    q_ref /= np.linalg.norm(q_ref, axis=1, keepdims=True)
    w = np.array([1.0, 0.0, 2.0])
    d = weighted_distance(p, p_ref, w, q, q_ref, orientation_weight=0.3)
    for k in range(5):
        R_rel = quat_to_matrix(q_ref[k]).T @ quat_to_matrix(q[k])
        angle = math.acos(np.clip((np.trace(R_rel) - 1) / 2, -1, 1))
        hand = math.sqrt(np.sum(w * (p[k] - p_ref[k]) ** 2) + 0.3 * angle**2)
        assert d[k] == pytest.approx(hand, rel=1e-7)
    with pytest.raises(ValueError, match="weights"):
        weighted_distance(p, p_ref, (1.0, -1.0, 0.0))


class NaNOracle(ShiftedHopOracle):
    def _solve(self, plan: ModePlan) -> Reference:
        ref = super()._solve(plan)
        ref.position[5, 2] = np.nan
        return ref


class FlatPositionOracle(ShiftedHopOracle):
    def _solve(self, plan: ModePlan) -> Reference:
        ref = super()._solve(plan)
        ref.position = ref.position[:, :2]
        return ref


@pytest.mark.parametrize(("cls", "message"), [(NaNOracle, "position is not finite"), (FlatPositionOracle, "shape")])
def test_a_broken_oracle_gets_an_error_naming_it(cls, message):
    with pytest.raises(ValueError, match=rf"oracle '{cls.__name__}'.*{message}"):
        estimate_epsilon(cls(), "dive", cases=[hop_case(ROBOT)])


def test_an_oracle_that_raises_is_named():
    class Broken(ShiftedHopOracle):
        def _solve(self, plan):
            raise RuntimeError("solver exploded")

    with pytest.raises(ValueError, match=r"oracle 'Broken'.*solver exploded"):
        estimate_epsilon(Broken(), "dive", cases=[hop_case(ROBOT)])


def test_check_reference_rejects_a_non_reference_and_a_wrong_horizon():
    ref = make_oracle("li").query(standing(ROBOT), "settle", {"v": 0.0}, horizon=10)
    assert check_reference(ref, "li", 10) is ref
    with pytest.raises(ValueError, match=r"oracle 'li'.*expected horizon"):
        check_reference(ref, "li", 12)
    with pytest.raises(ValueError, match=r"oracle 'x'.*expected a Reference"):
        check_reference({"t": []}, "x")
    assert oracle_name(make_oracle("prev")) == "prev"


def test_nonconvergence_warns_and_reports_the_last_iterate():
    ref = make_oracle("li").query(standing(ROBOT, 1.5), "flip", {"direction": "back", "h": 1.5}, horizon=None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = nearest_feasible(ref, ROBOT, weights=(0.0, 0.0, 1.0), max_iter=3)
    assert not sol.success
    assert any("did not converge" in str(w.message) for w in caught)
    assert np.isfinite(sol.epsilon)
