"""Compare the four oracles (li, lqr, prev, mpc) on every mode of both tasks, in the spirit of paper Fig. 3.

Every oracle is queried from the same start state for each mode:

* parkour: ``pace``, ``jump`` and ``leap`` from the standing state;
* dive: ``flip`` in all four directions from a 1.5 m platform, and ``settle`` from a state that has
  just landed at the nominal height moving forward at 1 m/s and down at 1 m/s.

The script draws one figure per task (a column per mode; rows: base height, horizontal position,
rotation angle, linear and angular velocity; contact phases shaded) and prints a table per oracle with
the median query latency, the dynamic-consistency residual and the contact-constraint violations.

Usage::

    python examples/compare_oracles.py [--no-show] [--out DIR] [--horizon N] [--task parkour|dive|both]
"""

from __future__ import annotations

import os

# The oracles work on small matrices, where BLAS threads only add overhead and jitter (on this 2-vCPU
# machine OpenBLAS threading made MPC queries up to 3x slower): one BLAS thread unless told otherwise.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import csv
import io
import math
import pathlib
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.models.robot import RobotModel
from ogmp.oracles import FLIP_VECTORS, Oracle, OracleWarning, PlatformTerrain, Reference, make_oracle
from ogmp.oracles.consistency import constraint_violation, dynamic_consistency, terrain_clearance
from ogmp.tasks import get_task, standing_state, task_names

Array = NDArray[np.float64]

ORACLES: tuple[str, ...] = ("li", "lqr", "prev", "mpc")
COLOURS: dict[str, str] = {"li": "0.45", "lqr": "tab:blue", "prev": "tab:orange", "mpc": "tab:green"}
#: wider lines underneath, so that references lying on top of each other stay visible
WIDTHS: dict[str, float] = {"li": 2.6, "lqr": 1.9, "prev": 1.4, "mpc": 1.4}
PLATFORM_HEIGHT = 1.5  # m, dive platform above the landing ground
SETTLE_VELOCITY = (1.0, 0.0, -1.0)  # m/s, touchdown velocity of the settle start state
LATENCY_REPEATS = 20
VIOLATIONS: tuple[tuple[str, str], ...] = (
    ("friction", "friction N"),
    ("negative_normal", "-f_z N"),
    ("normal_limit", "f_z>max N"),
    ("line_moment", "line tau N·m"),
    ("flight_wrench", "flight"),
    ("ground_penetration", "below ground m"),
)


@dataclass(frozen=True)
class Case:
    """One query: a mode with its parameters from a start state, plus how to project the result."""

    task: str
    label: str
    mode: str
    params: dict[str, Any]
    state: Array
    axis: Array  # rotation axis the angle and angular velocity are projected on (world)
    travel: Array  # horizontal direction of travel (world), for the velocity row
    terrain: Any = None  # what the oracle plans on (None: flat ground at 0)


@dataclass
class Result:
    """What one oracle produced for one case."""

    case: Case
    oracle: str
    ref: Reference | None = None
    latency_s: float = math.nan
    position_error: float = math.nan
    rotation_error: float = math.nan
    planned: bool = False
    violations: dict[str, float] = field(default_factory=dict)
    clearance: float = math.nan  # smallest height of the non-foot body envelope above the terrain [m]
    flight_clearance: float = math.nan  # the same over the flight samples
    warnings: int = 0
    error: str = ""


# ----------------------------------------------------------------------------- cases
def make_cases(robot: RobotModel, tasks: list[str]) -> list[Case]:
    """The queries of the chosen tasks, in the order of each task's modes."""
    ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    stand = standing_state(robot)
    cases: list[Case] = []
    for task in tasks:
        for mode in get_task(task).modes:
            if mode == "pace":
                cases.append(Case(task, "pace v=1.0", mode, {"v": 1.0}, stand, ey, ex))
            elif mode == "jump":
                cases.append(Case(task, "jump w=0.5 h=0.3", mode, {"w": 0.5, "h": 0.3}, stand, ey, ex))
            elif mode == "leap":
                cases.append(Case(task, "leap w=0.5 d=0.3", mode, {"w": 0.5, "d": 0.3}, stand, ey, ex))
            elif mode == "flip":
                platform = standing_state(robot, PLATFORM_HEIGHT)
                for direction, (dx, dy) in FLIP_VECTORS.items():
                    travel = np.array([dx, dy, 0.0])
                    axis = np.cross([0.0, 0.0, 1.0], travel)  # right-hand rule, as the plan defines it
                    params = {"direction": direction, "h": PLATFORM_HEIGHT}
                    terrain = PlatformTerrain(PLATFORM_HEIGHT, (dx, dy))
                    label = f"flip {direction} h={PLATFORM_HEIGHT}"
                    cases.append(Case(task, label, mode, params, platform, axis, travel, terrain))
            elif mode == "settle":
                landed = stand.copy()
                landed[7:10] = SETTLE_VELOCITY
                cases.append(Case(task, "settle (v from state)", mode, {}, landed, ey, ex))
            else:
                raise ValueError(f"mode: no example query for mode {mode!r}")
    return cases


# ----------------------------------------------------------------------------- queries
def run_case(oracle: Oracle, name: str, case: Case, horizon: int | None, repeats: int) -> Result:
    """Query once for the figure and the metrics, then ``repeats`` more times for the latency."""
    result = Result(case, name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", OracleWarning)
        try:
            result.ref = oracle.query(case.state, case.mode, case.params, case.terrain, horizon=horizon)
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                oracle.query(case.state, case.mode, case.params, case.terrain, horizon=horizon)
                times.append(time.perf_counter() - start)
            result.latency_s = float(np.median(times))
        except Exception as exc:  # report a failing oracle in the table instead of stopping the comparison
            result.error = f"{type(exc).__name__}: {exc}"
    result.warnings = sum(issubclass(w.category, OracleWarning) for w in caught)
    for w in caught:  # other warnings are not ours to swallow
        if not issubclass(w.category, OracleWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if result.ref is not None:
        consistency = dynamic_consistency(result.ref, oracle.robot)
        result.position_error = consistency.max_position_error
        result.rotation_error = consistency.max_rotation_error
        result.planned = consistency.planned
        result.violations = constraint_violation(result.ref, oracle.robot, terrain=case.terrain).as_dict()
        clearance = terrain_clearance(result.ref, oracle.robot, case.terrain)
        result.clearance, result.flight_clearance = clearance.minimum, clearance.flight_minimum
    return result


# ----------------------------------------------------------------------------- output files
def _atomic_write(path: pathlib.Path, data: bytes) -> None:
    """Write ``data`` to a temporary file next to ``path``, then rename it over ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_figure(fig: Any, path: pathlib.Path, dpi: int = 110) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    _atomic_write(path, buffer.getvalue())


def _row_values(r: Result) -> list[str]:
    if r.ref is None:
        return [r.case.label, "-", "failed"] + ["-"] * (6 + len(VIOLATIONS))
    cells = [
        r.case.label,
        str(r.ref.horizon),
        f"{r.latency_s * 1e3:.3f}",
        f"{r.position_error:.3g}",
        f"{r.rotation_error:.3g}",
        "planned" if r.planned else "implied",
    ]
    cells += [f"{r.violations[key]:.3g}" for key, _ in VIOLATIONS]
    cells += [f"{r.clearance:.3f}", f"{r.flight_clearance:.3f}" if np.isfinite(r.flight_clearance) else "-"]
    cells.append(str(r.warnings))
    return cells


HEADER = [
    "mode", "H", "latency ms", "CoM err m", "rot err rad", "wrenches", *[h for _, h in VIOLATIONS],
    "clearance m", "flight clr m", "warn",
]  # fmt: skip


def format_table(name: str, results: list[Result]) -> str:
    """Plain-text table of one oracle, one row per mode."""
    rows = [HEADER] + [_row_values(r) for r in results]
    widths = [max(len(row[i]) for row in rows) for i in range(len(HEADER))]
    lines = [f"== {name} =="]
    for j, row in enumerate(rows):
        pairs = zip(row, widths, strict=True)
        cells = [c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(pairs)]
        lines.append("  ".join(cells))
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    lines += [f"  {r.case.label}: {r.error}" for r in results if r.error]
    return "\n".join(lines)


def table_csv(results: list[Result]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(
        [
            "oracle",
            "task",
            "mode",
            "params",
            "horizon",
            "latency_ms",
            "com_error_m",
            "rotation_error_rad",
            "wrenches",
            *[key for key, _ in VIOLATIONS],
            "clearance_m",
            "flight_clearance_m",
            "oracle_warnings",
            "error",
        ]
    )
    for r in results:
        ok = r.ref is not None
        writer.writerow(
            [
                r.oracle,
                r.case.task,
                r.case.mode,
                repr(r.case.params),
                r.ref.horizon if ok else "",
                f"{r.latency_s * 1e3:.4f}" if ok else "",
                f"{r.position_error:.6g}",
                f"{r.rotation_error:.6g}",
                ("planned" if r.planned else "implied") if ok else "",
                *[f"{r.violations[key]:.6g}" if ok else "" for key, _ in VIOLATIONS],
                f"{r.clearance:.6g}" if ok else "",
                f"{r.flight_clearance:.6g}" if ok else "",
                r.warnings,
                r.error,
            ]
        )
    return out.getvalue()


def table_markdown(by_oracle: dict[str, list[Result]], repeats: int) -> str:
    lines = [
        "# Oracle comparison",
        "",
        f"Median latency over {repeats} repeated queries; dynamic-consistency residual = max drift of "
        "the nonlinear SRB under the reference's wrenches; violations of the MPC's contact constraints.",
        "",
    ]
    for name, results in by_oracle.items():
        lines += [f"## {name}", "", "| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
        lines += ["| " + " | ".join(_row_values(r)) + " |" for r in results]
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figure
def contact_spans(t: Array, contact: NDArray[np.bool_]) -> list[tuple[float, float]]:
    """Time intervals ``[t_k, t_{k+1})`` of the runs where ``contact[k]`` holds."""
    spans: list[tuple[float, float]] = []
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    k = 0
    while k < len(t):
        if contact[k]:
            start = k
            while k < len(t) and contact[k]:
                k += 1
            spans.append((t[start], t[k] if k < len(t) else t[-1] + dt))
        else:
            k += 1
    return spans


ROWS: tuple[str, ...] = (
    "base height z [m]",
    "position [m]\nx —, y - -",
    "rotation [deg]",
    "velocity [m/s]\ntravel —, z - -",
    "ang. velocity [rad/s]",
)


def plot_task(plt: Any, task: str, cases: list[Case], by_case: dict[str, list[Result]]) -> Any:
    """One column per mode; one line per oracle; contact phases shaded."""
    fig, axes = plt.subplots(
        len(ROWS), len(cases), figsize=(3.3 * len(cases), 2.0 * len(ROWS)), sharex="col", squeeze=False
    )
    for col, case in enumerate(cases):
        refs = [r for r in by_case[case.label] if r.ref is not None]
        if refs:
            shade = refs[0].ref
            for ax in axes[:, col]:
                for a, b in contact_spans(shade.t, shade.contact[:, 0]):
                    ax.axvspan(a, b, color="0.9", zorder=0, lw=0)
            if case.mode in ("jump", "leap", "flip"):  # the surface the body must stay above
                axes[0, col].plot(
                    shade.t, shade.foot_positions[:, 0, 2], color="k", lw=0.8, ls=":", label="planned foot z"
                )
        for r in refs:
            ref = r.ref
            t = ref.t
            style = {"color": COLOURS.get(r.oracle), "lw": WIDTHS.get(r.oracle, 1.4)}
            angle = np.degrees(ref.rotation_vector @ case.axis)
            axes[0, col].plot(t, ref.position[:, 2], label=r.oracle, **style)
            axes[1, col].plot(t, ref.position[:, 0], **style)
            axes[1, col].plot(t, ref.position[:, 1], ls="--", **style)
            axes[2, col].plot(t, angle, **style)
            axes[3, col].plot(t, ref.linear_velocity @ case.travel, **style)
            axes[3, col].plot(t, ref.linear_velocity[:, 2], ls="--", **style)
            axes[4, col].plot(t, ref.angular_velocity @ case.axis, **style)
        axes[0, col].set_title(case.label, fontsize=10)
        axis_name = "".join(f"{'+' if v > 0 else '-'}{n}" for v, n in zip(case.axis, "xyz", strict=True) if v)
        axes[2, col].text(0.02, 0.95, f"about {axis_name}", transform=axes[2, col].transAxes, va="top", fontsize=8)
        if case.mode == "flip":
            axes[2, col].axhline(360.0, color="k", lw=0.6, ls=":")
        axes[-1, col].set_xlabel("time [s]")
    for row, label in enumerate(ROWS):
        axes[row, 0].set_ylabel(label, fontsize=9)
    for ax in axes.ravel():
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=8)
    legend: dict[str, Any] = {}
    for ax in axes[0]:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(label, handle)
    fig.suptitle(f"{task}: oracle references from the same start state (shaded: foot in contact)", fontsize=11, y=0.995)
    fig.legend(
        legend.values(),
        legend.keys(),
        loc="upper center",
        bbox_to_anchor=(0.5, 0.97),
        ncol=len(legend),
        fontsize=9,
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return fig


# ----------------------------------------------------------------------------- main
def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--no-show", action="store_true", help="save the figures without opening a window")
    parser.add_argument(
        "--out", type=pathlib.Path, default=pathlib.Path("out/compare_oracles"), help="output directory (created)"
    )
    parser.add_argument(
        "--horizon",
        type=int,
        default=None,
        help="control steps per query (default: 30, a flip's natural length for flips)",
    )
    parser.add_argument("--task", choices=(*task_names(), "both"), default="both")
    args = parser.parse_args()
    if args.horizon is not None and args.horizon < 1:
        parser.error(f"--horizon: must be a positive number of control steps, got {args.horizon}")
    return args


def main() -> None:
    args = parse_args()
    import matplotlib

    if args.no_show:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    tasks = task_names() if args.task == "both" else [args.task]
    oracles = {name: make_oracle(name) for name in ORACLES}
    robot = oracles["li"].robot
    cases = make_cases(robot, tasks)

    wall = time.perf_counter()
    by_oracle: dict[str, list[Result]] = {name: [] for name in ORACLES}
    by_case: dict[str, list[Result]] = {case.label: [] for case in cases}
    for case in cases:
        for name, oracle in oracles.items():
            result = run_case(oracle, name, case, args.horizon, LATENCY_REPEATS)
            by_oracle[name].append(result)
            by_case[case.label].append(result)

    for name in ORACLES:
        print(format_table(name, by_oracle[name]))
        print()
    all_results = [r for name in ORACLES for r in by_oracle[name]]
    n_warn = sum(r.warnings for r in all_results)
    n_fail = sum(bool(r.error) for r in all_results)
    n_queries = len(all_results) * (LATENCY_REPEATS + 1)
    print(
        f"OracleWarnings: {n_warn} over {n_queries} queries; failed queries: "
        f"{n_fail}; CoM err / rot err: max drift of the nonlinear SRB re-integrated under the reference's "
        f"wrenches ('implied' = inverse dynamics of a wrench-free reference)"
    )

    _atomic_write(args.out / "oracle_table.csv", table_csv(all_results).encode())
    _atomic_write(args.out / "oracle_table.md", table_markdown(by_oracle, LATENCY_REPEATS).encode())
    for task in tasks:
        task_cases = [c for c in cases if c.task == task]
        fig = plot_task(plt, task, task_cases, by_case)
        save_figure(fig, args.out / f"{task}_oracles.png")
        if args.no_show:
            plt.close(fig)
    print(
        f"wrote {args.out}/ (tables and {', '.join(f'{t}_oracles.png' for t in tasks)}) "
        f"in {time.perf_counter() - wall:.1f} s"
    )
    if not args.no_show:
        plt.show()


if __name__ == "__main__":
    main()
