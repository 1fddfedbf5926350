"""The closed-loop rollout engine (paper Fig. 2e): oracle → encoder → latent command → policy → MuJoCo.

Everything that runs a controller in a task goes through here, and what it reports is a summary over
the records returned:

* :func:`run_steps`: every world of a :class:`~ogmp.envs.TaskCore` reset once and run for a fixed number
  of control steps, no automatic reset (a world that ends is held at its final state): a
  :class:`Rollout` of state trajectories, the inference pipeline's and the analyses' view;
* :func:`collect_episodes`: worlds reset as their episodes end until enough episodes have ended, each one
  an :class:`Episode`: what evaluation (:func:`ogmp.train.evaluate_policy`) and the rollout ε̂
  (:func:`ogmp.analysis.rollout_epsilon.rollout_epsilon`) summarise.

A *controller* maps observations ``(N, obs_dim)`` to joint targets ``(N, nu)`` [rad] and may have
``reset(done (N,) bool)`` to clear the memory of the worlds whose episode ended
(:func:`policy_controller` wraps an rsl_rl policy). Resets are seeded as the vector environment seeds
them (``reset(seed)`` spawns one child of ``SeedSequence(seed)`` per world; a world that ends draws its
next variant from its own generator), so that a run here equals the same run through
:class:`~ogmp.envs.BipedTaskVectorEnv`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ogmp.envs.core import TaskCore
from ogmp.train.policy import policy_actions, reset_policy

__all__ = ["Controller", "Episode", "Rollout", "collect_episodes", "policy_controller", "run_steps"]


class Controller(Protocol):
    """Observations ``(N, obs_dim)`` in, joint PD targets ``(N, nu)`` [rad] out; an optional
    ``reset(done (N,) bool)`` clears the memory of the worlds whose episode ended."""

    def __call__(self, observations: NDArray[np.float32]) -> NDArray[np.float64]: ...


class _PolicyController:
    """An rsl_rl inference policy as a controller."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def __call__(self, observations: NDArray[np.float32]) -> NDArray[np.float64]:
        return policy_actions(self.policy, observations)

    def reset(self, done: NDArray[np.bool_] | None = None) -> None:
        reset_policy(self.policy, done)


def policy_controller(policy: Any) -> Controller:
    """A controller from an rsl_rl inference policy (TensorDict in, actions out; recurrent memory reset)."""
    return _PolicyController(policy)


def _reset_controller(controller: Controller, done: NDArray[np.bool_] | None = None) -> None:
    reset = getattr(controller, "reset", None)
    if reset is not None:
        reset(done)


def _world_seeds(seed: int | None, n: int) -> list[int | None]:
    """One seed per world, as :class:`~ogmp.envs.BipedTaskVectorEnv` derives them from ``seed``."""
    if seed is None:
        return [None] * n
    return [int(child.generate_state(1)[0]) for child in np.random.SeedSequence(seed).spawn(n)]


@dataclass
class Rollout:
    """A closed-loop run of ``N`` worlds over ``T`` control steps (:func:`run_steps`).

    ``base_position (T+1, N, 3)`` [m], ``base_quaternion (T+1, N, 4)``, ``qpos (T+1, N, nq)``,
    ``qvel (T+1, N, nv)``; per step ``ref_position (T, N, 3)`` (the reference sample compared with),
    ``rewards``, ``weighted_error`` ``(T, N)``, ``modes (T, N)``; ``done (T, N)`` true from the step a
    world's episode ended (its later samples are held at the final state); ``frames`` the rendered
    images of world 0 when asked for.
    """

    base_position: NDArray[np.float64]
    base_quaternion: NDArray[np.float64]
    qpos: NDArray[np.float64]
    qvel: NDArray[np.float64]
    ref_position: NDArray[np.float64]
    rewards: NDArray[np.float64]
    weighted_error: NDArray[np.float64]
    modes: list[list[str]]
    done: NDArray[np.bool_]
    terminated: NDArray[np.bool_]
    frames: list[NDArray[np.uint8]] = field(default_factory=list)

    @property
    def returns(self) -> NDArray[np.float64]:
        """Episode return per world ``(N,)`` (rewards up to and including the final step)."""
        return self.rewards.sum(axis=0)  # rewards after a world's end are recorded as 0

    @property
    def lengths(self) -> NDArray[np.int64]:
        """Episode length per world ``(N,)`` [control steps]."""
        ended = self.done.any(axis=0)
        first = np.argmax(self.done, axis=0) + 1
        return np.where(ended, first, self.done.shape[0])


def run_steps(
    core: TaskCore,
    controller: Controller,
    steps: int,
    *,
    seed: int | None = 0,
    options: dict[str, Any] | None = None,
    render: Callable[[], NDArray[np.uint8]] | None = None,
) -> Rollout:
    """Reset every world of ``core`` (world ``i`` seeded ``seed + i``) and run ``controller`` for up to
    ``steps`` control steps, or until every world's episode has ended; ``render`` (world 0's frame)
    is called after the reset and after each step while world 0 runs."""
    if not (isinstance(steps, int | np.integer) and steps >= 1):
        raise ValueError(f"steps: must be a positive number of control steps, got {steps!r}")
    n = core.n_worlds
    for i in range(n):
        core.reset_world(i, seed=None if seed is None else seed + i, options=options)
    _reset_controller(controller)
    obs = core.observations()
    sim = core.sim
    qpos, qvel = [sim.qpos.copy()], [sim.qvel.copy()]
    refs, rewards, errors, modes, dones, terms = [], [], [], [], [], []
    frames = [render()] if render is not None else []
    done = np.zeros(n, dtype=bool)
    for _ in range(int(steps)):
        obs, reward, terminated, truncated, info = core.step(controller(obs))
        qp, qv = sim.qpos.copy(), sim.qvel.copy()
        qp[done], qv[done] = qpos[-1][done], qvel[-1][done]  # hold finished worlds at their final state
        qpos.append(qp)
        qvel.append(qv)
        refs.append(np.asarray(info["ref_position"]).copy())
        rewards.append(np.where(done, 0.0, reward))
        errors.append(np.where(done, np.nan, info["weighted_error"]))
        modes.append(list(info["mode"]))
        terms.append(terminated & ~done)
        done = done | terminated | truncated
        dones.append(done.copy())
        if render is not None and not done[0]:
            frames.append(render())
        if done.all():
            break
    qpos_a, qvel_a = np.array(qpos), np.array(qvel)
    return Rollout(
        base_position=qpos_a[..., 0:3],
        base_quaternion=qpos_a[..., 3:7],
        qpos=qpos_a,
        qvel=qvel_a,
        ref_position=np.array(refs),
        rewards=np.array(rewards),
        weighted_error=np.array(errors),
        modes=modes,
        done=np.array(dones),
        terminated=np.array(terms),
        frames=frames,
    )


@dataclass
class Episode:
    """One episode of :func:`collect_episodes`: the world it ran in, per step ``rewards``,
    ``weighted_errors`` (``‖x − x_ref‖_W`` [m]) and commanded ``modes``, and how it ended: ``terminated``
    or ``truncated`` (the time limit), ``landed``, ``flipped`` (landed having turned a flip about the
    commanded axis), ``flip_turn`` [rad] (that turn) and ``displacement`` [m] at its final step,
    ``max_heading_speed`` [m/s] the largest speed along the base's heading over its steps; ``variant`` the
    task variant it ran (a track, a platform)."""

    world: int
    rewards: list[float]
    weighted_errors: list[float]
    modes: list[str]
    terminated: bool
    truncated: bool
    landed: bool
    displacement: float
    flipped: bool = False
    flip_turn: float = 0.0
    variant: Any = None
    max_heading_speed: float = 0.0

    @property
    def length(self) -> int:
        return len(self.rewards)

    @property
    def total_reward(self) -> float:
        return float(sum(self.rewards))  # in step order, as a running return accumulates


def collect_episodes(
    core: TaskCore,
    controller: Controller,
    episodes: int,
    *,
    seed: int | None = 0,
    options: dict[str, Any] | None = None,
    episode_options: Callable[[int], dict[str, Any]] | None = None,
    every_started: bool = False,
) -> list[Episode]:
    """Run ``controller`` in every world of ``core``, resetting worlds as their episodes end.

    By default until ``episodes`` episodes have ended, returning the first ``episodes`` to end, in the order
    they ended (quick, but it favours short episodes). With ``every_started``, exactly ``episodes`` episodes
    are started (a world idles once none is left to start) and every one is run to its end: returned in the
    order they were started, so a summary over them counts every episode it began.

    ``options`` fixes the task variant of every episode (the first reset's and each later one's, seeded
    from ``SeedSequence(seed + 1)``); ``episode_options(k)`` gives the k-th started episode's reset options
    on top (for example the k-th direction of a stratified evaluation); without either each world draws its
    variants from its own generator."""
    if not (isinstance(episodes, int | np.integer) and episodes >= 1):
        raise ValueError(f"episodes: must be a positive integer, got {episodes!r}")
    n = core.n_worlds
    fixed_seeds = np.random.SeedSequence((0 if seed is None else seed) + 1)

    def options_of(k: int) -> dict[str, Any] | None:
        if episode_options is None:
            return options
        return {**(options or {}), **episode_options(k)}

    active = np.ones(n, dtype=bool)
    episode_of = np.arange(n)
    for i, world_seed in enumerate(_world_seeds(seed, n)):
        core.reset_world(i, seed=world_seed, options=options_of(i))
    if every_started:
        active[episodes:] = False
    started = min(n, episodes) if every_started else n
    obs = core.observations()
    _reset_controller(controller)
    rewards: list[list[float]] = [[] for _ in range(n)]
    errors: list[list[float]] = [[] for _ in range(n)]
    modes: list[list[str]] = [[] for _ in range(n)]
    fastest = np.full(n, -np.inf)
    finished: list[tuple[int, Episode]] = []
    while (len(finished) < episodes) if not every_started else active.any():
        obs, reward, terminated, truncated, info = core.step(controller(obs))
        for i in np.flatnonzero(active):
            rewards[i].append(float(reward[i]))
            errors[i].append(float(info["weighted_error"][i]))
            modes[i].append(str(info["mode"][i]))
        fastest = np.where(active, np.maximum(fastest, info["heading_speed"]), fastest)
        done = (terminated | truncated) & active
        ended = np.flatnonzero(done)
        for i in ended:
            finished.append(
                (
                    int(episode_of[i]),
                    Episode(
                        world=int(i),
                        rewards=rewards[i],
                        weighted_errors=errors[i],
                        modes=modes[i],
                        terminated=bool(terminated[i]),
                        truncated=bool(truncated[i]),
                        landed=bool(info["landed"][i]),
                        displacement=float(info["displacement"][i]),
                        flipped=bool(info["flipped"][i]),
                        flip_turn=float(info["flip_turn"][i]),
                        variant=core.worlds[int(i)].variant,
                        max_heading_speed=float(fastest[i]),
                    ),
                )
            )
            rewards[i], errors[i], modes[i] = [], [], []
            fastest[i] = -np.inf
            if every_started and started >= episodes:
                active[i] = False  # nothing left to start: the world idles (its steps are not counted)
                continue
            episode_of[i] = started
            started += 1
            core.reset_world(int(i))  # as the vector env does: the world's own generator draws the next variant
            chosen = options_of(int(episode_of[i]))
            if chosen is not None:  # then put the chosen variant back
                child = fixed_seeds.spawn(1)[0]
                core.reset_world(int(i), seed=int(child.generate_state(1)[0]), options=chosen)
        if len(ended):
            obs = obs.copy()
            obs[ended] = core.observations(ended)
            _reset_controller(controller, done)
    if every_started:
        return [e for _, e in sorted(finished, key=lambda pair: pair[0])]
    return [e for _, e in finished[:episodes]]
