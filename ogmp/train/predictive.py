"""Predictive sampling in MuJoCo: a closed-loop expert for the dive, and its episodes for distillation.

A receding-horizon planner over the env's own actions (joint-target offsets on the config's action
offset and prior). Every ``replan_every`` control steps it copies each episode's world into ``samples``
planning worlds (:meth:`~ogmp.envs.core.TaskCore.copy_world`: bitwise the same future for the same
actions), rolls out the nominal plan (the last best, shifted) and ``samples − 1`` perturbations of it
for ``horizon`` steps, and keeps the best by

    Σ_t alive_t · (reward_t + alive_weight) + terminal_alive · [alive at the end]
    − turn_weight · |turn − 2π| · [landed, or the flip's reference used up] + flip_bonus · [flipped at the end]
    − action_weight · mean_t ‖a_t‖²

(``turn`` the base's rotation about the commanded axis, ``info["flip_turn"]``; ``a_t`` the plan's offsets
[rad]: without that term the selected perturbations add up, and the offsets random-walk away from the
reference's pose). The perturbations are
Gaussian offsets at knots every ``knot_steps`` steps, linearly interpolated (smooth in time). Because the
nominal is one of the candidates and the copies are exact, the planned score never falls from one
re-plan to the next but for what the horizon's end newly reveals. It is the sampling-based MPC of
MuJoCo MPC's predictive sampling (Howell et al. 2022), with the task's reward as its objective.

:func:`expert_episodes` runs it over dive variants from the test env's true start and returns what the
robot observed and the actions it took: the data that :mod:`ogmp.train.distill` fits a policy to.
"""

from __future__ import annotations

import math
import os
import pathlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ogmp.envs.core import TaskConfig, TaskCore
from ogmp.envs.prior import interpolate_knots
from ogmp.io import write_atomic

Array = NDArray[np.float64]
#: observations (n, obs) in, joint-target offsets (n, nu) [rad] out (e.g. a policy)
Controller = Callable[[NDArray[np.float32]], Array]

__all__ = [
    "ExpertEpisode",
    "PredictivePlanner",
    "PredictiveSampling",
    "expert_episodes",
    "load_episodes",
    "save_episodes",
]


@dataclass(frozen=True)
class PredictiveSampling:
    """Settings of the planner (see the module docstring); times in control steps, offsets in rad."""

    samples: int = 32
    horizon: int = 36  # 24: 13 of 16 flips landed, 36: 15 of 16 (and 27 of 32 more), 48: 12 of 16 (README)
    replan_every: int = 2
    sigma: float = 0.15
    knot_steps: int = 3
    alive_weight: float = 0.5
    terminal_alive: float = 5.0
    turn_weight: float = 5.0
    flip_bonus: float = 10.0
    action_weight: float = 5.0
    # common random numbers: the perturbations at env step t are the same draws in every plan (seeded by
    # (seed, t)), so that equal states get equal plans and nearby states nearby ones (a consistent expert to
    # learn from); False: one generator runs on through every plan
    common_random_numbers: bool = True
    # "best": keep the best candidate (predictive sampling); "mppi": the candidates' average weighted by
    # exp((score − best) / (temperature · score std)) (MPPI, Williams et al. 2017), a smoother plan
    update: str = "best"
    temperature: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("samples", "horizon", "replan_every", "knot_steps"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        if self.samples < 2:
            raise ValueError(f"samples: the planner needs the nominal and at least one draw, got {self.samples}")
        if self.update not in ("best", "mppi"):
            raise ValueError(f"update: 'best' or 'mppi', got {self.update!r}")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ValueError(f"temperature: must be a positive number, got {self.temperature!r}")
        if self.replan_every > self.horizon:
            raise ValueError(f"replan_every: {self.replan_every} exceeds the horizon {self.horizon}")
        for name in ("sigma", "alive_weight", "terminal_alive", "turn_weight", "flip_bonus", "action_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: must be a finite non-negative number, got {value!r}")


class PredictivePlanner:
    """Plans for up to ``n_episodes`` worlds of a :class:`TaskCore` of ``config`` at once (``samples``
    planning worlds each)."""

    def __init__(self, config: TaskConfig, settings: PredictiveSampling | None = None, n_episodes: int = 1) -> None:
        self.settings = settings or PredictiveSampling()
        if not (isinstance(n_episodes, int) and n_episodes >= 1):
            raise ValueError(f"n_episodes: must be a positive integer, got {n_episodes!r}")
        self.config = config
        self.n_episodes = n_episodes
        self.core = TaskCore(config, self.settings.samples * n_episodes)
        self.rng = np.random.default_rng(self.settings.seed)
        self.nu = self.core.sim.nu

    def plan(
        self,
        source: TaskCore,
        worlds: Sequence[int],
        nominal: Array,
        base: Controller | None = None,
        anchor: Array | None = None,
    ) -> tuple[Array, Array]:
        """The best of the nominal ``(E, horizon, nu)`` and its perturbations for each of ``source``'s
        ``worlds`` (E of them, at most ``n_episodes``), from their current states. Returns the best plans
        ``(E, horizon, nu)`` and their scores ``(E,)``.

        With a ``base`` controller (observations in, actions out: a policy) the plans are residuals on it:
        every candidate's action at each step is ``base(o_t) + plan_t`` in closed loop, and the action
        cost weighs the residual only, so that the planner improves on the policy near its own behaviour.
        ``anchor (E, horizon, nu)``: an open-loop base sequence the same way (e.g. the actions that solved a
        neighbouring variant)."""
        s = self.settings
        worlds = list(worlds)
        n_ep = len(worlds)
        if not 1 <= n_ep <= self.n_episodes:
            raise ValueError(f"worlds: expected 1 to {self.n_episodes} worlds, got {n_ep}")
        nominal = np.asarray(nominal, dtype=float)
        if nominal.shape != (n_ep, s.horizon, self.nu):
            raise ValueError(f"nominal: expected shape {(n_ep, s.horizon, self.nu)}, got {nominal.shape}")
        S = s.samples
        for e, w in enumerate(worlds):
            self.core.copy_world(source, int(w), np.arange(e * S, (e + 1) * S))
        n_knots = s.horizon // s.knot_steps + 2
        if s.common_random_numbers:
            draws = np.concatenate([
                np.random.default_rng((s.seed, int(source.steps[w]))).standard_normal((S, n_knots, self.nu))
                for w in worlds
            ])  # fmt: skip
        else:
            draws = self.rng.standard_normal((n_ep * S, n_knots, self.nu))
        noise = interpolate_knots(s.sigma * draws, s.knot_steps, s.horizon)
        if anchor is not None and np.shape(anchor) != nominal.shape:
            raise ValueError(f"anchor: expected shape {nominal.shape}, got {np.shape(anchor)}")
        anchors = None if anchor is None else np.repeat(np.asarray(anchor, dtype=float), S, axis=0)
        candidates = np.repeat(nominal, S, axis=0) + noise
        candidates[::S] = nominal  # each episode's nominal is its first candidate
        n = self.core.n_worlds
        actions = np.zeros((n, self.nu))
        used = n_ep * S
        total, alive = np.zeros(used), np.ones(used, dtype=bool)
        turn, flipped = np.zeros(used), np.zeros(used, dtype=bool)
        landed = np.zeros(used, dtype=bool)
        modes = np.array([""] * used, dtype=object)
        obs = self.core.observations() if base is not None else None
        for h in range(s.horizon):
            actions[:used] = candidates[:, h]
            if anchors is not None:
                actions[:used] += anchors[:, h]
            if base is not None:
                actions[:used] += np.asarray(base(obs[:used]), dtype=float)
            obs, reward, terminated, truncated, info = self.core.step(actions)
            total += np.where(alive, reward[:used] + s.alive_weight, 0.0)
            turn = np.where(alive, info["flip_turn"][:used], turn)
            flipped = np.where(alive, info["flipped"][:used], flipped)
            landed = np.where(alive, info["landed"][:used], landed)
            modes = np.where(alive, np.array(info["mode"][:used], dtype=object), modes)
            alive &= ~(terminated[:used] | truncated[:used])
            # an episode whose time limit comes within the horizon is scored up to it
            if not alive.any():
                break
        flip_over = (modes != "flip") | landed
        finished = np.array([self.core.steps[i] >= self.config.episode_steps for i in range(used)])
        standing = alive | finished
        score = (
            total
            + s.terminal_alive * standing
            - s.turn_weight * np.where(flip_over, np.abs(turn - 2.0 * math.pi), 0.0)
            + s.flip_bonus * flipped
            - s.action_weight * np.mean(np.sum(candidates**2, axis=2), axis=1)
        )
        score = score.reshape(n_ep, S)
        best = np.argmax(score, axis=1)  # ties: the nominal (index 0) first
        candidates = candidates.reshape(n_ep, S, s.horizon, self.nu)
        if s.update == "mppi":
            spread = np.maximum(score.std(axis=1, keepdims=True), 1e-9)
            weights = np.exp((score - score.max(axis=1, keepdims=True)) / (s.temperature * spread))
            weights /= weights.sum(axis=1, keepdims=True)
            plans = np.einsum("es,esht->eht", weights, candidates)
        else:
            plans = candidates[np.arange(n_ep), best]
        return plans, score[np.arange(n_ep), best]


@dataclass
class ExpertEpisode:
    """One planned episode: its variant, the observations ``(T, obs)`` the robot had before each action,
    the actions ``(T, nu)`` [rad], and its figures (length, return, turn [rad], flipped at the end)."""

    direction: str
    height: float
    observations: NDArray[np.float32]
    actions: Array
    length: int
    total_reward: float
    turn: float
    flipped: bool
    seconds: float
    scores: list[float] = field(default_factory=list)
    labelled: bool = False  # a controller drove, the expert labelled (DAgger)


_EPISODE_FIELDS = ("direction", "height", "length", "total_reward", "turn", "flipped", "seconds", "labelled")


def save_episodes(path: str | os.PathLike, episodes: Sequence[ExpertEpisode]) -> pathlib.Path:
    """Write ``episodes`` to one ``.npz`` atomically (per-episode figures, and the observations and actions
    of all episodes concatenated)."""
    if not str(path).endswith(".npz"):
        raise ValueError(f"path: expert episodes are an .npz file, got {str(path)!r}")
    if not episodes:
        raise ValueError("episodes: nothing to save")
    arrays: dict[str, Any] = {name: np.array([getattr(e, name) for e in episodes]) for name in _EPISODE_FIELDS}
    arrays["observations"] = np.concatenate([e.observations for e in episodes])
    arrays["actions"] = np.concatenate([e.actions for e in episodes])
    arrays["steps"] = np.array([len(e.actions) for e in episodes])
    return write_atomic(path, lambda tmp: np.savez(tmp, **arrays))


def load_episodes(path: str | os.PathLike) -> list[ExpertEpisode]:
    """The episodes :func:`save_episodes` wrote; ``ValueError`` naming the file if it is not such a file."""
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        ends = np.cumsum(arrays["steps"])
        starts = ends - arrays["steps"]
        episodes = []
        for i in range(len(ends)):
            rows = slice(starts[i], ends[i])
            episode = ExpertEpisode(
                str(arrays["direction"][i]), float(arrays["height"][i]),
                arrays["observations"][rows].astype(np.float32), arrays["actions"][rows],
                int(arrays["length"][i]), float(arrays["total_reward"][i]), float(arrays["turn"][i]),
                bool(arrays["flipped"][i]), float(arrays["seconds"][i]), labelled=bool(arrays["labelled"][i]),
            )  # fmt: skip
            episodes.append(episode)
        return episodes
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"data: {str(path)!r} is not a file of expert episodes: {exc}") from None


def expert_episodes(
    config: TaskConfig,
    variants: Sequence[tuple[str, float]],
    settings: PredictiveSampling | None = None,
    *,
    batch: int = 4,
    controller: Controller | None = None,
    base: Controller | None = None,
    expert_share: float = 0.0,
    action_noise: float = 0.0,
    continuation: bool = False,
    progress: Callable[[ExpertEpisode], None] | None = None,
) -> list[ExpertEpisode]:
    """Run the planner over dive ``variants`` ``(direction, platform height [m])`` in ``config``'s test
    env from the true start, ``batch`` episodes at a time, each to its end (a fall or the time limit).

    With ``controller`` (observations ``(E, obs)`` in, actions ``(E, nu)`` out, e.g. a policy being
    distilled) the robot follows the controller while the planner labels every state it visits (the
    DAgger scheme: the expert's action is recorded, the controller's is taken), the planner's nominal
    warm-started by its own last plan; ``expert_share`` (DAgger's β) is the probability that a step takes
    the expert's action instead. ``action_noise`` [rad]: Gaussian noise added to every action taken
    (the label stays the clean expert action: DART, Laskey et al. 2017), so that the data holds the
    expert's recoveries from states off its own path. With ``base`` (a policy) the planner plans
    residuals on it (:meth:`PredictivePlanner.plan`) and the expert's action is ``base(o) + residual``.

    With ``continuation`` the variants are run direction by direction in order of height, one episode
    per direction at a time (``batch`` is then the number of directions), and each plans residuals on
    the actions of the last episode of its direction that landed the flip (an open-loop anchor,
    :meth:`PredictivePlanner.plan`): neighbouring variants then get neighbouring action sequences
    instead of independent random solutions, so that the data is one smooth map from state to action
    (behaviour cloning averages independent solutions of the same take-off state into one that does not
    flip). Episodes are returned in the order they ran."""
    if not 0.0 <= expert_share <= 1.0:
        raise ValueError(f"expert_share: a probability in [0, 1], got {expert_share!r}")
    if not (math.isfinite(action_noise) and action_noise >= 0):
        raise ValueError(f"action_noise: must be a finite non-negative std [rad], got {action_noise!r}")
    settings = settings or PredictiveSampling()
    config = config.as_test()
    if config.task != "dive":
        raise ValueError(f"config.task: the expert episodes are dive flips, got {config.task!r}")
    if not (isinstance(batch, int) and batch >= 1):
        raise ValueError(f"batch: must be a positive integer, got {batch!r}")
    variants = [(str(d), float(h)) for d, h in variants]
    out: list[ExpertEpisode] = []
    if not continuation:
        planner = PredictivePlanner(config, settings, n_episodes=min(batch, len(variants)))
        for start in range(0, len(variants), batch):
            chunk = variants[start : start + batch]
            out.extend(_run_chunk(config, chunk, planner, controller, base, expert_share, action_noise, progress))
        return out
    by_direction: dict[str, list[float]] = {}
    for d, h in variants:
        by_direction.setdefault(d, []).append(h)
    queues = {d: sorted(hs) for d, hs in by_direction.items()}
    planner = PredictivePlanner(config, settings, n_episodes=len(queues))
    solved: dict[str, Array] = {}
    steps = config.episode_steps + settings.horizon
    while any(queues.values()):
        chunk = [(d, queues[d].pop(0)) for d in queues if queues[d]]
        anchors = np.zeros((len(chunk), steps, planner.nu))
        for i, (d, _) in enumerate(chunk):
            if d in solved:
                seq = solved[d][:steps]
                anchors[i, : len(seq)] = seq
                anchors[i, len(seq) :] = seq[-1]  # held after its end
        runs = _run_chunk(config, chunk, planner, controller, base, expert_share, action_noise, progress, anchors)
        for (d, _), episode in zip(chunk, runs, strict=True):
            if episode.flipped:
                solved[d] = episode.actions
        out.extend(runs)
    return out


def _run_chunk(
    config: TaskConfig,
    chunk: list[tuple[str, float]],
    planner: PredictivePlanner,
    controller: Controller | None,
    base: Controller | None,
    expert_share: float,
    action_noise: float,
    progress: Callable[[ExpertEpisode], None] | None,
    anchors: Array | None = None,
) -> list[ExpertEpisode]:
    s = planner.settings
    n = len(chunk)
    began = time.monotonic()
    core = TaskCore(config, n)
    for i, (direction, height) in enumerate(chunk):
        core.reset_world(i, seed=0, options={"height": height, "direction": direction})
    obs = core.observations()
    nominal = np.zeros((n, s.horizon, planner.nu))
    running = np.ones(n, dtype=bool)
    record_obs: list[list[Any]] = [[] for _ in range(n)]
    record_act: list[list[Any]] = [[] for _ in range(n)]
    scores: list[list[float]] = [[] for _ in range(n)]
    total, turn = np.zeros(n), np.zeros(n)
    flipped, length = np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int64)
    t = 0
    while running.any():
        live = np.flatnonzero(running)
        label_now = controller is not None or t % s.replan_every == 0
        if label_now:
            window = None if anchors is None else anchors[live, t : t + s.horizon]
            plans, best = planner.plan(core, live, nominal[live], base, window)
            nominal[live] = plans
            for k, i in enumerate(live):
                scores[i].append(float(best[k]))
        expert = nominal[:, 0].copy()
        if anchors is not None:
            expert += anchors[:, t]
        if base is not None:
            expert += np.asarray(base(obs), dtype=float)
        taken = expert if controller is None else np.asarray(controller(obs), dtype=float)
        if controller is not None and expert_share > 0:
            use_expert = planner.rng.random(n) < expert_share
            taken = np.where(use_expert[:, None], expert, taken)
        if action_noise > 0:
            taken = taken + action_noise * planner.rng.standard_normal(taken.shape)
        for i in live:
            record_obs[i].append(obs[i].copy())
            record_act[i].append(expert[i].copy())
        actions = np.where(running[:, None], taken, 0.0)
        obs, reward, terminated, truncated, info = core.step(actions)
        nominal = np.concatenate([nominal[:, 1:], nominal[:, -1:]], axis=1)  # the plan moves on a step
        for i in live:
            total[i] += reward[i]
            length[i] += 1
            turn[i] = info["flip_turn"][i]
            flipped[i] = bool(info["flipped"][i]) and not terminated[i]
        running &= ~(terminated | truncated)
        t += 1
    seconds = time.monotonic() - began
    episodes = []
    for i, (direction, height) in enumerate(chunk):
        episode = ExpertEpisode(
            direction, height, np.array(record_obs[i], dtype=np.float32), np.array(record_act[i]),
            int(length[i]), float(total[i]), float(turn[i]), bool(flipped[i]), seconds, scores[i],
            labelled=controller is not None,
        )  # fmt: skip
        episodes.append(episode)
        if progress is not None:
            progress(episode)
    return episodes
