"""Parkour (paper Sec. III-A): advance along a random track of flat ground, blocks and gaps, the mode
selector choosing pace, jump or leap for each oracle horizon from the track ahead."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ogmp.oracles import Track, TrackElement, sample_params, select_mode
from ogmp.oracles.terrain import LANDING_MARGIN, PIT_DEPTH, PIT_LENGTH
from ogmp.tasks.base import QueryCase, Task, TerrainBatch, standing_state
from ogmp.tasks.geometry import track_boxes

Array = NDArray[np.float64]

__all__ = ["ParkourTask", "TrackTerrainBatch", "case_track", "pit_surface", "record_track", "track_record"]


def pit_surface(variant: Track) -> NDArray[np.float64]:
    """Each element's height ``(K,)`` [m] with every pit raised to the lower of its two rims: the surface
    a fall is measured from (a robot standing in a gap has fallen into it). A pit is select_mode's: a gap
    element at most ``PIT_LENGTH`` long whose rims are both more than ``PIT_DEPTH`` above its floor; a
    longer one is a lower level (a drop)."""
    heights = np.array([e.height for e in variant.elements])
    surface = heights.copy()
    for k, element in enumerate(variant.elements):
        if element.kind != "gap" or element.length > PIT_LENGTH:
            continue
        before = heights[k - 1] if k > 0 else 0.0  # the ground at 0 before the first element and after the last
        after = heights[k + 1] if k + 1 < len(heights) else 0.0
        rim = min(before, after)
        if rim > element.height + PIT_DEPTH:
            surface[k] = rim
    return surface


class TrackTerrainBatch(TerrainBatch):
    """Every world's track as padded element edges ``(n, K+1)`` (+inf past the last) and heights ``(n, K)``;
    ``surface (n, K)`` the heights with every pit raised to its rims (:func:`pit_surface`), for falls."""

    def __init__(self, n_worlds: int) -> None:
        self.edges = np.full((n_worlds, 1), np.inf)
        self.heights = np.zeros((n_worlds, 1))
        self.surface = np.zeros((n_worlds, 1))

    def set(self, world: int, variant: Track) -> None:
        edges = variant.edges
        heights = np.array([e.height for e in variant.elements])
        if len(edges) > self.edges.shape[1]:
            grow = len(edges) - self.edges.shape[1]
            self.edges = np.pad(self.edges, ((0, 0), (0, grow)), constant_values=np.inf)
            self.heights = np.pad(self.heights, ((0, 0), (0, grow)))
            self.surface = np.pad(self.surface, ((0, 0), (0, grow)))
        self.edges[world] = np.inf
        self.edges[world, : len(edges)] = edges
        self.heights[world] = 0.0  # past the last edge (and before the first): the ground at 0
        self.heights[world, : len(heights)] = heights
        self.surface[world] = 0.0
        self.surface[world, : len(heights)] = pit_surface(variant)

    def height(self, x: Array, y: Array, worlds: NDArray[np.int64]) -> Array:
        return self._lookup(self.heights, x, worlds)

    def fall_surface(self, x: Array, y: Array, worlds: NDArray[np.int64]) -> Array:
        """The track's height with its pits raised to their rims (a gap's floor is not ground to stand on)."""
        return self._lookup(self.surface, x, worlds)

    def _lookup(self, values: Array, x: Array, worlds: NDArray[np.int64]) -> Array:
        edges = self.edges[worlds]  # (n, K+1), +inf padded
        element = (edges[:, None, :] <= x[:, :, None]).sum(axis=2) - 1  # searchsorted(right) − 1
        inside = element >= 0
        return np.where(inside, np.take_along_axis(values[worlds], np.maximum(element, 0), 1), 0.0)


def track_record(tracks: list[Track]) -> dict[str, NDArray[Any]]:
    """``tracks`` as the arrays of a file of recorded states (:attr:`ParkourTask.record_keys`): each
    track's ``track_x0 (R,)`` [m] and its elements' ``track_kinds (R, K)`` (``""`` past its last),
    ``track_lengths (R, K)`` and ``track_heights (R, K)`` [m] (0 past its last), K its longest."""
    k = max((len(t.elements) for t in tracks), default=0)
    kinds = np.full((len(tracks), k), "", dtype="<U5")
    lengths, heights = np.zeros((len(tracks), k)), np.zeros((len(tracks), k))
    for r, track in enumerate(tracks):
        n = len(track.elements)
        kinds[r, :n] = [e.kind for e in track.elements]
        lengths[r, :n] = [e.length for e in track.elements]
        heights[r, :n] = [e.height for e in track.elements]
    x0 = np.array([t.x0 for t in tracks], dtype=float)
    return {"track_x0": x0, "track_kinds": kinds, "track_lengths": lengths, "track_heights": heights}


def record_track(records: Mapping[str, Any], k: int) -> Track:
    """Record ``k``'s track from :func:`track_record`'s arrays (the inverse: the same elements and x0)."""
    kinds = [str(kind) for kind in records["track_kinds"][k]]
    n = kinds.index("") if "" in kinds else len(kinds)
    elements = tuple(
        TrackElement(kinds[e], float(records["track_lengths"][k][e]), float(records["track_heights"][k][e]))
        for e in range(n)
    )
    return Track(elements, x0=float(records["track_x0"][k]))


def case_track(
    robot: Any, mode: str, params: Mapping[str, Any], landing_margin: float = LANDING_MARGIN
) -> Track | None:
    """A track that matches ``(mode, params)`` from the standing state (the edge ``w`` ahead of the CoM)."""
    com_x = float(robot.com_offset_base[0])
    if mode == "jump":
        w, h = float(params["w"]), float(params["h"])
        run_up = max(w - landing_margin, 0.05)
        kind = "block" if h > 0 else "gap"
        if abs(h) < 1e-6:
            return None
        return Track((TrackElement("flat", run_up), TrackElement(kind, 1.5, h)), x0=com_x)
    if mode == "leap":
        w, d = float(params["w"]), float(params["d"])
        return Track((TrackElement("flat", w), TrackElement("gap", d, -0.5), TrackElement("flat", 1.0)), x0=com_x)
    return None


class ParkourTask(Task):
    """``ogmp/Parkour-v0``: training tracks of ``track_length`` m (3), test tracks of 10 m; W picks x."""

    name: ClassVar[str] = "parkour"
    modes: ClassVar[tuple[str, ...]] = ("pace", "jump", "leap")
    gym_id: ClassVar[str] = "ogmp/Parkour-v0"
    weights: ClassVar[tuple[float, float, float]] = (1.0, 0.0, 0.0)
    rho: ClassVar[float] = 0.3
    episode_steps: ClassVar[int] = 200
    test_episode_steps: ClassVar[int] = 400
    observations: ClassVar[tuple[str, ...]] = ("clock", "mode", "heightmap")
    max_boxes: ClassVar[int] = 64
    reset_options: ClassVar[tuple[str, ...]] = ("track",)
    record_keys: ClassVar[tuple[str, ...]] = ("track_x0", "track_kinds", "track_lengths", "track_heights")

    def record_options(self, records: Mapping[str, Any], k: int) -> dict[str, Any]:
        """Record ``k``'s track (:func:`track_record`'s arrays) and the robot's state in it: the env
        re-plans from that state on that track, as the test env would where the record was taken."""
        return {"track": record_track(records, k), "qpos": np.array(records["qpos"][k], dtype=float),
                "qvel": np.array(records["qvel"][k], dtype=float)}  # fmt: skip

    def check_options(self, options: Mapping[str, Any]) -> None:
        if "track" in options and options["track"] is not None and not isinstance(options["track"], Track):
            raise ValueError(
                f"options.track: expected an ogmp.oracles.Track (e.g. Track.random(rng)), got {options['track']!r}"
            )

    def draw_variant(self, rng: np.random.Generator, config: Any, options: Mapping[str, Any]) -> Track:
        """``options["track"]``, or a random track (the training env's with ``training_track_options``)."""
        if options.get("track") is not None:
            return options["track"]
        track_options = dict(config.track_options)
        if not config.test:
            track_options.update(config.training_track_options)
        return Track.random(rng, config.track_length, **track_options)

    def scene_boxes(self, variant: Track, config: Any) -> tuple[Array, float]:
        return track_boxes(variant)

    def terrain_batch(self, n_worlds: int, config: Any) -> TrackTerrainBatch:
        return TrackTerrainBatch(n_worlds)

    def oracle_terrain(self, variant: Track, config: Any) -> Track:
        return variant

    def start_qpos(self, nominal_qpos: Array, variant: Track) -> Array:
        qpos = nominal_qpos.copy()
        qpos[0] = variant.x0
        return qpos

    def next_command(
        self, variant: Track, state: Array, first: bool, config: Any, robot: Any, *, pace_speed: float | None = None
    ) -> tuple[str, dict[str, Any]]:
        com_x = state[0] + robot.com_offset_base[0]
        speed = config.pace_speed if pace_speed is None else pace_speed
        return select_mode(variant, com_x, pace_speed=speed, horizon_time=config.horizon * config.control_dt)

    def query_cases(self, robot: Any, n_per_mode: int, rng: np.random.Generator, horizon: int = 30) -> list[QueryCase]:
        """Pace, jump and leap from the standing state; jumps and leaps on a track that matches them."""
        cases = []
        for mode in self.modes:
            for _ in range(n_per_mode):
                params = dict(sample_params(mode, rng))
                cases.append(QueryCase(mode, params, standing_state(robot), case_track(robot, mode, params), horizon))
        return cases
