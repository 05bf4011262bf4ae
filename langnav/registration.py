"""Gymnasium registration of langnav's environments (ids carry a version).

Entry points are strings, so registering (on ``import langnav``) imports nothing but gymnasium:
each env lives with the task whose success measure and rewards it uses (``langnav/GraphNav-v0``:
:mod:`langnav.tasks.pointnav.gym_env`), and importing the world or the env never loads a task."""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = ("langnav/GraphNav-v0",)
"""Every registered environment id."""


def register_envs() -> None:
    """Register langnav environments with Gymnasium (idempotent)."""
    if "langnav/GraphNav-v0" not in gym.registry:
        gym.register(id="langnav/GraphNav-v0", entry_point="langnav.tasks.pointnav.gym_env:GraphNavEnv", max_episode_steps=30)
