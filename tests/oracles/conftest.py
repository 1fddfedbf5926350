"""Shared fixtures: one oracle of each backend for the packaged biped."""

from __future__ import annotations

import pytest
from oracle_helpers import BACKENDS

from ogmp.models import load_biped
from ogmp.oracles import make_oracle


@pytest.fixture(scope="session")
def robot():
    return load_biped()


@pytest.fixture(scope="session")
def oracles(robot):
    return {name: make_oracle(name, robot) for name in BACKENDS}
