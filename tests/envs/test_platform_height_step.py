"""The dive's training-only platform-height grid and the first references it lets an env keep: heights on
the grid, the test env continuous, a kept reference installed exactly as a fresh query would install it,
and no oracle query for a variant seen before."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ogmp.cli.train import build_parser, config_from_args
from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.tasks import get_task

DIVE = get_task("dive")
REFERENCE_ARRAYS = ("_ref_position", "_ref_quaternion", "_ref_angular_velocity", "_ref_phase", "_ref_grace",
                    "_ref_planted", "_ref_joints", "_mode_codes", "_ref_horizon")  # fmt: skip


def _heights(config: TaskConfig, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([DIVE.draw_variant(rng, config, {}).height for _ in range(n)])


def test_training_heights_lie_on_the_grid_and_cover_it():
    config = TaskConfig.dive(platform_height_step=0.05)
    heights = _heights(config, 2000)
    grid = 1.0 + 0.05 * np.arange(16)  # 1.0, 1.05, ..., 1.75: both ends of the range are on it
    assert np.all(np.min(np.abs(heights[:, None] - grid[None, :]), axis=1) < 1e-9)
    assert len(np.unique(np.round(heights, 6))) == 16
    assert heights.min() == pytest.approx(1.0) and heights.max() == pytest.approx(1.75)


def test_a_step_that_does_not_divide_the_range_stays_inside_it():
    heights = _heights(TaskConfig.dive(platform_heights=(1.0, 1.5), platform_height_step=0.2), 500)
    assert set(np.round(heights, 9)) == {1.0, 1.2, 1.4}


def test_the_test_env_and_step_zero_draw_as_before():
    config = TaskConfig.dive(platform_height_step=0.05)
    assert config.as_test().platform_height_step == 0.0
    # step 0: the uniform draw, seed for seed (the runs before the option reproduce)
    assert _heights(TaskConfig.dive(), 1, seed=3)[0] == np.random.default_rng(3).uniform(1.0, 1.75)
    test_heights = _heights(config.as_test(), 200)
    assert len(np.unique(test_heights)) == 200  # continuous, not on the grid


def _installed(core: TaskCore, i: int) -> dict[str, np.ndarray]:
    n = len(core.worlds[i].ref.t)
    out = {}
    for name in REFERENCE_ARRAYS:
        value = getattr(core, name)[i]
        out[name] = value[:n] if name.startswith("_ref_") and np.ndim(value) >= 1 else value
    return out


def test_a_kept_first_reference_is_installed_as_a_fresh_query_installs_it_and_costs_no_query():
    config = TaskConfig.dive(platform_height_step=0.25, action_offset="reference", angular_momentum_weight=0.5)
    cached = TaskCore(config, 2, nthread=0)
    queries = []
    query = cached.oracle.query

    def counting(*args, **kwargs):
        queries.append(args[1])
        return query(*args, **kwargs)

    cached.oracle.query = counting
    options = {"height": 1.25, "direction": "left"}
    cached.reset_world(0, seed=1, options=options)
    assert queries == ["flip"]
    cached.reset_world(1, seed=2, options=options)  # the same variant in another world: kept, not queried
    assert queries == ["flip"]
    # an independent fresh query of that variant, in an env without the grid
    fresh = TaskCore(replace(config, platform_height_step=0.0), 1, nthread=0)
    fresh.reset_world(0, seed=5, options=options)
    expected = _installed(fresh, 0)
    for world in (0, 1):
        got = _installed(cached, world)
        for name, value in expected.items():
            np.testing.assert_array_equal(got[name], value, err_msg=name)
    np.testing.assert_array_equal(cached.observations()[1], fresh.observations()[0])
    # another variant (the same height in another direction, another height) is queried once, then kept too
    for variant in ({"height": 1.25, "direction": "right"}, {"height": 1.5, "direction": "left"}):
        cached.reset_world(0, options=variant)
        cached.reset_world(1, options=variant)
    assert queries == ["flip"] * 3


def test_a_start_state_given_by_option_is_always_queried():
    config = TaskConfig.dive(platform_height_step=0.25)
    core = TaskCore(config, 1, nthread=0)
    queries = []
    query = core.oracle.query
    core.oracle.query = lambda *a, **k: queries.append(a[1]) or query(*a, **k)
    options = {"height": 1.25, "direction": "back"}
    core.reset_world(0, options=options)
    qpos = DIVE.start_qpos(core.nominal_q, DIVE.draw_variant(np.random.default_rng(0), config, options))
    qpos[0] += 0.02  # another start: its reference is not the variant's
    core.reset_world(0, options={**options, "qpos": qpos})
    core.reset_world(0, options={**options, "mode": "flip", "params": {"direction": "back", "h": 1.25}})
    assert queries == ["flip", "flip", "flip"]


def test_the_cli_flag_reaches_the_training_env_only():
    parser = build_parser()
    args = parser.parse_args(["--task", "dive", "--platform-height-step", "0.01"])
    cfg, _ = config_from_args(args, parser)
    task = cfg.task_config()
    assert task.platform_height_step == 0.01
    assert task.as_test().platform_height_step == 0.0
    with pytest.raises(SystemExit):
        parser.parse_args(["--task", "dive", "--platform-height-step", "-0.01"])


@pytest.mark.parametrize(
    ("step", "task"),
    [(-0.01, "dive"), (float("nan"), "dive"), (float("inf"), "dive"), (True, "dive"), ("0.1", "dive"),
     (1e-6, "dive"), (0.05, "parkour")],
)  # fmt: skip
def test_bad_steps_are_refused_by_name(step, task):
    with pytest.raises(ValueError, match="platform_height_step"):
        replace(TaskConfig.for_task(task), platform_height_step=step)
