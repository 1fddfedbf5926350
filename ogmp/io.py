"""Atomic writes: a file is written next to its destination and renamed over it, so a process killed
while writing never leaves a truncated result (the old file, or none, stays)."""

from __future__ import annotations

import json
import os
import pathlib
from typing import Any

import numpy as np

__all__ = ["save_figure", "write_json", "write_text"]


def _temporary(path: pathlib.Path) -> pathlib.Path:
    return path.with_name(f".{path.stem}.tmp{path.suffix}")


def write_text(path: str | os.PathLike, text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` atomically (parent folders are made)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path)
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def _json_default(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def write_json(path: str | os.PathLike, payload: Any) -> pathlib.Path:
    """Write ``payload`` as indented JSON atomically (numpy scalars and arrays allowed)."""
    return write_text(path, json.dumps(payload, indent=2, default=_json_default))


def save_figure(fig: Any, path: str | os.PathLike, dpi: int = 110) -> pathlib.Path:
    """Save a matplotlib figure atomically and close it."""
    import matplotlib.pyplot as plt

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path)
    fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    os.replace(tmp, path)
    return path
