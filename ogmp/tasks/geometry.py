"""Terrain geometry of the tasks as boxes: what a MuJoCo scene builds, in plain arrays.

* Parkour (:func:`track_boxes`): the ground plane lies at the pit depth; every flat or block element of
  the :class:`~ogmp.oracles.Track` is a box whose top is the element's height, a gap is the absence of
  a box. Flat run-outs extend the track before its start and after its end.
* Dive (:func:`platform_boxes`): the ground plane at 0 and one box, the platform, whose top is at the
  platform height and whose edge lies a given distance ahead of the start in the flip direction.

A box is ``(cx, cy, cz, hx, hy, hz)``: its centre and half sizes [m, world].
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ogmp.oracles import Track

Array = NDArray[np.float64]

__all__ = ["platform_boxes", "track_boxes"]


def track_boxes(
    track: Track, *, pit_depth: float = 0.5, half_width: float = 1.0, run_out: float = 3.0
) -> tuple[Array, float]:
    """Boxes ``(k, 6)`` and the ground height for a parkour ``track`` (module docstring)."""
    if not (np.isfinite(pit_depth) and pit_depth > 0):
        raise ValueError(f"pit_depth: must be a positive depth in m, got {pit_depth!r}")
    edges = track.edges
    spans = [(edges[0] - run_out, edges[0], 0.0)]
    for element, (a, b) in zip(track.elements, itertools.pairwise(edges), strict=True):
        if element.kind != "gap":
            spans.append((a, b, element.height))
        elif -element.height > pit_depth + 1e-9:
            raise ValueError(f"track: gap depth {-element.height} m exceeds the pit depth {pit_depth} m")
    spans.append((edges[-1], edges[-1] + run_out, 0.0))
    boxes = np.array(
        [
            [(a + b) / 2, 0.0, (top - pit_depth) / 2, (b - a) / 2, half_width, (top + pit_depth) / 2]
            for a, b, top in spans
        ]
    )
    return boxes, -pit_depth


def platform_boxes(
    height: float, *, edge: float = 0.2, direction: ArrayLike = (1.0, 0.0), size: float = 2.0
) -> tuple[Array, float]:
    """The dive platform: a box of top ``height`` [m] whose edge is ``edge`` m ahead of the origin along
    the horizontal unit ``direction``; the ground at 0."""
    if not (np.isfinite(height) and height > 0):
        raise ValueError(f"height: must be a positive platform height in m, got {height!r}")
    d = np.asarray(direction, dtype=float)
    dx, dy = (float(d[0]), float(d[1])) if d.shape == (2,) else (math.nan, math.nan)
    if not abs(math.hypot(dx, dy) - 1.0) < 1e-8:
        raise ValueError(f"direction: expected a horizontal unit vector (2,), got {np.asarray(direction).tolist()}")
    c = edge - size / 2
    return np.array([[c * dx, c * dy, height / 2, size / 2, size / 2, height / 2]]), 0.0
