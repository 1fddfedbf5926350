"""Terrains the oracles plan on, and the parkour mode selector.

A terrain is anything with ``height_at(x, y=None) -> ndarray`` giving the ground height [m] at world
points (x, y) [m] (``y`` may be left out by a terrain that varies along x only; :func:`terrain_height`
calls either kind). :class:`Track` is the parkour track of paper Sec. III-A: a sequence of flat,
block (h > 0) and gap (h < 0, a pit) elements along x. :class:`PlatformTerrain` is the dive's
platform: its top up to an edge ahead in the flip direction, the ground beyond. :func:`select_mode`
turns the track ahead of the robot into the ``(mode, params)`` of the next oracle horizon.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "APPROACH",
    "ELEMENT_KINDS",
    "LANDING_MARGIN",
    "FlatTerrain",
    "PlatformTerrain",
    "Terrain",
    "Track",
    "TrackElement",
    "select_mode",
    "terrain_height",
]

ELEMENT_KINDS = ("flat", "block", "gap")
#: select_mode's defaults: how far before an edge a pace ends [m], and how far beyond it a jump lands [m]
APPROACH = 0.45
LANDING_MARGIN = 0.15
#: a pit: ground more than PIT_DEPTH [m] below the level before it that comes back up to within PIT_DEPTH of
#: that level within PIT_LENGTH [m] (``select_mode`` leaps it; a fall into it is a fall)
PIT_DEPTH = 0.1
PIT_LENGTH = 1.0


@runtime_checkable
class Terrain(Protocol):
    def height_at(self, x: ArrayLike, y: ArrayLike | None = None) -> NDArray[np.float64]:
        """Ground height [m] at world points (x, y) [m], the shape of ``x`` (``y`` may be omitted by
        terrains that vary along x only)."""
        ...


@functools.lru_cache(maxsize=64)
def _takes_y(kind: type) -> bool:
    try:
        return len(inspect.signature(kind.height_at).parameters) >= 3  # self, x, y
    except (TypeError, ValueError):  # pragma: no cover - a builtin or C callable
        return False


def terrain_height(terrain: Terrain, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
    """``terrain``'s height [m] at the world points (x, y) [m], for terrains of either kind."""
    if _takes_y(type(terrain)):
        return np.asarray(terrain.height_at(x, y), dtype=float)
    return np.asarray(terrain.height_at(x), dtype=float)


@dataclass(frozen=True)
class FlatTerrain:
    """Flat ground at ``height`` [m]."""

    height: float = 0.0

    def height_at(self, x: ArrayLike, y: ArrayLike | None = None) -> NDArray[np.float64]:
        return np.full(np.shape(x), float(self.height))


@dataclass(frozen=True)
class PlatformTerrain:
    """The dive's platform: its top at ``height`` [m] from behind the start up to an ``edge`` [m] ahead of
    ``origin`` (x, y) along the horizontal unit ``direction`` (the flip's), the ground at 0 beyond."""

    height: float
    direction: tuple[float, float]
    edge: float = 0.15
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.height) and self.height > 0):
            raise ValueError(f"height: must be a positive platform height in m, got {self.height!r}")
        dx, dy = (float(v) for v in self.direction)
        if not abs(math.hypot(dx, dy) - 1.0) < 1e-8:
            raise ValueError(f"direction: expected a horizontal unit vector, got {self.direction!r}")
        if not math.isfinite(self.edge):
            raise ValueError(f"edge: must be finite, got {self.edge!r}")

    def along(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Distance [m] of world points ahead of the origin along the direction."""
        dx, dy = self.direction
        return (np.asarray(x, dtype=float) - self.origin[0]) * dx + (np.asarray(y, dtype=float) - self.origin[1]) * dy

    def height_at(self, x: ArrayLike, y: ArrayLike | None = None) -> NDArray[np.float64]:
        y = np.full(np.shape(x), self.origin[1]) if y is None else y
        return np.where(self.along(x, y) <= self.edge, float(self.height), 0.0)


@dataclass(frozen=True)
class TrackElement:
    """One track element: ``kind`` ∈ {flat, block, gap}, ``length`` [m] along x, ``height`` [m]
    (block: > 0, gap: < 0 the pit depth, flat: 0)."""

    kind: str
    length: float
    height: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ELEMENT_KINDS:
            raise ValueError(f"kind: {self.kind!r} is not one of {ELEMENT_KINDS}")
        if not (math.isfinite(self.length) and self.length > 0):
            raise ValueError(f"length: must be a finite positive number of metres, got {self.length!r}")
        if not math.isfinite(self.height):
            raise ValueError(f"height: must be finite, got {self.height!r}")
        if self.kind == "flat" and self.height != 0.0:
            raise ValueError(f"height: a flat element has height 0, got {self.height!r}")
        if self.kind == "block" and self.height <= 0:
            raise ValueError(f"height: a block must be higher than 0, got {self.height!r}")
        if self.kind == "gap" and self.height >= 0:
            raise ValueError(f"height: a gap is a pit with height < 0, got {self.height!r}")


@dataclass(frozen=True)
class Track:
    """A parkour track starting at world ``x0`` [m]; ground at 0 before it and after its end."""

    elements: tuple[TrackElement, ...]
    x0: float = 0.0
    _edges: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _heights: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "elements", tuple(self.elements))
        lengths = np.array([e.length for e in self.elements])
        object.__setattr__(self, "_edges", self.x0 + np.concatenate([[0.0], np.cumsum(lengths)]))
        object.__setattr__(self, "_heights", np.array([e.height for e in self.elements]))

    @property
    def length(self) -> float:
        return float(self._edges[-1] - self.x0)

    @property
    def edges(self) -> NDArray[np.float64]:
        """Element boundaries ``(n_elements + 1,)`` [m, world x]."""
        return self._edges.copy()

    def height_at(self, x: ArrayLike, y: ArrayLike | None = None) -> NDArray[np.float64]:
        x = np.asarray(x, dtype=float)
        idx = np.searchsorted(self._edges, x, side="right") - 1
        inside = (idx >= 0) & (idx < len(self.elements))
        heights = np.zeros_like(x)
        heights[inside] = self._heights[idx[inside]]
        return heights

    @classmethod
    def random(
        cls,
        rng: np.random.Generator,
        length: float = 3.0,
        *,
        flat_length: tuple[float, float] = (0.3, 0.6),
        gap_length: tuple[float, float] = (0.2, 0.35),
        gap_depth: float = 0.5,
        block_length: tuple[float, float] = (0.3, 0.5),
        block_height: tuple[float, float] = (0.2, 0.35),
        start_flat: float = 0.45,
        kinds: Sequence[str] = ELEMENT_KINDS,
    ) -> Track:
        """A random track of about ``length`` m (facts.md §3 ranges): flat run-ups between blocks and gaps,
        elements drawn uniformly from ``kinds`` (a subset of :data:`ELEMENT_KINDS`)."""
        if not kinds or isinstance(kinds, str) or not set(kinds) <= set(ELEMENT_KINDS):
            raise ValueError(f"kinds: expected a non-empty sequence of {ELEMENT_KINDS}, got {kinds!r}")
        ranges = {"flat_length": flat_length, "gap_length": gap_length, "block_length": block_length,
                  "block_height": block_height}  # fmt: skip
        for name, span in ranges.items():
            pair = tuple(span) if isinstance(span, list | tuple) else ()
            real = all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in pair)
            if len(pair) != 2 or not real or not (0 < pair[0] <= pair[1]):
                raise ValueError(f"{name}: expected (low, high) [m] with 0 < low <= high, got {span!r}")
        for name, value in (("gap_depth", gap_depth), ("start_flat", start_flat)):
            real = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            if not (real and value > 0):
                raise ValueError(f"{name}: expected a positive number of metres, got {value!r}")
        elements = [TrackElement("flat", start_flat)]
        total = start_flat
        while total < length:
            kind = str(rng.choice(list(kinds)))
            if kind == "flat":
                el = TrackElement("flat", float(rng.uniform(*flat_length)))
            elif kind == "gap":
                el = TrackElement("gap", float(rng.uniform(*gap_length)), -gap_depth)
            else:
                el = TrackElement("block", float(rng.uniform(*block_length)), float(rng.uniform(*block_height)))
            elements.append(el)
            total += el.length
            if kind != "flat":
                run_up = TrackElement("flat", float(rng.uniform(*flat_length)))
                elements.append(run_up)
                total += run_up.length
        return cls(tuple(elements))


def select_mode(
    terrain: Terrain,
    x: float,
    *,
    pace_speed: float = 1.0,
    horizon_time: float = 0.9,
    lookahead: float = 0.6,
    approach: float = APPROACH,
    landing_margin: float = LANDING_MARGIN,
    resolution: float = 0.01,
) -> tuple[str, dict[str, float]]:
    """The ``(mode, params)`` for the next horizon from CoM position ``x`` [m, world] on ``terrain``.

    The first height change within ``lookahead`` m decides: a pit (ground more than 0.1 m below the
    current level that comes back up to within 0.1 m of it within 1 m: a gap, or a ditch between two
    blocks) gives ``leap`` with ``w`` = distance to its edge
    and ``d`` = its length; any other change gives ``jump`` with ``w`` = distance to the edge +
    ``landing_margin`` and ``h`` = the height change. With nothing that close, ``pace``: at
    ``pace_speed``, or slower if an edge further ahead would otherwise be overrun within the
    horizon (``horizon_time`` s), so that the horizon ends ``approach`` m before that edge.
    """
    reach = pace_speed * horizon_time + lookahead
    xs = x + np.arange(0.0, reach + 1.0 + resolution, resolution)
    heights = terrain.height_at(xs)
    here = heights[0]
    changes = np.flatnonzero(np.abs(np.diff(heights)) > 1e-6)
    if len(changes) == 0 or xs[changes[0] + 1] - x > reach:
        return "pace", {"v": float(pace_speed)}
    i = changes[0] + 1
    edge = float(xs[i])
    if edge - x > lookahead:  # an edge ahead, not yet in reach of a jump or leap: approach it
        return "pace", {"v": float(np.clip((edge - x - approach) / horizon_time, 0.0, pace_speed))}
    new = heights[i]
    if new < here - PIT_DEPTH:
        # a drop: a gap if the ground comes back up to the current level within reach, else jump down
        back = np.flatnonzero(heights[i:] >= here - PIT_DEPTH)
        if len(back) > 0 and xs[i + back[0]] - edge <= PIT_LENGTH:
            return "leap", {"w": float(edge - x), "d": float(xs[i + back[0]] - edge)}
    return "jump", {"w": float(edge - x + landing_margin), "h": float(new - here)}
