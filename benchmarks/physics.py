"""Physics throughput of the biped scene: the bare ``mj_step`` ceiling against :class:`BatchedSim`.

For each physics configuration (the paper's 0.5 ms PGS + Euler, and Newton + implicitfast at 1 and
2 ms) and 1, 16 and 64 worlds, the script measures control steps per second (one control step =
0.03 s = ``substeps`` physics steps) of

* ``bare``: a Python loop of ``mj_step(model, data)`` one physics step at a time (the paper's code
  pattern, without its Python PD law), the baseline;
* ``nstep``: ``BatchedSim(nthread=0)``: MuJoCo's rollout of all worlds on the calling thread;
* ``pool``: ``BatchedSim()``: the same rollout on a thread pool of one thread per CPU,

with zero joint targets from the nominal stance, and prints each as a ratio to ``bare`` measured in the
same run. It also reports the base height after 1 s, which shows whether the PD gains hold the robot.

Usage::

    python benchmarks/physics.py [--seconds S]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse

import mujoco
import numpy as np
from common import steps_per_second

from ogmp.envs import Scene
from ogmp.envs.sim import BatchedSim

CONFIGS = (
    ("0.5 ms PGS Euler", 0.0005, mujoco.mjtSolver.mjSOL_PGS, mujoco.mjtIntegrator.mjINT_EULER),
    ("1 ms Newton implicitfast", 0.001, mujoco.mjtSolver.mjSOL_NEWTON, mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
    ("2 ms Newton implicitfast", 0.002, mujoco.mjtSolver.mjSOL_NEWTON, mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
)
WORLDS = (1, 16, 64)


def scene_for(timestep: float, solver: int, integrator: int) -> Scene:
    scene = Scene(max_boxes=8, timestep=timestep)
    scene.template.opt.solver = solver
    scene.template.opt.integrator = integrator
    return scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="timing per measurement [s]")
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs; control period 0.03 s; zero joint targets from the nominal stance")
    print(f"{'physics':<26} {'worlds':>6} {'bare ctrl/s':>12} {'nstep':>16} {'pool':>16} {'base z @1s':>11}")
    for name, timestep, solver, integrator in CONFIGS:
        scene = scene_for(timestep, solver, integrator)
        substeps = round(0.03 / timestep)
        for n in WORLDS:
            models = [scene.model() for _ in range(n)]
            datas = [mujoco.MjData(m) for m in models]
            for m, d in zip(models, datas, strict=True):
                mujoco.mj_resetDataKeyframe(m, d, m.key("nominal").id)

            def bare(models=models, datas=datas, substeps=substeps) -> None:
                for m, d in zip(models, datas, strict=True):
                    for _ in range(substeps):
                        mujoco.mj_step(m, d)

            sims = {k: BatchedSim(n, scene, nthread=t) for k, t in (("nstep", 0), ("pool", None))}
            zero = np.zeros((n, 10))
            r_bare = steps_per_second(bare, n, args.seconds)
            r = {k: steps_per_second(lambda s=s, z=zero: s.step(z), n, args.seconds) for k, s in sims.items()}
            probe = BatchedSim(1, scene, nthread=0)
            for _ in range(round(1.0 / 0.03)):
                probe.step(np.zeros((1, 10)))
            print(
                f"{name:<26} {n:>6} {r_bare:>12,.0f} {r['nstep']:>9,.0f} ({r['nstep'] / r_bare:.2f}×)"
                f" {r['pool']:>9,.0f} ({r['pool'] / r_bare:.2f}×) {probe.qpos[0, 2]:>10.3f}"
            )


if __name__ == "__main__":
    main()
