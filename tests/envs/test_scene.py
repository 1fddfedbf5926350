"""Scenes: the MuJoCo terrain surface equals the track's height profile (ray casts), platforms."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ogmp.envs import Scene, platform_boxes, track_boxes
from ogmp.oracles import Track, TrackElement


@pytest.fixture(scope="module")
def scene():
    return Scene(max_boxes=40)


def surface_height(model, xs, y=0.6):
    """Height of the first static surface below (x, y, 5 m), by MuJoCo's own ray casting."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    out = []
    geomid = np.zeros(1, dtype=np.int32)
    for x in xs:
        dist = mujoco.mj_ray(model, data, np.array([x, y, 5.0]), np.array([0.0, 0.0, -1.0]), None, True, -1, geomid)
        out.append(5.0 - dist)
    return np.array(out)


def test_track_surface_matches_height_profile(scene):
    track = Track.random(np.random.default_rng(5), 6.0)
    model = scene.model()
    boxes, ground = track_boxes(track)
    scene.set_terrain(model, boxes, ground)
    # sample away from element edges, where the profile is discontinuous
    xs = np.linspace(-2.0, track.edges[-1] + 2.0, 400)
    away = np.min(np.abs(xs[:, None] - track.edges[None, :]), axis=1) > 0.01
    np.testing.assert_allclose(surface_height(model, xs[away]), track.height_at(xs[away]), atol=1e-9)


def test_robot_stands_on_the_track_start(scene):
    track = Track((TrackElement("flat", 1.0), TrackElement("gap", 0.3, -0.5), TrackElement("block", 0.4, 0.3)))
    model = scene.model()
    scene.set_terrain(model, *track_boxes(track))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nominal").id)
    mujoco.mj_forward(model, data)
    floor_contacts = [
        c for c in data.contact[: data.ncon] if model.geom_bodyid[c.geom1] == 0 or model.geom_bodyid[c.geom2] == 0
    ]
    assert floor_contacts, "the feet rest on the first box"
    assert all(abs(c.pos[2]) < 1e-3 for c in floor_contacts)


@pytest.mark.parametrize("direction", [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)])
def test_platform_edge_and_height(scene, direction):
    model = scene.model()
    scene.set_terrain(model, *platform_boxes(1.3, edge=0.2, direction=direction))
    d = np.array(direction)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, dtype=np.int32)
    side = np.array([-d[1], d[0]]) * 0.6  # beside the robot

    def height(along):
        p = np.r_[along * d + side, 5.0]
        return 5.0 - mujoco.mj_ray(model, data, p, np.array([0.0, 0.0, -1.0]), None, True, -1, geomid)

    assert height(0.1) == pytest.approx(1.3)
    assert height(0.3) == pytest.approx(0.0)


def test_bad_terrain_is_named(scene):
    model = scene.model()
    with pytest.raises(ValueError, match="exceed max_boxes=40"):
        scene.set_terrain(model, np.ones((41, 6)))
    with pytest.raises(ValueError, match="height"):
        platform_boxes(-1.0)
    deep = Track((TrackElement("flat", 1.0), TrackElement("gap", 0.3, -0.8)))
    with pytest.raises(ValueError, match="pit depth"):
        track_boxes(deep)
