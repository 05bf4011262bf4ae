"""The one trainer: task plug-ins, stages, checkpoints, resume, early stopping, logging, DDP."""

from langnav.training.config import OptimConfig, StageConfig, TrainConfig
from langnav.training.plugin import TaskPlugin, get_task, register_task, task_names
from langnav.training.trainer import Trainer

__all__ = ["OptimConfig", "StageConfig", "TaskPlugin", "TrainConfig", "Trainer", "get_task", "register_task", "task_names"]
