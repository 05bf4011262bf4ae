"""Route step features for the speaker, computed by walking each route in the batched environment.

Step ``t`` of a route with ``n`` viewpoints (``t < n - 1`` moves, then one STOP step):

====================  ===========================================================================
0 .. D-1              feature of the view holding the next viewpoint (STOP: the view faced)
D .. D+5              the move's relative geometry (:data:`langnav.env.CANDIDATE_DIM`; STOP: zeros)
D+6 .. 2D+5           mean of the panorama where the agent stands
2D+6                  1 on the STOP step
====================  ===========================================================================

The speaker also attends over the panorama of every step (:func:`panorama_views`): each of the
36 views' feature with its direction relative to the agent (sin, cos of heading and elevation).
"""

from __future__ import annotations

import numpy as np

from langnav.env import CANDIDATE_DIM, BatchNavEnv, EnvConfig
from langnav.world import World
from langnav.world.geometry import VIEW_ELEVATIONS, VIEW_HEADINGS


def step_dim(feature_dim: int) -> int:
    """Size of one route step's feature for view features of size ``feature_dim``."""
    return 2 * feature_dim + CANDIDATE_DIM + 1


def view_dim(feature_dim: int) -> int:
    """Size of one panorama view for the speaker's view attention."""
    return feature_dim + 4


def panorama_views(features: np.ndarray, viewpoints: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """(B, T, 36, D + 4) views of every step: feature, sin / cos of the view's heading relative to
    the agent's and of its elevation; zeros where ``viewpoints`` is -1 (padding)."""
    vp = np.maximum(viewpoints, 0)
    out = np.empty((*viewpoints.shape, features.shape[1], features.shape[2] + 4), dtype=np.float32)
    out[..., :-4] = features[vp]
    rel = VIEW_HEADINGS[None, None, :] - headings[..., None]
    out[..., -4] = np.sin(rel)
    out[..., -3] = np.cos(rel)
    out[..., -2] = np.sin(VIEW_ELEVATIONS)
    out[..., -1] = np.cos(VIEW_ELEVATIONS)
    out[viewpoints < 0] = 0.0
    return out


def route_features(world: World, features: np.ndarray, paths: list[np.ndarray], headings: np.ndarray, *, batch: int = 512) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Step features of every route: (N, T, step_dim) float32 (0-padded), lengths (N,), and per
    step the viewpoint (N, T; -1 padding) and the agent's heading there (N, T) for
    :func:`panorama_views`.

    ``paths`` are global viewpoint indices (each consecutive pair adjacent), ``headings`` the start
    headings in radians.
    """
    d = features.shape[2]
    lengths = np.array([len(p) for p in paths], dtype=np.int64)  # moves + the STOP step
    width_all = int(lengths.max(initial=1))
    out = np.zeros((len(paths), width_all, step_dim(d)), dtype=np.float32)
    step_vp = np.full((len(paths), width_all), -1, dtype=np.int64)
    step_heading = np.zeros((len(paths), width_all), dtype=np.float32)
    from langnav.tasks.runner import follow, run_episodes

    env = BatchNavEnv(world, features, EnvConfig(action_space="panoramic"))
    for lo in range(0, len(paths), batch):
        chunk = paths[lo : lo + batch]
        width = int(lengths[lo : lo + batch].max())
        grid = np.full((len(chunk), width), -1, dtype=np.int64)
        for i, p in enumerate(chunk):
            grid[i, : len(p)] = p
        rows = np.arange(len(chunk))
        f_all, vp_all, head_all = out[lo : lo + batch], step_vp[lo : lo + batch], step_heading[lo : lo + batch]

        def gather(_, act, obs, env) -> None:
            t = int(env.steps.max())  # every live agent has taken t actions
            live = ~env.done
            moving = live & (act > 0)
            slot = np.maximum(act - 1, 0)
            pano = obs["panorama"]
            view = np.where(moving, obs["cand_view"][rows, slot], obs["view_index"])
            f = f_all[:, t]
            f[:, :d] = pano[rows, view]
            f[:, d : d + CANDIDATE_DIM] = np.where(moving[:, None], obs["cand_features"][rows, slot], 0.0)
            f[:, d + CANDIDATE_DIM : 2 * d + CANDIDATE_DIM] = pano.mean(axis=1)
            f[:, -1] = live & ~moving
            f[~live] = 0.0
            vp_all[:, t] = np.where(live, obs["viewpoint"], -1)
            head_all[:, t] = np.where(live, obs["heading"], 0.0)

        try:
            run_episodes(env, None, follow(grid), grid[:, 0], headings[lo : lo + batch], on_step=gather)
        except ValueError as err:  # name the route in the whole list, not in this chunk
            i, rest = str(err).removeprefix("route ").split(":", 1)
            raise ValueError(f"route {lo + int(i)}:{rest}") from None
    return out, lengths, step_vp, step_heading
