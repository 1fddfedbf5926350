"""Is MuJoCo's step small enough for this robot? Stand it at its nominal pose at several physics steps.

    python examples/standing_check.py [--robot FILE.xml] [--timesteps 0.002 0.001 0.0005] [--kp KP --kv KV]

Per step: the trunk's pitch over the last second (range and mean) and where the base ended, against the
smallest step given (taken as converged). A range of more than a fraction of a degree, or a base that
walked, at the envs' step (``TaskConfig.timestep``, 2 ms) means the joint servos chatter there: give the
robot's joints armature (its actuators' reflected rotor inertia) or the envs a smaller step.
"""

from __future__ import annotations

import argparse

import numpy as np

from ogmp.analysis.physics import standing_still


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", default=None, help="the robot's MJCF (default: the packaged biped)")
    parser.add_argument("--timesteps", type=float, nargs="+", default=[0.002, 0.001, 0.0005])
    parser.add_argument("--kp", type=float, default=None, help="servo gain [N·m/rad] (default: the envs')")
    parser.add_argument("--kv", type=float, default=None, help="servo damping [N·m·s/rad] (default: the envs')")
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    results = [
        standing_still(args.robot, timestep=t, kp=args.kp, kv=args.kv, seconds=args.seconds) for t in args.timesteps
    ]
    converged = min(results, key=lambda r: r.timestep)
    print(f"{'step [ms]':>9}  {'pitch range [deg]':>17}  {'pitch mean [deg]':>16}  {'base off the converged [m]':>26}")
    for r in results:
        off = float(np.linalg.norm(r.base_position - converged.base_position))
        print(f"{r.timestep * 1e3:9.2f}  {r.pitch_range_deg:17.2f}  {r.pitch_mean_deg:16.2f}  {off:26.3f}")


if __name__ == "__main__":
    main()
