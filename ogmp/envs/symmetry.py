"""The biped's left-right mirror symmetry as maps of observations and actions (the xz-plane of the base).

Mirroring the world in its xz-plane (``y → −y``) maps a state of the robot to another state, a left flip to
a right flip, and (for a robot whose right leg mirrors its left) a rollout to the mirrored rollout. In the
observation that means:

====================  ==========================================================================
part                  mirrored
====================  ==========================================================================
base height, clock    unchanged
quaternion (w,x,y,z)  (w, −x, y, −z)
joints, positions     each joint takes its partner's value (``L_*`` ↔ ``R_*``), its sign flipped
and velocities        where the mirrored axis of one is minus the other's (hip yaw and roll here)
base linear velocity  (vx, −vy, vz) (body frame)
base angular velocity (−ωx, ωy, −ωz) (body frame: a pseudovector)
mode command          the one-hot unchanged; a flip's direction code left ↔ right (``direction_code``
                      "vector": its (dx, dy) → (dx, −dy))
height map            unchanged (sampled along the heading, at the base's y)
history               each past step's proprioception and joint targets, as above
====================  ==========================================================================

and joint targets map as joint positions. :func:`mirror_map` derives the joint pairs and signs from the
MuJoCo model (joint names and world-frame axes at the nominal pose), so any robot with ``L_``/``R_`` joint
names and mirrored frames is handled; a latent mode command (a trained encoder) has no mirror here and is
refused, except where the task's modes have no lateral parameter (parkour: the latent is then taken as
mirror-invariant).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch
from numpy.typing import NDArray

from ogmp.envs.core import discrete_code
from ogmp.oracles import MODES

__all__ = ["MirrorMap", "mirror_map"]

#: the flip directions that mirroring in the xz-plane swaps
_MIRRORED_DIRECTION = {"front": "front", "back": "back", "left": "right", "right": "left"}


@dataclass(frozen=True)
class MirrorMap:
    """Observation and action mirrors as signed permutations: ``mirrored[k] = sign[k] · x[index[k]]``, plus
    the flip-direction code at observation column ``direction_column`` (``None``: none), mapped through
    ``direction_codes`` ``(codes, mirrored codes)``. Works on NumPy arrays and torch tensors ``(..., n)``."""

    obs_index: NDArray[np.int64]
    obs_sign: NDArray[np.float64]
    action_index: NDArray[np.int64]
    action_sign: NDArray[np.float64]
    direction_column: int | None = None
    direction_codes: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    flip_column: int | None = None  # the one-hot column of the flip mode (the direction code counts there)

    def observations(self, obs: Any) -> Any:
        """The mirror of observations ``(..., obs_size)``."""
        out = self._signed(obs, self.obs_index, self.obs_sign)
        if self.direction_column is not None and self.direction_codes is not None:
            codes, mirrored = self.direction_codes
            x = obs[..., self.direction_column]
            if isinstance(obs, torch.Tensor):
                c = torch.as_tensor(codes, dtype=obs.dtype, device=obs.device)
                m = torch.as_tensor(mirrored, dtype=obs.dtype, device=obs.device)
                nearest = torch.argmin(torch.abs(x[..., None] - c), dim=-1)
                flipping = obs[..., self.flip_column] > 0.5
                out[..., self.direction_column] = torch.where(flipping, m[nearest], x)
            else:
                nearest = np.argmin(np.abs(np.asarray(x)[..., None] - codes), axis=-1)
                flipping = np.asarray(obs)[..., self.flip_column] > 0.5
                out[..., self.direction_column] = np.where(flipping, mirrored[nearest], x)
        return out

    def actions(self, actions: Any) -> Any:
        """The mirror of joint targets ``(..., nu)``."""
        return self._signed(actions, self.action_index, self.action_sign)

    @staticmethod
    def _signed(x: Any, index: NDArray[np.int64], sign: NDArray[np.float64]) -> Any:
        if isinstance(x, torch.Tensor):
            signs = torch.as_tensor(sign, dtype=x.dtype, device=x.device)
            return x[..., torch.as_tensor(index, device=x.device)] * signs
        x = np.asarray(x)
        return (x[..., index] * sign).astype(x.dtype, copy=False)


def _joint_mirror(model: mujoco.MjModel) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """For the actuated joints in actuator order: each one's partner (index among them) and sign."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("nominal").id)
    mujoco.mj_forward(model, data)
    joints = [int(model.actuator_trnid[a, 0]) for a in range(model.nu)]
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
    index, sign = np.zeros(len(joints), dtype=np.int64), np.zeros(len(joints))
    for k, name in enumerate(names):
        partner = "R_" + name[2:] if name.startswith("L_") else "L_" + name[2:] if name.startswith("R_") else name
        if partner not in names:
            raise ValueError(f"robot: joint {name!r} has no mirror partner {partner!r} among {names}")
        p = names.index(partner)
        axis = data.xaxis[joints[k]]
        mirrored = np.array([-axis[0], axis[1], -axis[2]])  # a rotation axis is a pseudovector
        dot = float(mirrored @ data.xaxis[joints[p]])
        if abs(abs(dot) - 1.0) > 1e-6:
            raise ValueError(f"robot: the mirrored axis of {name!r} is not ± the axis of {partner!r} (dot {dot:.4f})")
        index[k], sign[k] = p, np.sign(dot)
    return index, sign


def mirror_map(core: Any) -> MirrorMap:
    """The :class:`MirrorMap` of a :class:`~ogmp.envs.TaskCore`'s observation layout and actuators;
    ``ValueError`` where a part has no mirror (a latent mode command of a task with lateral mode parameters)."""
    j_index, j_sign = _joint_mirror(core.sim.models[0])
    nj = len(j_index)
    parts = dict(core.layout)
    # each proprioceptive part's signed permutation within the part (the layout's own names and slices)
    within = {
        "base_height": ([0], [1.0]),
        "orientation": ([0, 1, 2, 3], [1.0, -1.0, 1.0, -1.0]),  # (w, −x, y, −z)
        "joint_positions": (j_index, j_sign),
        "base_linear_velocity": ([0, 1, 2], [1.0, -1.0, 1.0]),
        "base_angular_velocity": ([0, 1, 2], [-1.0, 1.0, -1.0]),  # a pseudovector
        "joint_velocities": (j_index, j_sign),
    }
    prop_index, prop_sign = [], []
    for name, (local, signs) in within.items():
        prop_index += list(parts[name].start + np.asarray(local))
        prop_sign += list(signs)
    n_prop = len(prop_index)
    index = np.arange(core.obs_size)
    sign = np.ones(core.obs_size)
    index[:n_prop], sign[:n_prop] = prop_index, prop_sign
    direction_column = flip_column = codes = None
    if "mode" in parts:
        if core.encoder is not None:
            lateral = any(spec.is_discrete and spec.name == "direction" for m in core.modes for spec in MODES[m].params)
            if lateral:
                raise ValueError("mode: a latent mode command of a task with flip directions has no mirror here")
        elif "flip" in core.modes and core.config.direction_code == "vector":  # (dx, dy) → (dx, −dy)
            sign[parts["mode"].start + len(core.modes) + 3] = -1.0
        elif "flip" in core.modes:
            specs = MODES["flip"].params[:2]
            k = next((i for i, s in enumerate(specs) if s.name == "direction"), None)
            if k is not None:
                choices = list(specs[k].choices)
                value = np.array([discrete_code(i, len(choices)) for i in range(len(choices))])
                target = np.array([discrete_code(choices.index(_MIRRORED_DIRECTION[c]), len(choices)) for c in choices])
                direction_column = parts["mode"].start + len(core.modes) + k
                flip_column = parts["mode"].start + core.modes.index("flip")
                codes = (value, target)
    if "history" in parts:
        n_step = n_prop + nj
        for h in range(core.config.history):
            base = parts["history"].start + h * n_step
            index[base : base + n_prop] = base + np.asarray(prop_index)
            sign[base : base + n_prop] = prop_sign
            index[base + n_prop : base + n_step] = base + n_prop + j_index
            sign[base + n_prop : base + n_step] = j_sign
    return MirrorMap(index, sign, j_index, j_sign, direction_column, codes, flip_column)
