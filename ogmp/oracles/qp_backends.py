"""QP solver backends for :class:`~ogmp.oracles.MPCOracle`, one class each behind :func:`make_qp_backend`.

Every backend solves ``min ½ zᵀHz + qᵀz  s.t.  l ≤ A z ≤ u`` (``A`` dense, with its structural
non-zeros given as a boolean ``pattern``) and keeps what it can between queries:

* ``"daqp"`` (default): DAQP's dual active-set solver called directly, warm-started with the previous
  primal and dual solution of the same structure. The MPC's QPs are small and dense, where an
  active-set method is both the fastest and exact (see ``benchmarks/oracles.py``).
* ``"osqp"``: one persistent ``osqp.OSQP`` object per problem structure; later queries only
  ``update`` the matrix values and vectors and warm-start from the previous solution.
* ``"casadi"`` or ``"casadi:<plugin>"`` (default plugin qpoases): a ``casadi.conic`` built once per
  structure and called with new numbers.
* any other name: a :mod:`qpsolvers` solver (``"daqp"``, ``"proxqp"``, ``"piqp"``, ``"clarabel"``, ...),
  a new solve per query (qpsolvers has no persistent interface).

A result carries ``ok`` (solved to tolerance) and a status string; the oracle decides how to degrade.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = ["QPResult", "make_qp_backend"]

INF = 1e20
DAQP_INF = 1e30


@dataclass
class QPResult:
    x: Array | None
    ok: bool
    status: str
    iterations: int = -1


class QPBackend:
    name = "qp"
    #: a dense solver: it factorises the Hessian itself, so the MPC hands it an identity Hessian
    dense = False

    def solve(
        self,
        key: Any,
        H: Array,
        q: Array,
        A: Array,
        l: Array,
        u: Array,
        pattern: NDArray[np.bool_],
        slot: int = 0,
    ) -> QPResult:
        """Solve one QP; ``key`` identifies ``pattern`` (the non-zeros of ``A``) and the fixed ``H``.

        ``slot`` names a warm-start slot within ``key``: the MPC passes its SQP iteration, so that each
        iteration starts from the same iteration of the previous query (the closest problem), or from
        the latest solution of ``key`` when its slot is still empty. Backends without warm starts ignore it.
        """
        raise NotImplementedError


def _csc(A: Array, pattern: NDArray[np.bool_]) -> sp.csc_matrix:
    """``A`` as CSC keeping exactly the entries of ``pattern`` (explicit zeros included)."""
    cols_nnz = pattern.sum(axis=0)
    indptr = np.concatenate([[0], np.cumsum(cols_nnz)]).astype(np.int32)
    indices = np.nonzero(pattern.T)[1].astype(np.int32)
    return sp.csc_matrix((A.T[pattern.T], indices, indptr), shape=A.shape)


class DAQPBackend(QPBackend):
    """DAQP (dual active set) on the dense problem, warm-started per structure ``key``."""

    name = "daqp"
    dense = True

    def __init__(self, **settings: Any) -> None:
        import daqp

        self._daqp = daqp
        self.settings = settings
        self._start: dict[Any, tuple[Array, Array]] = {}

    def solve(self, key, H, q, A, l, u, pattern, slot=0):
        sense = np.where((l == u), 5, 0).astype(np.int32)  # 5: equality constraint
        lo = np.where(l <= -INF, -DAQP_INF, l)  # DAQP reads ±1e30 as "no bound"
        hi = np.where(u >= INF, DAQP_INF, u)
        start = self._start.get((key, slot), self._start.get((key, None)))
        kwargs = dict(self.settings)
        if start is not None and len(start[1]) == len(lo):
            kwargs.update(primal_start=start[0], dual_start=start[1])
        try:
            x, _, exitflag, info = self._daqp.solve(H, q, A, hi, lo, sense, **kwargs)
            if exitflag < 1 and "dual_start" in kwargs:  # a stale working set: solve cold
                kwargs.pop("primal_start")
                kwargs.pop("dual_start")
                x, _, exitflag, info = self._daqp.solve(H, q, A, hi, lo, sense, **kwargs)
        except Exception as exc:  # a backend error is a failed solve, not a crash
            return QPResult(x=None, ok=False, status=f"error: {exc}")
        ok = exitflag >= 1
        x = np.asarray(x)
        if ok and np.all(np.isfinite(x)):
            self._start[(key, slot)] = self._start[(key, None)] = (x.copy(), np.asarray(info["lam"]).copy())
        else:
            self._start.pop((key, slot), None)
        status = {
            1: "solved",
            2: "solved (soft)",
            -1: "infeasible",
            -2: "cycling",
            -3: "unbounded",
            -4: "iteration limit",
            -5: "not convex",
            -6: "initial working set overdetermined",
        }
        return QPResult(
            x=x if np.all(np.isfinite(x)) else None,
            ok=ok,
            status=status.get(exitflag, str(exitflag)),
            iterations=int(info.get("iterations", -1)),
        )


class OSQPBackend(QPBackend):
    """Persistent OSQP with value updates and warm start (one solver per sparsity ``key``)."""

    name = "osqp"

    def __init__(self, **settings: Any) -> None:
        import osqp

        self._osqp = osqp
        self.settings = {
            "verbose": False,
            "eps_abs": 1e-4,
            "eps_rel": 1e-4,
            "max_iter": 4000,
            "polishing": False,
            "warm_starting": True,
            "adaptive_rho": True,
            **settings,
        }
        self._solvers: dict[Any, Any] = {}
        self._starts: dict[Any, tuple[Array, Array]] = {}

    def solve(self, key, H, q, A, l, u, pattern, slot=0):
        A = _csc(A, pattern)
        solver = self._solvers.get(key)
        if solver is None:
            # every upper-triangular entry is kept so that the pattern never changes for this key
            rows, cols = np.triu_indices(H.shape[0])
            P = sp.csc_matrix((H[rows, cols], (rows, cols)), shape=H.shape)
            solver = self._osqp.OSQP()
            solver.setup(P=P, q=q, A=A, l=l, u=u, **self.settings)
            self._solvers[key] = solver
        else:  # H is fixed per key (it depends only on the contact pattern): update vectors and A
            solver.update(q=q, l=l, u=u, Ax=A.data)
            start = self._starts.get((key, slot))
            if start is not None:  # else OSQP starts from its own latest solution
                solver.warm_start(x=start[0], y=start[1])
        res = solver.solve(raise_error=False)
        status = str(res.info.status)
        ok = res.info.status_val == 1
        x = None if res.x is None or not np.all(np.isfinite(res.x)) else np.asarray(res.x)
        if x is not None and res.y is not None and np.all(np.isfinite(res.y)):
            self._starts[(key, slot)] = (x.copy(), np.asarray(res.y).copy())
        return QPResult(x=x, ok=ok, status=status, iterations=int(res.info.iter))


class QPSolversBackend(QPBackend):
    """Any :mod:`qpsolvers` solver by name (a fresh solve every query)."""

    def __init__(self, solver: str, **settings: Any) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ValueError(
                f"solver: {solver!r} is not an installed qpsolvers backend; available: "
                f"{sorted(qpsolvers.available_solvers)} (or 'daqp', 'osqp', 'casadi', 'casadi:<plugin>')"
            )
        self._qpsolvers = qpsolvers
        self._sparse = solver in qpsolvers.sparse_solvers and solver not in qpsolvers.dense_solvers
        self.dense = not self._sparse
        self.name = solver
        self.settings = settings

    def solve(self, key, H, q, A, l, u, pattern, slot=0):
        eq = (l == u) & (np.abs(u) < INF)
        upper = (~eq) & (u < INF)
        lower = (~eq) & (l > -INF)
        G = np.vstack([A[upper], -A[lower]])
        h = np.concatenate([u[upper], -l[lower]])
        A_eq = A[eq] if eq.any() else None
        P = H
        if self._sparse:  # a sparse-only solver: hand it CSC matrices
            P, G = sp.csc_matrix(H), sp.csc_matrix(G)
            A_eq = sp.csc_matrix(A_eq) if A_eq is not None else None
        problem = self._qpsolvers.Problem(
            P=P,
            q=q,
            G=G if G.shape[0] else None,
            h=h if G.shape[0] else None,
            A=A_eq,
            b=u[eq] if eq.any() else None,
        )
        try:
            sol = self._qpsolvers.solve_problem(problem, solver=self.name, **self.settings)
        except Exception as exc:  # a backend error is a failed solve, not a crash
            return QPResult(x=None, ok=False, status=f"error: {exc}")
        x = sol.x if sol.x is not None and np.all(np.isfinite(sol.x)) else None
        return QPResult(x=x, ok=bool(sol.found), status="solved" if sol.found else "failed")


class CasadiBackend(QPBackend):
    """``casadi.conic`` with a given plugin, built once per structure ``key``."""

    def __init__(self, plugin: str = "qpoases", **options: Any) -> None:
        import casadi

        if not casadi.has_conic(plugin):
            raise ValueError(f"solver: CasADi has no QP plugin {plugin!r}")
        self._ca = casadi
        self.plugin = plugin
        self.name = f"casadi:{plugin}"
        self.dense = plugin in ("qpoases", "daqp", "qrqp")
        defaults: dict[str, Any] = {"error_on_fail": False}
        if plugin == "qpoases":
            defaults["printLevel"] = "none"
            defaults["sparse"] = False
        elif plugin == "osqp":
            defaults["osqp"] = {"verbose": False}
        self.options = {**defaults, **options}
        self._solvers: dict[Any, Any] = {}

    def solve(self, key, H, q, A, l, u, pattern, slot=0):
        ca = self._ca
        A = _csc(A, pattern)
        a_sparsity = ca.Sparsity(A.shape[0], A.shape[1], A.indptr.tolist(), A.indices.tolist())
        solver = self._solvers.get(key)
        if solver is None:
            solver = ca.conic("mpc", self.plugin, {"h": ca.Sparsity.dense(*H.shape), "a": a_sparsity}, self.options)
            self._solvers[key] = solver
        try:
            out = solver(
                h=ca.DM(H),
                g=ca.DM(q),
                a=ca.DM(a_sparsity, A.data),
                lba=ca.DM(np.maximum(l, -INF)),
                uba=ca.DM(np.minimum(u, INF)),
            )
        except RuntimeError as exc:
            return QPResult(x=None, ok=False, status=f"error: {exc}")
        stats = solver.stats()
        x = np.asarray(out["x"]).ravel()
        ok = bool(stats.get("success", False))
        return QPResult(x=x if np.all(np.isfinite(x)) else None, ok=ok, status=str(stats.get("return_status", "")))


def make_qp_backend(solver: str, **settings: Any) -> QPBackend:
    """``"daqp"``, ``"osqp"``, ``"casadi"`` / ``"casadi:<plugin>"``, or any installed qpsolvers solver name."""
    if not isinstance(solver, str):
        raise ValueError(f"solver: expected a solver name, got {solver!r}")
    if solver == "daqp":
        return DAQPBackend(**settings)
    if solver == "osqp":
        return OSQPBackend(**settings)
    if solver == "casadi" or solver.startswith("casadi:"):
        plugin = solver.partition(":")[2] or "qpoases"
        return CasadiBackend(plugin, **settings)
    return QPSolversBackend(solver, **settings)
