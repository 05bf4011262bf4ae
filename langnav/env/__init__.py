"""Environments over the navigation-graph world (never imports models or training)."""

from langnav.env.batch import CANDIDATE_DIM, IGNORE, STOP, BatchNavEnv, EnvConfig, LowLevelAction

__all__ = ["CANDIDATE_DIM", "IGNORE", "STOP", "BatchNavEnv", "EnvConfig", "LowLevelAction"]
