"""Gymnasium registration of langnav's environments (ids carry a version)."""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = ("langnav/GraphNav-v0",)
"""Every registered environment id."""


def register_envs() -> None:
    """Register langnav environments with Gymnasium (idempotent)."""
    if "langnav/GraphNav-v0" not in gym.registry:
        gym.register(id="langnav/GraphNav-v0", entry_point="langnav.env.gym_env:GraphNavEnv", max_episode_steps=30)
