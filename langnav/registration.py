"""Gymnasium registration of langnav's environments (ids carry a version).

Entry points are strings, so registering (on ``import langnav``) imports nothing but gymnasium:
each env lives with the task whose success measure and rewards it uses (``langnav/GraphNav-v0``:
:mod:`langnav.tasks.pointnav.gym_env`; ``langnav/ObjectNav-v0``: :mod:`langnav.tasks.objectnav.search.gym_env`; ``langnav/FindObject-v0``:
:mod:`langnav.tasks.find.gym_env`),
and importing the world or the env never loads a task."""

from __future__ import annotations

import gymnasium as gym

POINTNAV_ENV_IDS = ("langnav/GraphNav-v0",)
"""The point-goal envs over any world (``world=``, ``min_hops=``, goal-viewpoint reset options)."""
OBJECTNAV_ENV_IDS = ("langnav/ObjectNav-v0",)
"""The object-search envs over the task's procedural houses (``split=``, ``config=``)."""
FIND_ENV_IDS = ("langnav/FindObject-v0",)
"""The "find my red mug" envs over procedural houses with anchored objects (``split=``, ``world=``, ``data=``)."""
ENV_IDS = POINTNAV_ENV_IDS + OBJECTNAV_ENV_IDS + FIND_ENV_IDS
"""Every registered environment id."""
OBJECTNAV_MAX_STEPS = 40
"""Step limit of ``langnav/ObjectNav-v0``: ``ObjectNavTaskConfig().max_steps`` (a literal here so
registering imports no task; tests/tasks/objectnav/test_objectnav_gym.py checks that the two agree)."""


def register_envs() -> None:
    """Register langnav environments with Gymnasium (idempotent)."""
    if "langnav/GraphNav-v0" not in gym.registry:
        gym.register(id="langnav/GraphNav-v0", entry_point="langnav.tasks.pointnav.gym_env:GraphNavEnv", max_episode_steps=30)
    if "langnav/ObjectNav-v0" not in gym.registry:
        gym.register(id="langnav/ObjectNav-v0", entry_point="langnav.tasks.objectnav.search.gym_env:ObjectNavEnv", max_episode_steps=OBJECTNAV_MAX_STEPS)
    if "langnav/FindObject-v0" not in gym.registry:
        gym.register(id="langnav/FindObject-v0", entry_point="langnav.tasks.find.gym_env:FindObjectEnv", max_episode_steps=60)
