"""The parkour training curriculum: per-episode pace speeds and training-only track options; the test env
keeps the paper's tracks and 1 m/s."""

from __future__ import annotations

import numpy as np
import pytest

from ogmp.envs.core import TaskConfig, TaskCore


def _first_commands(config: TaskConfig, n_worlds: int, seed: int = 0) -> tuple[list, list]:
    core = TaskCore(config, n_worlds, nthread=0)
    for i in range(n_worlds):
        core.reset_world(i, seed=seed + i)
    return [w.ref.mode for w in core.worlds], [w.variant for w in core.worlds]


def test_training_episodes_pace_at_drawn_speeds_on_flat_tracks_and_the_test_env_is_the_papers():
    config = TaskConfig.parkour(pace_speeds=(0.2, 0.6), training_track_options={"kinds": ("flat",)})
    modes, tracks = _first_commands(config, 8)
    speeds = [m.params["v"] for m in modes]
    assert all(m.mode == "pace" for m in modes)
    assert all(0.2 <= v <= 0.6 for v in speeds) and len(set(speeds)) == len(speeds)  # one draw per episode
    assert all(e.kind == "flat" for t in tracks for e in t.elements)
    # the test env: the paper's 10 m tracks (blocks and gaps among them) and the configured 1 m/s
    test_modes, test_tracks = _first_commands(config.as_test(), 8)
    assert all(m.params.get("v", 1.0) == pytest.approx(1.0) for m in test_modes if m.mode == "pace")
    assert {e.kind for t in test_tracks for e in t.elements} == {"flat", "block", "gap"}
    # on flat test tracks (track_options apply to both envs) every first command is the paper's 1 m/s pace
    flat_test = TaskConfig.parkour(pace_speeds=(0.2, 0.6), track_options={"kinds": ("flat",)}).as_test()
    assert [(m.mode, m.params["v"]) for m in _first_commands(flat_test, 4)[0]] == [("pace", 1.0)] * 4
    # the curriculum leaves the test env exactly the plain config's: same tracks, same commands (no extra draw)
    plain_modes, plain_tracks = _first_commands(TaskConfig.parkour().as_test(), 8)
    assert plain_tracks == test_tracks
    assert [(m.mode, m.params) for m in plain_modes] == [(m.mode, m.params) for m in test_modes]


def test_a_world_keeps_its_pace_speed_through_its_replans_and_copies():
    config = TaskConfig.parkour(pace_speeds=(0.0, 1.5), training_track_options={"kinds": ("flat",)}, horizon=5)
    core = TaskCore(config, 2, nthread=0)
    core.reset_world(0, seed=3)
    core.reset_world(1, seed=4)
    drawn = core.worlds[0].pace_speed
    assert drawn is not None and drawn != core.worlds[1].pace_speed
    for _ in range(12):  # two re-plans (Δt = 5 control steps)
        core.step(np.zeros((2, core.sim.nu)))
    assert core.worlds[0].ref.mode.params["v"] == pytest.approx(drawn)
    other = TaskCore(config, 1, nthread=0)
    other.reset_world(0, seed=9)
    other.copy_world(core, 0, [0])
    assert other.worlds[0].pace_speed == drawn


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"pace_speeds": (0.5, 0.2)}, "pace_speeds"),
        ({"pace_speeds": (-0.1, 0.2)}, "pace_speeds"),
        ({"training_track_options": {"kind": ("flat",)}}, "training_track_options"),
        ({"training_track_options": {"kinds": ("wall",)}}, "training_track_options"),
        ({"training_track_options": {"block_height": (0.3,)}}, "training_track_options"),
    ],
)
def test_bad_curriculum_options_are_named(overrides, field):
    with pytest.raises(ValueError, match=field):
        TaskConfig.parkour(**overrides)
    with pytest.raises(ValueError, match=field.split("_")[0]):
        TaskConfig.dive(**{field: overrides[field]})


def test_the_lag_limit_ends_a_training_episode_that_stands_behind_its_reference():
    """With Eq. 12 relaxed (ρ and the reward bound out of reach, a grace window over everything) a robot
    that stands still on a flat track while its pace reference moves on is never ended; with
    ``lag_limit`` it ends at the first step its base is more than that behind the reference sample (x),
    computed here from the step's own info. The test env and the dive refuse or ignore it as documented."""
    relaxed = dict(rho=100.0, min_reward=-100.0, transition_grace=(500, 500), pace_speeds=(1.0, 1.0),
                   training_track_options={"kinds": ("flat",)})  # fmt: skip
    ended_at = {}
    for limit in (None, 0.15):
        core = TaskCore(TaskConfig.parkour(lag_limit=limit, **relaxed), 1, nthread=0)
        core.reset_world(0, seed=2)
        stand = core.nominal_q[7:][None, :]  # joint targets at the nominal pose: the robot stands
        for t in range(40):
            _, _, terminated, _, info = core.step(stand)
            lag = info["ref_position"][0, 0] - core.sim.state[0, core.sim.qpos_columns][0]
            fell = info["fall_clearance"][0] < core.config.fall_height
            assert terminated[0] == (fell or (limit is not None and lag > limit)), (limit, t, lag)
            if terminated[0]:
                ended_at[limit] = (t, lag)
                break
    assert None not in ended_at  # it stood for 40 steps: Eq. 12 relaxed never ends it
    assert ended_at[0.15][1] > 0.15
    test = TaskCore(TaskConfig.parkour(lag_limit=0.15, **relaxed).as_test(), 1, nthread=0)
    test.reset_world(0, seed=2)
    for _ in range(20):  # the test env ends at falls only
        _, _, terminated, _, _ = test.step(test.nominal_q[7:][None, :])
        assert not terminated[0]
    for bad in (0.0, -1.0, float("inf"), True):
        with pytest.raises(ValueError, match="lag_limit"):
            TaskConfig.parkour(lag_limit=bad)
    with pytest.raises(ValueError, match="lag_limit"):
        TaskConfig.dive(lag_limit=0.3)
