"""ε̂ of an oracle over sampled task variants: per mode and aggregated, with bootstrap confidence intervals.

:func:`task_cases` draws the queries of a task (parkour: pace, jump and leap from the standing state
on a matching track; dive: flips in all four directions from a platform, and settles from a just-landed
state), :func:`estimate_epsilon` queries the oracle for each, finds the nearest feasible trajectory
(:func:`~ogmp.analysis.feasible.nearest_feasible`) and aggregates. The estimate is a *lower bound* on
the oracle's ε under the feasibility model (see :mod:`ogmp.analysis.feasible`).
"""

from __future__ import annotations

import math
import os
import pathlib
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.analysis.feasible import FeasibilityModel, check_reference, nearest_feasible
from ogmp.io import safe_name, write_json
from ogmp.oracles import Oracle
from ogmp.oracles.consistency import constraint_violation
from ogmp.tasks import QueryCase, get_task

Array = NDArray[np.float64]

__all__ = [
    "Case",
    "CaseResult",
    "EpsilonEstimate",
    "bootstrap_interval",
    "epsilon_filename",
    "estimate_epsilon",
    "oracle_name",
    "task_cases",
]

#: one query of a task (:class:`ogmp.tasks.QueryCase`)
Case = QueryCase


@dataclass
class CaseResult:
    """ε̂ of one case [m], when in the reference it is largest [s], how the solve went, and the
    reference's own contact-constraint violations (:func:`~ogmp.oracles.consistency.constraint_violation`,
    N, N·m and m), which usually say *why* a reference is far from feasible."""

    mode: str
    params: dict[str, Any]
    epsilon: float
    argmax_time: float
    success: bool
    status: str
    solve_seconds: float
    distances: list[float] = field(repr=False, default_factory=list)
    violations: dict[str, float] = field(default_factory=dict)


def bootstrap_interval(
    values: ArrayLike, *, level: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the mean of ``values``."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return (math.nan, math.nan)
    if x.size == 1:
        return (float(x[0]), float(x[0]))
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    a = (1.0 - level) / 2.0
    return (float(np.quantile(means, a)), float(np.quantile(means, 1.0 - a)))


@dataclass
class EpsilonEstimate:
    """The model-based ε̂ of one oracle on one task.

    ``cases`` per query; ``per_mode[mode]`` and ``overall`` hold ``mean``, ``ci_low``, ``ci_high``
    (bootstrap 95 % interval of the mean), ``max`` [m] and ``n`` over the cases whose solve converged,
    and ``failed``: the cases where IPOPT did not (an infeasible problem under the model, for example a
    planned foothold out of reach; they are listed in ``cases`` and left out of the statistics).
    ``epsilon`` is the overall mean, the figure the ρ selection uses.
    """

    oracle: str
    task: str
    weights: tuple[float, float, float]
    cases: list[CaseResult]
    per_mode: dict[str, dict[str, float]]
    overall: dict[str, float]
    seed: int
    seconds: float

    @property
    def epsilon(self) -> float:
        return self.overall["mean"]

    def as_dict(self) -> dict[str, Any]:
        return asdict(self) | {"epsilon": self.epsilon}

    def table(self) -> str:
        """A text table: one row per mode and the overall aggregate."""
        lines = [f"ε̂ lower bound, oracle {self.oracle!r}, task {self.task!r}, W = diag{self.weights} [m]"]
        lines.append(f"{'mode':>10} {'n':>3} {'mean':>8} {'95% CI':>19} {'max':>8} {'failed':>6}")
        rows = [*self.per_mode.items(), ("all", self.overall)]
        for mode, s in rows:
            failed = s["failed"]
            lines.append(
                f"{mode:>10} {s['n']:>3d} {s['mean']:8.4f} [{s['ci_low']:8.4f}, {s['ci_high']:8.4f}] "
                f"{s['max']:8.4f} {failed:>6d}"
            )
        lines.append("reference's own constraint violations, mean over the cases (max):")
        for mode in self.per_mode:
            cases = [c for c in self.cases if c.mode == mode and c.violations]
            if cases:
                keys = cases[0].violations
                parts = [
                    f"{k} {np.mean([c.violations[k] for c in cases]):.3g} ({max(c.violations[k] for c in cases):.3g})"
                    for k in keys
                ]
                lines.append(f"{mode:>10}: " + ", ".join(parts))
        return "\n".join(lines)

    def save(self, path: str | os.PathLike) -> pathlib.Path:
        """Write the estimate as JSON, atomically."""
        return write_json(path, self.as_dict())


def epsilon_filename(task: str, oracle: str) -> str:
    """``epsilon_<task>_<oracle>.json`` with the oracle spec made file-safe (``a/b.py:C`` → ``a_b_py_C``)."""
    return f"epsilon_{task}_{safe_name(oracle)}.json"


def oracle_name(oracle: Oracle) -> str:
    """The registry name of a built-in oracle, else the class name of a user's oracle."""
    return oracle.name if oracle.name != Oracle.name else type(oracle).__name__


def task_cases(task: str, robot: Any, n_per_mode: int = 8, *, seed: int = 0, horizon: int = 30) -> list[Case]:
    """``n_per_mode`` seeded queries for every mode of ``task`` (:meth:`ogmp.tasks.Task.query_cases`:
    parameters uniform over the training domain; dive flips cycle through the four directions)."""
    spec = get_task(task)
    if not (isinstance(n_per_mode, int) and n_per_mode >= 1):
        raise ValueError(f"n_per_mode: must be a positive integer, got {n_per_mode!r}")
    return spec.query_cases(robot, n_per_mode, np.random.default_rng(seed), horizon)


def _summary(values: list[float], seed: int) -> dict[str, float]:
    lo, hi = bootstrap_interval(values, seed=seed)
    return {
        "n": len(values),
        "mean": float(np.mean(values)) if values else math.nan,
        "ci_low": lo,
        "ci_high": hi,
        "max": float(np.max(values)) if values else math.nan,
    }


def estimate_epsilon(
    oracle: Oracle,
    task: str,
    *,
    n_per_mode: int = 8,
    weights: ArrayLike | None = None,
    orientation_weight: float = 0.0,
    model: FeasibilityModel | None = None,
    seed: int = 0,
    cases: list[Case] | None = None,
    progress: bool = False,
) -> EpsilonEstimate:
    """Model-based ε̂ of ``oracle`` on ``task`` over ``n_per_mode`` sampled variants per mode.

    ``weights`` default the task's W (:attr:`ogmp.tasks.Task.weights`, as the environments); ``cases``
    replaces the sampled queries. Every reference is checked first: a NaN or a wrong shape raises
    ``ValueError`` naming the oracle.
    """
    if not isinstance(oracle, Oracle):
        raise ValueError(f"oracle: expected an ogmp.oracles.Oracle, got {type(oracle).__name__}")
    name = oracle_name(oracle)
    spec = get_task(task)
    w = tuple(float(v) for v in (spec.weights if weights is None else weights))
    cases = task_cases(task, oracle.robot, n_per_mode, seed=seed, horizon=oracle.horizon) if cases is None else cases
    start = time.perf_counter()
    results: list[CaseResult] = []
    iterator = cases
    if progress:
        from tqdm import tqdm

        iterator = tqdm(cases, desc=f"ε̂ {name} {task}", unit="case")
    for case in iterator:
        try:
            ref = oracle.query(case.state, case.mode, case.params, terrain=case.terrain, horizon=case.horizon)
        except Exception as exc:  # name the oracle that broke
            raise ValueError(f"oracle {name!r}: query({case.mode!r}, {case.params}) failed: {exc}") from exc
        check_reference(ref, name, case.horizon)
        sol = nearest_feasible(
            ref, oracle.robot, weights=w, orientation_weight=orientation_weight, start=case.state, model=model,
            terrain=case.terrain,
        )  # fmt: skip
        k = int(np.argmax(sol.distances))
        results.append(
            CaseResult(
                mode=case.mode,
                params=dict(case.params),
                epsilon=sol.epsilon,
                argmax_time=float(ref.t[k]),
                success=sol.success,
                status=sol.status,
                solve_seconds=sol.solve_seconds,
                distances=sol.distances.tolist(),
                violations=constraint_violation(ref, oracle.robot, terrain=case.terrain).as_dict(),
            )
        )
    ok = [c for c in results if c.success]
    per_mode = {}
    for mode in dict.fromkeys(c.mode for c in results):
        per_mode[mode] = _summary([c.epsilon for c in ok if c.mode == mode], seed)
        per_mode[mode]["failed"] = sum(not c.success for c in results if c.mode == mode)
    overall = _summary([c.epsilon for c in ok], seed) | {"failed": len(results) - len(ok)}
    return EpsilonEstimate(
        oracle=name,
        task=task,
        weights=w,  # type: ignore[arg-type]
        cases=results,
        per_mode=per_mode,
        overall=overall,
        seed=seed,
        seconds=time.perf_counter() - start,
    )
