"""Receding-horizon rollouts of the oracles along a parkour track, the mode selector choosing."""

from __future__ import annotations

import numpy as np
import pytest
from oracle_helpers import standing

from ogmp.oracles import Track, select_mode


@pytest.mark.parametrize("backend", ["li", "mpc"])
def test_oracles_traverse_a_random_track(oracles, robot, backend):
    """Each horizon starts where the previous reference ended; the CoM never meets the terrain and the
    whole track is crossed with leaps, jumps and paces.

    The margin is 0.12 m: with its line-foot moment limits met (the SQP runs to ``moment_tol``), mpc's
    pace after the jump off the block squats to 0.139-0.145 m; the 3-QP SQP it replaced stayed above
    0.2 m only by exceeding those limits by 29 N·m. Stance heights are the references issue's to fix."""
    oracle = oracles[backend]
    track = Track.random(np.random.default_rng(2), 4.0)
    state = standing(robot)
    modes = []
    for _ in range(8):
        com_x = state[0] + robot.com_offset_base[0]
        mode, params = select_mode(track, com_x)
        ref = oracle.query(state, mode, params, terrain=track)
        clearance = ref.com_position[:, 2] - track.height_at(ref.com_position[:, 0])
        assert clearance.min() > 0.12, f"{mode} {params}: CoM {clearance.min():.3f} m above the terrain"
        modes.append(mode)
        state = ref.states()[-1]
    assert {"leap", "jump", "pace"} <= set(modes)
    assert state[0] > track.edges[-1]
