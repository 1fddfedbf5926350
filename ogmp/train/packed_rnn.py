"""rsl_rl's recurrent model with an update pass that skips most of the padding.

rsl_rl's PPO update cuts every rollout of ``T`` steps into episodes at the ``dones`` and pads each
episode to ``T`` steps (``split_and_pad_trajectories``), then runs the LSTM over the padded
``(T, n_trajectories, features)`` block and keeps the valid steps. With short episodes (a dive
episode lasts 6–16 control steps early in training) the block is mostly padding: in a measured
64-world × 24-step dive rollout there were about 300 trajectories, so the LSTM stepped
300 × 24 = 7,200 rows for 1,536 samples.

:class:`PackedRNNModel` is rsl_rl's ``RNNModel`` whose update pass groups the trajectories by length
(:func:`length_groups`) and runs each group as one dense (fused) LSTM call over its longest length
only. The LSTM is causal, so every valid output — and so every gradient — is the one the padded pass
gives (checked against rsl_rl's own module in ``tests/train/test_packed_rnn.py``). Rollout
inference (one step at a time) is rsl_rl's, and the parameters have rsl_rl's names, so checkpoints
of either model load into the other.

Select it with ``"class_name": "ogmp.train.packed_rnn:PackedRNNModel"`` in an rsl_rl model config
(:func:`ogmp.train.ppo_config` does).
"""

from __future__ import annotations

from typing import Any

import torch
from rsl_rl.models import RNNModel
from rsl_rl.modules import RNN, HiddenState
from rsl_rl.utils import unpad_trajectories

__all__ = ["PackedRNN", "PackedRNNModel", "length_groups"]


#: the cost of one LSTM time step in rows of batch (CPU, fwd + bwd, 2 × 128 units, measured: about
#: 130 µs per step and 7 µs per row), which sets how trajectories are grouped by length
STEP_COST_ROWS = 20.0


def length_groups(lengths: list[int], step_cost: float = STEP_COST_ROWS) -> list[tuple[int, int]]:
    """Partition trajectory lengths into groups of consecutive lengths that run as one dense LSTM call.

    A group of ``n`` trajectories of lengths in ``[lo, hi]`` costs ``hi * (step_cost + n)`` rows:
    the dense call steps ``hi`` times over ``n`` rows (shorter ones padded). The partition minimising
    the total cost is found by dynamic programming over the distinct lengths. Returns ``(lo, hi)`` pairs,
    shortest first; every length lies in exactly one.
    """
    distinct = sorted(set(lengths))
    counts = [lengths.count(v) for v in distinct]
    best = [0.0] + [float("inf")] * len(distinct)  # best[k]: cost of the k shortest distinct lengths
    cut = [0] * (len(distinct) + 1)
    for k in range(1, len(distinct) + 1):
        n = 0
        for j in range(k, 0, -1):  # the last group holds distinct lengths j-1 .. k-1
            n += counts[j - 1]
            cost = best[j - 1] + distinct[k - 1] * (step_cost + n)
            if cost < best[k]:
                best[k], cut[k] = cost, j - 1
    groups, k = [], len(distinct)
    while k > 0:
        groups.append((distinct[cut[k]], distinct[k - 1]))
        k = cut[k]
    return groups[::-1]


class PackedRNN(RNN):
    """rsl_rl's ``RNN`` memory whose batched (update) pass skips most of the padding.

    In batch mode ``input`` is ``(T, n_trajectories, features)`` with trajectories padded at the end,
    ``masks`` ``(T, n_trajectories)`` marks the valid steps (a prefix of each column) and
    ``hidden_state`` holds the states at each trajectory's first step, ``(layers, n_trajectories,
    hidden)`` (a pair for an LSTM). The trajectories are grouped by length (:func:`length_groups`)
    and each group runs as one dense call of the torch RNN over its longest length only. Returns the
    valid outputs in rsl_rl's unpadded layout, ``(T, n_envs, hidden)``.
    """

    def forward(
        self,
        input: torch.Tensor,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
    ) -> torch.Tensor:
        if masks is None:
            return super().forward(input, masks, hidden_state)
        if hidden_state is None:
            raise ValueError("hidden_state: the update pass needs the trajectories' initial hidden states")
        if masks.shape != input.shape[:2]:
            raise ValueError(f"masks: expected shape {tuple(input.shape[:2])}, got {tuple(masks.shape)}")
        lengths = masks.sum(dim=0)
        if bool((lengths < 1).any()):
            raise ValueError("masks: every trajectory needs at least one valid step")
        out = input.new_zeros(*input.shape[:2], self.rnn.hidden_size)
        for lo, hi in length_groups(lengths.tolist()):
            idx = torch.nonzero((lengths >= lo) & (lengths <= hi)).squeeze(1)
            h0 = (
                tuple(h.index_select(1, idx) for h in hidden_state)
                if isinstance(hidden_state, tuple)
                else hidden_state.index_select(1, idx)
            )
            group_out, _ = self.rnn(input[:hi].index_select(1, idx), h0)
            out[:hi, idx] = group_out
        return unpad_trajectories(out, masks)


class PackedRNNModel(RNNModel):
    """rsl_rl's ``RNNModel`` (same arguments) with :class:`PackedRNN` as its memory.

    The initial weights are those of rsl_rl's model under the same seed: the stock memory is built
    (drawing the random numbers it always draws) and its weights are moved into the packed one, which
    is built without touching the global random state."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        stock = self.rnn.rnn
        kind = "gru" if isinstance(stock, torch.nn.GRU) else "lstm"
        with torch.random.fork_rng(devices=[]):
            packed = PackedRNN(stock.input_size, stock.hidden_size, stock.num_layers, kind)
        packed.rnn.load_state_dict(stock.state_dict())
        self.rnn = packed
