"""Do the oracles' references clear the terrain, and with which wrenches? (the references issue).

Kinematic replay in the task scenes (base pose from the reference, joints at the nominal pose, MuJoCo's
contact sensors on the non-foot bodies), for every oracle, with its defaults and with the paper's setup
(``--setup paper``: the paper's flip schedule and straight-segment hops, the LTI laws of lqr and prev,
the MPC with 4-step input blocks and a normal force of 4 m·g):

* dive: flips in the four directions from platforms 1.0-1.75 m high: flight samples with a non-foot body
  in the platform or the ground; at the first landing-contact sample the tilt and the base height; the
  spin at touchdown against the largest spin the landing stance can stop within 10° of further turning;
  the whole body's angular momentum about the planned feet at touchdown and how far short along the
  travel the feet are of the point that would zero it (``consistency.landing_momentum``);
* parkour: receding-horizon runs along seeded training tracks, each query from the previous reference's
  end state: samples in contact per mode;
* wrenches: the take-off and landing wrenches of every flip and jump against the friction cone and the
  legs' actuator-derived force bound (the implied ones for Ξ_li), and the feet's moments against the line
  foot (the centre of pressure on the sole).

``--setup crouched`` is the defaults with the jumps onto blocks touching down crouched
(``ModeTiming(hop_touchdown="crouched", jump_clearance=0.03)``); ``--leg-pose reference`` replays the parkour
references with the leg pose a policy env gives them (``TaskCore.reference_joints``: the stance legs bent
to the planned CoM height) instead of the nominal pose; ``--setup approach`` is the defaults with the jumps
and leaps starting from the state's speed (``ModeTiming(hop_approach="state")``). The wrench rows include
leaps over gaps, and jumps and leaps on their tracks from a pace of 1.2 m/s.

    python examples/reference_clearance.py [--tracks 50] [--oracles li lqr prev mpc]
        [--setup default paper crouched approach] [--leg-pose nominal|reference]
        [--parts dive parkour wrenches]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
import warnings

import numpy as np

from ogmp.envs.replay import replay_reference, replay_track_queries
from ogmp.oracles import FLIP_DIRECTIONS, FLIP_VECTORS, OracleWarning, PlatformTerrain, make_oracle
from ogmp.oracles.consistency import landing_momentum, landing_spin, phase_wrenches
from ogmp.oracles.plan import ModeTiming
from ogmp.tasks import Platform, get_task
from ogmp.tasks.parkour import case_track

HEIGHTS = (1.0, 1.25, 1.5, 1.75)
PAPER_TIMING = ModeTiming(flip_schedule="fixed", hop_profile="linear")
CROUCHED_TIMING = ModeTiming(hop_touchdown="crouched", jump_clearance=0.03)
APPROACH_TIMING = ModeTiming(hop_approach="state")
PARTS = ("dive", "parkour", "wrenches")


def oracle_for(name: str, setup: str):
    """The oracle ``name`` with its defaults, as the paper set it up, or with crouched block landings."""
    if setup == "default":
        return make_oracle(name)
    if setup == "crouched":
        return make_oracle(name, timing=CROUCHED_TIMING)
    if setup == "approach":
        return make_oracle(name, timing=APPROACH_TIMING)
    options = {"lqr": {"law": "lti"}, "prev": {"law": "lti"}}.get(name, {})
    if name == "mpc":
        robot = make_oracle("li").robot
        options = {"input_block": 4, "f_max": 4.0 * robot.mass * 9.81, "mode_weights": {}}  # one set of weights
    return make_oracle(name, timing=PAPER_TIMING, **options)


def dive_rows(oracle) -> dict:
    task = get_task("dive")
    flight = contacts = 0
    tilts, heights, spins, stoppable, momenta, shortfall = [], [], [], [], [], []
    for direction in FLIP_DIRECTIONS:
        for h in HEIGHTS:
            params = {"direction": direction, "h": h}
            terrain = PlatformTerrain(h, FLIP_VECTORS[direction])
            ref = oracle.query(task.start_state(oracle.robot, "flip", params), "flip", params, terrain, horizon=None)
            report = replay_reference(ref, "dive", Platform(h, direction))
            flight += report.flight_samples
            contacts += report.flight_contacts
            spin = landing_spin(ref, oracle.robot)
            if spin is None:
                continue
            landed = ref.touchdown_sample()
            tilts.append(np.degrees(spin.tilt))
            heights.append(ref.position[landed, 2])
            spins.append(spin.omega)
            stoppable.append(spin.omega_max)
            momentum = landing_momentum(ref, oracle.robot)
            if momentum is not None:
                momenta.append(momentum.about_feet)
                shortfall.append(momentum.feet_needed - momentum.feet_ahead)
    return {
        "flight_contacts": contacts,
        "flight_samples": flight,
        "tilt": (min(tilts), max(tilts)),
        "base_height": (min(heights), max(heights)),
        "spin": (min(spins), max(spins)),
        "stoppable": (min(stoppable), max(stoppable)),
        "momentum": (min(momenta), max(momenta)) if momenta else (np.nan, np.nan),
        "feet_short": (min(shortfall), max(shortfall)) if shortfall else (np.nan, np.nan),
    }


def wrench_rows(oracle) -> dict[str, dict[str, float]]:
    """The worst take-off and landing violations over the dive's flips and a set of jumps."""
    task = get_task("dive")
    cases = []
    for direction in FLIP_DIRECTIONS:
        for h in HEIGHTS:
            params = {"direction": direction, "h": h}
            terrain = PlatformTerrain(h, FLIP_VECTORS[direction])
            cases.append(("flip", oracle.query(task.start_state(oracle.robot, "flip", params), "flip", params,
                                               terrain, horizon=None)))  # fmt: skip
    start = get_task("parkour").start_state(oracle.robot, "pace", {})
    for w in (0.3, 0.45, 0.6):
        for h in (-0.35, -0.2, 0.2, 0.35):
            cases.append(("jump", oracle.query(start, "jump", {"w": w, "h": h})))
    # leaps over gaps, and jumps and leaps on their tracks from a pace of 1.2 m/s (the test tracks chain
    # hops at 1.1-1.4 m/s): the edge `w` ahead of the CoM
    for speed in (0.0, 1.2):
        moving = start.copy()
        moving[7] = speed
        hops = [("leap", {"w": w, "d": d}) for w in (0.3, 0.45, 0.6) for d in (0.2, 0.35)]
        if speed > 0:
            hops += [("jump", {"w": w, "h": h}) for w in (0.3, 0.45, 0.6) for h in (-0.35, -0.2, 0.2, 0.35)]
        for mode, params in hops:
            track = case_track(oracle.robot, mode, params)
            label = mode if speed == 0 else f"{mode} {speed:.1f} m/s"
            cases.append((label, oracle.query(moving, mode, params, terrain=track, feet_down=True)))
    out: dict[str, dict[str, float]] = {}
    for mode, ref in cases:
        report = phase_wrenches(ref, oracle.robot)
        for phase in ("takeoff", "landing"):
            row = out.setdefault(f"{mode} {phase}", {"friction": 0.0, "negative_normal": 0.0, "normal_limit": 0.0,
                                                      "limit_steps": 0.0, "foot_moment": 0.0, "moment_steps": 0.0,
                                                      "cases": 0.0})  # fmt: skip
            values = getattr(report, phase)
            for key in ("friction", "negative_normal", "normal_limit", "foot_moment"):
                row[key] = max(row[key], values[key])
            row["limit_steps"] += values["limit_steps"]
            row["moment_steps"] += values["moment_steps"]
            row["cases"] += 1
    return out


def dive_report(oracles: list[str], setup: str) -> None:
    print(f"dive: {len(FLIP_DIRECTIONS)} directions × platforms {HEIGHTS} m")
    print(f"{'oracle':>7} {'flight samples in contact':>27} {'landing tilt °':>15} {'base z m':>12} "
          f"{'touchdown |ω| rad/s':>20} {'stoppable |ω|':>14} {'L about feet N·m·s':>19} "
          f"{'feet short m':>13}")  # fmt: skip
    for name in oracles:
        r = dive_rows(oracle_for(name, setup))
        print(
            f"{name:>7} {r['flight_contacts']:>12d} of {r['flight_samples']:<11d} "
            f"{r['tilt'][0]:5.1f}-{r['tilt'][1]:<5.1f}   {r['base_height'][0]:5.2f}-{r['base_height'][1]:<5.2f} "
            f"{r['spin'][0]:9.1f}-{r['spin'][1]:<5.1f}     {r['stoppable'][0]:5.1f}-{r['stoppable'][1]:<5.1f}"
            f"     {r['momentum'][0]:6.1f}-{r['momentum'][1]:<6.1f}"
            f"     {r['feet_short'][0]:5.2f}-{r['feet_short'][1]:<5.2f}"
        )


def parkour_report(oracles: list[str], setup: str, tracks: int, leg_pose: str) -> None:
    print(f"\nparkour: {tracks} seeded 3 m training tracks, each query from the last reference's end")
    print(f"{'oracle':>7} {'mode':>6} {'samples in contact':>24} {'flight samples in contact':>27}")
    for name in oracles:
        rows = replay_track_queries(oracle_for(name, setup), tracks, leg_pose=leg_pose)
        total = [sum(v[i] for v in rows.values()) for i in range(4)]
        for mode, (c, n, fc, fn) in [*sorted(rows.items()), ("all", tuple(total))]:
            print(f"{name:>7} {mode:>6} {c:>8d} of {n:<6d} ({c / max(n, 1):5.1%}) {fc:>11d} of {fn:<6d}")


def wrench_report(oracles: list[str], setup: str) -> None:
    print("\nwrenches: worst excess [N] over the cone (μ 0.5), below 0, over the legs' bound; (step, foot)"
          " pairs over the bound; worst moment [N·m] that no split over the soles delivers (steps over"
          " 1 N·m)")  # fmt: skip
    for name in oracles:
        for phase, row in wrench_rows(oracle_for(name, setup)).items():
            print(
                f"{name:>7} {phase:>14}: friction {row['friction']:7.1f}  negative {row['negative_normal']:7.1f}"
                f"  over bound {row['normal_limit']:7.1f} ({int(row['limit_steps'])} over "
                f"{int(row['cases'])} references)  undelivered moment {row['foot_moment']:6.1f} N·m "
                f"({int(row['moment_steps'])})"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tracks", type=int, default=50, help="seeded parkour training tracks")
    parser.add_argument("--oracles", nargs="+", default=["li", "lqr", "prev", "mpc"])
    parser.add_argument(
        "--setup", nargs="+", default=["default", "paper"], choices=["default", "paper", "crouched", "approach"]
    )
    parser.add_argument(
        "--parts", nargs="+", default=list(PARTS), choices=PARTS, help="which reports to print (all by default)"
    )
    parser.add_argument(
        "--leg-pose",
        default="nominal",
        choices=["nominal", "reference"],
        help="the legs of the parkour replay: nominal, or the policy env's reference leg pose",
    )
    args = parser.parse_args()
    warnings.simplefilter("ignore", OracleWarning)
    start = time.perf_counter()
    for setup in args.setup:
        print(f"\n=== setup: {setup} ===")
        if "dive" in args.parts:
            dive_report(args.oracles, setup)
        if "parkour" in args.parts:
            parkour_report(args.oracles, setup, args.tracks, args.leg_pose)
        if "wrenches" in args.parts:
            wrench_report(args.oracles, setup)
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
