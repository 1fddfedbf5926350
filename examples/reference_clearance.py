"""Do the oracles' references clear the terrain? Kinematic replay in the task scenes (the references issue).

For every oracle: the dive's flips in the four directions from platforms 1.0-1.75 m high (flight samples
with a non-foot body in the platform or the ground, and the landing: tilt, base height above the ground
and angular speed at the first landing-contact sample), and parkour receding-horizon runs along seeded
training tracks, each query from the previous reference's end state (samples in contact per mode).

    python examples/reference_clearance.py [--tracks 8] [--oracles li lqr prev mpc]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
import warnings

import numpy as np

from ogmp.envs.replay import replay_reference
from ogmp.oracles import FLIP_DIRECTIONS, OracleWarning, Track, make_oracle, select_mode
from ogmp.tasks import Platform, get_task

HEIGHTS = (1.0, 1.25, 1.5, 1.75)


def dive_rows(oracle) -> dict[str, float]:
    task = get_task("dive")
    flight = contacts = 0
    tilts, heights, spins = [], [], []
    for direction in FLIP_DIRECTIONS:
        for h in HEIGHTS:
            params = {"direction": direction, "h": h}
            ref = oracle.query(task.start_state(oracle.robot, "flip", params), "flip", params, horizon=None)
            report = replay_reference(ref, "dive", Platform(h, direction))
            flight += report.flight_samples
            contacts += report.flight_contacts
            stance = ref.contact.any(axis=1)
            airborne = np.flatnonzero(~stance)
            if len(airborne) == 0:
                continue
            landing = airborne[-1] + 1
            if landing < len(stance):
                _, x, y, _ = ref.quaternion[landing]
                tilts.append(np.degrees(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1, 1))))
                heights.append(ref.position[landing, 2])
                spins.append(np.linalg.norm(ref.angular_velocity[landing]))
    return {
        "flight_contacts": contacts,
        "flight_samples": flight,
        "tilt": (min(tilts), max(tilts)),
        "base_height": (min(heights), max(heights)),
        "spin": (min(spins), max(spins)),
    }


def parkour_rows(oracle, tracks: int, seed: int = 0) -> dict[str, tuple[int, int]]:
    rng = np.random.default_rng(seed)
    counts: dict[str, list[int]] = {}
    com_x = float(oracle.robot.com_offset_base[0])
    for _ in range(tracks):
        track = Track.random(rng, 3.0)
        state = get_task("parkour").start_state(oracle.robot, "pace", {})
        for _ in range(12):
            mode, params = select_mode(track, state[0] + com_x)
            ref = oracle.query(state, mode, params, terrain=track)
            report = replay_reference(ref, "parkour", track)
            c = counts.setdefault(mode, [0, 0, 0, 0])
            c[0] += report.contacts
            c[1] += len(report.contact)
            c[2] += report.flight_contacts
            c[3] += report.flight_samples
            state = ref.states()[-1]
            if state[0] > track.edges[-1]:
                break
    return {mode: tuple(v) for mode, v in counts.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tracks", type=int, default=8, help="seeded parkour training tracks")
    parser.add_argument("--oracles", nargs="+", default=["li", "lqr", "prev", "mpc"])
    args = parser.parse_args()
    warnings.simplefilter("ignore", OracleWarning)
    start = time.perf_counter()
    print(f"dive: {len(FLIP_DIRECTIONS)} directions × platforms {HEIGHTS} m")
    print(f"{'oracle':>7} {'flight samples in contact':>27} {'landing tilt °':>16} {'base z m':>14} {'|ω| rad/s':>12}")
    for name in args.oracles:
        r = dive_rows(make_oracle(name))
        print(
            f"{name:>7} {r['flight_contacts']:>12d} of {r['flight_samples']:<11d} "
            f"{r['tilt'][0]:6.1f}-{r['tilt'][1]:<6.1f} {r['base_height'][0]:6.2f}-{r['base_height'][1]:<6.2f} "
            f"{r['spin'][0]:5.1f}-{r['spin'][1]:<5.1f}"
        )
    print(f"\nparkour: {args.tracks} seeded 3 m training tracks, each query from the last reference's end")
    print(f"{'oracle':>7} {'mode':>6} {'samples in contact':>22} {'flight samples in contact':>27}")
    for name in args.oracles:
        rows = parkour_rows(make_oracle(name), args.tracks)
        total = [sum(v[i] for v in rows.values()) for i in range(4)]
        for mode, (c, n, fc, fn) in [*rows.items(), ("all", tuple(total))]:
            print(f"{name:>7} {mode:>6} {c:>8d} of {n:<5d} ({c / max(n, 1):5.1%}) {fc:>11d} of {fn:<6d}")
    print(f"\n({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
