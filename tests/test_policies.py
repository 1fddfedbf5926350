"""The home of the shipped policies: what is there loads by name, what is not gets a clear error."""

from __future__ import annotations

import pytest

from ogmp.policies import available_policies, policy_dir


def test_an_unknown_policy_is_named_with_what_is_shipped():
    with pytest.raises(ValueError, match=r"policy: no shipped policy 'nope'; shipped: "):
        policy_dir("nope")


@pytest.mark.parametrize("name", available_policies())
def test_every_shipped_policy_is_a_run_directory_with_a_model_card(name):
    folder = policy_dir(name)
    assert (folder / "config.json").is_file() and (folder / "last.pt").is_file()
    assert (folder / "MODEL_CARD.md").is_file()


@pytest.mark.parametrize("name", available_policies())
def test_every_shipped_policy_loads_by_name_and_runs_its_test_env(name):
    """A shipped policy is self-contained: it loads from the package alone (no path of the machine that
    trained it), with its prior and its mode encoder if it has them, and steps its task's test env to finite
    returns."""
    import json

    import numpy as np

    from ogmp.train.pipeline import InferencePipeline

    folder = policy_dir(name)
    config = json.loads((folder / "config.json").read_text())
    for key in ("init_from", "rsi_states"):
        assert config.get(key) is None
    if config.get("action_prior"):
        assert (folder / config["action_prior"]).is_file()
    encoder = (config.get("env_overrides") or {}).get("encoder")
    if encoder:  # a policy that observes a trained latent ships its encoder, by a path inside its folder
        assert not encoder.startswith("/") and (folder / encoder).is_file()
    out = InferencePipeline.from_policy(name, num_envs=2).rollout(5, seed=0)
    assert np.all(np.isfinite(out.returns))
