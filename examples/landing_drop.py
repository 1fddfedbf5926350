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

import numpy as np

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.models.limits import force_profile


def lowest_base(core: TaskCore, joints: np.ndarray, speed: float, steps: int = 25) -> float:
    """Drop world 0 with its soles 5 mm over the ground at ``speed`` [m/s] down, the PD targets held at
    ``joints``; the lowest base height [m] over ``steps`` control steps."""
    qpos = core.nominal_q.copy()
    qpos[:7] = [-2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]  # behind the platform, over the ground
    qpos[7:] = joints
    core.sim.reset(0, qpos=qpos, qvel=np.zeros(core.sim.nv))
    data = core.sim.data(0)
    soles = min(data.site_xpos[data.model.site(name).id][2] for name in core.robot.foot_names)
    qpos[2] = -soles + 0.005
    qvel = np.zeros(core.sim.nv)
    qvel[2] = -speed
    core.sim.reset(0, qpos=qpos, qvel=qvel)
    lowest = np.inf
    for _ in range(steps):
        core.sim.step(joints[None, :])
        lowest = min(lowest, float(core.sim.state[0, core.sim.qpos_columns][2]))
    return lowest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=[3.5, 4.0, 4.5, 5.0])
    parser.add_argument("--extensions", type=float, nargs="+", default=[0.1, 0.15, 0.18])
    args = parser.parse_args()
    core = TaskCore(TaskConfig.dive(), 1)
    core.reset_world(0, seed=0)
    profile = force_profile(core.robot)
    print(f"{'extension [m]':>13}  " + "  ".join(f"{v:>5.1f} m/s" for v in args.speeds))
    for extension in args.extensions:
        joints = np.array([np.interp(extension, profile.offsets, profile.configurations[:, 7 + k])
                           for k in range(core.sim.nu)])  # fmt: skip
        lows = [lowest_base(core, joints, speed) for speed in args.speeds]
        print(f"{extension:>13.2f}  " + "  ".join(f"{z:>7.2f} m" for z in lows))


if __name__ == "__main__":
    main()
