"""What the packaged biped's legs can stop: the robot dropped upright onto flat ground at a vertical speed,
its joints held at one leg pose by the PD targets (the force profile's upright pose ``--extensions`` m over
standing; 0.18 is its straightest), and the lowest base height that follows (the paper's test env calls a
base under 0.3 m a fall).

A dive's landing comes down at 4-6 m/s (the fall from a 1.0-1.75 m platform). Held straight, the legs act
as struts and the landing is stopped by the contact with the base still at about 0.63 m; held bent, the
knees' 50 N·m give way and the base sinks to the ground. This is why ``TaskConfig.landing_pose="straight"``.

    python examples/landing_drop.py [--speeds 3.5 4 4.5 5] [--extensions 0.1 0.15 0.18]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse

from ogmp.analysis.landing import drop_lowest_base, upright_leg_pose
from ogmp.envs.core import TaskConfig, TaskCore


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=[3.5, 4.0, 4.5, 5.0])
    parser.add_argument("--extensions", type=float, nargs="+", default=[0.1, 0.15, 0.18])
    args = parser.parse_args()
    core = TaskCore(TaskConfig.dive(), 1)
    core.reset_world(0, seed=0)
    print(f"{'extension [m]':>13}  " + "  ".join(f"{v:>5.1f} m/s" for v in args.speeds))
    for extension in args.extensions:
        joints = upright_leg_pose(core, extension)
        lows = [drop_lowest_base(core, joints, speed) for speed in args.speeds]
        print(f"{extension:>13.2f}  " + "  ".join(f"{z:>7.2f} m" for z in lows))


if __name__ == "__main__":
    main()
