"""A third task is one new definition: a Task subclass, registered, runs in every layer without edits."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

from ogmp.tasks import QueryCase, Task, TerrainBatch, get_task, register_task, standing_state, task_names


class FlatTerrainBatch(TerrainBatch):
    def __init__(self, n_worlds: int) -> None:
        self.n = n_worlds

    def set(self, world: int, variant: Any) -> None:
        pass

    def height(self, x, y, worlds):
        return np.zeros_like(x)


class StrollTask(Task):
    """Pace on flat ground at a drawn speed: the smallest task there is."""

    name: ClassVar[str] = "stroll"
    modes: ClassVar[tuple[str, ...]] = ("pace",)
    gym_id: ClassVar[str] = "ogmp/Stroll-v0"
    weights: ClassVar[tuple[float, float, float]] = (1.0, 1.0, 0.0)
    rho: ClassVar[float] = 0.4
    episode_steps: ClassVar[int] = 60
    test_episode_steps: ClassVar[int] = 90
    observations: ClassVar[tuple[str, ...]] = ("clock", "mode")
    max_boxes: ClassVar[int] = 1
    reset_options: ClassVar[tuple[str, ...]] = ("speed",)

    def draw_variant(self, rng, config, options):
        return float(options.get("speed", rng.uniform(0.2, 0.8)))

    def scene_boxes(self, variant, config):
        return np.array([[0.0, 0.0, -0.5, 20.0, 2.0, 0.5]]), -1.0  # one slab whose top is the ground at 0

    def terrain_batch(self, n_worlds, config):
        return FlatTerrainBatch(n_worlds)

    def start_qpos(self, nominal_qpos, variant):
        return nominal_qpos.copy()

    def next_command(self, variant, state, first, config, robot):
        return "pace", {"v": variant}

    def query_cases(self, robot, n_per_mode, rng, horizon=30):
        return [QueryCase("pace", {"v": float(rng.uniform(0.2, 0.8))}, standing_state(robot), None, horizon)
                for _ in range(n_per_mode)]  # fmt: skip


@pytest.fixture
def stroll():
    from ogmp.envs import register_envs
    from ogmp.tasks import base

    task = register_task(StrollTask())
    register_envs()
    yield task
    base._TASKS.pop(task.name)  # leave the registry as the other tests expect it
    gym.registry.pop(task.gym_id)


def test_a_new_task_runs_in_every_layer(stroll):
    from ogmp.analysis import task_cases
    from ogmp.encoder import build_dataset
    from ogmp.envs import TaskConfig
    from ogmp.oracles import make_oracle
    from ogmp.train import TrainConfig

    assert "stroll" in task_names() and get_task("stroll") is stroll
    env = gym.make("ogmp/Stroll-v0")
    obs, info = env.reset(seed=0, options={"speed": 0.5})
    assert info["mode"] == "pace" and info["params"] == {"v": 0.5}
    for _ in range(40):  # past the first re-plan (Δt = 30)
        obs, reward, terminated, truncated, _ = env.step(env.unwrapped.core.nominal_q[7:].astype(np.float32))
        assert np.isfinite(obs).all() and np.isfinite(reward)
        if terminated or truncated:
            break
    with pytest.raises(ValueError, match=r"options\.track: only the parkour task takes it"):
        env.reset(options={"track": None})
    config = TaskConfig.for_task("stroll")
    assert (config.weights, config.rho, config.episode_steps) == ((1.0, 1.0, 0.0), 0.4, 60)
    assert config.as_test().episode_steps == 90
    assert TrainConfig(task="stroll").task_config().task == "stroll"
    assert len(task_cases("stroll", make_oracle("li").robot, 3)) == 3
    assert len(build_dataset("stroll", make_oracle("li"), n_variants=3, n_states=1)) == 3
    env.close()
