"""rsl_rl's PPO with one cost removed from the update under mirror augmentation.

With ``use_data_augmentation`` and without ``use_mirror_loss``, rsl_rl's :class:`~rsl_rl.extensions.Symmetry`
still computes the mirror loss for its log, by running the actor once more over the augmented mini-batch
(with autograd recording, then detached): about 15 % of the update of the shipped dive learner (MLP 256×256,
5 epochs × 4 mini-batches; ``python benchmarks/train.py --shipped dive``). The PPO step has just run the
actor over that same augmented batch, so :class:`ReusedForwardSymmetry` reads the logged loss from that
forward's action means instead: the same number, no second pass. Every other case (the mirror loss in the
objective, or symmetry for logging only) is rsl_rl's own code path.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from rsl_rl.algorithms import PPO
from rsl_rl.extensions import Symmetry


class ReusedForwardSymmetry(Symmetry):
    """:class:`~rsl_rl.extensions.Symmetry` whose logged mirror loss, under augmentation alone, is computed from
    the action means of the PPO step's own actor forward over the augmented batch (``actor``'s current output
    distribution, ``(2B, nu)``: the ``B`` original samples, then their mirrors)."""

    def compute_loss(self, actor: Any, batch: Any, original_batch_size: int) -> torch.Tensor:
        if self.use_mirror_loss or not self.use_data_augmentation:
            return super().compute_loss(actor, batch, original_batch_size)
        with torch.no_grad():
            mean = actor.output_distribution_params[0]
            if mean.shape[0] != 2 * original_batch_size:  # not the augmented forward: rsl_rl's own pass
                return super().compute_loss(actor, batch, original_batch_size)
            _, mirrored = self.data_augmentation_func(env=self.env, obs=None, actions=mean[:original_batch_size])
            return F.mse_loss(mean[original_batch_size:], mirrored[original_batch_size:])


class MirrorPPO(PPO):
    """rsl_rl's :class:`~rsl_rl.algorithms.PPO` with :class:`ReusedForwardSymmetry` as its symmetry extension
    (the same algorithm and updates; the augmentation-only update skips the logging forward)."""

    def __init__(self, *args: Any, symmetry_cfg: dict | None = None, **kwargs: Any) -> None:
        super().__init__(*args, symmetry_cfg=symmetry_cfg, **kwargs)
        if self.symmetry is not None:
            self.symmetry = ReusedForwardSymmetry(**symmetry_cfg)
