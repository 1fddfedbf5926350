"""The dive's training-only flip-direction weights: training episodes draw their directions with them, the
test env stays uniform, and without them the draws are the unweighted ones seed for seed."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ogmp.cli.train import build_parser, config_from_args
from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.tasks import get_task

DIVE = get_task("dive")


def _directions(config: TaskConfig, n: int, seed: int = 0, options: dict | None = None) -> list[str]:
    rng = np.random.default_rng(seed)
    return [DIVE.draw_variant(rng, config, options or {}).direction for _ in range(n)]


def test_training_episodes_draw_directions_by_their_weights_within_binomial_bounds():
    weights = (3.0, 1.0, 0.0, 2.0)
    n = 6000
    drawn = _directions(TaskConfig.dive(flip_direction_weights=weights), n)
    for direction, weight in zip(FLIP_DIRECTIONS, weights, strict=True):
        p = weight / sum(weights)
        count = drawn.count(direction)
        # five binomial standard deviations (a seeded draw: the same every run)
        assert abs(count - n * p) <= 5 * math.sqrt(n * p * (1 - p)) + 1e-9, (direction, count, n * p)
    assert "left" not in drawn  # a zero weight is never drawn


def test_the_test_env_and_unweighted_configs_draw_as_before():
    weighted = TaskConfig.dive(flip_direction_weights=(0.0, 1.0, 0.0, 0.0))
    assert weighted.as_test().flip_direction_weights is None
    assert set(_directions(weighted.as_test(), 200)) == set(FLIP_DIRECTIONS)
    # None: the uniform draw of FLIP_DIRECTIONS[rng.integers(4)], seed for seed (runs before the option reproduce)
    rng = np.random.default_rng(7)
    expected = []
    for _ in range(50):
        rng.uniform(1.0, 1.75)  # draw_variant draws the height first
        expected.append(FLIP_DIRECTIONS[rng.integers(len(FLIP_DIRECTIONS))])
    rng = np.random.default_rng(7)
    plain = TaskConfig.dive()
    got = []
    for _ in range(50):
        got.append(DIVE.draw_variant(rng, plain, {}).direction)
    assert got == expected


def test_a_reset_option_names_the_direction_whatever_the_weights():
    config = TaskConfig.dive(flip_direction_weights=(0.0, 1.0, 0.0, 0.0))
    assert set(_directions(config, 20, options={"direction": "front"})) == {"front"}
    core = TaskCore(config, 2, nthread=0)
    core.reset_world(0, seed=1)
    core.reset_world(1, seed=2, options={"direction": "left"})
    assert [w.variant.direction for w in core.worlds] == ["back", "left"]


def test_the_cli_flag_reaches_the_training_env_and_not_the_test_env():
    parser = build_parser()
    args = parser.parse_args(["--task", "dive", "--flip-direction-weights", "2", "1", "1", "1"])
    cfg, _ = config_from_args(args, parser)
    assert cfg.flip_direction_weights == (2.0, 1.0, 1.0, 1.0)
    task = cfg.task_config()
    assert task.flip_direction_weights == (2.0, 1.0, 1.0, 1.0)
    assert task.as_test().flip_direction_weights is None
    with pytest.raises(SystemExit):
        parser.parse_args(["--task", "dive", "--flip-direction-weights", "1", "-1", "1", "1"])


@pytest.mark.parametrize(
    ("weights", "task"),
    [
        ((1.0, 1.0, 1.0), "dive"),
        ((1.0, -1.0, 1.0, 1.0), "dive"),
        ((0.0, 0.0, 0.0, 0.0), "dive"),
        ((1.0, float("nan"), 1.0, 1.0), "dive"),
        ((True, 1.0, 1.0, 1.0), "dive"),
        ("front", "dive"),
        ((1.0, 1.0, 1.0, 1.0), "parkour"),
    ],
)
def test_bad_weights_are_refused_by_name(weights, task):
    with pytest.raises(ValueError, match="flip_direction_weights"):
        replace(TaskConfig.for_task(task), flip_direction_weights=weights)
