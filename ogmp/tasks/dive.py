"""Dive (paper Sec. III-A): flip off a platform (front, back, left or right) and settle on the ground
below; the oracle plans the whole flip, then a settle from the landing."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ogmp.oracles import FLIP_DIRECTIONS, FLIP_VECTORS, PlatformTerrain, sample_params
from ogmp.tasks.base import QueryCase, Task, TerrainBatch, standing_state
from ogmp.tasks.geometry import platform_boxes

Array = NDArray[np.float64]

__all__ = ["DiveTask", "Platform", "PlatformTerrainBatch", "platform_bin_grid"]


def platform_bin_grid(heights: tuple[float, float], step: float, bins: int, k: int) -> NDArray[np.int64]:
    """Indices ``i`` of the grid heights ``low + step · i`` (``step`` > 0 [m], up to ``high``) that lie in bin
    ``k`` of ``bins`` equal bins of ``heights = (low, high)`` [m]: ``[lo_k, hi_k)``, the last bin closed
    (to 1e-9 m, as the grid's own end is)."""
    low, high = heights
    last = math.floor((high - low) / step + 1e-9)
    lo_k = (high - low) * k / bins
    hi_k = (high - low) * (k + 1) / bins
    first = math.ceil(lo_k / step - 1e-9)
    end = last if k == bins - 1 else min(last, math.ceil(hi_k / step - 1e-9) - 1)
    return np.arange(first, end + 1, dtype=np.int64)


class Platform:
    """A dive variant: the platform's ``height`` [m] and the flip ``direction`` (one of the four)."""

    __slots__ = ("direction", "height")

    def __init__(self, height: float, direction: str) -> None:
        self.height = height
        self.direction = direction

    def __repr__(self) -> str:
        return f"Platform(height={self.height!r}, direction={self.direction!r})"


class PlatformTerrainBatch(TerrainBatch):
    """Every world's platform: its height and the flip direction (its edge ``edge`` m ahead of the start)."""

    def __init__(self, n_worlds: int, edge: float) -> None:
        self.edge = float(edge)
        self.heights = np.zeros(n_worlds)
        self.directions = np.zeros((n_worlds, 2))

    def set(self, world: int, variant: Platform) -> None:
        self.heights[world] = variant.height
        self.directions[world] = FLIP_VECTORS[variant.direction]

    def height(self, x: Array, y: Array, worlds: NDArray[np.int64]) -> Array:
        d = self.directions[worlds]
        along = x * d[:, :1] + y * d[:, 1:]  # distance ahead along the flip direction
        return np.where(along <= self.edge, self.heights[worlds, None], 0.0)


class DiveTask(Task):
    """``ogmp/Dive-v0``: platforms ``platform_heights`` high (1.0-1.75 m); W picks z."""

    name: ClassVar[str] = "dive"
    modes: ClassVar[tuple[str, ...]] = ("flip", "settle")
    gym_id: ClassVar[str] = "ogmp/Dive-v0"
    weights: ClassVar[tuple[float, float, float]] = (0.0, 0.0, 1.0)
    rho: ClassVar[float] = 0.1
    episode_steps: ClassVar[int] = 100
    test_episode_steps: ClassVar[int] = 150
    observations: ClassVar[tuple[str, ...]] = ("clock", "mode")
    max_boxes: ClassVar[int] = 2
    reset_options: ClassVar[tuple[str, ...]] = ("height", "direction")
    record_keys: ClassVar[tuple[str, ...]] = ("height", "direction", "turn")

    def record_options(self, records: Mapping[str, Any], k: int) -> dict[str, Any]:
        """Record ``k``'s platform (its ``height`` [m] and ``direction``); the env puts the robot in the
        record's state and continues the flip's first reference from the record's ``step``."""
        return {"height": float(records["height"][k]), "direction": str(records["direction"][k])}

    def test_overrides(self) -> dict[str, Any]:
        """The test env's platforms are the paper's, U[1.0, 1.75] m, and its directions uniform, whatever
        the training env's."""
        return {
            **super().test_overrides(),
            "platform_heights": (1.0, 1.75),
            "flip_direction_weights": None,
            "platform_height_step": 0.0,
            "platform_height_weights": None,
        }

    def check_options(self, options: Mapping[str, Any]) -> None:
        if "height" in options:
            height = options["height"]
            if (
                isinstance(height, bool)
                or not isinstance(height, int | float | np.floating | np.integer)
                or not (math.isfinite(height) and height > 0)
            ):
                raise ValueError(f"options.height: expected a positive platform height in m, got {height!r}")

    def commanded_turn_axis(self, variant: Platform) -> Array:
        """ẑ × the flip direction (world frame: the start faces +x): front +y, back −y, left −x, right +x."""
        dx, dy = FLIP_VECTORS[variant.direction]
        return np.array([-dy, dx, 0.0])

    def draw_variant(self, rng: np.random.Generator, config: Any, options: Mapping[str, Any]) -> Platform:
        low, high = config.platform_heights
        step = config.platform_height_step
        weights = config.platform_height_weights
        if "height" not in options and (weights is not None or step > 0):
            # a bin by its weight (one bin without weights), then a height within it: on the grid low,
            # low + step, ... <= high (to 1e-9) where a step is set, else uniform
            bins = 1 if weights is None else len(weights)
            k = 0 if weights is None else int(rng.choice(bins, p=np.asarray(weights) / sum(weights)))
            if step > 0:
                grid = platform_bin_grid((low, high), step, bins, k)
                height = round(low + step * int(grid[rng.integers(len(grid))]), 9)
            else:
                span = (high - low) / bins
                height = float(rng.uniform(low + span * k, low + span * (k + 1)))
        else:  # (the uniform draw is made even beside an option, as it always was: the streams stay the same)
            height = float(options.get("height", rng.uniform(low, high)))
        direction = options.get("direction")
        if not direction:
            weights = config.flip_direction_weights
            if weights is None:
                direction = FLIP_DIRECTIONS[rng.integers(len(FLIP_DIRECTIONS))]
            else:  # FLIP_DIRECTIONS' order: front, back, left, right
                direction = FLIP_DIRECTIONS[rng.choice(len(FLIP_DIRECTIONS), p=np.asarray(weights) / sum(weights))]
        direction = str(direction)
        if direction not in FLIP_VECTORS:
            raise ValueError(f"options.direction: {direction!r} is not one of {list(FLIP_VECTORS)}")
        return Platform(height, direction)

    def scene_boxes(self, variant: Platform, config: Any) -> tuple[Array, float]:
        return platform_boxes(variant.height, edge=config.platform_edge, direction=FLIP_VECTORS[variant.direction])

    def terrain_batch(self, n_worlds: int, config: Any) -> PlatformTerrainBatch:
        return PlatformTerrainBatch(n_worlds, config.platform_edge)

    def oracle_terrain(self, variant: Platform, config: Any) -> PlatformTerrain:
        """The platform (its top up to the edge ahead in the flip direction) and the ground beyond."""
        return PlatformTerrain(variant.height, FLIP_VECTORS[variant.direction], config.platform_edge)

    def start_qpos(self, nominal_qpos: Array, variant: Platform) -> Array:
        qpos = nominal_qpos.copy()
        qpos[2] += variant.height
        return qpos

    def next_command(
        self, variant: Platform, state: Array, first: bool, config: Any, robot: Any, *, pace_speed: float | None = None
    ) -> tuple[str, dict[str, Any]]:
        if first:
            return "flip", {"direction": variant.direction, "h": variant.height}
        return "settle", {}

    def start_state(self, robot: Any, mode: str, params: Mapping[str, Any]) -> Array:
        """On the platform for a flip; standing on the ground otherwise."""
        return standing_state(robot, float(params["h"]) if mode == "flip" else 0.0)

    def query_cases(self, robot: Any, n_per_mode: int, rng: np.random.Generator, horizon: int = 30) -> list[QueryCase]:
        """Flips in the four directions in turn from their platform (natural length), and settles from a
        just-landed state (touching down at the heading speed to be stopped, still falling)."""
        cases = []
        for mode in self.modes:
            for j in range(n_per_mode):
                params = dict(sample_params(mode, rng))
                if mode == "flip":
                    params["direction"] = FLIP_DIRECTIONS[j % len(FLIP_DIRECTIONS)]
                    cases.append(QueryCase(mode, params, self.start_state(robot, mode, params), None, None))
                else:
                    state = standing_state(robot)
                    state[7] = float(params["v"])
                    state[9] = float(rng.uniform(-1.5, -0.5))
                    cases.append(QueryCase(mode, params, state, None, horizon))
        return cases
