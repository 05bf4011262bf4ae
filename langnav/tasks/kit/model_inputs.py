"""The navigator's inputs from a batched env observation: panorama, view angles, candidates, mask
(the R2R follower's and the RoomNav navigator's)."""

from __future__ import annotations

import numpy as np
import torch

from langnav.world.geometry import VIEW_ELEVATIONS, VIEW_HEADINGS


def follower_inputs(
    obs: dict[str, np.ndarray], *, visited: bool = True, drop: np.ndarray | None = None, adjacent: bool = False, beyond: bool = False
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Model inputs from an observation: panorama, relative view angles, candidates, action mask.

    Each candidate is its view's feature, its relative geometry and (``visited``) the flag
    "already stood there in this episode"; on a graph map (``cand_view_features`` in ``obs``) the
    view is the one it was seen in, and ``adjacent`` adds the flag "a neighbour of the current
    viewpoint", and ``beyond`` what lies beyond each candidate (``cand_beyond``: the known graph's
    and / or the seen viewpoints'). ``drop`` (B, 1, D) scales the view features (environmental dropout)."""
    pano = obs["panorama"]
    if drop is not None:
        pano = pano * drop
    rel_h = VIEW_HEADINGS[None, :] - obs["heading"][:, None]
    rel_e = VIEW_ELEVATIONS[None, :] - obs["elevation"][:, None]
    angles = np.stack([np.sin(rel_h), np.cos(rel_h), np.sin(rel_e), np.cos(rel_e)], axis=-1).astype(np.float32)
    if "cand_view_features" in obs:
        cand_feat = obs["cand_view_features"] if drop is None else obs["cand_view_features"] * drop
    else:
        view = np.maximum(obs["cand_view"], 0)
        cand_feat = np.take_along_axis(pano, view[:, :, None], axis=1)
    parts = [cand_feat, obs["cand_features"]]
    if visited:
        parts.append(obs["cand_visited"][:, :, None].astype(np.float32))
    if adjacent:
        parts.append(obs["cand_adjacent"][:, :, None].astype(np.float32))
    if beyond:
        parts.append(obs["cand_beyond"])
    cand = np.concatenate(parts, axis=-1)
    return torch.from_numpy(pano), torch.from_numpy(angles), torch.from_numpy(cand), torch.from_numpy(obs["action_mask"])
