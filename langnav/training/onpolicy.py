"""The trainer's on-policy pieces: DD-PPO's straggler rule, and the update's math re-exported.

The math — GAE returns and the clipped PPO / A2C loss over a task's :class:`Rollout` — is
:mod:`langnav.tasks.actor_critic` (on the tasks' side, so that a task's own learner, the R2R
follower's IL + RL stage, uses the same implementation as the trainer's on-policy stages).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from langnav.tasks.actor_critic import actor_critic_terms, compute_gae, discounted_returns, explained_variance, ppo_terms
from langnav.tasks.stages import PPOConfig

__all__ = ["actor_critic_terms", "compute_gae", "discounted_returns", "explained_variance", "ppo_terms", "preemption_rule"]


def preemption_rule(store: Any, key: str, world_size: int, cfg: PPOConfig) -> Callable[[int], bool]:
    """DD-PPO's straggler rule for one collect: after step t, stop once ``ceil(sync_fraction ·
    world_size)`` ranks have added 1 to ``key`` in the torch.distributed ``store`` (each rank does
    when its rollout ends), but never before ``min_collect`` of the rollout is done."""
    need = max(1, math.ceil(cfg.sync_fraction * world_size - 1e-9))
    least = max(1, int(cfg.min_collect * cfg.rollout_steps))

    def should_stop(t: int) -> bool:
        return t + 1 >= least and int(store.add(key, 0)) >= need

    return should_stop
