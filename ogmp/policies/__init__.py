"""Shipped policies: trained run directories packaged with ogmp, loadable by name.

Each shipped policy is a folder here named after it (``dive``, ``parkour``, ...) holding what
``ogmp-train`` wrote for it (``config.json``, ``last.pt``; an ``encoder.pt`` if it observes a trained
latent) and a ``MODEL_CARD.md`` (the command, seed, oracle, samples, wall clock and measured metrics).
Policies are produced by the project's own commands and kept small (a few MB at most).

>>> from ogmp.policies import available_policies, policy_dir
>>> available_policies()                      # doctest: +SKIP
['dive']
>>> policy_dir("dive")                        # doctest: +SKIP
PosixPath('.../ogmp/policies/dive')
"""

from __future__ import annotations

import pathlib

__all__ = ["available_policies", "policies_root", "policy_dir"]

_HERE = pathlib.Path(__file__).resolve().parent


def policies_root() -> pathlib.Path:
    """The folder the shipped policies live in (``ogmp/policies``)."""
    return _HERE


def available_policies() -> list[str]:
    """Names of the shipped policies (folders with a ``config.json`` and a ``last.pt``)."""
    return sorted(p.name for p in _HERE.iterdir() if (p / "config.json").is_file() and (p / "last.pt").is_file())


def policy_dir(name: str) -> pathlib.Path:
    """The run directory of the shipped policy ``name``; ``ValueError`` naming it and the available ones."""
    shipped = available_policies()
    if not isinstance(name, str) or name not in shipped:
        raise ValueError(f"policy: no shipped policy {name!r}; shipped: {shipped or 'none yet'}")
    return _HERE / name
