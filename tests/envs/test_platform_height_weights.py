"""The dive's training-only platform-height weights: training episodes draw a bin of the height range by its
weight (uniform within it, on the grid where there is one), the test env stays uniform, and without them the
draws are the unweighted ones seed for seed."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ogmp.cli.train import build_parser, config_from_args
from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.tasks import get_task
from ogmp.tasks.dive import platform_bin_grid

DIVE = get_task("dive")


def _heights(config: TaskConfig, n: int, seed: int = 0, options: dict | None = None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([DIVE.draw_variant(rng, config, options or {}).height for _ in range(n)])


def _bin_of(height: float, low: float, high: float, bins: int) -> int:
    """The bin of ``height``, computed here from the bin edges (the last bin closed at ``high``)."""
    edges = np.linspace(low, high, bins + 1)
    for k in range(bins):
        if edges[k] - 1e-9 <= height < edges[k + 1] - 1e-9 or (k == bins - 1 and height <= high + 1e-9):
            return k
    raise AssertionError(f"{height} outside [{low}, {high}]")


def test_continuous_heights_fall_in_the_bins_by_their_weights_within_binomial_bounds():
    weights = (1.0, 0.0, 3.0)
    n = 6000
    heights = _heights(TaskConfig.dive(platform_height_weights=weights), n)
    assert heights.min() >= 1.0 and heights.max() <= 1.75
    counts = np.bincount([_bin_of(h, 1.0, 1.75, 3) for h in heights], minlength=3)
    for k, weight in enumerate(weights):
        p = weight / sum(weights)
        # five binomial standard deviations (a seeded draw: the same every run)
        assert abs(counts[k] - n * p) <= 5 * math.sqrt(n * p * (1 - p)) + 1e-9, (k, counts[k], n * p)
    assert counts[1] == 0  # a zero weight is never drawn
    top = heights[heights >= 1.5]  # uniform within the bin: its quarters drawn about equally
    quarters = np.bincount(np.minimum(((top - 1.5) / 0.0625).astype(int), 3), minlength=4)
    assert quarters.min() > 0.8 * len(top) / 4


def test_grid_heights_stay_on_the_grid_and_cover_every_weighted_bin():
    config = TaskConfig.dive(platform_height_step=0.05, platform_height_weights=(0.0, 1.0, 1.0))
    heights = _heights(config, 3000)
    grid = 1.0 + 0.05 * np.arange(16)  # 1.0, 1.05, ..., 1.75
    assert np.all(np.min(np.abs(heights[:, None] - grid[None, :]), axis=1) < 1e-9)
    expected = {round(h, 6) for h in grid if _bin_of(h, 1.0, 1.75, 3) > 0}
    assert set(np.round(heights, 6)) == expected  # every grid height of bins 1 and 2, none of bin 0


@settings(max_examples=60, deadline=None)
@given(
    low=st.floats(0.5, 1.5),
    span=st.floats(0.0, 1.0),
    step=st.floats(0.01, 0.3),
    bins=st.integers(1, 7),
)
def test_the_bins_partition_the_grid(low, span, step, bins):
    high = low + span
    last = math.floor(span / step + 1e-9)
    parts = [platform_bin_grid((low, high), step, bins, k) for k in range(bins)]
    joined = np.concatenate(parts)
    assert sorted(joined.tolist()) == list(range(last + 1))  # every grid height in exactly one bin
    for k, part in enumerate(parts):  # and in its own bin, by the edges computed independently
        for i in part:
            assert _bin_of(low + step * i, low, high, bins) == k or span == 0


def test_the_test_env_an_option_and_unweighted_configs_draw_as_before():
    config = TaskConfig.dive(platform_height_weights=(0.0, 0.0, 1.0))
    assert config.as_test().platform_height_weights is None
    assert _heights(config.as_test(), 300).min() < 1.25  # uniform over the whole range again
    assert set(_heights(config, 20, options={"height": 1.1})) == {1.1}
    # None: the plain uniform draw, seed for seed (runs before the option reproduce)
    assert _heights(TaskConfig.dive(), 1, seed=3)[0] == np.random.default_rng(3).uniform(1.0, 1.75)
    core = TaskCore(config, 1, nthread=0)
    core.reset_world(0, seed=4)
    assert core.worlds[0].variant.height >= 1.5


def test_the_cli_flag_reaches_the_training_env_and_not_the_test_env():
    parser = build_parser()
    flags = ["--task", "dive", "--platform-height-step", "0.01", "--platform-height-weights", "1", "2"]
    args = parser.parse_args(flags)
    cfg, _ = config_from_args(args, parser)
    task = cfg.task_config()
    assert task.platform_height_weights == (1.0, 2.0)
    assert task.as_test().platform_height_weights is None
    with pytest.raises(SystemExit):
        parser.parse_args(["--task", "dive", "--platform-height-weights", "1", "-1"])


@pytest.mark.parametrize(
    ("fields", "task"),
    [
        ({"platform_height_weights": ()}, "dive"),
        ({"platform_height_weights": (1.0, -1.0)}, "dive"),
        ({"platform_height_weights": (0.0, 0.0)}, "dive"),
        ({"platform_height_weights": (1.0, float("nan"))}, "dive"),
        ({"platform_height_weights": (True, 1.0)}, "dive"),
        ({"platform_height_weights": "high"}, "dive"),
        ({"platform_height_weights": (1.0, 1.0)}, "parkour"),
        # step 0.3 over [1.0, 1.75]: grid 1.0, 1.3, 1.6; of 5 bins (0.15 m) the second, [1.15, 1.3), holds none
        ({"platform_height_weights": (1.0, 1.0, 1.0, 1.0, 1.0), "platform_height_step": 0.3}, "dive"),
    ],
)
def test_bad_weights_are_refused_by_name(fields, task):
    with pytest.raises(ValueError, match="platform_height_weights"):
        replace(TaskConfig.for_task(task), **fields)


def test_an_empty_bin_of_weight_zero_is_allowed():
    config = TaskConfig.dive(platform_height_step=0.3, platform_height_weights=(1.0, 0.0, 1.0, 0.0, 1.0))
    assert set(np.round(_heights(config, 400), 6)) == {1.0, 1.3, 1.6}
