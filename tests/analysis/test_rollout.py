"""The rollout-based ε estimator against a hand computation of the same closed-loop run."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ogmp.analysis.rollout_epsilon import NominalPoseController, rollout_epsilon
from ogmp.envs import TaskConfig
from ogmp.envs.vector_env import BipedTaskVectorEnv
from ogmp.oracles import Track, TrackElement

FLAT = Track((TrackElement("flat", 20.0),))
STAND = {"track": FLAT, "mode": "settle", "params": {"v": 0.0}}


def test_rollout_epsilon_of_standing_matches_a_hand_computation():
    task = replace(TaskConfig.parkour().as_test(), episode_steps=60)
    controller = NominalPoseController(np.zeros(10))
    env = BipedTaskVectorEnv(task, 1)
    controller.nominal = env.core.nominal_q[7:].copy()
    result = rollout_epsilon(task, controller, episodes=2, num_envs=1, seed=0, weights=(1, 1, 1), options=STAND)
    assert result.success == [True, True]
    # by hand: the same run, the base against the reference sample of each step
    env.reset(seed=0, options=STAND)
    errors = []
    for _ in range(60):
        env.step(controller.nominal[None, :])
        ref = env.core.worlds[0].ref
        sample = env.core._ref_sample(0)
        errors.append(np.linalg.norm(env.core.sim.qpos[0, :3] - ref.position[sample]))
    assert max(errors) == pytest.approx(result.episode_max[0], rel=1e-9)
    assert result.epsilon == pytest.approx(max(result.episode_max), rel=1e-12)
    assert 0.0 < result.epsilon < 0.3  # the nominal PD pose sways (about 0.15 m here) but stays up
    assert result.quantiles["0.5"] <= result.quantiles["0.99"] <= result.epsilon


def test_failed_rollouts_are_left_out():
    """Holding the nominal pose on the dive platform never flips: every episode still ends by the time
    limit (standing on the platform) or a fall, and only the former count."""
    task = replace(TaskConfig.dive().as_test(), episode_steps=40)
    controller = NominalPoseController(BipedTaskVectorEnv(task, 1).core.nominal_q[7:])
    result = rollout_epsilon(task, controller, episodes=2, num_envs=2, seed=0)
    assert len(result.success) == 2
    ok = [m for m, s in zip(result.episode_max, result.success, strict=True) if s]
    assert (np.isnan(result.epsilon) and not ok) or result.epsilon == pytest.approx(max(ok))
    with pytest.raises(ValueError, match="episodes"):
        rollout_epsilon(task, controller, episodes=0)
