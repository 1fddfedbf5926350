"""The batched environment: make_vec, same-step autoreset, determinism, shared core."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import ogmp.envs  # noqa: F401
from ogmp.envs import BipedTaskVectorEnv, DiveVectorEnv


def test_make_vec_builds_the_batched_env():
    env = gym.make_vec("ogmp/Parkour-v0", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = env.reset(seed=0)
    assert isinstance(env, BipedTaskVectorEnv) and env.config.task == "parkour"
    assert obs.shape == (3, env.single_observation_space.shape[0])
    assert env.observation_space.contains(obs)
    obs, rewards, terminated, truncated, info = env.step(np.zeros((3, 10)))
    assert rewards.shape == terminated.shape == truncated.shape == (3,)
    assert info["position_error"].shape == (3,)


def test_episodes_reset_in_the_step_that_ends_them():
    env = DiveVectorEnv(num_envs=4, nthread=0)
    env.reset(seed=1)
    for _ in range(60):
        obs, _, terminated, truncated, info = env.step(np.zeros((4, 10)))
        done = terminated | truncated
        if done.any():
            i = int(np.flatnonzero(done)[0])
            assert info["_final_obs"][i]
            assert not np.array_equal(info["final_obs"][i], obs[i])
            assert env.core.steps[i] == 0  # the new episode has begun
            assert env.core.worlds[i].ref.mode.mode == "flip"
            return
    raise AssertionError("zero actions should end a dive episode within 60 steps")


def test_same_seed_same_batch():
    actions = np.random.default_rng(2).normal(0.0, 0.2, (20, 2, 10))

    def run():
        env = DiveVectorEnv(num_envs=2)
        out = [env.reset(seed=7)[0]]
        for a in actions:
            out.append(env.step(a)[0])
        return np.array(out)

    np.testing.assert_array_equal(run(), run())
