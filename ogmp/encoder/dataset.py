"""A balanced dataset of oracle references for the mode encoder (paper Sec. III-B.2, Fig. 2c).

Each mode's parameter set is discretised uniformly (9 variants per mode by default) and the oracle is
queried for every variant from a set of initial states. A reference becomes a *relative* state
trajectory (modes are time-invariant relative-state trajectories): CoM position and rotation relative
to the start, and velocities, all in the start's heading frame (x forward, y left, z up).

=====  ===================================================  =====
index  feature                                              unit
=====  ===================================================  =====
0-2    CoM position minus the start CoM (heading frame)     m
3-5    rotation since the start, unwrapped (heading frame)  rad
6-8    CoM velocity (heading frame)                         m/s
9-11   angular velocity (heading frame)                     rad/s
12     fraction of the feet in contact (the contact phase)  —
=====  ===================================================  =====

The contact phase is part of the reference and of what distinguishes modes (a hop gait against one
long flight), so the encoder sees it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ogmp.oracles import Oracle, Reference, discretize_mode
from ogmp.rotations import heading_yaw
from ogmp.tasks import get_task, task_of_mode

__all__ = ["FEATURE_NAMES", "ModeDataset", "build_dataset", "initial_states", "reference_features"]

FEATURE_NAMES: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz", "vx", "vy", "vz", "wx", "wy", "wz", "contact")
#: channels sharing one normalisation scale
FEATURE_GROUPS: tuple[tuple[int, ...], ...] = ((0, 1, 2), (3, 4, 5), (6, 7, 8), (9, 10, 11), (12,))


def reference_features(ref: Reference) -> NDArray[np.float32]:
    """The relative state trajectory ``(n+1, 13)`` of a reference (table in the module docstring)."""
    yaw = float(heading_yaw(ref.quaternion[0]))
    c, s = np.cos(yaw), np.sin(yaw)
    to_heading = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world → heading frame
    out = np.empty((len(ref.t), len(FEATURE_NAMES)))
    out[:, 0:3] = (ref.com_position - ref.com_position[0]) @ to_heading.T
    out[:, 3:6] = ref.rotation_vector @ to_heading.T
    out[:, 6:9] = ref.com_velocity @ to_heading.T
    out[:, 9:12] = ref.angular_velocity @ to_heading.T
    out[:, 12] = ref.contact.mean(axis=1)
    return out.astype(np.float32)


def initial_states(
    robot: object, mode: str, params: dict, n_states: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """``n_states`` start states ``(n, 13)`` for ``mode``: the task's canonical start (on the platform for a
    flip; just landed for settle) and seeded perturbations of height, velocity and angular velocity."""
    base = task_of_mode(mode).start_state(robot, mode, params)
    states = np.repeat(base[None, :], n_states, axis=0)
    if mode == "settle":
        states[:, 7] = rng.uniform(-1.0, 1.0, n_states)  # touchdown speed along the heading
        states[:, 9] = rng.uniform(-1.5, 0.0, n_states)  # still falling
    if n_states > 1:  # the first state stays nominal
        states[1:, 2] += rng.normal(0.0, 0.01, n_states - 1)
        states[1:, 7:10] += rng.normal(0.0, 0.1, (n_states - 1, 3))
        states[1:, 10:13] += rng.normal(0.0, 0.2, (n_states - 1, 3))
    return states


@dataclass
class ModeDataset:
    """Relative state trajectories ``features (N, T, 13)`` with their ``labels (N,)`` (index into
    ``modes``), parameters and normalisation statistics ``mean``, ``std`` ``(13,)``."""

    features: NDArray[np.float32]
    labels: NDArray[np.int64]
    modes: tuple[str, ...]
    params: list[dict] = field(default_factory=list)
    task: str = ""
    oracle: str = ""

    def __post_init__(self) -> None:
        # one scale per physical group (positions, rotations, velocities, rates, contact), so that a
        # channel that barely varies (a parkour run's roll) is not blown up to unit variance
        flat = self.features.reshape(-1, self.features.shape[-1])
        self.mean = flat.mean(axis=0).astype(np.float32)
        std = np.empty(flat.shape[1], dtype=np.float32)
        for group in FEATURE_GROUPS:
            cols = list(group)
            std[cols] = max(float(np.sqrt(((flat[:, cols] - self.mean[cols]) ** 2).mean())), 1e-3)
        self.std = std

    def __len__(self) -> int:
        return len(self.features)

    def normalized(self) -> NDArray[np.float32]:
        return ((self.features - self.mean) / self.std).astype(np.float32)


def build_dataset(
    task: str,
    oracle: Oracle,
    *,
    n_variants: int = 9,
    n_states: int = 9,
    horizon: int | None = None,
    seed: int = 0,
) -> ModeDataset:
    """Query ``oracle`` for every discretised variant of every mode of ``task`` from ``n_states``
    seeded start states; every reference has ``horizon`` steps (default: the oracle's)."""
    spec = get_task(task)
    if n_states < 1:
        raise ValueError(f"n_states: must be >= 1, got {n_states}")
    rng = np.random.default_rng(seed)
    steps = oracle.horizon if horizon is None else horizon
    features, labels, params_out = [], [], []
    modes = spec.modes
    for label, mode in enumerate(modes):
        for params in discretize_mode(mode, n_variants):
            for state in initial_states(oracle.robot, mode, params, n_states, rng):
                ref = oracle.query(state, mode, params, horizon=steps)
                feats = reference_features(ref)
                if not np.all(np.isfinite(feats)):
                    raise ValueError(f"oracle {oracle.name!r}: non-finite reference for {mode} {params}")
                features.append(feats)
                labels.append(label)
                params_out.append({"mode": mode, **ref.mode.params})
    return ModeDataset(
        features=np.stack(features),
        labels=np.array(labels),
        modes=modes,
        params=params_out,
        task=task,
        oracle=oracle.name,
    )
