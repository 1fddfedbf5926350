"""What a task is: its modes, weights and episode settings, its variants and their terrain, the mode it
commands next, and its canonical start states and query cases.

A :class:`Task` sits between the oracles and everything that runs a task (the encoder's dataset, the
environments, ε estimation, training): each of those asks the task instead of branching on its name.
A new task is one subclass registered with :func:`register_task` (see ``ARCHITECTURE.md``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ogmp.oracles import Terrain

Array = NDArray[np.float64]

__all__ = [
    "QueryCase",
    "Task",
    "TerrainBatch",
    "get_task",
    "register_task",
    "standing_state",
    "task_names",
    "task_of_mode",
]


def standing_state(robot: Any, height: float = 0.0) -> Array:
    """The robot standing at the nominal pose at the origin, ``height`` m up (on a platform), facing +x:
    a flat base state ``(13,)`` as :class:`~ogmp.oracles.BaseState` orders it."""
    return np.array([0.0, 0.0, robot.nominal_base_height + height, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0.0])


@dataclass(frozen=True)
class QueryCase:
    """One oracle query of a task: ``mode`` with ``params`` from ``state (13,)`` on ``terrain``,
    ``horizon`` steps (``None``: the mode's natural length, used for flips)."""

    mode: str
    params: dict[str, Any]
    state: Array
    terrain: Terrain | None = None
    horizon: int | None = 30


class TerrainBatch(ABC):
    """The terrain of ``n`` worlds of one task as arrays, for heights under many points at once."""

    @abstractmethod
    def set(self, world: int, variant: Any) -> None:
        """Give ``world`` the terrain of ``variant``."""

    @abstractmethod
    def height(self, x: Array, y: Array, worlds: NDArray[np.int64]) -> Array:
        """Terrain height [m] under the points ``x, y (n, P)`` [m, world] of ``worlds (n,)``."""

    def fall_surface(self, x: Array, y: Array, worlds: NDArray[np.int64]) -> Array:
        """The height [m] a fall is measured from under the points ``x, y (n, P)`` of ``worlds (n,)``: the
        terrain's own (:meth:`height`), unless a task's terrain has pits a robot must not stand in."""
        return self.height(x, y, worlds)


class Task(ABC):
    """One task (paper Sec. III-A). Class attributes hold its definition; methods its behaviour.

    ==========================  =========================================================================
    attribute                   meaning
    ==========================  =========================================================================
    ``name``                    the task's name (``--task``, ``TaskConfig.task``)
    ``modes``                   its behaviour modes (paper Table I), in the order of the mode one-hot
    ``gym_id``                  the Gymnasium id its environment is registered under
    ``weights``                 W over the base position (x, y, z) of ``‖x − x_ref‖_W`` (Eq. 12)
    ``rho``                     the default exploration bound ρ [m]
    ``episode_steps``           training episode length [control steps]
    ``test_episode_steps``      test episode length [control steps]
    ``observations``            the observation parts beyond proprioception (paper Table II)
    ``max_boxes``               terrain boxes its scenes need
    ``reset_options``           the ``reset(options=...)`` keys that choose its variant
    ==========================  =========================================================================
    """

    name: ClassVar[str]
    modes: ClassVar[tuple[str, ...]]
    gym_id: ClassVar[str]
    weights: ClassVar[tuple[float, float, float]]
    rho: ClassVar[float]
    episode_steps: ClassVar[int]
    test_episode_steps: ClassVar[int]
    observations: ClassVar[tuple[str, ...]]
    max_boxes: ClassVar[int]
    reset_options: ClassVar[tuple[str, ...]] = ()
    #: the arrays a file of recorded states (``TaskConfig.rsi_states``) holds for each record's variant,
    #: beside ``step``, ``qpos`` and ``qvel`` (empty: the task takes no recorded states)
    record_keys: ClassVar[tuple[str, ...]] = ()

    def config_defaults(self) -> dict[str, Any]:
        """The task's training-environment settings (``TaskConfig`` fields)."""
        return {
            "task": self.name,
            "episode_steps": self.episode_steps,
            "rho": self.rho,
            "weights": self.weights,
            "observations": self.observations,
        }

    def test_overrides(self) -> dict[str, Any]:
        """What the paper's test environment changes (``TaskConfig.as_test``)."""
        return {"episode_steps": self.test_episode_steps, "track_length": 10.0}

    # ------------------------------------------------------------ variants
    def check_options(self, options: Mapping[str, Any]) -> None:  # noqa: B027 (an optional hook)
        """``ValueError`` naming the key if a task-specific reset option has a bad value (default: none)."""

    @abstractmethod
    def draw_variant(self, rng: np.random.Generator, config: Any, options: Mapping[str, Any]) -> Any:
        """The episode's task variant: from ``options`` where given, else drawn from ``rng``."""

    def record_options(self, records: Mapping[str, Any], k: int) -> dict[str, Any]:
        """The reset options that start an episode at record ``k`` of ``records`` (the arrays of
        :attr:`record_keys`, ``step``, ``qpos``, ``qvel``): its variant, and the robot's state where the
        task re-plans from it (then the env queries the oracle from that state instead of continuing the
        first reference from the record's step). ``ValueError`` for a task that takes no records."""
        raise ValueError(f"rsi_states: the {self.name} task takes no recorded states")

    @abstractmethod
    def scene_boxes(self, variant: Any, config: Any) -> tuple[Array, float]:
        """The variant's terrain as scene boxes ``(k, 6)`` (centre, half sizes) and the ground height."""

    @abstractmethod
    def terrain_batch(self, n_worlds: int, config: Any) -> TerrainBatch:
        """Arrays for the terrain of ``n_worlds`` worlds of this task."""

    def oracle_terrain(self, variant: Any, config: Any) -> Terrain | None:
        """The terrain the oracle is told of for ``variant`` (``None``: flat ground at 0)."""
        return None

    def commanded_turn_axis(self, variant: Any) -> Array | None:
        """The world-frame unit axis ``(3,)`` the base is commanded to turn about over an episode of
        ``variant`` (a flip's), or None for a task that commands no turn."""
        return None

    @abstractmethod
    def start_qpos(self, nominal_qpos: Array, variant: Any) -> Array:
        """The episode's initial generalised positions ``(nq,)`` from the robot's nominal ones."""

    @abstractmethod
    def next_command(
        self, variant: Any, state: Array, first: bool, config: Any, robot: Any, *, pace_speed: float | None = None
    ) -> tuple[str, dict[str, Any]]:
        """The ``(mode, params)`` to query from base state ``state (13,)``; ``first`` at the episode's start;
        ``pace_speed`` [m/s] the episode's commanded pace speed where a curriculum drew one (None: the
        config's; tasks without a pace ignore it)."""

    # ------------------------------------------------------- canonical queries
    def start_state(self, robot: Any, mode: str, params: Mapping[str, Any]) -> Array:
        """The canonical start state ``(13,)`` of a query of ``mode`` (standing, unless the mode says)."""
        return standing_state(robot)

    @abstractmethod
    def query_cases(self, robot: Any, n_per_mode: int, rng: np.random.Generator, horizon: int = 30) -> list[QueryCase]:
        """``n_per_mode`` seeded queries for every mode (ε estimation, the analyses)."""


_TASKS: dict[str, Task] = {}


def register_task(task: Task) -> Task:
    """Register ``task`` under ``task.name`` (its environment is registered with Gymnasium by
    :mod:`ogmp.envs`)."""
    if not isinstance(task, Task):
        raise ValueError(f"task: expected an ogmp.tasks.Task instance, got {task!r}")
    existing = _TASKS.get(task.name)
    if existing is not None and type(existing) is not type(task):
        raise ValueError(f"task: {task.name!r} is already registered to {type(existing).__qualname__}")
    _TASKS[task.name] = task
    return task


def get_task(name: str) -> Task:
    """The registered task ``name``; ``ValueError`` naming it if there is none."""
    task = _TASKS.get(name) if isinstance(name, str) else None
    if task is None:
        raise ValueError(f"task: unknown task {name!r}; expected one of {task_names()}")
    return task


def task_names() -> list[str]:
    """The registered tasks' names, in registration order."""
    return list(_TASKS)


def task_of_mode(mode: str) -> Task:
    """The first registered task whose modes include ``mode``; ``ValueError`` naming it if none does."""
    for task in _TASKS.values():
        if mode in task.modes:
            return task
    raise ValueError(f"mode: {mode!r} belongs to no registered task ({task_names()})")
