"""Render a rollout of an ogmp environment to an animated GIF (and a contact sheet PNG of its frames).

    MUJOCO_GL=egl python examples/render_rollout.py --env dive --policy nominal --out out/dive.gif

``--policy nominal`` holds the nominal joint targets, ``random`` samples the action space (seeded);
``--ghost`` (default on) draws the oracle reference's base pose as a translucent green robot.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import pathlib

import gymnasium as gym
import numpy as np
from PIL import Image

import ogmp.envs  # noqa: F401  (registers the environments)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", choices=("dive", "parkour"), default="dive")
    parser.add_argument("--policy", choices=("nominal", "random"), default="nominal")
    parser.add_argument("--oracle", default="prev")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=1, help="keep every n-th frame")
    parser.add_argument("--no-ghost", action="store_true")
    parser.add_argument("--test", action="store_true", help="the test environment (ends only on a fall)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/rollout.gif"))
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    env_id = {"dive": "ogmp/Dive-v0", "parkour": "ogmp/Parkour-v0"}[args.env]
    env = gym.make(env_id, render_mode="rgb_array", oracle=args.oracle, ghost=not args.no_ghost, test=args.test)
    core = env.unwrapped.core
    _, info = env.reset(seed=args.seed)
    print(f"{env_id}: first mode {info['mode']} {info['params']}")
    rng = np.random.default_rng(args.seed)
    frames = [env.render()]
    total = 0.0
    for step in range(args.steps):
        action = core.nominal_q[7:] if args.policy == "nominal" else rng.uniform(-0.5, 0.5, 10) + core.nominal_q[7:]
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        if step % args.every == 0:
            frames.append(env.render())
        if terminated or truncated:
            end = "terminated" if terminated else "truncated"
            print(f"episode ended at step {step + 1} ({end}), mode {info['mode']}")
            break
    env.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=30 * args.every, loop=0)
    os.replace(tmp, args.out)
    # contact sheet: up to 12 frames in a grid, for looking at a rollout frame by frame
    pick = np.linspace(0, len(frames) - 1, min(12, len(frames))).astype(int)
    h, w, _ = frames[0].shape
    cols = 4
    rows = -(-len(pick) // cols)
    sheet = np.full((rows * h, cols * w, 3), 255, dtype=np.uint8)
    for k, i in enumerate(pick):
        r, c = divmod(k, cols)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = frames[i]
    sheet_path = args.out.with_suffix(".png")
    Image.fromarray(sheet).save(sheet_path)
    print(f"return {total:.2f} over {len(frames) - 1} steps; wrote {args.out} and {sheet_path}")


if __name__ == "__main__":
    main()
