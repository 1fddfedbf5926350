"""Open-loop action priors: joint-target sequences, per task variant, added to the policy's action.

A prior holds, for each of its variants and each size of a grid, a sequence of joint-target offsets [rad]
at knots every ``knot_steps`` control steps; between knots the offset is interpolated linearly, after the
last knot it is zero. For a size between two grid sizes the two sequences are interpolated linearly in
the size; outside the grid the nearest is taken. Its ``trigger`` says when a sequence runs:

* ``"start"`` (the dive's): the variants are flip directions, the sizes platform heights [m], and the
  sequence runs from the episode's true start. A world that starts at sample ``j`` of its first reference
  (reference state initialisation) takes the prior from its step ``j``, as if it had run from the true start.
* ``"mode"`` (parkour's): the variants are modes (``jump``, ``leap``), the sizes the mode's parameter (a
  jump's height change ``h``, a leap's gap length ``d`` [m]), and the sequence runs from the first step of
  every reference of that mode (from its sample ``j`` for a reference entered at sample ``j``).

The file is a NumPy ``.npz``: ``directions (D,)`` strings (the variants), ``heights (H,)`` [m] increasing,
``knot_steps`` (int), ``knots (D, H, K, nu)`` [rad] and ``trigger`` (absent: ``"start"``).
:func:`ogmp.train.open_loop.build_prior` makes one by sampling-based trajectory optimisation in the task's
test scene.
"""

from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ogmp.io import write_atomic

Array = NDArray[np.float64]

__all__ = ["MODE_SIZE_PARAMS", "PRIOR_TRIGGERS", "TASK_TRIGGERS", "OpenLoopPrior", "interpolate_knots"]

#: when a prior's sequence runs (module docstring)
PRIOR_TRIGGERS = ("start", "mode")
#: the mode parameter that sizes a "mode" prior's sequence, per mode
MODE_SIZE_PARAMS = {"jump": "h", "leap": "d"}
#: the trigger of each task's priors (the tasks that take one)
TASK_TRIGGERS = {"dive": "start", "parkour": "mode"}


def interpolate_knots(knots: Array, knot_steps: int, steps: int) -> Array:
    """Offsets at control steps ``0 … steps − 1`` from ``knots (..., K, nu)`` one every ``knot_steps``:
    linear between knots, zero from the last knot's step on; ``(..., steps, nu)``. The one interpolation of
    a prior, as the env applies it and as the search scores it."""
    span = (knots.shape[-2] - 1) * knot_steps
    t_knots = np.arange(knots.shape[-2]) * knot_steps
    t = np.minimum(np.arange(steps), span)
    index = np.minimum(np.searchsorted(t_knots, t, side="right") - 1, knots.shape[-2] - 2)
    w = ((t - t_knots[index]) / knot_steps)[:, None]
    out = (1.0 - w) * knots[..., index, :] + w * knots[..., index + 1, :]
    out[..., span:, :] = 0.0
    return out


@dataclass(frozen=True)
class OpenLoopPrior:
    """Joint-target offsets ``knots (D, H, K, nu)`` [rad] for ``directions`` × ``heights`` [m] (the variants
    and sizes: flip directions × platform heights, or with ``trigger`` "mode" modes × their size parameter),
    one knot every ``knot_steps`` control steps from where the sequence starts (see the module docstring)."""

    directions: tuple[str, ...]
    heights: Array
    knot_steps: int
    knots: Array
    trigger: str = "start"

    def __post_init__(self) -> None:
        heights = np.asarray(self.heights, dtype=float)
        knots = np.asarray(self.knots, dtype=float)
        if heights.ndim != 1 or len(heights) < 1 or not np.all(np.isfinite(heights)) or np.any(np.diff(heights) <= 0):
            raise ValueError(f"heights: expected increasing finite platform heights [m], got {self.heights!r}")
        if knots.ndim != 4 or knots.shape[:2] != (len(self.directions), len(heights)) or knots.shape[2] < 2:
            raise ValueError(
                f"knots: expected shape (directions {len(self.directions)}, heights {len(heights)}, K >= 2, nu), "
                f"got {knots.shape}"
            )
        if not np.all(np.isfinite(knots)):
            raise ValueError("knots: joint-target offsets must be finite")
        if self.trigger not in PRIOR_TRIGGERS:
            raise ValueError(f"trigger: expected one of {PRIOR_TRIGGERS}, got {self.trigger!r}")
        if self.trigger == "mode" and not set(self.directions) <= set(MODE_SIZE_PARAMS):
            raise ValueError(
                f"directions: a 'mode' prior holds modes of {sorted(MODE_SIZE_PARAMS)}, got {list(self.directions)}"
            )
        if not (isinstance(self.knot_steps, int | np.integer) and self.knot_steps >= 1):
            raise ValueError(f"knot_steps: must be a positive integer of control steps, got {self.knot_steps!r}")
        object.__setattr__(self, "heights", heights)
        object.__setattr__(self, "knots", knots)
        object.__setattr__(self, "knot_steps", int(self.knot_steps))
        object.__setattr__(self, "directions", tuple(str(d) for d in self.directions))

    @property
    def n_actions(self) -> int:
        return int(self.knots.shape[3])

    @property
    def span(self) -> int:
        """Control steps from the true start to the last knot (the offset is zero from there on)."""
        return (self.knots.shape[2] - 1) * self.knot_steps

    def knots_at(self, direction: str, height: float) -> Array:
        """The knots ``(K, nu)`` [rad] at platform ``height`` [m]: linear in the height between the grid's
        two neighbours, the nearest grid height's outside the grid."""
        if direction not in self.directions:
            raise ValueError(f"direction: the prior has no {direction!r} (it has {list(self.directions)})")
        knots = self.knots[self.directions.index(direction)]
        if len(self.heights) == 1:
            return knots[0].copy()
        h = float(np.clip(height, self.heights[0], self.heights[-1]))
        upper = int(np.clip(np.searchsorted(self.heights, h), 1, len(self.heights) - 1))
        w = (h - self.heights[upper - 1]) / (self.heights[upper] - self.heights[upper - 1])
        return (1.0 - w) * knots[upper - 1] + w * knots[upper]

    def sequence(self, direction: str, height: float) -> Array:
        """The offsets ``(span + 1, nu)`` [rad] at each control step from the sequence's start (the last row 0)."""
        return interpolate_knots(self.knots_at(direction, height), self.knot_steps, self.span + 1)

    def save(self, path: str | os.PathLike) -> pathlib.Path:
        """Write the prior as ``.npz`` atomically (``path`` must end in ``.npz``)."""
        if not str(path).endswith(".npz"):
            raise ValueError(f"path: an open-loop prior is an .npz file, got {str(path)!r}")
        arrays = {
            "directions": np.array(self.directions),
            "heights": self.heights,
            "knot_steps": np.array(self.knot_steps),
            "knots": self.knots,
            "trigger": np.array(self.trigger),
        }
        return write_atomic(path, lambda tmp: np.savez(tmp, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> OpenLoopPrior:
        """Read a prior written by :meth:`save`; a missing or malformed file is a ``ValueError`` naming it."""
        try:
            with np.load(path, allow_pickle=False) as data:
                return cls(
                    directions=tuple(str(d) for d in data["directions"]),
                    heights=data["heights"],
                    knot_steps=int(data["knot_steps"]),
                    knots=data["knots"],
                    trigger=str(data["trigger"]) if "trigger" in data else "start",
                )
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"action_prior: cannot read an open-loop prior from {str(path)!r}: {exc}") from exc
