"""Environments: the tasks of the biped with the oracle in the loop.

Importing this package registers every registered task's environment with Gymnasium under its
:attr:`~ogmp.tasks.Task.gym_id` (``ogmp/Parkour-v0``, ``ogmp/Dive-v0``); after registering a task of
your own, call :func:`register_envs` to give it its id too.
"""

import functools

import gymnasium as gym

from ogmp.envs.biped_env import BipedTaskEnv, DiveEnv, ParkourEnv, task_env
from ogmp.envs.core import OBSERVATION_PARTS, TaskConfig, TaskCore
from ogmp.envs.scene import Scene, platform_boxes, track_boxes
from ogmp.envs.sim import BatchedSim
from ogmp.envs.vector_env import BipedTaskVectorEnv, DiveVectorEnv, ParkourVectorEnv, task_vector_env
from ogmp.tasks import get_task, task_names

__all__ = [
    "OBSERVATION_PARTS",
    "BatchedSim",
    "BipedTaskEnv",
    "BipedTaskVectorEnv",
    "DiveEnv",
    "DiveVectorEnv",
    "ParkourEnv",
    "ParkourVectorEnv",
    "Scene",
    "TaskConfig",
    "TaskCore",
    "platform_boxes",
    "register_envs",
    "task_env",
    "task_vector_env",
    "track_boxes",
]


def register_envs() -> list[str]:
    """Register the Gymnasium id of every registered task not registered yet; returns the ids."""
    ids = []
    for name in task_names():
        env_id = get_task(name).gym_id
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point=functools.partial(task_env, name),
                vector_entry_point=functools.partial(task_vector_env, name),
            )
        ids.append(env_id)
    return ids


register_envs()
