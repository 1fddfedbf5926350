"""Oracle-guided PPO training (rsl_rl) and evaluation."""

from ogmp.train.trainer import EvalResult, TrainConfig, evaluate, load_policy, ppo_config, train

__all__ = ["EvalResult", "TrainConfig", "evaluate", "load_policy", "ppo_config", "train"]
