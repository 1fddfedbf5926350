"""Estimating an oracle's ε (paper Sec. II-A): model-based (:func:`nearest_feasible`) and rollout-based."""

from ogmp.epsilon.feasible import (
    FeasibilityModel,
    NearestFeasible,
    check_reference,
    nearest_feasible,
    weighted_distance,
)

__all__ = ["FeasibilityModel", "NearestFeasible", "check_reference", "nearest_feasible", "weighted_distance"]
