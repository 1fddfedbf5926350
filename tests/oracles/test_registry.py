"""The registry: built-in names, a user's oracle, 'module:Class', errors."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest
from oracle_helpers import standing

from ogmp.oracles import (
    LinearOracle,
    LQROracle,
    MPCOracle,
    Oracle,
    PreviewOracle,
    Reference,
    available_oracles,
    make_oracle,
    register_oracle,
)


def test_builtin_names():
    assert {"li", "lqr", "prev", "mpc"} <= set(available_oracles())
    for name, cls in (("li", LinearOracle), ("lqr", LQROracle), ("prev", PreviewOracle), ("mpc", MPCOracle)):
        assert type(make_oracle(name)) is cls


class HoldStill(Oracle):
    """A user's oracle: stay where you are (uses the plan's schedule, ignores its demand)."""

    name = "hold"

    def _solve(self, plan):
        n1 = plan.n + 1
        com = np.repeat(plan.com0[None, :], n1, axis=0)
        zero = np.zeros((n1, 3))
        return plan.make_reference(self.name, com, zero, zero, zero)


def test_register_a_users_oracle(robot):
    register_oracle("hold-test", HoldStill)
    oracle = make_oracle("hold-test", robot, horizon=7)
    ref = oracle.query(standing(robot), "pace", {"v": 1.0})
    assert isinstance(ref, Reference) and ref.horizon == 7 and ref.oracle == "hold"
    np.testing.assert_allclose(ref.position, np.broadcast_to(standing(robot)[:3], (8, 3)), atol=1e-12)
    with pytest.raises(ValueError, match="already registered"):
        register_oracle("hold-test", LinearOracle)


def test_module_colon_class(robot):
    module = types.ModuleType("user_oracles_for_test")
    module.HoldStill = HoldStill
    sys.modules["user_oracles_for_test"] = module
    assert isinstance(make_oracle("user_oracles_for_test:HoldStill", robot), HoldStill)
    with pytest.raises(ValueError, match="cannot import"):
        make_oracle("user_oracles_for_test:Nope")


def test_errors_name_the_value():
    with pytest.raises(ValueError, match="oracle: unknown oracle 'magic'"):
        make_oracle("magic")
    with pytest.raises(ValueError, match="not a subclass"):
        register_oracle("bad", dict)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="horizon"):
        make_oracle("li", horizon=0)
    with pytest.raises(ValueError, match="dt"):
        make_oracle("prev", dt=-0.03)


def test_an_oracle_class_in_a_python_file_is_found_by_path(tmp_path):
    source = tmp_path / "my_oracle.py"
    source.write_text(
        "from ogmp.oracles import LinearOracle\n\nclass FileOracle(LinearOracle):\n    name = 'file-li'\n"
    )
    oracle = make_oracle(f"{source}:FileOracle")
    assert type(oracle).__name__ == "FileOracle"
    assert oracle.query(standing(oracle.robot), "settle", {"v": 0.0}).oracle == "file-li"
    with pytest.raises(ValueError, match="cannot import"):
        make_oracle(f"{tmp_path / 'missing.py'}:FileOracle")
