"""Atomic writes: a file is written next to its destination and renamed over it, so a process killed
while writing never leaves a truncated result (the old file, or none, stays); and file-safe names."""

from __future__ import annotations

import json
import os
import pathlib
import re
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["safe_name", "save_figure", "write_atomic", "write_gif", "write_json", "write_text"]


def _temporary(path: pathlib.Path) -> pathlib.Path:
    return path.with_name(f".{path.stem}.tmp{path.suffix}")


def write_atomic(path: str | os.PathLike, write: Callable[[pathlib.Path], object]) -> pathlib.Path:
    """Call ``write(tmp)`` on a temporary file next to ``path``, then rename it over ``path`` (parent
    folders are made). The temporary is ``.<stem>.tmp<suffix>``, so format-sniffing writers keep the suffix."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(path)
    write(tmp)
    os.replace(tmp, path)
    return path


def write_text(path: str | os.PathLike, text: str) -> pathlib.Path:
    """Write ``text`` to ``path`` atomically (parent folders are made)."""
    return write_atomic(path, lambda tmp: tmp.write_text(text))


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

    try:
        return write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi))
    finally:
        plt.close(fig)


def write_gif(path: str | os.PathLike, frames: Any, frame_seconds: float = 0.03) -> pathlib.Path:
    """RGB ``frames`` (each ``(H, W, 3)`` uint8) as a looping GIF at ``frame_seconds`` per frame, atomically."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames]
    if not images:
        raise ValueError("frames: no frames to write")
    options = {"format": "GIF", "save_all": True, "append_images": images[1:], "loop": 0}
    options["duration"] = round(1000 * frame_seconds)
    return write_atomic(path, lambda tmp: images[0].save(tmp, **options))


def safe_name(text: str) -> str:
    """``text`` with every run of characters other than letters, digits, ``_`` and ``-`` made one ``_``
    (an oracle spec ``path/to/file.py:Class`` becomes ``path_to_file_py_Class``), for file names."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", text)
