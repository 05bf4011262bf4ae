"""Trainer settings (declared on the tasks side, :mod:`langnav.tasks.stages`, so tasks never import training)."""

from langnav.tasks.stages import OptimConfig, PPOConfig, StageConfig, TrainConfig

__all__ = ["OptimConfig", "PPOConfig", "StageConfig", "TrainConfig"]
