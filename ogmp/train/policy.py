"""The policy adapter: an rsl_rl inference policy driven with NumPy observations, and its memory reset.

One adapter serves the trainer's evaluation, the rollout engine and the analyses.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from tensordict import TensorDict

__all__ = ["policy_actions", "reset_policy"]


def _device(policy: Any) -> torch.device | None:
    params = next(policy.parameters(), None) if hasattr(policy, "parameters") else None
    return params.device if params is not None else None


def policy_actions(policy: Any, observations: NDArray[np.float32]) -> NDArray[np.float64]:
    """Joint PD targets ``(N, nu)`` [rad] from an rsl_rl inference policy for numpy observations
    ``(N, obs_dim)`` (moved to the policy's device and back)."""
    obs = torch.as_tensor(np.asarray(observations, dtype=np.float32), device=_device(policy))
    with torch.inference_mode():
        actions = policy(TensorDict({"policy": obs}, batch_size=[len(obs)]))
    return actions.detach().cpu().numpy().astype(float)


def reset_policy(policy: Any, done: NDArray[np.bool_] | None = None) -> None:
    """Clear a recurrent policy's memory: every world's, or only those marked in ``done (N,)``."""
    if hasattr(policy, "reset"):
        with torch.inference_mode():  # the hidden state was made under inference mode
            policy.reset(None if done is None else torch.as_tensor(done, device=_device(policy)))
