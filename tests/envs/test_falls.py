"""A fall is the base less than ``fall_height`` above the ground it could stand on: a parkour gap's pit is not
such ground (a robot standing in it has fallen), a lower level after a drop is."""

from __future__ import annotations

import numpy as np
import pytest

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.oracles import Track, TrackElement
from ogmp.tasks.parkour import pit_surface

GAP_TRACK = Track(
    (
        TrackElement("flat", 0.45),
        TrackElement("gap", 0.6, -0.5),
        TrackElement("flat", 0.5),
        TrackElement("block", 0.4, 0.3),
        TrackElement("gap", 0.3, -0.5),  # a ditch between a block and the ground: its lower rim is the ground
        TrackElement("flat", 0.4),
        TrackElement("block", 0.4, 0.3),
        TrackElement("gap", 1.5, -0.35),  # longer than a pit: a lower level the robot may jump down to
    )
)


def test_pits_are_raised_to_their_lower_rim_and_drops_are_not():
    np.testing.assert_array_equal(pit_surface(GAP_TRACK), [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.3, -0.35])
    # a random track's gaps (0.2-0.35 m between flat run-ups) are all pits at the ground's level
    track = Track.random(np.random.default_rng(3), 10.0)
    surface = pit_surface(track)
    for element, height in zip(track.elements, surface, strict=True):
        assert height == (0.0 if element.kind == "gap" else element.height)


@pytest.mark.parametrize("test_env", [False, True])
def test_a_robot_standing_in_a_pit_has_fallen_and_one_standing_on_a_lower_level_has_not(test_env):
    config = TaskConfig.parkour()
    core = TaskCore(config.as_test() if test_env else config, 1, nthread=0)
    core.reset_world(0, seed=0, options={"track": GAP_TRACK})
    standing = core.sim.qpos[0].copy()
    edges = GAP_TRACK.edges
    cases = {  # base x [m, world], terrain height there [m], fallen?
        "on the first flat": (0.5 * (edges[0] + edges[1]), 0.0, False),
        "in the first gap's pit": (0.5 * (edges[1] + edges[2]), -0.5, True),
        "in the ditch after the block": (0.5 * (edges[4] + edges[5]), -0.5, True),
        "on the block": (0.5 * (edges[3] + edges[4]), 0.3, False),
        "on the level below the drop": (edges[7] + 0.7, -0.35, False),
    }
    for name, (x, ground, fallen) in cases.items():
        qpos = standing.copy()
        qpos[0] = x
        qpos[2] = standing[2] + ground
        core.sim.reset(0, qpos=qpos)
        _, terms = core.reward(np.zeros((1, core.sim.nu)))
        assert terms["base_height"][0] == pytest.approx(standing[2]), name  # above the terrain under it
        assert bool(terms["fall_clearance"][0] < config.fall_height) == fallen, name
        if test_env:  # only a fall ends a test episode (in training, here, ρ too: the robot was moved along x)
            assert bool(core.terminated(np.ones(1), terms)[0]) == fallen, name
