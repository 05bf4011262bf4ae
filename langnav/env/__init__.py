"""Environments over the navigation-graph world (never imports models or training)."""

from langnav.env.batch import CANDIDATE_DIM, IGNORE, STOP, BatchNavEnv, EnvConfig, LowLevelAction
from langnav.env.graph_map import GraphMapEnv

__all__ = ["CANDIDATE_DIM", "IGNORE", "STOP", "BatchNavEnv", "EnvConfig", "GraphMapEnv", "LowLevelAction"]
