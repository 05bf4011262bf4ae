"""Route step features for the speaker, computed by walking each route in the batched environment.

Step ``t`` of a route with ``n`` viewpoints (``t < n - 1`` moves, then one STOP step):

====================  ===========================================================================
0 .. D-1              feature of the view holding the next viewpoint (STOP: the view faced)
D .. D+5              the move's relative geometry (:data:`langnav.env.CANDIDATE_DIM`; STOP: zeros)
D+6 .. 2D+5           mean of the panorama where the agent stands
2D+6                  1 on the STOP step
====================  ===========================================================================
"""

from __future__ import annotations

import numpy as np

from langnav.env import CANDIDATE_DIM, BatchNavEnv, EnvConfig
from langnav.world import World


def step_dim(feature_dim: int) -> int:
    """Size of one route step's feature for view features of size ``feature_dim``."""
    return 2 * feature_dim + CANDIDATE_DIM + 1


def route_features(world: World, features: np.ndarray, paths: list[np.ndarray], headings: np.ndarray, *, batch: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """Step features of every route: (N, T, step_dim) float32 (0-padded) and lengths (N,).

    ``paths`` are global viewpoint indices (each consecutive pair adjacent), ``headings`` the start
    headings in radians.
    """
    d = features.shape[2]
    lengths = np.array([len(p) for p in paths], dtype=np.int64)  # moves + the STOP step
    out = np.zeros((len(paths), int(lengths.max(initial=1)), step_dim(d)), dtype=np.float32)
    env = BatchNavEnv(world, features, EnvConfig(action_space="panoramic"))
    for lo in range(0, len(paths), batch):
        chunk = paths[lo : lo + batch]
        n = lengths[lo : lo + batch]
        width = int(n.max())
        grid = np.full((len(chunk), width), -1, dtype=np.int64)
        for i, p in enumerate(chunk):
            grid[i, : len(p)] = p
        obs = env.reset(grid[:, 0], headings[lo : lo + batch])
        rows = np.arange(len(chunk))
        for t in range(width):
            live = t < n
            nxt = grid[:, t + 1] if t + 1 < width else np.full(len(chunk), -1)
            moving = live & (nxt >= 0)
            slot = np.where(moving, world.candidate_slot(obs["viewpoint"], np.maximum(nxt, 0)), -1)
            if (moving & (slot < 0)).any():
                i = int(np.argmax(moving & (slot < 0)))
                raise ValueError(f"route {lo + i}: step {t} moves between non-adjacent viewpoints")
            pano = obs["panorama"]
            view = np.where(moving, obs["cand_view"][rows, np.maximum(slot, 0)], obs["view_index"])
            f = out[lo : lo + batch, t]
            f[:, :d] = pano[rows, view]
            f[:, d : d + CANDIDATE_DIM] = np.where(moving[:, None], obs["cand_features"][rows, np.maximum(slot, 0)], 0.0)
            f[:, d + CANDIDATE_DIM : 2 * d + CANDIDATE_DIM] = pano.mean(axis=1)
            f[:, -1] = live & ~moving
            f[~live] = 0.0
            obs, _, _ = env.step(np.where(moving, slot + 1, np.where(env.done, -1, 0)))
            if env.done.all():
                break
    return out, lengths
