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
