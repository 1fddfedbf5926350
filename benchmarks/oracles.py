"""Query-latency benchmark of the oracle backends: li, lqr, prev and mpc with every available QP solver.

For each backend, mode and horizon (10 and 30 control steps) the script times ``oracle.query`` from
start states perturbed by small seeded noise (so warm starts are realistic but never trivial), after
one warm-up query per configuration, and prints the median and 95th-percentile latency. Baselines
measured in the same run:

* lqr and prev (their default time-varying laws over the contact schedule) against ``lqr:lti`` and
  ``prev:lti`` (the paper's LTI laws) in the latency table.
* PreviewOracle with the LTI law: the full query, and the solver alone (``_solve``, the compiled per-step
  kernel) against the per-step loop of the same control law (``solve_stepwise``) on the same plans; plus
  a "loop query" (plan building + ``solve_stepwise``). Goal: ≤ 100 µs per query at a 30-step horizon.
* MPCOracle: the default solver against every other solver (ratio of medians), and one SQP iteration
  against the default number (time and line-foot moment violation). Goal: ≤ 2 ms median at a 30-step
  horizon with the default solver.

Usage::

    python benchmarks/oracles.py [--repeats R] [--quick] [--out FILE.json]
"""

from __future__ import annotations

import os

# The oracles work on small matrices, where BLAS threads only add overhead and jitter (on this 2-vCPU
# machine OpenBLAS threading made MPC queries up to 3x slower): one BLAS thread unless told otherwise.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import contextlib
import ctypes
import gc
import inspect
import itertools
import json
import pathlib
import platform
import sys
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.models.robot import RobotModel
from ogmp.oracles import MPCOracle, Oracle, OracleWarning, PreviewOracle, make_oracle
from ogmp.oracles.consistency import constraint_violation
from ogmp.oracles.plan import ModePlan
from ogmp.tasks import task_of_mode

Array = NDArray[np.float64]

HORIZONS: tuple[int, ...] = (10, 30)
MODES: tuple[str, ...] = ("pace", "jump", "leap", "flip", "settle")
PARAMS: dict[str, dict[str, Any]] = {
    "pace": {"v": 1.0},
    "jump": {"w": 0.5, "h": 0.3},
    "leap": {"w": 0.5, "d": 0.3},
    "flip": {"direction": "back", "h": 1.5},
    "settle": {},
}
MPC_SOLVERS: tuple[str, ...] = ("daqp", "osqp", "proxqp", "piqp", "clarabel", "casadi:qpoases", "casadi:osqp")
DEFAULT_SOLVER = "daqp"
DEFAULT_REPEATS, QUICK_REPEATS = 100, 10
POSITION_NOISE = 0.005  # m, standard deviation per axis
VELOCITY_NOISE = 0.02  # m/s
PREVIEW_GOAL_S = 100e-6  # PreviewOracle query at a 30-step horizon
MPC_GOAL_S = 2e-3  # MPCOracle median at a 30-step horizon, default solver
GOAL_HORIZON = 30
NAME_WIDTH = 19  # backend column of the tables


@dataclass
class Timing:
    """Latency samples of one (backend, mode, horizon) configuration."""

    backend: str
    mode: str
    horizon: int
    samples: list[float] = field(default_factory=list)
    oracle_warnings: int = 0
    other_warnings: dict[str, int] = field(default_factory=dict)
    first_oracle_warning: str = ""
    error: str = ""

    @property
    def ok(self) -> bool:
        return not self.error and bool(self.samples)

    @property
    def median(self) -> float:
        return float(np.median(self.samples)) if self.samples else float("nan")

    @property
    def p95(self) -> float:
        return float(np.percentile(self.samples, 95)) if self.samples else float("nan")

    def add_warnings(self, caught: list[warnings.WarningMessage]) -> None:
        others: Counter[str] = Counter(self.other_warnings)
        for w in caught:
            if issubclass(w.category, OracleWarning):
                self.oracle_warnings += 1
                self.first_oracle_warning = self.first_oracle_warning or str(w.message)
            else:
                others[w.category.__name__] += 1
        self.other_warnings = dict(others)

    def summary(self) -> dict[str, Any]:
        out = {k: v for k, v in asdict(self).items() if k != "samples"}
        out.update(median_s=self.median, p95_s=self.p95, repeats=len(self.samples))
        return out


# ----------------------------------------------------------------------------- helpers
def fmt_time(seconds: float) -> str:
    """``85.3µs`` below a millisecond, ``1.23ms`` above."""
    if not np.isfinite(seconds):
        return "-"
    return f"{seconds * 1e6:.0f}µs" if seconds < 1e-3 else f"{seconds * 1e3:.2f}ms"


def start_states(robot: RobotModel, mode: str, repeats: int) -> tuple[Array, Array]:
    """The nominal start state of ``mode`` and ``repeats`` noisy copies (same noise for every backend)."""
    state = task_of_mode(mode).start_state(robot, mode, PARAMS[mode])  # on the platform for a flip
    if mode == "settle":
        state[7:10] = (1.0, 0.0, -1.0)  # just landed, moving forward and down
    rng = np.random.default_rng(0)
    noisy = np.repeat(state[None, :], repeats, axis=0)
    noisy[:, 0:3] += rng.normal(0.0, POSITION_NOISE, (repeats, 3))
    noisy[:, 7:10] += rng.normal(0.0, VELOCITY_NOISE, (repeats, 3))
    return state, noisy


def time_rounds(
    calls: dict[str, Callable[[int], Any]], repeats: int, timings: dict[str, Timing], keep: frozenset[str] = frozenset()
) -> dict[str, list[Any]]:
    """Time ``call(i)`` of every entry for ``i < repeats`` with the garbage collector off.

    The repeats are split into a few rounds; in each round every entry runs a block of consecutive
    calls (hot caches, as in a control loop), preceded by an untimed replay of the state it saw last.
    Rounds spread a change of machine load (a small shared machine) over all compared entries instead
    of charging it to one. Samples, warnings and errors go to ``timings[name]``; the results of the
    names in ``keep`` are returned.
    """
    results: dict[str, list[Any]] = {name: [] for name in keep}
    live = dict(calls)
    n_rounds = max(1, min(5, repeats // 5))
    bounds = np.linspace(0, repeats, n_rounds + 1).astype(int)
    enabled = gc.isenabled()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gc.disable()
        try:
            for lo, hi in itertools.pairwise(bounds.tolist()):
                for name, call in list(live.items()):
                    seen = len(caught)
                    try:
                        if lo > 0:
                            call(lo - 1)  # untimed: the caches and the warm start as they were
                        samples = []
                        for i in range(lo, hi):
                            start = time.perf_counter()
                            out = call(i)
                            samples.append(time.perf_counter() - start)
                            if name in results:
                                results[name].append(out)
                    except Exception as exc:  # a failing backend leaves the benchmark, the rest go on
                        timings[name].error = f"{type(exc).__name__}: {exc}"
                        del live[name]
                        continue
                    finally:
                        if len(caught) > seen:
                            timings[name].add_warnings(caught[seen:])
                    timings[name].samples.extend(samples)
        finally:
            if enabled:
                gc.enable()
    return results


@contextlib.contextmanager
def quiet_native_stdout() -> Iterator[None]:
    """Silence what compiled solvers print straight to file descriptor 1 (qpOASES prints a banner)."""
    sys.stdout.flush()
    libc = ctypes.CDLL(None)
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                libc.fflush(None)
    finally:
        os.dup2(saved, 1)
        os.close(saved)


@contextlib.contextmanager
def count_warnings(timing: Timing) -> Iterator[None]:
    """Record every warning raised inside into ``timing`` instead of printing it."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    timing.add_warnings(caught)


def make_backends(failures: dict[str, str]) -> dict[str, Oracle]:
    """li, lqr, prev and one MPCOracle per QP solver that constructs; failures are recorded."""
    backends: dict[str, Oracle] = {}
    for name in ("li", "lqr", "prev"):
        backends[name] = make_oracle(name)
    for name in ("lqr", "prev"):  # the paper's LTI laws, the baseline of the laws over the contact schedule
        backends[f"{name}:lti"] = make_oracle(name, law="lti")
    for solver in MPC_SOLVERS:
        try:
            with quiet_native_stdout():
                backends[f"mpc:{solver}"] = MPCOracle(solver=solver)
        except Exception as exc:  # a solver that is not installed is skipped, not fatal
            failures[f"mpc:{solver}"] = f"{type(exc).__name__}: {exc}"
    try:
        backends["mpc:iter1"] = MPCOracle(solver=DEFAULT_SOLVER, iterations=1)
    except Exception as exc:
        failures["mpc:iter1"] = f"{type(exc).__name__}: {exc}"
    return backends


def build_plans(oracle: Oracle, states: Array, mode: str, horizon: int) -> list[ModePlan]:
    """The plans ``oracle.query`` would build for ``states``."""
    return [oracle.plan(s, mode, PARAMS[mode], horizon=horizon) for s in states]


# ----------------------------------------------------------------------------- measurements
def time_mode(
    backends: dict[str, Oracle], mode: str, horizon: int, nominal: Array, states: Array, keep: frozenset[str]
) -> tuple[dict[str, Timing], dict[str, list[Any]]]:
    """Warm every backend up once from the nominal state, then time them in rounds on the noisy states."""
    params = PARAMS[mode]
    timings = {name: Timing(name, mode, horizon) for name in backends}
    calls: dict[str, Callable[[int], Any]] = {}
    for name, oracle in backends.items():
        with count_warnings(timings[name]):
            try:
                with quiet_native_stdout():
                    oracle.query(nominal, mode, params, horizon=horizon)
            except Exception as exc:  # a failing solver is reported in the table
                timings[name].error = f"{type(exc).__name__}: {exc}"
                continue

        def call(i: int, oracle: Oracle = oracle) -> Any:
            return oracle.query(states[i], mode, params, horizon=horizon)

        calls[name] = call
    refs = time_rounds(calls, len(states), timings, keep & set(calls))
    return timings, refs


def preview_baselines(oracle: PreviewOracle, mode: str, horizon: int, states: Array) -> dict[str, Any]:
    """Fast path vs per-step loop of the preview law on the same plans, and the two full queries."""
    plans = build_plans(oracle, states, mode, horizon)
    oracle._solve(plans[0])  # warm-up
    oracle.solve_stepwise(plans[0])
    params = PARAMS[mode]

    def loop_query(i: int) -> Any:
        plan = build_plans(oracle, states[i : i + 1], mode, horizon)[0]
        return oracle.solve_stepwise(plan)

    calls: dict[str, Callable[[int], Any]] = {
        "plan": lambda i: build_plans(oracle, states[i : i + 1], mode, horizon),
        "fast_solve": lambda i: oracle._solve(plans[i]),
        "step_solve": lambda i: oracle.solve_stepwise(plans[i]),
        "query": lambda i: oracle.query(states[i], mode, params, horizon=horizon),
        "loop_query": loop_query,
    }
    timings = {name: Timing(f"prev:{name}", mode, horizon) for name in calls}
    out = time_rounds(calls, len(states), timings, frozenset({"fast_solve", "step_solve"}))
    diff = max(
        max(
            np.abs(a.com_position - b.com_position).max(),
            np.abs(a.rotation_vector - b.rotation_vector).max(),
            np.abs(a.foot_forces - b.foot_forces).max() / 100.0,
        )
        for a, b in zip(out["fast_solve"], out["step_solve"], strict=True)
    )
    errors = {name: t.error for name, t in timings.items() if t.error}
    if errors:
        raise RuntimeError(f"PreviewOracle baseline failed for {mode} H={horizon}: {errors}")
    return {
        "mode": mode,
        "horizon": horizon,
        "median_s": {name: t.median for name, t in timings.items()},
        "max_difference": float(diff),
        "p95_query_s": timings["query"].p95,
    }


# ----------------------------------------------------------------------------- printing
def print_latency_table(timings: dict[tuple[str, str, int], Timing], backends: list[str], horizon: int) -> None:
    width = 20
    print(f"\nQuery latency, horizon {horizon} control steps: median / p95")
    print(f"{'backend':<{NAME_WIDTH}}" + "".join(f"{m:>{width}}" for m in MODES) + "   warnings")
    print("-" * (NAME_WIDTH + width * len(MODES) + 11))
    for name in backends:
        cells, notes = [], Counter()
        for mode in MODES:
            t = timings.get((name, mode, horizon))
            if t is None or not t.ok:
                cells.append(f"{'failed':>{width}}")
            else:
                cells.append(f"{fmt_time(t.median) + ' / ' + fmt_time(t.p95):>{width}}")
            if t is not None:
                notes["OracleWarning"] += t.oracle_warnings
                notes.update(t.other_warnings)
        note = ", ".join(f"{k}×{v}" for k, v in notes.items() if v) or "-"
        print(f"{name:<{NAME_WIDTH}}" + "".join(cells) + f"   {note}")


def print_preview(rows: list[dict[str, Any]]) -> dict[str, Any]:
    print("\nPreviewOracle: fast path (_solve) vs per-step loop (solve_stepwise), same plans; medians")
    head = [
        "mode",
        "H",
        "plan",
        "_solve",
        "stepwise",
        "speed-up",
        "query",
        "p95 query",
        "loop query",
        "fast/loop",
        "max |Δ|",
    ]
    print("".join(f"{h:>11}" for h in head))
    print("-" * 11 * len(head))
    for r in rows:
        m = r["median_s"]
        print(
            "".join(
                f"{c:>11}"
                for c in (
                    r["mode"],
                    str(r["horizon"]),
                    fmt_time(m["plan"]),
                    fmt_time(m["fast_solve"]),
                    fmt_time(m["step_solve"]),
                    f"{m['step_solve'] / m['fast_solve']:.1f}×",
                    fmt_time(m["query"]),
                    fmt_time(r["p95_query_s"]),
                    fmt_time(m["loop_query"]),
                    f"{m['query'] / m['loop_query']:.2f}",
                    f"{r['max_difference']:.1e}",
                )
            )
        )
    at_goal = [r for r in rows if r["horizon"] == GOAL_HORIZON]
    worst = max(r["median_s"]["query"] for r in at_goal)
    passed = worst <= PREVIEW_GOAL_S
    print(
        f"Goal: PreviewOracle query ≤ {fmt_time(PREVIEW_GOAL_S)} at a {GOAL_HORIZON}-step horizon: "
        f"{'PASS' if passed else 'FAIL'} (slowest mode median {fmt_time(worst)})"
    )
    return {"goal_s": PREVIEW_GOAL_S, "worst_median_s": worst, "pass": passed}


def print_mpc(
    timings: dict[tuple[str, str, int], Timing], solvers: list[str], violations: dict[tuple[str, str, int], float]
) -> dict[str, Any]:
    default, nan = f"mpc:{DEFAULT_SOLVER}", float("nan")
    print(f"\nMPCOracle: median latency of each solver relative to the default ({DEFAULT_SOLVER}); >1 = slower")
    cols = [(mode, h) for h in HORIZONS for mode in MODES]
    print(f"{'solver':<{NAME_WIDTH}}" + "".join(f"{m[:6] + ' ' + str(h):>10}" for m, h in cols))
    print("-" * (NAME_WIDTH + 10 * len(cols)))
    for name in solvers:
        cells = []
        for mode, h in cols:
            base, t = timings.get((default, mode, h)), timings.get((name, mode, h))
            ok = base is not None and t is not None and base.ok and t.ok
            cells.append(f"{t.median / base.median:.2f}×" if ok else "failed")
        print(f"{name:<{NAME_WIDTH}}" + "".join(f"{c:>10}" for c in cells))

    default_iterations = inspect.signature(MPCOracle.__init__).parameters["iterations"].default
    print(
        f"\nMPCOracle: SQP iterations=1 vs the default (at most {default_iterations}, to moment_tol): "
        "median latency and max line-foot moment violation"
    )
    head = ["mode", "H", "t iter=1", "t default", "speed-up", "τ viol it=1", "τ viol def"]
    print("".join(f"{h:>13}" for h in head))
    print("-" * 13 * len(head))
    for h in HORIZONS:
        for mode in MODES:
            one, full = timings.get(("mpc:iter1", mode, h)), timings.get((default, mode, h))
            if one is None or full is None or not (one.ok and full.ok):
                print(f"{mode:>13}{h:>13}{'failed':>13}")
                continue
            print(
                "".join(
                    f"{c:>13}"
                    for c in (
                        mode,
                        str(h),
                        fmt_time(one.median),
                        fmt_time(full.median),
                        f"{full.median / one.median:.2f}×",
                        f"{violations.get(('mpc:iter1', mode, h), nan):.3g} N·m",
                        f"{violations.get((default, mode, h), nan):.3g} N·m",
                    )
                )
            )
    at_goal = [timings[(default, mode, GOAL_HORIZON)] for mode in MODES if (default, mode, GOAL_HORIZON) in timings]
    medians = [t.median for t in at_goal if t.ok]
    worst = max(medians) if medians else float("nan")
    passed = bool(medians) and len(medians) == len(MODES) and worst <= MPC_GOAL_S
    print(
        f"Goal: MPCOracle ({DEFAULT_SOLVER}) median ≤ {fmt_time(MPC_GOAL_S)} at a {GOAL_HORIZON}-step horizon: "
        f"{'PASS' if passed else 'FAIL'} (slowest mode median {fmt_time(worst)})"
    )
    return {"goal_s": MPC_GOAL_S, "worst_median_s": worst, "pass": passed}


# ----------------------------------------------------------------------------- main
def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--repeats",
        type=int,
        default=None,
        help=f"timed queries per configuration (default {DEFAULT_REPEATS}, --quick {QUICK_REPEATS})",
    )
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_REPEATS} repeats per configuration")
    parser.add_argument("--out", type=pathlib.Path, default=None, help="write the results as JSON")
    args = parser.parse_args()
    if args.repeats is None:
        args.repeats = QUICK_REPEATS if args.quick else DEFAULT_REPEATS
    if args.repeats < 1:
        parser.error(f"--repeats: must be a positive integer, got {args.repeats}")
    return args


def main() -> None:
    args = parse_args()
    wall = time.perf_counter()
    print(
        f"oracle latency benchmark: {args.repeats} repeats per configuration, horizons {HORIZONS}, "
        f"state noise σ = {POSITION_NOISE} m / {VELOCITY_NOISE} m/s (seed 0)"
    )
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}, "
        f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (other processes skew timings)"
    )
    failures: dict[str, str] = {}
    backends = make_backends(failures)
    robot = backends["li"].robot
    states = {mode: start_states(robot, mode, args.repeats) for mode in MODES}

    timings: dict[tuple[str, str, int], Timing] = {}
    violations: dict[tuple[str, str, int], float] = {}
    line_moment_keys = frozenset({f"mpc:{DEFAULT_SOLVER}", "mpc:iter1"})
    for horizon in HORIZONS:
        for mode in MODES:
            nominal, noisy = states[mode]
            found, refs = time_mode(backends, mode, horizon, nominal, noisy, line_moment_keys)
            timings.update({(name, mode, horizon): t for name, t in found.items()})
            for name, kept in refs.items():
                if kept:
                    violations[(name, mode, horizon)] = max(constraint_violation(r, robot).line_moment for r in kept)

    listed = [name for name in backends if name != "mpc:iter1"]
    for horizon in HORIZONS:
        print_latency_table(timings, listed, horizon)
    for name, why in failures.items():
        print(f"skipped {name}: {why}")

    preview = backends["prev:lti"]  # the compiled LTI preview kernel against its per-step loop
    assert isinstance(preview, PreviewOracle)
    preview_rows = [preview_baselines(preview, mode, h, states[mode][1]) for h in HORIZONS for mode in MODES]
    preview_goal = print_preview(preview_rows)
    print(
        f"(preview length N_L = {preview.preview_length} steps; max |Δ| = largest difference between the two "
        "solvers' CoM [m], rotation [rad] and forces [N/100])"
    )
    mpc_solvers = [name for name in listed if name.startswith("mpc:") and name != f"mpc:{DEFAULT_SOLVER}"]
    mpc_goal = print_mpc(timings, mpc_solvers, violations)

    n_oracle = sum(t.oracle_warnings for t in timings.values())
    other: Counter[str] = Counter()
    for t in timings.values():
        other.update(t.other_warnings)
    errors = {f"{k[0]} {k[1]} H={k[2]}": t.error for k, t in timings.items() if t.error}
    print(
        f"\nwarnings: OracleWarning×{n_oracle}"
        + "".join(f", {k}×{v}" for k, v in other.items())
        + f"; failed configurations: {len(errors)}; constructors failed: {len(failures)}"
    )
    for key, why in errors.items():
        print(f"  {key}: {why}")
    for t in timings.values():
        if t.oracle_warnings:
            print(
                f"  {t.backend} {t.mode} H={t.horizon}: {t.oracle_warnings} OracleWarning, first: "
                f"{t.first_oracle_warning}"
            )
    print(f"total {time.perf_counter() - wall:.1f} s, load average {os.getloadavg()[0]:.2f}")

    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        report = {
            "repeats": args.repeats,
            "horizons": list(HORIZONS),
            "modes": {m: PARAMS[m] for m in MODES},
            "noise": {"position_m": POSITION_NOISE, "velocity_m_s": VELOCITY_NOISE, "seed": 0},
            "platform": {
                "python": platform.python_version(),
                "numpy": np.__version__,
                "machine": platform.machine(),
                "cpus": os.cpu_count(),
            },
            "timings": [t.summary() for t in timings.values()],
            "line_moment_violation": [
                {"backend": k[0], "mode": k[1], "horizon": k[2], "max_n_m": v} for k, v in violations.items()
            ],
            "preview": {"rows": preview_rows, "goal": preview_goal},
            "mpc_goal": mpc_goal,
            "constructor_failures": failures,
        }
        tmp = args.out.with_name(f".{args.out.name}.tmp")
        tmp.write_text(json.dumps(report, indent=2))
        os.replace(tmp, args.out)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
