"""Record the batched environments' observations and rewards for fixed seeds and actions.

``python tests/env_golden.py`` writes ``tests/data/env_golden.npz``; ``tests/envs/test_golden.py``
replays the same seeds and actions and requires bitwise-identical observations, rewards and episode
ends (on one machine: another CPU may round differently, and then the file is regenerated there).
Re-recorded: when the flips began to clear the platform (ModeTiming.flip_schedule "clearance"), when
lqr and prev moved to the time-varying law over the contact schedule (law="schedule"), and when the plans
got their push-offs, ballistic hops and landings and the MPC the legs' force bound (the references issue),
and when the joints got their armature (0.01 kg·m², the standing robot chattered at the 2 ms step).
The file pins behaviour across refactors: a change that *means* to change what the environments
compute (a new reference, a new reward) regenerates it with this script and says so in its commit.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the test session (conftest): BLAS threads change rounding

import pathlib

import numpy as np

GOLDEN = pathlib.Path(__file__).resolve().parent / "data" / "env_golden.npz"
#: (task, oracle) pairs recorded; each: 4 worlds, 70 control steps, seeded Gaussian joint targets
CASES: tuple[tuple[str, str], ...] = (("dive", "prev"), ("dive", "mpc"), ("parkour", "prev"), ("parkour", "li"))
WORLDS, STEPS, SEED = 4, 70, 123


def record(task: str, oracle: str) -> dict[str, np.ndarray]:
    """Observations ``(STEPS + 1, WORLDS, obs)``, rewards, terminated and truncated ``(STEPS, WORLDS)``."""
    import gymnasium as gym

    import ogmp.envs  # noqa: F401  (registers the ids)

    env_id = {"dive": "ogmp/Dive-v0", "parkour": "ogmp/Parkour-v0"}[task]
    env = gym.make_vec(env_id, num_envs=WORLDS, vectorization_mode="vector_entry_point", oracle=oracle)
    nominal = env.unwrapped.core.nominal_q[7:17]
    rng = np.random.default_rng(SEED)
    obs, _ = env.reset(seed=SEED)
    out = {"obs": [obs], "rewards": [], "terminated": [], "truncated": []}
    for _ in range(STEPS):
        actions = nominal[None, :] + rng.normal(0.0, 0.25, (WORLDS, 10))
        obs, rewards, terminated, truncated, _ = env.step(actions)
        for key, value in (("obs", obs), ("rewards", rewards), ("terminated", terminated), ("truncated", truncated)):
            out[key].append(np.array(value))
    env.close()
    return {k: np.array(v) for k, v in out.items()}


def main() -> None:
    arrays = {}
    for task, oracle in CASES:
        for key, value in record(task, oracle).items():
            arrays[f"{task}_{oracle}_{key}"] = value
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(GOLDEN, **arrays)
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
