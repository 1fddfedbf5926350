"""Is a dive's landing feasible at all? A cross-entropy search over open-loop joint-target offsets around
the flip's touchdown, on top of the untrained prior (``action_offset="reference"``, the action 0), in the
test environment (only a fall ends an episode).

    python examples/landing_search.py [--direction front] [--heights 1.0] [--full] [--iterations 25]
        [--population 128] [--sigma 0.3] [--knots -6 -3 0 3 6 12 20] [--lead 6] [--after 60]

Each candidate is one offset per joint group (hip pitch, knee, ankle; both legs alike) at each knot [control
steps from the reference's touchdown], linearly interpolated between knots and 0 before the first; it is
scored over the ``--heights`` (mean) by the steps it survives up to ``--after`` steps past the touchdown,
half a point per step for the trunk's uprightness (cos of its tilt), and 50 for a landed flip (2π ± π/4
about the commanded axis, upright, on the ground below the platform). Every start is the flip's reference
``--lead`` samples before its touchdown (``reset_world`` option ``reference_sample``), or with ``--full``
the episode's true start on the platform (the prior's own take-off). The elite eighth of each population
sets the next mean and spread (spread floored at 0.03 rad). Per iteration it prints how many of the
population's episodes landed a flip and whether the mean candidate does.

A landing that no open-loop offset finds from the reference's own touchdown state is not one a policy can be
expected to learn; one that only a narrow set of offsets finds, differently for neighbouring heights, needs
feedback (the policy's job).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses

import numpy as np

from ogmp.envs import TaskCore
from ogmp.envs.core import TaskConfig
from ogmp.oracles import FLIP_DIRECTIONS

JOINT_GROUPS = ("hip_pitch", "knee", "ankle")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--direction", default="front", choices=FLIP_DIRECTIONS)
    parser.add_argument("--heights", type=float, nargs="+", default=[1.0])
    parser.add_argument("--full", action="store_true", help="start on the platform, not before the touchdown")
    parser.add_argument("--iterations", type=int, default=25)
    parser.add_argument("--population", type=int, default=128)
    parser.add_argument("--sigma", type=float, default=0.3, help="initial spread of the offsets [rad]")
    parser.add_argument("--knots", type=int, nargs="+", default=[-6, -3, 0, 3, 6, 12, 20])
    parser.add_argument("--lead", type=int, default=6, help="samples before the touchdown the episodes start")
    parser.add_argument("--after", type=int, default=60, help="steps after the touchdown an episode is scored")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.population < 8 or args.iterations < 1 or args.sigma <= 0 or args.lead < 1 or args.after < 1:
        parser.error("--population >= 8, --iterations >= 1, --sigma > 0, --lead >= 1 and --after >= 1")
    if sorted(args.knots) != args.knots or len(set(args.knots)) != len(args.knots):
        parser.error("--knots must increase")
    config = TaskConfig.dive(
        action_offset="reference", landing_pose="straight", timing={"flip_landing_feet": "momentum"}
    ).as_test()
    heights, population = args.heights, args.population
    core = TaskCore(dataclasses.replace(config, episode_steps=400), population * len(heights))
    model = core.sim.models[0]
    names = [model.joint(int(model.actuator_trnid[k, 0])).name for k in range(model.nu)]
    groups = [[k for k, name in enumerate(names) if name.endswith(group)] for group in JOINT_GROUPS]
    knots = np.asarray(args.knots, dtype=float)
    rng = np.random.default_rng(args.seed)
    mean = np.zeros((len(groups), len(knots)))
    spread = np.full_like(mean, args.sigma)
    for iteration in range(args.iterations):
        candidates = mean + spread * rng.standard_normal((population, *mean.shape))
        candidates[0] = mean
        score, flipped = _score(core, candidates, groups, knots, heights, args)
        elite = np.argsort(score)[-population // 8 :]
        mean, spread = candidates[elite].mean(axis=0), np.maximum(candidates[elite].std(axis=0), 0.03)
        print(
            f"iteration {iteration:>3}: {int(flipped.sum()):>4} of {flipped.size} episodes landed a flip; "
            f"the mean candidate landed {int(flipped[0].sum())} of {len(heights)}",
            flush=True,
        )
    for group, row in zip(JOINT_GROUPS, mean, strict=True):
        print(f"{group:<9} offsets at knots {args.knots}: {np.round(row, 2).tolist()}")


def _score(core: TaskCore, candidates: np.ndarray, groups: list[list[int]], knots: np.ndarray,
           heights: list[float], args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Run every candidate at every height: its mean score ``(P,)`` and landed flips ``(P, H)``."""
    n = len(candidates) * len(heights)
    touchdown = np.zeros(n, dtype=int)  # the step of each episode's touchdown
    for i in range(n):
        options = {"direction": args.direction, "height": heights[i % len(heights)]}
        core.reset_world(i, seed=args.seed + i, options=options)
        ref = core.worlds[i].ref
        k = ref.touchdown_sample()
        if args.full:
            touchdown[i] = k
        else:
            core.reset_world(i, seed=args.seed + i, options={**options, "reference_sample": k - args.lead})
            touchdown[i] = args.lead
    offsets = np.repeat(candidates, len(heights), axis=0)  # (n, groups, knots)
    end = touchdown + args.after
    alive = np.ones(n, dtype=bool)
    score, flipped = np.zeros(n), np.zeros(n, dtype=bool)
    for step in range(int(end.max())):
        since = step - touchdown
        actions = np.zeros((n, core.sim.nu))
        for g, columns in enumerate(groups):
            values = np.array([np.interp(since[i], knots, offsets[i, g], left=0.0) for i in range(n)])
            actions[:, columns] = values[:, None]
        _, _, terminated, _, info = core.step(actions)
        quaternion = core.sim.state[:, core.sim.qpos_columns][:, 3:7]
        upright = 1.0 - 2.0 * (quaternion[:, 1] ** 2 + quaternion[:, 2] ** 2)
        scored = alive & (step < end)
        score[scored] += 1.0 + 0.5 * upright[scored]
        last = scored & (step + 1 == end)
        flipped[last] = info["flipped"][last]
        alive &= ~terminated
    score += 50.0 * flipped
    return score.reshape(len(candidates), len(heights)).mean(axis=1), flipped.reshape(len(candidates), len(heights))


if __name__ == "__main__":
    main()
