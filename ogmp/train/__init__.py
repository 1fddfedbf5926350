"""Oracle-guided PPO training (rsl_rl) and evaluation."""

from ogmp.train.trainer import (
    EvalResult,
    RunSetupError,
    TrainConfig,
    evaluate,
    evaluate_checkpoints,
    load_policy,
    ppo_config,
    train,
)

__all__ = [
    "EvalResult",
    "RunSetupError",
    "TrainConfig",
    "evaluate",
    "evaluate_checkpoints",
    "load_policy",
    "ppo_config",
    "train",
]
