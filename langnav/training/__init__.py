"""The one trainer: stages running the supervised or the on-policy loop, checkpoints, resume, logs, DDP.

The task contract and registry live on the tasks side (:mod:`langnav.tasks.base`); they are
re-exported here for convenience.
"""

from langnav.tasks.base import Rollout, Task, get_task, register_task, task_names
from langnav.tasks.stages import OptimConfig, PPOConfig, StageConfig, TrainConfig
from langnav.training.trainer import Trainer

TaskPlugin = Task
"""The former name of :class:`~langnav.tasks.base.Task`."""

__all__ = ["OptimConfig", "PPOConfig", "Rollout", "StageConfig", "Task", "TaskPlugin", "TrainConfig", "Trainer", "get_task", "register_task", "task_names"]
