"""Oracles: model-based reference generators, one module per backend behind one entry point.

>>> from ogmp.oracles import PreviewOracle, make_oracle
>>> oracle = PreviewOracle()                      # or make_oracle("prev")
>>> ref = oracle.query(state, "jump", {"w": 0.5, "h": 0.3})   # doctest: +SKIP
"""

from ogmp.oracles.base import BaseState, Oracle, OracleWarning, Reference
from ogmp.oracles.linear import LinearOracle
from ogmp.oracles.lqr import LQROracle
from ogmp.oracles.modes import (
    FLIP_DIRECTIONS,
    FLIP_VECTORS,
    MODES,
    ModeCommand,
    discretize_mode,
    sample_params,
    validate_params,
)
from ogmp.oracles.mpc import MPCOracle
from ogmp.oracles.plan import ModePlan, ModeTiming
from ogmp.oracles.preview import PreviewOracle
from ogmp.oracles.registry import available_oracles, make_oracle, oracle_class, register_oracle
from ogmp.oracles.terrain import FlatTerrain, PlatformTerrain, Terrain, Track, TrackElement, select_mode, terrain_height

register_oracle("li", LinearOracle)
register_oracle("lqr", LQROracle)
register_oracle("prev", PreviewOracle)
register_oracle("mpc", MPCOracle)

__all__ = [
    "FLIP_DIRECTIONS",
    "FLIP_VECTORS",
    "MODES",
    "BaseState",
    "FlatTerrain",
    "LQROracle",
    "LinearOracle",
    "MPCOracle",
    "ModeCommand",
    "ModePlan",
    "ModeTiming",
    "Oracle",
    "OracleWarning",
    "PlatformTerrain",
    "PreviewOracle",
    "Reference",
    "Terrain",
    "Track",
    "TrackElement",
    "available_oracles",
    "discretize_mode",
    "make_oracle",
    "oracle_class",
    "register_oracle",
    "sample_params",
    "select_mode",
    "terrain_height",
    "validate_params",
]
