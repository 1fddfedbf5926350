"""The rollout engine against the vector environment it stands for, and its fixed-length runs."""

from __future__ import annotations

import json

import numpy as np

from ogmp.envs import TaskConfig, TaskCore
from ogmp.envs.vector_env import BipedTaskVectorEnv
from ogmp.train.rollout import collect_episodes, run_steps


class NoisyNominal:
    """Nominal joint targets plus seeded noise, one draw per call (so two runs see the same actions)."""

    def __init__(self, nominal: np.ndarray, seed: int) -> None:
        self.nominal, self.rng, self.resets = nominal, np.random.default_rng(seed), 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.nominal[None, :] + self.rng.normal(0.0, 0.3, (len(obs), len(self.nominal)))

    def reset(self, done=None) -> None:
        self.resets += 1


def test_collect_episodes_equals_the_same_run_through_the_vector_env():
    config = TaskConfig.dive().as_test()
    core = TaskCore(config, 3)
    nominal = core.nominal_q[7:].copy()
    episodes = collect_episodes(core, NoisyNominal(nominal, 4), 7, seed=11)
    # by hand, through the Gymnasium vector env
    env = BipedTaskVectorEnv(config, 3)
    controller = NoisyNominal(nominal, 4)
    obs, _ = env.reset(seed=11)
    running, finished = np.zeros(3), []
    steps = np.zeros(3, dtype=int)
    while len(finished) < 7:
        obs, rewards, terminated, truncated, info = env.step(controller(obs))
        running += rewards
        steps += 1
        for i in np.flatnonzero(terminated | truncated):
            finished.append((int(i), running[i], int(steps[i]), bool(truncated[i]), float(info["displacement"][i])))
            running[i], steps[i] = 0.0, 0
    for episode, (world, total, length, truncated, displacement) in zip(episodes, finished[:7], strict=True):
        assert (episode.world, episode.length, episode.truncated) == (world, length, truncated)
        assert episode.total_reward == total and episode.displacement == displacement


def test_run_steps_holds_finished_worlds_and_counts_their_steps():
    config = TaskConfig.dive().as_test()
    core = TaskCore(config, 2)
    controller = NoisyNominal(core.nominal_q[7:].copy(), 0)
    out = run_steps(core, controller, 150, seed=3)
    assert out.qpos.shape[1:] == (2, core.sim.nq) and len(out.qpos) == len(out.rewards) + 1
    for w in range(2):
        length = out.lengths[w]
        assert out.done[length - 1, w] and not out.done[: length - 1, w].any()
        assert (out.qpos[length:, w] == out.qpos[length, w]).all()  # held at the final state
        assert (out.rewards[length:, w] == 0).all()
    assert controller.resets == 1


def test_flips_landed_counts_flips_only_and_breaks_them_down():
    """A flip counts when the episode reached the time limit having landed a flip (``flipped``); stepping
    off and landing upright (``landed`` only) does not. By direction and height bin, over the episodes of
    each; a direction or bin no episode ran reports NaN."""
    from ogmp.tasks import Platform
    from ogmp.train.rollout import Episode
    from ogmp.train.trainer import flips_landed

    def episode(direction, height, flipped, truncated=True):
        return Episode(0, [1.0], [0.0], ["flip"], not truncated, truncated, True, 0.0, flipped, 6.3 if flipped else 0.0,
                       Platform(height, direction))  # fmt: skip

    episodes = [
        episode("front", 1.1, True),
        episode("front", 1.6, False),  # landed upright without the turn
        episode("back", 1.3, True),
        episode("back", 1.4, True, truncated=False),  # a flip, but the episode ended early
    ]
    mean, by_direction, by_height = flips_landed(episodes)
    assert mean == 0.5
    assert by_direction["front"] == 0.5 and by_direction["back"] == 0.5
    assert np.isnan(by_direction["left"]) and np.isnan(by_direction["right"])
    assert by_height == {"1.00-1.25": 1.0, "1.25-1.50": 0.5, "1.50-1.75": 0.0}


def test_every_started_episode_is_counted_and_dive_evaluations_are_stratified():
    """With ``every_started`` exactly the episodes started are run to their end and returned in start
    order (10 over 3 worlds: no world starts an 11th), and ``episode_options`` gives the k-th its variant:
    the directions cycle front, back, left, right."""
    from ogmp.envs.core import TaskConfig, TaskCore
    from ogmp.oracles import FLIP_DIRECTIONS
    from ogmp.train.rollout import collect_episodes

    core = TaskCore(TaskConfig.for_task("dive", test=True), 3)
    nominal = core.nominal_q[7:]
    episodes = collect_episodes(
        core, lambda obs: np.tile(nominal, (len(obs), 1)), 10, seed=4,
        episode_options=lambda k: {"direction": FLIP_DIRECTIONS[k % 4]}, every_started=True,
    )  # fmt: skip
    assert len(episodes) == 10
    assert [e.variant.direction for e in episodes] == [FLIP_DIRECTIONS[k % 4] for k in range(10)]
    assert all(e.terminated or e.truncated for e in episodes)


def test_heading_speed_and_the_parkour_summary():
    """``info["heading_speed"]`` is the base velocity along its x axis projected on the ground (computed here
    from the rotation matrix); the parkour evaluation reports each episode's largest one (M.H.S.) and the
    fraction of tracks completed."""
    import numpy as np
    import pytest

    from ogmp.envs.core import TaskConfig, TaskCore
    from ogmp.rotations import quat_to_matrix
    from ogmp.train.trainer import evaluate_controller

    core = TaskCore(TaskConfig.parkour().as_test(), 2)
    qvel = np.zeros(core.sim.nv)
    qvel[:2] = [1.2, -0.4]
    for i in range(2):
        core.reset_world(i, seed=i, options={"qvel": qvel})
    _, _, _, _, info = core.step(np.zeros((2, core.sim.nu)))
    for i in range(2):
        state = core.sim.state[i]
        x_axis = quat_to_matrix(state[core.sim.qpos_columns][3:7])[:, 0]
        heading = x_axis[:2] / np.linalg.norm(x_axis[:2])
        assert info["heading_speed"][i] == pytest.approx(state[core.sim.qvel_columns][:2] @ heading, abs=1e-9)
        assert info["heading_speed"][i] > 0.5  # still moving forward after one step
    summary = evaluate_controller(lambda obs: np.zeros((len(obs), 10)), core, 2, "parkour", seed=0).summary()
    assert summary["tracks_completed"] == 0.0  # standing still completes no track
    assert 0.0 <= summary["max_heading_speed_mean"] < 0.5
    # a parkour summary holds no dive figure, so its eval.json is strict JSON (no NaN)
    assert not {"flips_landed", "landed_upright", "flip_turn_mean"} & set(summary)
    json.dumps(summary, allow_nan=False)
