"""The studies wing: what is measured on oracles and trained policies.

* ε estimation (paper Sec. II-A): model-based (:mod:`ogmp.analysis.feasible`, :mod:`ogmp.analysis.epsilon`)
  and rollout-based (:mod:`ogmp.analysis.rollout_epsilon`);
* ρ selection from the α(ε) trend (:mod:`ogmp.analysis.rho`) over a resumable grid of training runs
  (:mod:`ogmp.analysis.grid`, any ``TrainConfig`` fields: the hyperparameter studies use it too);
* figures and tables (:mod:`ogmp.analysis.plots`);
* what the robot's legs can stop in a landing (:mod:`ogmp.analysis.landing`: the drop test).
* whether the physics step is converged for a robot (:mod:`ogmp.analysis.physics`: the standing check).

The paper's other analyses (agility table, mode-parameter heatmaps, latent reachability) belong here.
"""

from ogmp.analysis.epsilon import EpsilonEstimate, estimate_epsilon, task_cases
from ogmp.analysis.feasible import (
    DEFAULT_STARTS,
    STARTS,
    FeasibilityModel,
    NearestFeasible,
    check_reference,
    nearest_feasible,
    weighted_distance,
)
from ogmp.analysis.grid import grid_points, run_grid

__all__ = [
    "DEFAULT_STARTS",
    "STARTS",
    "EpsilonEstimate",
    "FeasibilityModel",
    "NearestFeasible",
    "check_reference",
    "estimate_epsilon",
    "grid_points",
    "nearest_feasible",
    "run_grid",
    "task_cases",
    "weighted_distance",
]
