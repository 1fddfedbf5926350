"""argparse types shared by the command-line entry points: each names what it expected and what it got,
and argparse turns the message into a one-line usage error (exit status 2)."""

from __future__ import annotations

import argparse
import math

__all__ = [
    "non_negative_float",
    "non_negative_int",
    "positive_float",
    "positive_int",
    "reward_item",
    "timing_item",
    "track_item",
]


def _integer(text: str, least: int, kind: str) -> int:
    """``text`` as an integer ≥ ``least``, else an argparse error naming ``kind`` ("positive", ...)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a {kind} integer, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be a {kind} integer, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer ≥ 1."""
    return _integer(text, 1, "positive")


def non_negative_int(text: str) -> int:
    """An argparse type: an integer ≥ 0."""
    return _integer(text, 0, "non-negative")


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number ≥ 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite non-negative number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    value = non_negative_float(text)
    if value == 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def unit_fraction(text: str) -> float:
    """An argparse type: a number in (0, 1]."""
    value = positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1], got {text!r}")
    return value


def timing_item(text: str) -> tuple[str, float | str]:
    """``FIELD=VALUE`` for ``--timing``: the value a number where it reads as one, else the text."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE (a ModeTiming field), got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        return name, value


#: the reward's named weights and scales (``TaskConfig`` fields) that ``--reward`` may set
REWARD_FIELDS: tuple[str, ...] = (
    "orientation_weight", "orientation_scale", "position_weight", "position_scale", "torque_weight",
    "torque_scale", "contact_penalty", "angular_velocity_scale", "angular_momentum_weight", "angular_momentum_scale",
    "stance_air_penalty",
)  # fmt: skip


def reward_item(text: str) -> tuple[str, float]:
    """``FIELD=VALUE`` for ``--reward``: one of the reward's named weights or scales, a finite value >= 0."""
    name, sep, value = text.partition("=")
    if not sep or name not in REWARD_FIELDS:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE with FIELD one of {list(REWARD_FIELDS)}, got {text!r}")
    try:
        return name, non_negative_float(value)
    except argparse.ArgumentTypeError as err:
        raise argparse.ArgumentTypeError(f"{name}: {err}") from None


def track_item(text: str) -> tuple[str, float | tuple[float, ...] | tuple[str, ...]]:
    """``FIELD=VALUE`` for ``--track``: a :meth:`~ogmp.oracles.Track.random` option; ``kinds`` a comma list
    of element kinds (``kinds=flat,block``), a range two comma-separated numbers (``block_height=0.1,0.2``),
    else one number (``gap_depth=0.3``). The env checks the names and values."""
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE (a Track.random option), got {text!r}")
    parts = value.split(",")
    if name == "kinds":
        return name, tuple(parts)
    try:
        numbers = tuple(float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: expected a number or LOW,HIGH, got {value!r}") from None
    if not all(math.isfinite(v) for v in numbers):
        raise argparse.ArgumentTypeError(f"{name}: expected finite numbers, got {value!r}")
    return name, numbers[0] if len(numbers) == 1 else numbers
