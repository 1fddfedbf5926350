"""Open-loop priors for the dive and parkour by sampling-based trajectory optimisation in the test scene.

For one flip direction and platform height, the cross-entropy method searches the joint-target offsets
added to the policy's action (on top of the config's ``action_offset``) at knots every ``knot_steps``
control steps, linearly interpolated, zero after ``span`` steps. Each candidate is rolled out in MuJoCo in
the task's test environment (the true start, ended by a fall only) at ``n_heights`` platform heights
``height ± height_spread``, so that the sequence does not hinge on one exact fall time; its score is the
mean over those heights of

    return + length_weight · steps survived − turn_weight · |turn − 2π| + flip_bonus · [flip landed]
    + alive_bonus · [not fallen at the end]

(the turn about the commanded axis as the env sums it, ``info["flip_turn"]``). With ``objective``
``"takeoff"`` the search looks at the take-off alone: its score is, at ``takeoff_after`` samples after the
reference's first flight sample (the robot then flies ballistically),

    − (w_L ‖L − L_ref‖ + w_v ‖v − v_ref‖ + w_p ‖p − p_ref‖ + w_o e_o) − fall_penalty · [fallen by then]
    − offset_weight · mean(offsets²)

with L the whole body's angular momentum about its CoM [N·m·s] against the SRB reference's, v and p the
base's velocity [m/s] and position [m], e_o its orientation error [rad]: a push that leaves the platform
in the reference's flight state, so that a landing learnt from the reference's flight follows it.

For a front or back flip the offsets can be kept left-right symmetric (``symmetric``: every candidate
projected onto the mirror's fixed points, ``(a + mirror(a)) / 2``), which halves the dimensions searched.
The search is deterministic for a seed. :func:`build_prior` runs it over a grid of directions and heights (a right flip
as the mirror image of a left one) and returns an :class:`~ogmp.envs.prior.OpenLoopPrior` for
``TaskConfig.action_prior``.

For parkour the variants are the hop modes (``jump``, ``leap``) and the sizes their parameter (a jump's
height change ``h``, a leap's gap length ``d`` [m]); each candidate starts standing ``approach`` m before
the edge on a track that matches the mode (:func:`ogmp.tasks.parkour.case_track`: where the parkour
task's approach ends, the oracle's first query is that jump or leap), only the ``"takeoff"`` objective
applies, the offsets are left-right symmetric by default, and the prior runs from the start of each
reference of its mode (trigger ``"mode"``).

A parkour hop in a test track seldom starts from standing: the robot arrives from the hop before it, or
pacing at speed (a leap's reference from standing asks for 1.1 m/s within two samples, which no push
delivers: the standing search misses its take-off point by 0.26 m). :func:`record_arrivals` runs a policy
in the test env and keeps the robot's state wherever a reference of a hop mode begins (an
:class:`Arrival`: the track, ``qpos``, ``qvel``, the mode and its size), which is where the env starts the
mode's prior; :func:`build_arrival_prior` then searches each grid size over the arrivals nearest to it
(``starts``: the candidates scored from each of those states, the scores averaged), so that the prior fits
the states the policy itself brings to the edge.
"""

from __future__ import annotations

import math
import os
import pathlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.envs import kernels
from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.envs.prior import MODE_SIZE_PARAMS, TASK_TRIGGERS, OpenLoopPrior, interpolate_knots
from ogmp.envs.symmetry import mirror_map
from ogmp.io import write_atomic
from ogmp.oracles import FLIP_DIRECTIONS
from ogmp.oracles.terrain import APPROACH, LANDING_MARGIN
from ogmp.tasks.parkour import case_track, track_record
from ogmp.train.rollout import Controller, policy_controller
from ogmp.train.trainer import load_policy

Array = NDArray[np.float64]

__all__ = [
    "Arrival",
    "PriorSearch",
    "SearchResult",
    "build_arrival_prior",
    "build_prior",
    "direction_counts",
    "optimise_open_loop",
    "prior_from_episodes",
    "record_arrivals",
    "record_episode_states",
    "record_policy_states",
    "record_states",
    "record_track_states",
    "refine_prior",
    "rollout_scores",
    "save_states",
    "variant_options",
]


#: the search's objectives (PriorSearch.objective)
OBJECTIVES = ("flip", "takeoff")


@dataclass(frozen=True)
class PriorSearch:
    """Settings of the cross-entropy search (see the module docstring); times in control steps."""

    samples: int = 64
    elites: int = 8
    iterations: int = 80
    knot_steps: int = 3
    span: int = 30
    rollout_steps: int = 60
    sigma: float = 0.3  # initial std of the offsets [rad]
    std_floor: float = 0.01  # [rad]
    keep: float = 0.3  # weight of the old mean and std in each update
    height_spread: float = 0.03  # [m]
    n_heights: int = 3
    length_weight: float = 0.3
    turn_weight: float = 15.0  # a flip not turned costs more than standing still earns
    flip_bonus: float = 30.0
    alive_bonus: float = 10.0
    # "flip": the whole flip's score; "takeoff": the state after the take-off against the reference's
    objective: str = "flip"
    takeoff_after: int = 2  # samples after the reference's take-off sample
    momentum_weight: float = 1.0  # per N·m·s
    velocity_weight: float = 1.0  # per m/s
    position_weight: float = 2.0  # per m
    orientation_weight: float = 1.0  # per rad
    fall_penalty: float = 10.0
    # "takeoff": the score's control cost per rad² of mean squared offset over the knots and joints (0: none);
    # it keeps at 0 the knots that no start's take-off constrains (after an early take-off, in flight)
    offset_weight: float = 0.0
    # left-right symmetric offsets (each leg's the other's mirrored): None = for front and back flips (and
    # parkour's jumps and leaps)
    symmetric: bool | None = False
    # parkour: the CoM's distance to the edge at the standing start [m] (select_mode's approach)
    approach: float = APPROACH
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("samples", "elites", "iterations", "knot_steps", "span", "rollout_steps", "n_heights"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        if self.elites > self.samples:
            raise ValueError(f"elites: {self.elites} exceeds samples {self.samples}")
        if self.span % self.knot_steps:
            raise ValueError(f"span: {self.span} is not a multiple of knot_steps {self.knot_steps}")
        if self.samples < 2:
            raise ValueError(f"samples: the search needs at least 2 (the mean and one draw), got {self.samples}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective: expected one of {OBJECTIVES}, got {self.objective!r}")
        if not (isinstance(self.takeoff_after, int) and self.takeoff_after >= 0):
            raise ValueError(f"takeoff_after: must be a non-negative integer, got {self.takeoff_after!r}")
        for name in ("sigma", "std_floor", "height_spread", "length_weight", "turn_weight", "flip_bonus",
                     "alive_bonus", "momentum_weight", "velocity_weight", "position_weight",
                     "orientation_weight", "fall_penalty", "approach", "offset_weight"):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be a finite non-negative number, got {value!r}")
        if not 0.0 <= self.keep < 1.0:
            raise ValueError(f"keep: must lie in [0, 1), got {self.keep!r}")

    @property
    def n_knots(self) -> int:
        return self.span // self.knot_steps + 1


@dataclass
class SearchResult:
    """The best knots ``(K, nu)`` [rad] found, its score, its rollout figures (means over the heights, as
    :func:`rollout_scores` returns them for the search's objective) and the per-iteration best score."""

    knots: Array
    score: float
    figures: dict[str, float] = field(default_factory=dict)
    history: list[float] = field(default_factory=list)

    # the flip objective's figures (0 where the objective has none)
    @property
    def flipped(self) -> float:
        return self.figures.get("flipped", 0.0)

    @property
    def alive(self) -> float:
        return self.figures.get("alive", 0.0)

    @property
    def turn(self) -> float:
        return self.figures.get("turn", 0.0)

    @property
    def length(self) -> float:
        return self.figures.get("length", 0.0)


def rollout_scores(
    core: TaskCore,
    knots: Array,
    direction: str,
    heights: Sequence[float],
    search: PriorSearch,
    starts: Sequence[Arrival] | None = None,
) -> dict[str, Array]:
    """Roll out every candidate ``knots (S, K, nu)`` at every height in ``core`` (``S · len(heights)``
    worlds, a test-env config) from the true start; per candidate, the means over the heights of
    ``score``, ``return``, ``length``, ``turn`` [rad], ``flipped`` and ``alive`` ``(S,)``. For parkour,
    ``direction`` is a hop mode and ``heights`` its sizes (module docstring); with ``starts`` (one per
    height) each candidate starts from those recorded arrivals instead of standing before the edge."""
    n_candidates, n_heights = knots.shape[0], len(heights)
    if starts is not None and len(starts) != n_heights:
        raise ValueError(f"starts: expected one arrival per height ({n_heights}), got {len(starts)}")
    n = n_candidates * n_heights
    if core.n_worlds != n:
        raise ValueError(f"core: expected {n} worlds (candidates × heights), it has {core.n_worlds}")
    actions = np.repeat(interpolate_knots(knots, search.knot_steps, search.rollout_steps), n_heights, axis=0)
    for i in range(n):
        if starts is not None:
            options = starts[i % n_heights].options()
        else:
            options = variant_options(core, direction, float(heights[i % n_heights]), search)
        core.reset_world(i, seed=0, options=options)
    if search.objective == "takeoff":
        figures = _takeoff_scores(core, actions, search, n_candidates, n_heights)
        if search.offset_weight > 0:  # the control cost: offsets the take-off does not need stay near 0
            cost = np.mean(np.asarray(knots, dtype=float) ** 2, axis=(1, 2))
            figures = {**figures, "score": figures["score"] - search.offset_weight * cost, "offset_cost": cost}
        return figures
    ret, length, turn = np.zeros(n), np.zeros(n), np.zeros(n)
    flipped, alive = np.zeros(n, dtype=bool), np.ones(n, dtype=bool)
    for t in range(search.rollout_steps):
        _, reward, terminated, _, info = core.step(actions[:, t])
        ret += np.where(alive, reward, 0.0)
        length += alive
        turn = np.where(alive, info["flip_turn"], turn)
        flipped = np.where(alive, info["flipped"], flipped)
        alive &= ~terminated
    score = (
        ret
        + search.length_weight * length
        - search.turn_weight * np.abs(turn - 2.0 * math.pi)
        + search.flip_bonus * flipped
        + search.alive_bonus * alive
    )

    mean = partial(_mean_over_heights, n_candidates=n_candidates, n_heights=n_heights)
    return {
        "score": mean(score),
        "return": mean(ret),
        "length": mean(length),
        "turn": mean(turn),
        "flipped": mean(flipped),
        "alive": mean(alive),
    }


def variant_options(core: TaskCore, variant: str, size: float, search: PriorSearch) -> dict[str, Any]:
    """The reset options of one search world: the dive's platform ``size`` [m] and flip direction
    ``variant``; parkour's track for hop mode ``variant`` of ``size`` (a jump's height change, a leap's gap
    length [m]) with the CoM standing ``search.approach`` m before its edge."""
    if core.config.task == "dive":
        return {"height": size, "direction": variant}
    if variant == "jump":
        params = {"w": search.approach + LANDING_MARGIN, "h": size}  # the w select_mode gives there
    elif variant == "leap":
        params = {"w": search.approach, "d": size}
    else:
        raise ValueError(f"direction: parkour's priors are for the modes jump and leap, got {variant!r}")
    track = case_track(core.robot, variant, params)
    if track is None:
        raise ValueError(f"height: a {variant} of size {size!r} m has no track (a jump needs a height change)")
    return {"track": track}


def _mean_over_heights(values: Array, n_candidates: int, n_heights: int) -> Array:
    """Per candidate ``(S,)``, the mean of per-world ``values`` (candidate-major: ``S · n_heights`` worlds)."""
    return np.asarray(values, dtype=float).reshape(n_candidates, n_heights).mean(axis=1)


def _takeoff_scores(
    core: TaskCore, actions: Array, search: PriorSearch, n_candidates: int, n_heights: int
) -> dict[str, Array]:
    """``rollout_scores`` for the ``"takeoff"`` objective: roll out to ``takeoff_after`` samples past each
    world's reference take-off and score the state there against the reference's (module docstring).
    Per candidate, the means over the heights of ``score``, ``momentum_error`` [N·m·s], ``velocity_error``
    [m/s], ``position_error`` [m], ``orientation_error`` [rad] and ``alive`` (no fall by then)."""
    n = core.n_worlds
    refs = [w.ref for w in core.worlds]
    if any(r.takeoff_sample() is None for r in refs):
        raise ValueError("objective: 'takeoff' needs a reference that leaves the ground")
    target = np.array([r.takeoff_sample() for r in refs], dtype=np.int64) + search.takeoff_after
    if target.max() > actions.shape[1]:
        raise ValueError(f"rollout_steps: {actions.shape[1]} ends before the take-off's sample {target.max()}")
    # the reference's state at each world's target sample
    L_ref = np.array([core.reference_angular_momentum(r)[k] for r, k in zip(refs, target, strict=True)])
    v_ref = np.array([r.linear_velocity[k] for r, k in zip(refs, target, strict=True)])
    p_ref = np.array([r.position[k] for r, k in zip(refs, target, strict=True)])
    q_ref = np.array([r.quaternion[k] for r, k in zip(refs, target, strict=True)])
    errors = np.zeros((n, 4))  # momentum, velocity, position, orientation
    alive = np.ones(n, dtype=bool)
    for t in range(int(target.max())):  # the action of step t heads for sample t + 1
        _, _, terminated, _, _ = core.step(actions[:, t])
        alive &= ~(terminated & (t + 1 <= target))
        rows = np.flatnonzero(t + 1 == target)
        if len(rows):
            base = core.sim.base_states()[rows]
            e_p, e_o = kernels.tracking_errors(base, p_ref[rows], q_ref[rows])  # as the reward measures them
            errors[rows, 0] = np.linalg.norm(core.sim.angular_momentum()[rows] - L_ref[rows], axis=1)
            errors[rows, 1] = np.linalg.norm(base[:, 7:10] - v_ref[rows], axis=1)
            errors[rows, 2] = e_p
            errors[rows, 3] = e_o
    weights = np.array(
        [search.momentum_weight, search.velocity_weight, search.position_weight, search.orientation_weight]
    )
    score = -(errors @ weights) - search.fall_penalty * ~alive

    mean = partial(_mean_over_heights, n_candidates=n_candidates, n_heights=n_heights)
    names = ("momentum_error", "velocity_error", "position_error", "orientation_error")
    return {"score": mean(score), "alive": mean(alive), **{k: mean(errors[:, c]) for c, k in enumerate(names)}}


def _search_config(config: TaskConfig, search: PriorSearch | None = None) -> TaskConfig:
    if config.task not in TASK_TRIGGERS:
        raise ValueError(f"config.task: open-loop priors are searched for {sorted(TASK_TRIGGERS)}, got {config.task!r}")
    if config.task == "parkour" and search is not None and search.objective != "takeoff":
        raise ValueError(f"objective: parkour's priors are searched for the take-off, got {search.objective!r}")
    return replace(config.as_test(), action_prior=None, prior_exclusive=False)


def optimise_open_loop(
    config: TaskConfig,
    direction: str,
    height: float,
    search: PriorSearch | None = None,
    *,
    initial: Array | None = None,
    progress: Callable[[int, float], None] | None = None,
    starts: Sequence[Arrival] | None = None,
) -> SearchResult:
    """The cross-entropy search for one ``direction`` and platform ``height`` [m] in ``config``'s test
    scene (its oracle, action offset and landing pose); ``initial (K, nu)``: the starting mean (zeros).
    ``starts``: parkour arrivals of mode ``direction`` to score every candidate from (their mean), instead
    of the ``n_heights`` standing starts at ``height`` ± ``height_spread``."""
    search = search or PriorSearch()
    config = _search_config(config, search)
    spread = search.height_spread * np.linspace(-1.0, 1.0, search.n_heights) if search.n_heights > 1 else [0.0]
    heights = [height + float(s) for s in spread]
    if starts is not None:
        if config.task != "parkour" or not starts:
            raise ValueError("starts: recorded arrivals are parkour's, and at least one is needed")
        if any(a.mode != direction for a in starts):
            raise ValueError(f"starts: every arrival must be a {direction!r}, got {sorted({a.mode for a in starts})}")
        heights = [float(a.size) for a in starts]
    if config.task == "dive" and min(heights) <= 0:
        raise ValueError(f"height: {height!r} less the spread leaves a non-positive platform height")
    core = TaskCore(config, search.samples * len(heights))
    shape = (search.n_knots, core.sim.nu)
    mean = np.zeros(shape) if initial is None else np.array(initial, dtype=float)
    if mean.shape != shape:
        raise ValueError(f"initial: expected knots of shape {shape}, got {mean.shape}")
    std = np.full(shape, search.sigma)
    symmetric = direction in ("front", "back", "jump", "leap") if search.symmetric is None else search.symmetric
    mirror = mirror_map(core) if symmetric else None
    rng = np.random.default_rng(search.seed)
    best: SearchResult | None = None
    history: list[float] = []
    for iteration in range(search.iterations):
        candidates = mean + std * rng.standard_normal((search.samples, *shape))
        if mirror is not None:
            candidates = 0.5 * (candidates + mirror.actions(candidates))
        candidates[0] = mean  # the mean itself is always scored
        figures = rollout_scores(core, candidates, direction, heights, search, starts)
        order = np.argsort(-figures["score"], kind="stable")
        top = int(order[0])
        if best is None or figures["score"][top] > best.score:
            best = SearchResult(
                candidates[top].copy(),
                float(figures["score"][top]),
                {name: float(values[top]) for name, values in figures.items() if name != "score"},
            )
        history.append(best.score)
        elite = candidates[order[: search.elites]]
        mean = search.keep * mean + (1.0 - search.keep) * elite.mean(axis=0)
        std = search.keep * std + (1.0 - search.keep) * elite.std(axis=0) + search.std_floor
        if progress is not None:
            progress(iteration, best.score)
    assert best is not None
    best.history = history
    return best


def build_prior(
    config: TaskConfig,
    heights: Sequence[float],
    directions: Sequence[str] = ("front", "back", "left"),
    search: PriorSearch | None = None,
    *,
    mirror_right: bool = True,
    descending: bool = False,
    sweeps: int = 1,
    progress: Callable[[str, float, SearchResult], None] | None = None,
) -> tuple[OpenLoopPrior, dict[tuple[str, float], SearchResult]]:
    """Search every direction × height, each height of a direction from the best knots of the height below
    (with ``descending``, above: from the highest platform down), so that neighbouring sequences stay alike
    and the prior interpolates between them. Each further sweep (``sweeps``) runs back the other way, every
    height searched again from its neighbour's kept knots and kept if it scores higher (a height that the
    first sweep searched from zeros, and failed, gets its neighbour's solution). With ``mirror_right``
    (and ``left`` searched, ``right`` not) the right flip's offsets are the left's mirrored
    (:func:`~ogmp.envs.symmetry.mirror_map`). Returns the prior over the directions (right appended) and
    each height's kept search result."""
    if not (isinstance(sweeps, int) and sweeps >= 1):
        raise ValueError(f"sweeps: must be a positive integer, got {sweeps!r}")
    search = search or PriorSearch()
    heights = sorted(float(h) for h in heights)
    results: dict[tuple[str, float], SearchResult] = {}
    for direction in directions:
        previous = None
        for sweep in range(sweeps):
            order = reversed(heights) if descending != (sweep % 2 == 1) else iter(heights)
            for h in order:  # each from its neighbour, so that they interpolate
                found = optimise_open_loop(config, direction, h, search, initial=previous)
                kept = results.get((direction, h))
                if kept is None or found.score > kept.score:
                    results[(direction, h)] = kept = found
                previous = kept.knots
                if progress is not None:
                    progress(direction, h, kept)
    names = list(directions)
    knots = [[results[(d, h)].knots for h in heights] for d in names]
    if mirror_right and "left" in names and "right" not in names:
        mirror = mirror_map(TaskCore(_search_config(config), 1))
        knots.append([mirror.actions(results[("left", h)].knots) for h in heights])
        names.append("right")
    trigger = TASK_TRIGGERS[config.task]
    prior = OpenLoopPrior(tuple(names), np.array(heights), search.knot_steps, np.array(knots), trigger)
    return prior, results


def refine_prior(
    config: TaskConfig,
    prior: OpenLoopPrior,
    heights: Sequence[float],
    search: PriorSearch | None = None,
    *,
    mirror_right: bool = True,
    directions: Sequence[str] | None = None,
    progress: Callable[[str, float, SearchResult], None] | None = None,
) -> tuple[OpenLoopPrior, dict[tuple[str, float], SearchResult]]:
    """``prior`` on a denser height grid: every height of ``heights`` [m] that its grid lacks is searched,
    for each of its directions, from the prior's knots interpolated there (what the env runs at that height),
    and the search's best kept (never worse than the interpolation: the search always scores its mean). The
    prior's own heights keep their knots, which a policy trained on it relies on. With ``mirror_right``
    (and the prior holding ``left``) the right flip's new knots are the left's mirrored. (Interpolated
    between grid heights 0.25 m apart, the shipped dive prior's take-off left with up to 0.93 N·m·s of
    angular-momentum error, against 0.005-0.11 at its grid heights.) ``directions`` (by default all the
    prior's) are those searched; another direction's knots at a new height are its interpolation there, so
    that it runs exactly as before (the right flip searched only through the left one when mirrored).
    Returns the refined prior and each new height's search result."""
    search = search or PriorSearch()
    if search.knot_steps != prior.knot_steps or search.n_knots != prior.knots.shape[2]:
        raise ValueError(
            f"search: knot_steps {search.knot_steps} and span {search.span} give {search.n_knots} knots every "
            f"{search.knot_steps} steps; the prior has {prior.knots.shape[2]} every {prior.knot_steps}"
        )
    added = sorted({float(h) for h in heights if not np.any(np.isclose(prior.heights, h, atol=1e-9))})
    if any(not (math.isfinite(h) and h > 0) for h in added):
        raise ValueError(f"heights: expected positive platform heights [m], got {list(heights)!r}")
    wanted = list(prior.directions) if directions is None else [str(d) for d in directions]
    unknown = sorted(set(wanted) - set(prior.directions))
    if unknown or not wanted:
        raise ValueError(f"directions: expected some of the prior's {list(prior.directions)}, got {wanted!r}")
    mirrored = mirror_right and "left" in wanted and "right" in prior.directions
    searched = [d for d in prior.directions if d in wanted and not (mirrored and d == "right")]
    results: dict[tuple[str, float], SearchResult] = {}
    for direction in searched:
        for h in added:
            results[(direction, h)] = found = optimise_open_loop(
                config, direction, h, search, initial=prior.knots_at(direction, h)
            )
            if progress is not None:
                progress(direction, h, found)
    mirror = mirror_map(TaskCore(_search_config(config), 1)) if mirrored and added else None
    grid = sorted({*map(float, prior.heights), *added})
    knots = np.zeros((len(prior.directions), len(grid), *prior.knots.shape[2:]))
    for a, direction in enumerate(prior.directions):
        for b, h in enumerate(grid):
            if h not in added:
                knots[a, b] = prior.knots[a, int(np.argmin(np.abs(prior.heights - h)))]
            elif direction in searched:
                knots[a, b] = results[(direction, h)].knots
            elif mirrored and direction == "right":
                assert mirror is not None
                knots[a, b] = mirror.actions(results[("left", h)].knots)
            else:  # not searched: as the env interpolated it
                knots[a, b] = prior.knots_at(direction, h)
    return OpenLoopPrior(prior.directions, np.array(grid), prior.knot_steps, knots, prior.trigger), results


@dataclass(frozen=True)
class Arrival:
    """Where a reference of a parkour hop mode began in a closed-loop run: the world's ``track``
    (:class:`~ogmp.oracles.terrain.Track`), the robot's ``qpos (nq,)`` and ``qvel (nv,)`` there (world
    frame [m, rad, m/s, rad/s]), the hop ``mode`` and its ``size`` (a jump's height change ``h`` or a
    leap's gap length ``d`` [m]), and the control ``step`` of the episode."""

    mode: str
    size: float
    track: Any
    qpos: Array
    qvel: Array
    step: int

    def options(self) -> dict[str, Any]:
        """The reset options that put a test-env world in this state on this track (its oracle then plans
        the same hop from it)."""
        return {"track": self.track, "qpos": np.array(self.qpos), "qvel": np.array(self.qvel)}


def record_arrivals(
    config: TaskConfig,
    controller: Controller,
    n_episodes: int,
    *,
    modes: Sequence[str] = ("jump", "leap"),
    seed: int = 0,
) -> list[Arrival]:
    """Run ``controller`` (a policy's, on its observations) in ``config``'s parkour test env, its prior
    included, over ``n_episodes`` test tracks (one world each, world ``i`` seeded ``seed + i``) to each
    episode's end, and return every :class:`Arrival`: the state at the first step of each reference of one
    of ``modes`` (where the env starts that mode's prior)."""
    if config.task != "parkour":
        raise ValueError(f"config.task: arrivals are recorded on parkour tracks, got {config.task!r}")
    if not (isinstance(n_episodes, int) and not isinstance(n_episodes, bool) and n_episodes >= 1):
        raise ValueError(f"n_episodes: must be a positive integer, got {n_episodes!r}")
    unknown = sorted(set(modes) - set(MODE_SIZE_PARAMS))
    if unknown:
        raise ValueError(f"modes: arrivals are of the hop modes {sorted(MODE_SIZE_PARAMS)}, got {unknown}")
    arrivals: list[Arrival] = []
    seen: list[Any] = [None] * n_episodes
    for _, core, alive in _test_track_steps(config, controller, n_episodes, seed):
        for i in np.flatnonzero(alive):
            ref = core.worlds[i].ref
            if ref is seen[i]:
                continue
            seen[i] = ref
            mode = ref.mode.mode
            if mode in modes:
                state = core.sim.state[i]
                arrivals.append(Arrival(
                    mode, float(ref.mode.params[MODE_SIZE_PARAMS[mode]]), core.worlds[i].variant,
                    state[core.sim.qpos_columns].copy(), state[core.sim.qvel_columns].copy(), int(core.steps[i]),
                ))  # fmt: skip
    return arrivals


def _test_track_steps(
    config: TaskConfig, controller: Controller | None, n_episodes: int, seed: int
) -> Iterator[tuple[int, TaskCore, NDArray[np.bool_]]]:
    """``controller`` (None: the zero action) on ``n_episodes`` parkour test tracks, world ``i`` seeded
    ``seed + i``: yields ``(t, core, alive)`` before each control step ``t`` while an episode is running
    (``alive`` the worlds whose episode has not ended), then steps every world."""
    core = TaskCore(config.as_test(), n_episodes)
    for i in range(n_episodes):
        core.reset_world(i, seed=seed + i)
    reset = getattr(controller, "reset", None)
    if reset is not None:
        reset(None)  # a recurrent policy's memory
    alive = np.ones(n_episodes, dtype=bool)
    observations = core.observations()
    for t in range(core.config.episode_steps):
        yield t, core, alive
        actions = np.zeros((n_episodes, core.sim.nu)) if controller is None else controller(observations)
        observations, _, terminated, truncated, _ = core.step(actions)
        alive &= ~(terminated | truncated)
        if not alive.any():
            return


def build_arrival_prior(
    config: TaskConfig,
    arrivals: Sequence[Arrival],
    sizes: dict[str, Sequence[float]],
    search: PriorSearch | None = None,
    *,
    per_size: int = 6,
    initial: OpenLoopPrior | None = None,
    progress: Callable[[str, float, SearchResult], None] | None = None,
) -> tuple[OpenLoopPrior, dict[tuple[str, float], SearchResult]]:
    """A parkour prior searched from recorded arrivals: for every mode and grid size of ``sizes`` [m], the
    search scores each candidate from the ``per_size`` arrivals of that mode nearest in size (their mean),
    each size from the best knots of the size before, or from ``initial``'s knots at that size where that
    prior holds the mode (e.g. the prior the policy trained on; the search always scores its mean, so the
    result does no worse on those arrivals). The prior's grid is the union of the modes' sizes; a mode's
    knots at a size of another mode's grid are those of its own nearest size. Returns the prior (trigger
    ``"mode"``) and each size's search result."""
    search = search or PriorSearch()
    if initial is not None and (initial.knot_steps != search.knot_steps or initial.knots.shape[2] != search.n_knots):
        raise ValueError(
            f"initial: its {initial.knots.shape[2]} knots every {initial.knot_steps} steps are not the search's "
            f"{search.n_knots} every {search.knot_steps}"
        )
    if not (isinstance(per_size, int) and per_size >= 1):
        raise ValueError(f"per_size: must be a positive integer, got {per_size!r}")
    if not sizes or any(mode not in MODE_SIZE_PARAMS for mode in sizes):
        raise ValueError(f"sizes: expected grids for hop modes of {sorted(MODE_SIZE_PARAMS)}, got {sorted(sizes)}")
    results: dict[tuple[str, float], SearchResult] = {}
    for mode, grid in sizes.items():
        own = [a for a in arrivals if a.mode == mode]
        if not own:
            raise ValueError(f"arrivals: none of mode {mode!r} recorded")
        previous = None
        for size in sorted(float(s) for s in grid):
            nearest = sorted(own, key=lambda a: (abs(a.size - size), a.step))[:per_size]
            start = initial.knots_at(mode, size) if initial is not None and mode in initial.directions else previous
            found = optimise_open_loop(config, mode, size, search, initial=start, starts=nearest)
            results[(mode, size)] = found
            previous = found.knots
            if progress is not None:
                progress(mode, size, found)
    names = list(sizes)
    union = sorted({float(s) for grid in sizes.values() for s in grid})
    knots = np.zeros((len(names), len(union), *next(iter(results.values())).knots.shape))
    for a, mode in enumerate(names):
        own_sizes = np.array(sorted(float(s) for s in sizes[mode]))
        for b, size in enumerate(union):
            knots[a, b] = results[(mode, float(own_sizes[np.argmin(np.abs(own_sizes - size))]))].knots
    return OpenLoopPrior(tuple(names), np.array(union), search.knot_steps, knots, "mode"), results


def record_states(
    config: TaskConfig,
    n_episodes: int,
    steps: tuple[int, int],
    *,
    seed: int = 0,
    controller: Callable[[NDArray[np.float32]], NDArray[Any]] | None = None,
    direction_weights: Sequence[float] | None = None,
) -> dict[str, NDArray[Any]]:
    """States of the zero action (on ``config``'s action offset and prior), or of ``controller`` (the
    test env's observations ``(n_episodes, obs)`` in, actions ``(n_episodes, nu)`` out, e.g.
    :func:`ogmp.train.rollout.policy_controller` of a trained policy: the landings its own flights lead to),
    from the true start in the test scene: ``n_episodes`` variants (the directions in turn, or with
    ``direction_weights`` (one non-negative weight per direction of ``FLIP_DIRECTIONS``) episodes in
    proportion to them, :func:`direction_counts`; heights uniform over ``config.platform_heights`` drawn with
    ``seed``), every state at control steps ``low <= t < high`` before a fall. Returns the arrays of
    ``TaskConfig.rsi_states``: ``height``, ``direction``, ``step``, ``qpos``, ``qvel``, ``turn``."""
    low, high = steps
    if not (isinstance(n_episodes, int) and n_episodes >= 1):
        raise ValueError(f"n_episodes: must be a positive integer, got {n_episodes!r}")
    if not (0 <= low < high):
        raise ValueError(f"steps: expected (low, high) control steps with 0 <= low < high, got {steps!r}")
    if direction_weights is None:
        directions = [FLIP_DIRECTIONS[k % len(FLIP_DIRECTIONS)] for k in range(n_episodes)]
    else:
        counts = direction_counts(n_episodes, direction_weights)
        directions = [name for name, count in zip(FLIP_DIRECTIONS, counts, strict=True) for _ in range(count)]
    core = TaskCore(config.as_test(), n_episodes)  # each world's height is given at its reset
    rng = np.random.default_rng(seed)
    heights = rng.uniform(*config.platform_heights, size=n_episodes)
    for i in range(n_episodes):
        core.reset_world(i, seed=0, options={"height": float(heights[i]), "direction": directions[i]})
    rows: dict[str, list[Any]] = {k: [] for k in ("height", "direction", "step", "qpos", "qvel", "turn")}
    alive = np.ones(n_episodes, dtype=bool)
    turn = np.zeros(n_episodes)
    if controller is not None and hasattr(controller, "reset"):
        controller.reset(None)  # a recurrent policy's memory
    observations = core.observations()
    for t in range(high):
        if t >= low:
            for i in np.flatnonzero(alive):
                rows["height"].append(heights[i])
                rows["direction"].append(directions[i])
                rows["step"].append(t)
                rows["qpos"].append(core.sim.state[i, core.sim.qpos_columns].copy())
                rows["qvel"].append(core.sim.state[i, core.sim.qvel_columns].copy())
                rows["turn"].append(turn[i])
        actions = np.zeros((n_episodes, core.sim.nu)) if controller is None else controller(observations)
        observations, _, terminated, _, info = core.step(actions)
        turn = info["flip_turn"].copy()
        alive &= ~terminated
    if not rows["step"]:
        raise ValueError(f"steps: every episode fell before step {low}; nothing recorded")
    return {k: np.array(v) for k, v in rows.items()}


def record_track_states(
    config: TaskConfig,
    n_episodes: int,
    steps: tuple[int, int],
    *,
    stride: int = 1,
    seed: int = 0,
    controller: Callable[[NDArray[np.float32]], NDArray[Any]] | None = None,
) -> dict[str, NDArray[Any]]:
    """Parkour's :func:`record_states`: the states of the zero action (on ``config``'s action offset and
    prior) or of ``controller`` on ``n_episodes`` test tracks (world ``i`` seeded ``seed + i``), every
    ``stride``-th control step ``low <= t < high`` before the episode ends (a fall, or its track's end).
    Returns the arrays of ``TaskConfig.rsi_states`` for parkour: ``step``, ``qpos``, ``qvel`` and each
    state's track (:func:`ogmp.tasks.parkour.track_record`); an RSI episode started at one re-plans from
    that state on that track, as the test env does there."""
    low, high = steps
    if config.task != "parkour":
        raise ValueError(f"config.task: track states are recorded on parkour tracks, got {config.task!r}")
    if not (isinstance(n_episodes, int) and not isinstance(n_episodes, bool) and n_episodes >= 1):
        raise ValueError(f"n_episodes: must be a positive integer, got {n_episodes!r}")
    if not (0 <= low < high):
        raise ValueError(f"steps: expected (low, high) control steps with 0 <= low < high, got {steps!r}")
    if not (isinstance(stride, int) and not isinstance(stride, bool) and stride >= 1):
        raise ValueError(f"stride: must be a positive integer of control steps, got {stride!r}")
    rows: dict[str, list[Any]] = {k: [] for k in ("step", "qpos", "qvel")}
    tracks: list[Any] = []
    for t, core, alive in _test_track_steps(config, controller, n_episodes, seed):
        if t >= high:
            break
        if t >= low and (t - low) % stride == 0:
            for i in np.flatnonzero(alive):
                rows["step"].append(t)
                rows["qpos"].append(core.sim.state[i, core.sim.qpos_columns].copy())
                rows["qvel"].append(core.sim.state[i, core.sim.qvel_columns].copy())
                tracks.append(core.worlds[i].variant)
    if not rows["step"]:
        raise ValueError(f"steps: every episode ended before step {low}; nothing recorded")
    return {**{k: np.array(v) for k, v in rows.items()}, **track_record(tracks)}


def direction_counts(n_episodes: int, weights: Sequence[float]) -> list[int]:
    """``n_episodes`` shared among ``FLIP_DIRECTIONS`` in proportion to ``weights`` (one non-negative,
    finite weight per direction, not all zero), by largest remainder (ties to the earlier direction): the
    counts sum to ``n_episodes`` and each is within one of its exact share."""
    if not (isinstance(n_episodes, int | np.integer) and not isinstance(n_episodes, bool) and n_episodes >= 0):
        raise ValueError(f"n_episodes: must be a non-negative integer, got {n_episodes!r}")
    w = np.asarray(weights, dtype=float)
    if w.shape != (len(FLIP_DIRECTIONS),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(
            f"direction_weights: expected {len(FLIP_DIRECTIONS)} non-negative finite weights "
            f"({', '.join(FLIP_DIRECTIONS)}), not all zero, got {list(weights)!r}"
        )
    share = n_episodes * w / w.sum()
    counts = np.floor(share).astype(int)
    left = n_episodes - int(counts.sum())
    order = sorted(range(len(w)), key=lambda d: (-(share[d] - counts[d]), d))
    for d in order[:left]:
        counts[d] += 1
    return [int(c) for c in counts]


def record_policy_states(
    run_dir: str | os.PathLike,
    checkpoint: str,
    n_episodes: int,
    steps: tuple[int, int],
    *,
    seed: int = 0,
    direction_weights: Sequence[float] | None = None,
    stride: int = 1,
) -> dict[str, NDArray[Any]]:
    """:func:`record_states` (dive) or :func:`record_track_states` (parkour, every ``stride``-th step)
    with a trained policy (``run_dir``'s ``checkpoint``) as the controller, in its run's own task
    configuration: the states its own test episodes pass through. ``ValueError`` naming the argument for
    a task that records none or ``direction_weights`` beside a parkour run."""
    policy, _, cfg = load_policy(run_dir, checkpoint=checkpoint, num_envs=1)
    if cfg.task == "parkour":
        if direction_weights is not None:
            raise ValueError("direction_weights: a dive's (flip directions); this run trained parkour")
        return record_track_states(cfg.task_config(), n_episodes, steps, stride=stride, seed=seed,
                                   controller=policy_controller(policy))  # fmt: skip
    if cfg.task != "dive":
        raise ValueError(f"run_dir: a dive or parkour run is needed, {str(run_dir)!r} trained {cfg.task!r}")
    if stride != 1:
        raise ValueError(f"stride: parkour's (a dive records every step of its window), got {stride!r}")
    return record_states(cfg.task_config(), n_episodes, steps, seed=seed, controller=policy_controller(policy),
                         direction_weights=direction_weights)  # fmt: skip


def save_states(path: str | os.PathLike, states: dict[str, NDArray[Any]]) -> pathlib.Path:
    """Write :func:`record_states`' arrays as ``.npz`` atomically (``path`` must end in ``.npz``)."""
    if not str(path).endswith(".npz"):
        raise ValueError(f"path: recorded states are an .npz file, got {str(path)!r}")
    return write_atomic(path, lambda tmp: np.savez(tmp, **states))


def prior_from_episodes(
    episodes: Sequence[Any], heights: Sequence[float] | None = None, *, directions: Sequence[str] | None = None
) -> OpenLoopPrior:
    """An open-loop prior (one knot per control step) from planned episodes that landed their flip
    (:class:`ogmp.train.predictive.ExpertEpisode`: ``direction``, ``height``, ``actions (T, nu)``,
    ``flipped``): each direction's action sequence at each grid height is the linear interpolation in the
    platform height between the two nearest landed episodes of that direction (the nearest outside them),
    step by step; a sequence shorter than the longest holds its last action. ``heights`` (by default every
    landed episode's height) is the prior's grid; ``directions`` those kept (by default every direction
    with a landed episode). A zero policy action on the prior then replays each landed episode exactly at
    its own height. ``ValueError`` if a direction asked for has no landed episode."""
    landed = [e for e in episodes if bool(e.flipped)]
    names = list(directions) if directions is not None else sorted({str(e.direction) for e in landed})
    if not landed or not names:
        raise ValueError("episodes: none landed its flip; a prior needs at least one per direction")
    grid = np.array(sorted({float(h) for h in heights})) if heights is not None else None
    if grid is None:
        grid = np.array(sorted({float(e.height) for e in landed}))
    steps = max(len(e.actions) for e in landed) + 1  # one more knot: the last action is still applied
    knots = np.zeros((len(names), len(grid), steps, landed[0].actions.shape[1]))
    for d, name in enumerate(names):
        mine = sorted((e for e in landed if str(e.direction) == name), key=lambda e: float(e.height))
        if not mine:
            raise ValueError(f"directions: no landed episode for {name!r}")
        own_heights = np.array([float(e.height) for e in mine])
        seqs = np.stack([np.vstack([e.actions, np.repeat(e.actions[-1:], steps - len(e.actions), 0)]) for e in mine])
        for j, h in enumerate(grid):
            if len(mine) == 1 or h <= own_heights[0]:
                knots[d, j] = seqs[0]
            elif h >= own_heights[-1]:
                knots[d, j] = seqs[-1]
            else:
                upper = int(np.searchsorted(own_heights, h))
                w = (h - own_heights[upper - 1]) / (own_heights[upper] - own_heights[upper - 1])
                knots[d, j] = (1.0 - w) * seqs[upper - 1] + w * seqs[upper]
    return OpenLoopPrior(tuple(names), grid, 1, knots)


def record_episode_states(
    config: TaskConfig, episodes: Sequence[Any], steps: tuple[int, int]
) -> dict[str, NDArray[Any]]:
    """Whole-robot states along planned episodes that landed their flip: each is replayed open loop (its
    ``actions`` on ``config``'s action offset, no prior) from the true start on its own variant in the
    test scene, which the deterministic physics reproduces, and its states at control steps
    ``low <= t < high`` (before the episode's end) are recorded. Returns the arrays of
    ``TaskConfig.rsi_states`` (``height``, ``direction``, ``step``, ``qpos``, ``qvel``, ``turn``), so that RSI
    episodes start where a landed flip really was (with the prior of :func:`prior_from_episodes`, a zero
    action then continues that flip)."""
    low, high = steps
    if not (0 <= low < high):
        raise ValueError(f"steps: expected (low, high) control steps with 0 <= low < high, got {steps!r}")
    landed = [e for e in episodes if bool(e.flipped)]
    if not landed:
        raise ValueError("episodes: none landed its flip; nothing to record")
    test = replace(config.as_test(), action_prior=None)
    core = TaskCore(test, len(landed))
    for i, e in enumerate(landed):
        core.reset_world(i, seed=0, options={"height": float(e.height), "direction": str(e.direction)})
    rows: dict[str, list[Any]] = {k: [] for k in ("height", "direction", "step", "qpos", "qvel", "turn")}
    turn = np.zeros(len(landed))
    for t in range(min(high, max(len(e.actions) for e in landed))):
        if t >= low:
            for i, e in enumerate(landed):
                if t < len(e.actions):
                    rows["height"].append(float(e.height))
                    rows["direction"].append(str(e.direction))
                    rows["step"].append(t)
                    rows["qpos"].append(core.sim.state[i, core.sim.qpos_columns].copy())
                    rows["qvel"].append(core.sim.state[i, core.sim.qvel_columns].copy())
                    rows["turn"].append(turn[i])
        actions = np.stack([e.actions[min(t, len(e.actions) - 1)] for e in landed])
        _, _, _, _, info = core.step(actions)
        turn = info["flip_turn"].copy()
    if not rows["step"]:
        raise ValueError(f"steps: the episodes end before step {low}; nothing recorded")
    return {k: np.array(v) for k, v in rows.items()}
