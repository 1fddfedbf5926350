"""Choosing a run's checkpoint by test episodes: the step between the stages of a training lineage.

A run's last checkpoints swing by several points of flips landed from one save to the next (the training
log's dive stages: 35-48 % over five checkpoints 100 iterations apart), so a stage continues from the best
of its last few, judged in the test environment at a few seeds, not from ``last.pt``.
"""

from __future__ import annotations

import math
import os
import pathlib
from collections.abc import Sequence

from ogmp.train.trainer import RunSetupError, checkpoint_iteration, evaluate

__all__ = ["DEFAULT_METRIC", "best_checkpoint", "recent_checkpoints", "score_checkpoint"]

#: the summary key a task's checkpoints are judged by when none is named
DEFAULT_METRIC = {"dive": "flips_landed", "parkour": "displacement_mean"}


def recent_checkpoints(run_dir: str | os.PathLike, last: int = 5) -> list[str]:
    """The file names of the run's ``last`` newest checkpoints, oldest first: its Polyak twins
    ``ema_<iteration>.pt`` where the run keeps them (``weight_average`` > 0), else ``model_<iteration>.pt``."""
    if not (isinstance(last, int) and last >= 1):
        raise ValueError(f"last: must be a positive integer, got {last!r}")
    run_dir = pathlib.Path(run_dir)
    for prefix in ("ema_", "model_"):
        found = sorted(run_dir.glob(f"{prefix}*.pt"), key=checkpoint_iteration)
        if found:
            return [p.name for p in found[-last:]]
    raise RunSetupError(f"run_dir: no ema_<iteration>.pt or model_<iteration>.pt checkpoints in {str(run_dir)!r}")


def score_checkpoint(
    run_dir: str | os.PathLike, checkpoint: str, seeds: Sequence[int], metric: str, episodes: int = 100,
    num_envs: int = 10,
) -> dict[int, float]:  # fmt: skip
    """``metric`` of the checkpoint's test episodes (:func:`ogmp.train.evaluate`, ``episodes`` per seed) at
    each of ``seeds``. Raises ValueError naming ``metric`` when the evaluation's summary has no such key."""
    scores: dict[int, float] = {}
    for seed in seeds:
        summary = evaluate(run_dir, episodes=episodes, checkpoint=checkpoint, num_envs=num_envs, seed=seed).summary()
        if metric not in summary:
            raise ValueError(f"metric: {metric!r} is not in the evaluation's summary (keys: {sorted(summary)})")
        value = float(summary[metric])
        scores[int(seed)] = value if math.isfinite(value) else -math.inf  # a NaN never wins
    return scores


def best_checkpoint(scores: dict[str, dict[int, float]]) -> str:
    """The checkpoint whose scores sum highest over the seeds; a tie goes to the newer one (the higher
    iteration in its name: a later checkpoint has seen more samples)."""
    if not scores:
        raise ValueError("scores: no checkpoint was scored")
    return max(scores, key=lambda name: (sum(scores[name].values()), checkpoint_iteration(name)))
