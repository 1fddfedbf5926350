"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

import time
from collections.abc import Callable


def steps_per_second(step: Callable[[], object], n_worlds: int, seconds: float) -> float:
    """World-steps per second of ``step()`` (one step of ``n_worlds`` worlds), after one warm-up call,
    timed for about ``seconds``."""
    step()
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        count += 1
    return count * n_worlds / (time.perf_counter() - start)
