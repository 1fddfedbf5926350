"""Ξ_mpc: constrained MPC tracking Ξ_li on the SRB model, one QP per query.

Decision variables: a wrench ``w_{b,i} = [f_i (3) N world, τ̄'_i (3) N·m phase frame]`` per foot ``i``
and input block ``b`` (``input_block`` consecutive control steps share one wrench; 1 = a wrench per
step). The wrench acts at the steps of its block where the foot is in contact and is zero elsewhere,
so every flight is ballistic by construction. The state is condensed out (``x = x_free + Γ z``
through the exact-ZOH phase-frame model), leaving a dense QP::

    min  Σ_k ‖x_k − x_li,k‖²_Q + Σ_{k,i in contact} ‖w − ū_k,i‖²_R
    s.t. per stance foot and step, with r_i from the CoM (interval midpoint) to the planned foot point:
         |f_t1|, |f_t2| ≤ μ f_z   (friction pyramid, heading-aligned axes)
         0 ≤ f_z ≤ f_max (the legs' actuator-derived bound at the planned extension)
         τ_i = R̄ τ̄'_i − r_i × f_i in the foot frame: |τ_x| ≤ w f_z (a line foot of half-width w
         carries almost no moment about its own axis), −l_toe f_z ≤ τ_y ≤ l_heel f_z,
         |τ_z| ≤ μ (l/2) f_z

The moment ``r_i × f_i`` is bilinear in the CoM (which depends on the forces) and the force. Each
query therefore runs a few Gauss-Newton SQP iterations: the moment rows are linearised about a CoM
path and forces (first Ξ_li's CoM with gravity-compensating forces, then each solution), the CoM's
dependence on the wrenches entering those rows exactly through the condensed dynamics. Feet are
placed where the first solution touches down. At convergence the reported foot moments, computed
with the solution's own moment arms, satisfy the line-foot limits; the rotation is consistent with
the wrenches by construction.

``Γ``, the Hessian and the constraint pattern depend only on the contact pattern and are cached
per pattern; a query computes the linear term and the constraint values. The QP goes to DAQP
(default: a dual active-set method, exact and the fastest on these small dense QPs, warm-started),
a persistent warm-started OSQP, any :mod:`qpsolvers` backend by name, or CasADi's ``conic``.
A failed solve degrades with an :class:`~ogmp.oracles.OracleWarning`: the solver's last finite
iterate if it has one, else gravity compensation.
"""

from __future__ import annotations

import warnings
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cholesky, solve_triangular

from ogmp.models.limits import ForceProfile, force_profile
from ogmp.models.robot import RobotModel
from ogmp.oracles import kernels
from ogmp.oracles.base import Oracle, OracleWarning, Reference
from ogmp.oracles.plan import ModePlan
from ogmp.oracles.qp_backends import INF, make_qp_backend
from ogmp.oracles.srb_common import (
    _as_weight,
    midpoints,
    phase_frame_demand,
    srb_reference,
    start_state,
    to_world_trajectory,
)
from ogmp.rotations import cross

Array = NDArray[np.float64]

__all__ = ["DEFAULT_MODE_WEIGHTS", "MPCOracle"]


def _slack_weight(name: str, value: Any) -> float:
    if not (isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a positive weight per N², got {value!r}")
    return float(value)


DEFAULT_MPC_Q = (200.0, 200.0, 200.0, 1000.0, 1000.0, 2000.0, 2.0, 2.0, 2.0, 20.0, 20.0, 20.0)
DEFAULT_MPC_R = (1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3)
DEFAULT_FORCE_SLACK_WEIGHT = 1e-4  # per N² of normal force over the legs' bound
#: the parkour hops' weights (pace, jump, leap): position and velocity weights 8× the defaults and the force
#: slack 100× dearer. Chained over 50 seeded training tracks (``examples/reference_clearance.py``) the
#: default weights left 1.15 % of the samples with a body touching a block or the ground (13 flight
#: samples), these 0.12 % (1); a flip with them over-rotates by 0.2-0.5 rad, so flips and settles keep Q.
HOP_MODES = ("pace", "jump", "leap")
HOP_Q_SCALE = np.array([1.0, 1.0, 1.0, 8.0, 8.0, 8.0, 1.0, 1.0, 1.0, 8.0, 8.0, 8.0])
HOP_SLACK_SCALE = 100.0
HOP_MODE_WEIGHTS = {
    "Q": tuple(HOP_Q_SCALE * DEFAULT_MPC_Q),
    "force_slack_weight": HOP_SLACK_SCALE * DEFAULT_FORCE_SLACK_WEIGHT,
}
#: what ``mode_weights=None`` gives with the default ``Q`` and ``force_slack_weight`` (with others, the
#: hops' weights are theirs scaled the same way)
DEFAULT_MODE_WEIGHTS = {mode: HOP_MODE_WEIGHTS for mode in HOP_MODES}
FORCE_ROWS = 5  # friction pyramid (4), normal force bounds (1)
MOMENT_ROWS = 6  # |τ_x|, τ_y, |τ_z| limits in the foot frame


@dataclass
class _Structure:
    """Everything that depends only on the contact pattern (cached per pattern)."""

    n: int
    n_blocks: int
    block_of: NDArray[np.int64]  # (n,) block of each step
    count: Array  # (n_blocks, n_feet) contact steps per block and foot
    used: NDArray[np.bool_]  # (n_blocks, n_feet) wrenches that act at all (the QP's variables)
    pairs: tuple[NDArray[np.int64], NDArray[np.int64]]  # (step, foot) of every stance foot
    var_of_pair: NDArray[np.int64]  # (p,) first variable index of each pair's wrench
    gamma: Array  # (n*12, nz) states 1..n per variable
    com_mid: Array  # (n, 3, nz) interval-midpoint CoM per variable
    com_mid_w: Array  # (n, 3, nz) the same per whitened variable
    W: Array  # (nz, nz) whitening z = W y, upper triangular, H = W⁻ᵀ W⁻¹
    W_blocks: Array  # (n_used, 6, nz) rows of W per wrench
    W_pairs: Array  # (p, 6, nz) rows of W of each stance (step, foot)'s wrench
    H: Array  # (nz, nz)
    pattern: NDArray[np.bool_]  # (n_rows, nz) structural non-zeros of the constraint matrix
    key: Any

    @property
    def nz(self) -> int:
        return int(self.used.sum()) * 6

    @property
    def n_rows(self) -> int:
        return self.pattern.shape[0]


class MPCOracle(Oracle):
    """Ξ_mpc: constrained MPC tracking Ξ_li with friction, force and line-foot moment limits.

    Parameters
    ----------
    robot, dt, horizon, strict, timing
        See :class:`~ogmp.oracles.base.Oracle`.
    solver : str
        ``"daqp"`` (default, warm-started), ``"osqp"`` (persistent, warm-started), ``"casadi"`` /
        ``"casadi:<plugin>"``, or a :mod:`qpsolvers` solver name (``"proxqp"``, ``"piqp"``, ``"clarabel"``, ...).
    solver_settings : dict, optional
        Passed to the backend.
    Q : 12 weights over ``[θ' (rad), p (m), ω' (rad/s), v (m/s)]``.
    mode_weights : mapping, optional
        Per mode name, ``{"Q": 12 weights, "force_slack_weight": w}`` (either key) in place of ``Q`` and
        ``force_slack_weight`` for that mode's queries. Default: the parkour hops (pace, jump, leap) with
        ``Q``'s position and velocity weights × 8 and ``force_slack_weight`` × 100
        (:data:`DEFAULT_MODE_WEIGHTS` with the default weights); ``{}`` the same weights for every mode.
    R : 6 weights over one foot's wrench ``[f (N), τ̄' (N·m)]``, about gravity compensation.
    mu : float
        Friction coefficient of the pyramid.
    f_max : float, optional
        Normal force limit per foot [N]; default the legs' own, derived from the robot file's actuator
        limits through the leg Jacobian at the extension the demand plans for each stance step
        (:func:`~ogmp.models.limits.force_profile`: 266 N at the packaged biped's standing crouch,
        more as the legs extend).
    input_block : int
        Control steps sharing one wrench (move blocking); 1 gives a wrench per step.
    iterations : int
        Most QP solves per query (Gauss-Newton SQP on the moment arms, see the module docstring); on
        the packaged biped's training domain the SQP reaches ``moment_tol`` in 2-6.
    moment_tol : float
        The SQP stops once the foot moments, taken with the solution's own moment arms, exceed the
        line-foot limits by at most this much [N·m]; ``info["moment_excess"]`` reports the final value,
        and a query that ends above it (out of iterations) warns with an ``OracleWarning``.
    """

    name = "mpc"

    def __init__(
        self,
        robot: RobotModel | None = None,
        *,
        solver: str = "daqp",
        solver_settings: dict[str, Any] | None = None,
        Q: Sequence[float] = DEFAULT_MPC_Q,
        R: Sequence[float] = DEFAULT_MPC_R,
        mu: float = 0.5,
        f_max: float | None = None,
        input_block: int = 1,
        iterations: int = 10,
        moment_tol: float = 0.1,
        cache_size: int = 64,
        force_slack_weight: float = DEFAULT_FORCE_SLACK_WEIGHT,
        mode_weights: Mapping[str, Mapping[str, Any]] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(robot, **kwargs)
        self.force_slack_weight = _slack_weight("force_slack_weight", force_slack_weight)
        self.Q = _as_weight("Q", Q, 12)
        self.mode_weights: dict[str, tuple[Array, float]] = {}
        if mode_weights is None:  # the hops track tighter than the given weights
            hop = {"Q": HOP_Q_SCALE * self.Q, "force_slack_weight": HOP_SLACK_SCALE * self.force_slack_weight}
            mode_weights = dict.fromkeys(HOP_MODES, hop)
        for mode, weights in mode_weights.items():
            if not isinstance(weights, Mapping) or not set(weights) <= {"Q", "force_slack_weight"}:
                raise ValueError(
                    f"mode_weights[{mode!r}]: expected a mapping with keys 'Q' and/or 'force_slack_weight', "
                    f"got {weights!r}"
                )
            self.mode_weights[str(mode)] = (
                _as_weight(f"mode_weights[{mode!r}]['Q']", weights.get("Q", self.Q), 12),
                _slack_weight(f"mode_weights[{mode!r}]['force_slack_weight']",
                              weights.get("force_slack_weight", self.force_slack_weight)),
            )  # fmt: skip
        self.R = _as_weight("R", R, 6, positive=True)
        if not (np.isfinite(mu) and mu > 0):
            raise ValueError(f"mu: must be a positive friction coefficient, got {mu!r}")
        if f_max is None:  # the legs' own bound at the planned extension
            self.f_max: float | None = None
            self.force_profile: ForceProfile | None = force_profile(self.robot)
        else:
            self.f_max, self.force_profile = float(f_max), None
            if not (np.isfinite(self.f_max) and self.f_max > 0):
                raise ValueError(f"f_max: must be a positive force in N, got {f_max!r}")
        if not (isinstance(input_block, int) and input_block >= 1):
            raise ValueError(f"input_block: must be a positive integer number of steps, got {input_block!r}")
        if not (isinstance(iterations, int) and iterations >= 1):
            raise ValueError(f"iterations: must be a positive integer, got {iterations!r}")
        self.iterations = iterations
        if not (np.isfinite(moment_tol) and moment_tol >= 0):
            raise ValueError(f"moment_tol: must be a non-negative moment in N·m, got {moment_tol!r}")
        self.moment_tol = float(moment_tol)
        self.mu = float(mu)
        self.input_block = input_block
        self.solver_name = solver
        self.backend = make_qp_backend(solver, **(solver_settings or {}))
        self.whiten = bool(self.backend.dense)
        model = self.srb.discretize(self.dt, n_feet=1)
        self.A, self.B1, self.d = model.A, model.B, model.d
        self.n_feet = len(self.robot.foot_names)
        self.l_toe = self.l_heel = float(self.robot.foot_half_length)
        self.mu_torsion = self.mu * self.l_toe / 2.0
        self._cache: OrderedDict[Any, _Structure] = OrderedDict()
        self._cache_size = cache_size
        self.w_half = float(self.robot.foot_half_width)
        self._limits = np.array([self.mu, np.nan, self.w_half, self.l_heel, self.l_toe, self.mu_torsion])
        self._eyes: dict[int, Array] = {}
        self._A_pow: list[Array] = [np.eye(12)]
        self._drift: list[Array] = [np.zeros(12)]

    # ------------------------------------------------------------------ helpers
    def _weights(self, plan: ModePlan) -> tuple[Array, float, str | None]:
        """The state weights and force-slack weight of ``plan``'s mode, and the mode's name if it has its own."""
        mode = plan.mode.mode
        if mode in self.mode_weights:
            return (*self.mode_weights[mode], mode)
        return self.Q, self.force_slack_weight, None

    def _moment_excess(self, S: _Structure, yaw: float, forces: Array, moments: Array) -> float:
        """Largest excess [N·m] of the stance feet's moments over the line-foot limits."""
        steps, fidx = S.pairs
        cy, sy = np.cos(yaw), np.sin(yaw)
        Rh = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        tau = moments[steps, fidx] @ Rh  # foot-frame components (Rhᵀ τ)
        fz = forces[steps, fidx, 2]
        excess = np.abs(tau) - fz[:, None] * np.array([self.w_half, self.l_toe, self.mu_torsion])
        return float(max(0.0, excess.max(initial=0.0)))

    def _identity(self, nz: int) -> Array:
        eye = self._eyes.get(nz)
        if eye is None:
            eye = self._eyes[nz] = np.eye(nz)
        return eye

    def _powers(self, n: int) -> tuple[Array, Array]:
        while len(self._A_pow) <= n:
            self._drift.append(self.A @ self._drift[-1] + self.d)
            self._A_pow.append(self.A @ self._A_pow[-1])
        return np.asarray(self._A_pow[: n + 1]), np.asarray(self._drift[: n + 1])

    def _structure(self, plan: ModePlan) -> _Structure:
        n, nf = plan.n, self.n_feet
        contact = plan.contact[:n]
        Q, _, own = self._weights(plan)
        key = (n, self.input_block, contact.tobytes(), own)
        cached = self._cache.get(key)
        if cached is not None:
            self._cache.move_to_end(key)
            return cached
        nb = -(-n // self.input_block)
        block_of = np.arange(n) // self.input_block
        mask = np.zeros((n, nb, nf))
        mask[np.arange(n), block_of, :] = contact
        count = mask.sum(axis=0)
        used = count > 0
        nz = int(used.sum()) * 6
        A_pow, _ = self._powers(n)
        AB = A_pow[:n] @ self.B1  # (n, 12, 6): A^l B
        lag = np.arange(n)[:, None] - np.arange(n)[None, :]  # state j+1 from the input of step k
        T = AB[np.clip(lag, 0, n - 1)] * (lag >= 0)[:, :, None, None]  # (n, n, 12, 6)
        gamma = np.einsum("jkxu,kbi->jxbiu", T, mask).reshape(n * 12, nb, nf, 6)[:, used].reshape(n * 12, -1)
        com = gamma.reshape(n, 12, nz)[:, 3:6, :]
        com_mid = 0.5 * com
        com_mid[1:] += 0.5 * com[:-1]
        Qv = np.tile(Q, n)
        H = gamma.T @ (Qv[:, None] * gamma) + np.diag((count[used][:, None] * self.R).ravel())
        H = 0.5 * (H + H.T)
        # for dense solvers, whitening z = W y with H = W⁻ᵀ W⁻¹ (W = R⁻¹ of the Cholesky factor
        # H = RᵀR): the QP in y has the identity Hessian (a least-distance problem), so no solver
        # factorises H per query, and the rows map through W cheaply as their structure is known here.
        # Sparse solvers keep z (W = I): whitening would make every constraint row dense.
        W = solve_triangular(cholesky(H), np.eye(nz), lower=False) if self.whiten else np.eye(nz)
        com_mid_w = com_mid @ W  # (n, 3, nz)
        # constraint pattern: 5 force rows per wrench (friction pyramid, normal force), 6 moment rows
        # per stance (step, foot) on its block's wrench and on every wrench that moves the CoM
        # before that step (the Gauss-Newton term of the moment arm)
        n_used = int(used.sum())
        var_of = np.full((nb, nf), -1)
        var_of[used] = np.arange(n_used) * 6
        steps, feet = np.nonzero(contact)
        var_of_pair = var_of[block_of[steps], feet]
        force_pattern = np.zeros((n_used, FORCE_ROWS, nz), dtype=bool)
        force_pattern[np.arange(n_used)[:, None], :, (np.arange(n_used) * 6)[:, None] + np.arange(3)] = True
        moment_pattern = np.zeros((len(steps), MOMENT_ROWS, nz), dtype=bool)
        moment_pattern[np.arange(len(steps))[:, None], :, var_of_pair[:, None] + np.arange(6)] = True
        moment_pattern |= (np.abs(com_mid[steps]).max(axis=1) > 0)[:, None, :]
        pattern = np.vstack([force_pattern.reshape(-1, nz), moment_pattern.reshape(-1, nz)])
        if self.whiten:
            pattern = (pattern.astype(float) @ (np.abs(W) > 0)) > 0  # the rows' support after whitening
        structure = _Structure(
            n=n,
            n_blocks=nb,
            block_of=block_of,
            count=count,
            used=used,
            pairs=(steps, feet),
            var_of_pair=var_of_pair,
            gamma=gamma,
            com_mid=com_mid,
            com_mid_w=com_mid_w,
            W=W,
            W_blocks=W.reshape(n_used, 6, nz),
            W_pairs=W.reshape(n_used, 6, nz)[var_of_pair // 6],
            H=H,
            pattern=pattern,
            key=key,
        )
        self._cache[key] = structure
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return structure

    def normal_limits(self, plan: ModePlan) -> Array:
        """The normal force limit [N] of every stance (step, foot) ``(n, n_feet)``: ``f_max`` if given, else
        the robot's :func:`~ogmp.models.limits.force_profile` at the leg extension the demand plans (its CoM
        height above the planned foot point, over the nominal one)."""
        n = plan.n
        if self.force_profile is None:
            return np.full((n, self.n_feet), float(self.f_max))
        com_z = midpoints(plan.com[: n + 1, 2])
        offset = com_z[:, None] - plan.foot_positions[:n, :, 2] - float(self.robot.nominal_com_height)
        return self.force_profile.per_foot(offset)

    def _constraints(
        self,
        S: _Structure,
        yaw: float,
        R_bar: Array,
        feet: Array,
        c_bar: Array,
        f_bar: Array,
        c_free: Array,
        f_max: Array,
    ) -> tuple[Array, Array, Array]:
        """Constraint matrix (in the whitened variables ``y``, ``z = W y``) and bounds, the moment rows
        linearised about the CoM midpoints ``c_bar (n, 3)`` and foot forces ``f_bar (n, n_feet, 3)``;
        ``c_free (n, 3)`` is the midpoint CoM with no wrench (so that ``c_mid = c_free + com_mid @ z``)."""
        steps, fidx = S.pairs
        return kernels.mpc_constraints(
            yaw, R_bar, feet, c_bar, f_bar, c_free, steps, fidx, S.com_mid_w, S.W_blocks, S.W_pairs,
            self._limits, INF, f_max,
        )  # fmt: skip

    def _keep_out_rows(self, S: _Structure, plan: ModePlan, x_free: Array) -> tuple | None:
        """The plan's clearance half-spaces as QP rows ``normal · com_k ≥ bound`` in the (whitened)
        variables: ``(A, lo, hi, key, pattern)``, or None without any."""
        if plan.keep_out is None or len(plan.keep_out[0]) == 0:
            return None
        steps, normals, bounds = plan.keep_out
        com = S.gamma.reshape(S.n, 12, S.nz)[steps - 1, 3:6, :]  # (r, 3, nz): states 1..n
        rows = np.einsum("ri,riz->rz", normals, com) @ S.W
        lo = bounds - np.einsum("ri,ri->r", normals, x_free[steps - 1, 3:6])
        pattern = (np.abs(com).max(axis=1) > 0).astype(float) @ (np.abs(S.W) > 0) > 0
        return rows, lo, np.full(len(steps), INF), steps.tobytes(), pattern

    def _leg_rows(self, S: _Structure, plan: ModePlan, x_free: Array) -> tuple | None:
        """The legs' reach as QP rows: at every stance sample after the plan's first (the start's, or the
        touchdown that ends a flight from an airborne start, which no wrench reaches), the CoM's height
        above the planned foot points at most the straightest leg of the force profile, so that the MPC
        cannot buy a softer landing with legs longer than the robot's (no lower limit: a fall the legs
        cannot stop within the force bound sinks rather than makes the QP infeasible).
        ``(A, lo, hi, key, pattern)`` or None."""
        if self.force_profile is None:
            return None
        n = S.n
        stance = plan.contact[: n + 1].any(axis=1)
        first_stance = int(np.argmax(stance)) if stance.any() else n + 1  # before it: a flight from the query
        steps = np.array([k for k in range(max(1, first_stance + 1), n + 1) if stance[k]], dtype=np.int64)
        if len(steps) == 0:
            return None
        z_nom = float(self.robot.nominal_com_height)
        feet_z = plan.foot_positions[steps, :, 2].max(axis=1)
        com_z = S.gamma.reshape(n, 12, S.nz)[steps - 1, 5, :]  # (r, nz)
        rows = com_z @ S.W
        free = x_free[steps - 1, 5]
        lo = np.full(len(steps), -INF)
        hi = feet_z + z_nom + float(self.force_profile.offsets.max()) - free
        pattern = (np.abs(com_z) > 0).astype(float) @ (np.abs(S.W) > 0) > 0
        return rows, lo, hi, ("legs", steps.tobytes()), pattern

    # ------------------------------------------------------------------- solve
    def _solve(self, plan: ModePlan) -> Reference:
        if not plan.contact[: plan.n].any():  # airborne through the whole horizon: no wrench, a ballistic flight
            A_pow, drift = self._powers(plan.n)
            X = A_pow @ start_state(plan) + drift  # (n+1, 12): A⁰ = I, no drift at step 0
            return srb_reference(plan, self.name, X, np.zeros((plan.n, 6)), info={"solver": None, "ballistic": True})
        S = self._structure(plan)
        n, nf = plan.n, self.n_feet
        x0 = start_state(plan)
        X_ref = phase_frame_demand(plan)
        A_pow, drift = self._powers(n)
        x_free = A_pow[1:] @ x0 + drift[1:]  # (n, 12) states 1..n with no wrench
        c_free = midpoints(np.vstack([x0[3:6], x_free[:, 3:6]]))
        contact = plan.contact[:n].astype(float)
        n_c = contact.sum(axis=1, keepdims=True)
        fz_bar = np.divide(self.srb.mass * self.srb.gravity * contact, n_c, out=np.zeros_like(contact), where=n_c > 0)
        # Σ_{k in b} c_ki ū_ki: the gravity share (only f_z is non-zero) for the input cost
        u_ref = np.zeros((S.n_blocks, nf, 6))
        np.add.at(u_ref[:, :, 2], S.block_of, fz_bar)
        u_ref = u_ref[S.used]
        Q, slack_weight, _ = self._weights(plan)
        q = S.gamma.T @ ((x_free - X_ref[1 : n + 1]).ravel() * np.tile(Q, n)) - (u_ref * self.R).ravel()
        q_w = S.W.T @ q  # the linear term in the whitened variables
        # linearisation point: Ξ_li's CoM and gravity-compensating forces, then each solution in turn
        feet = plan.foot_positions[: n + 1].copy()
        c_bar = midpoints(plan.com[: n + 1])
        f_bar = np.zeros((n, nf, 3))
        f_bar[:, :, 2] = fz_bar
        touchdowns = [(k0, k1) for k0, k1, stance in plan.segments() if stance and k0 > 0]
        info: dict[str, Any] = {"solver": self.backend.name, "iterations": []}
        extra = self._keep_out_rows(S, plan, x_free)
        # the normal force limit of each used wrench: the least over the contact steps its block spans
        limits = self.normal_limits(plan)
        per_block = np.full((S.n_blocks, nf), np.inf)
        np.minimum.at(per_block, S.block_of, np.where(contact > 0, limits, np.inf))
        f_max = np.ascontiguousarray(per_block[S.used])
        rows = [r for r in (extra, self._leg_rows(S, plan, x_free)) if r is not None]
        # a slack on every normal-force limit (weighed by force_slack_weight per N²), so that where no
        # trajectory within the legs' reach keeps to the legs' force (a fall too high to stop within
        # the stroke) the QP asks for the least excess rather than failing; scaled to unit weight
        n_used = int(S.used.sum())
        soft = self.force_profile is not None
        n_s = n_used if soft else 0
        slack_scale = 1.0 / np.sqrt(slack_weight)
        key = (S.key, *(r[3] for r in rows), n_s)
        pattern = np.vstack([S.pattern, *(r[4] for r in rows)])
        if soft:
            slack_pattern = np.zeros((len(pattern), n_s), dtype=bool)
            slack_pattern[5 * np.arange(n_used) + 4, np.arange(n_used)] = True
            pattern = np.block([[pattern, slack_pattern], [np.zeros((n_s, S.nz), dtype=bool), np.eye(n_s, dtype=bool)]])
            q_ext = np.concatenate([q_w, np.zeros(n_s)])
        else:
            q_ext = q_w
        if self.whiten:
            hessian = self._identity(S.nz + n_s)
        elif soft:
            hessian = np.block([[S.H, np.zeros((S.nz, n_s))], [np.zeros((n_s, S.nz)), np.eye(n_s)]])
        else:
            hessian = S.H
        # the full constraint matrix, allocated once per query: the MPC's rows, the extra rows, and with soft
        # force limits a slack column per normal-force row (f_z − s ≤ f_max) and the rows s ≥ 0
        n_extra = sum(len(r[1]) for r in rows)
        n_base = 5 * n_used + 6 * len(S.pairs[0])
        A_full = np.zeros((n_base + n_extra + n_s, S.nz + n_s))
        lo_full, hi_full = np.empty(len(A_full)), np.empty(len(A_full))
        row = n_base
        for r in rows:
            A_full[row : row + len(r[1]), : S.nz] = r[0]
            lo_full[row : row + len(r[1])], hi_full[row : row + len(r[1])] = r[1], r[2]
            row += len(r[1])
        if soft:
            A_full[5 * np.arange(n_used) + 4, S.nz + np.arange(n_used)] = -slack_scale
            A_full[row:, S.nz :] = np.eye(n_s)
            lo_full[row:], hi_full[row:] = 0.0, INF
        for it in range(self.iterations):
            A_mpc, lo_mpc, hi_mpc = self._constraints(S, plan.yaw, plan.R_bar, feet, c_bar, f_bar, c_free, f_max)
            A_full[:n_base, : S.nz] = A_mpc
            lo_full[:n_base], hi_full[:n_base] = lo_mpc, hi_mpc
            A, lo, hi = A_full, lo_full, hi_full
            result = self.backend.solve(key, hessian, q_ext, A, lo, hi, pattern, slot=it)
            info["solver_status"] = result.status
            info["iterations"].append(result.iterations)
            if result.x is not None and soft:
                info["force_excess"] = float(np.max(result.x[S.nz :], initial=0.0) * slack_scale)
            z = None if result.x is None else S.W @ result.x[: S.nz]
            if z is not None and not np.all(np.isfinite(z)):
                z = None
            failed = not result.ok or z is None  # a "solved" status with no finite solution is a failure too
            if failed:
                fallback = "last iterate" if z is not None else "gravity compensation"
                warnings.warn(
                    f"MPCOracle: QP solver {self.backend.name!r} failed ({result.status}) for mode "
                    f"{plan.mode.mode!r}; using its {fallback}",
                    OracleWarning,
                    stacklevel=3,
                )
                info["fallback"] = fallback
                if z is None:
                    z = (u_ref / S.count[S.used][:, None]).ravel()
            per_block = np.zeros((S.n_blocks, nf, 6))
            per_block[S.used] = z.reshape(-1, 6)
            w = per_block[S.block_of] * contact[:, :, None]  # (n, nf, 6), zero off contact
            x = np.vstack([x0, x_free + (S.gamma @ z).reshape(n, 12)])
            c_new, forces = midpoints(x[:, 3:6]), w[:, :, :3]
            # the foot moments with this solution's own moment arms, and how far they leave the limits
            moments = w[:, :, 3:] @ plan.R_bar.T - cross(feet[:n] - c_new[:, None, :], forces)
            excess = self._moment_excess(S, plan.yaw, forces, moments)
            info["moment_excess"] = excess
            if excess <= self.moment_tol or failed or it + 1 == self.iterations:
                break
            c_bar, f_bar = c_new, forces
            if it == 0:  # place the feet where the first solution touches down, then keep them
                for k0, k1 in touchdowns:
                    moved = x[k0, 3:5] - plan.com[k0, :2]
                    feet[k0 : k1 + 1, :, :2] = plan.foot_positions[k0 : k1 + 1, :, :2] + moved
        if info["moment_excess"] > self.moment_tol and "fallback" not in info:
            warnings.warn(
                f"MPCOracle: the foot moments of mode {plan.mode.mode!r} exceed the line-foot limits by "
                f"{info['moment_excess']:.3g} N·m after {len(info['iterations'])} SQP iteration(s) "
                f"(moment_tol {self.moment_tol:g}); raise iterations to tighten them",
                OracleWarning,
                stacklevel=3,
            )
        com, vel, rotvec, omega = to_world_trajectory(plan, x)
        return plan.make_reference(self.name, com, vel, rotvec, omega, forces, moments, info=info, foot_positions=feet)
