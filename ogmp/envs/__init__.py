"""Environments: the parkour and dive tasks of the biped with the oracle in the loop.

Importing this package registers ``ogmp/Parkour-v0`` and ``ogmp/Dive-v0`` with Gymnasium.
"""

import gymnasium as gym

from ogmp.envs.biped_env import BipedTaskEnv, DiveEnv, ParkourEnv
from ogmp.envs.core import OBSERVATION_PARTS, TaskConfig, TaskCore
from ogmp.envs.scene import Scene, platform_boxes, track_boxes
from ogmp.envs.sim import BatchedSim
from ogmp.envs.vector_env import BipedTaskVectorEnv, DiveVectorEnv, ParkourVectorEnv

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
    "track_boxes",
]

_ENVS = {
    "ogmp/Parkour-v0": ("ogmp.envs.biped_env:ParkourEnv", "ogmp.envs.vector_env:ParkourVectorEnv"),
    "ogmp/Dive-v0": ("ogmp.envs.biped_env:DiveEnv", "ogmp.envs.vector_env:DiveVectorEnv"),
}
for _id, (_entry, _vector_entry) in _ENVS.items():
    if _id not in gym.registry:
        gym.register(_id, entry_point=_entry, vector_entry_point=_vector_entry)
