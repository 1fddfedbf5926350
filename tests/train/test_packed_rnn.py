"""The packed-sequence update pass gives rsl_rl's padded pass exactly: outputs, log-probs, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from rsl_rl.models import RNNModel
from rsl_rl.utils import split_and_pad_trajectories
from tensordict import TensorDict

from ogmp.train.packed_rnn import PackedRNN, PackedRNNModel

N_OBS, N_ACT, N_ENVS = 7, 3, 5


def _models(rnn_type: str = "lstm", layers: int = 2):
    obs = TensorDict({"policy": torch.zeros(N_ENVS, N_OBS)}, batch_size=[N_ENVS])
    kwargs = dict(
        hidden_dims=[16],
        rnn_type=rnn_type,
        rnn_hidden_dim=12,
        rnn_num_layers=layers,
        distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.5},
    )
    torch.manual_seed(0)
    stock = RNNModel(obs, {"actor": ["policy"]}, "actor", N_ACT, **kwargs)
    torch.manual_seed(0)
    packed = PackedRNNModel(obs, {"actor": ["policy"]}, "actor", N_ACT, **kwargs)
    return stock, packed


def _batch(dones: np.ndarray, rnn_type: str, layers: int, seed: int):
    """A rollout ``(T, N_ENVS)`` cut into padded trajectories as rsl_rl's storage does."""
    gen = torch.Generator().manual_seed(seed)
    steps = dones.shape[0]
    obs = TensorDict({"policy": torch.randn(steps, N_ENVS, N_OBS, generator=gen)}, batch_size=[steps, N_ENVS])
    padded, masks = split_and_pad_trajectories(obs, torch.as_tensor(dones[..., None]))
    n_traj = masks.shape[1]
    h = torch.randn(layers, n_traj, 12, generator=gen)
    hidden = (h, torch.randn(layers, n_traj, 12, generator=gen)) if rnn_type == "lstm" else h
    actions = torch.randn(steps, N_ENVS, N_ACT, generator=gen)
    return padded, masks, hidden, actions


def test_initial_weights_and_names_are_rsl_rls():
    stock, packed = _models()
    assert isinstance(packed.rnn, PackedRNN)
    a, b = stock.state_dict(), packed.state_dict()
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


@settings(max_examples=25, deadline=None)
@given(
    dones=st.lists(st.lists(st.booleans(), min_size=N_ENVS, max_size=N_ENVS), min_size=1, max_size=12),
    rnn_type=st.sampled_from(["lstm", "gru"]),
    layers=st.integers(1, 2),
    seed=st.integers(0, 2**16),
)
def test_update_pass_equals_the_padded_pass(dones, rnn_type, layers, seed):
    stock, packed = _models(rnn_type, layers)
    padded, masks, hidden, actions = _batch(np.array(dones, dtype=bool), rnn_type, layers, seed)
    results = []
    for model in (stock, packed):
        model.zero_grad()
        model(padded, masks=masks, hidden_state=hidden, stochastic_output=True)  # as rsl_rl's PPO update
        mean = model.output_distribution_params[0]
        log_prob = model.get_output_log_prob(actions)
        (mean.square().sum() + log_prob.sum()).backward()
        results.append((mean.detach(), log_prob.detach(), {k: p.grad.clone() for k, p in model.named_parameters()}))
    (m0, l0, g0), (m1, l1, g1) = results
    assert m0.shape == m1.shape and m0.numel() == len(dones) * N_ENVS * N_ACT  # rsl_rl squeezes T = 1
    torch.testing.assert_close(m1, m0, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(l1, l0, rtol=1e-5, atol=1e-5)
    for key in g0:
        torch.testing.assert_close(g1[key], g0[key], rtol=1e-4, atol=1e-6, msg=key)


def test_rollout_steps_are_rsl_rls():
    stock, packed = _models()
    obs = TensorDict({"policy": torch.randn(N_ENVS, N_OBS)}, batch_size=[N_ENVS])
    with torch.no_grad():
        for _ in range(3):
            torch.testing.assert_close(packed(obs), stock(obs))
    torch.testing.assert_close(packed.get_hidden_state()[0], stock.get_hidden_state()[0])


def test_bad_update_inputs_are_named():
    _, packed = _models()
    x = torch.zeros(4, 2, N_OBS)
    with pytest.raises(ValueError, match="hidden_state"):
        packed.rnn(x, masks=torch.ones(4, 2, dtype=torch.bool))
    h = (torch.zeros(2, 2, 12), torch.zeros(2, 2, 12))
    with pytest.raises(ValueError, match=r"masks: expected shape \(4, 2\)"):
        packed.rnn(x, masks=torch.ones(3, 2, dtype=torch.bool), hidden_state=h)
    with pytest.raises(ValueError, match="at least one valid step"):
        packed.rnn(x, masks=torch.zeros(4, 2, dtype=torch.bool), hidden_state=h)
