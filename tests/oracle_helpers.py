"""Start states and query lists shared by the oracle tests."""

from __future__ import annotations

import numpy as np

from ogmp.tasks import standing_state

BACKENDS = ("li", "lqr", "prev", "mpc")

PARKOUR_QUERIES = [
    ("pace", {"v": 1.0}),
    ("jump", {"w": 0.5, "h": 0.3}),
    ("jump", {"w": 0.4, "h": -0.3}),
    ("leap", {"w": 0.5, "d": 0.3}),
    ("settle", {}),
]


def standing(robot, z_offset: float = 0.0) -> np.ndarray:
    """The nominal standing base state, optionally raised by ``z_offset`` (on a platform)."""
    return standing_state(robot, z_offset)
