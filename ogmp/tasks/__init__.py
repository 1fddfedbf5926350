"""Tasks: the definitions every layer above the oracles asks for (modes, W, ρ, episode lengths, variants,
terrain, the next command, start states and query cases).

>>> from ogmp.tasks import get_task, task_names
>>> task_names()
['parkour', 'dive']
>>> get_task("dive").weights
(0.0, 0.0, 1.0)
"""

from ogmp.oracles import FLIP_DIRECTIONS, FLIP_VECTORS
from ogmp.tasks.base import (
    QueryCase,
    Task,
    TerrainBatch,
    get_task,
    register_task,
    standing_state,
    task_names,
    task_of_mode,
)
from ogmp.tasks.dive import DiveTask, Platform
from ogmp.tasks.parkour import ParkourTask

register_task(ParkourTask())
register_task(DiveTask())

__all__ = [
    "FLIP_DIRECTIONS",
    "FLIP_VECTORS",
    "DiveTask",
    "ParkourTask",
    "Platform",
    "QueryCase",
    "Task",
    "TerrainBatch",
    "get_task",
    "register_task",
    "standing_state",
    "task_names",
    "task_of_mode",
]
