"""Geometry-only view features, derived from the navigation graph alone (no images).

On real R2R without images this is all an agent can see: in which directions the building opens,
how far the next navigable viewpoint is, whether the way goes up or down stairs and how connected
the place it leads to is. For each of the 36 views (see :mod:`langnav.world.geometry`) the
features are, in order:

====  ==================================================================================
0-1   sin, cos of the view's heading
2     sin of the view's elevation
3     1 if a navigable neighbour lies in this view, else 0
4     distance (m) to the nearest navigable neighbour in this view (0 if none)
5     height change (m) to that neighbour (0 if none)
6     degree of that neighbour, divided by 10 (0 if none)
7     number of viewpoints ``visible`` in this view, divided by 10
8     distance (m) to the farthest visible viewpoint in this view, divided by 10
====  ==================================================================================

A direction belongs to the view whose centre is nearest in heading (30° bins) and elevation
(bins at -30°, 0°, +30°).
"""

from __future__ import annotations

import numpy as np

from langnav.features.base import FeatureStore
from langnav.world import Scan, World
from langnav.world.geometry import NUM_VIEWS, VIEW_ELEVATIONS, VIEW_HEADINGS, elevation_of, heading_of, view_index

GEOMETRY_DIM = 9
"""Size of one view's geometry-only feature vector."""


class GeometryFeatures(FeatureStore):
    """Geometry-only features computed from each scan's graph (see the module docstring)."""

    name = "geometry"

    @property
    def dim(self) -> int:
        """Feature size of one view."""
        return GEOMETRY_DIM

    def table(self, world: World) -> np.ndarray:
        """Features of every viewpoint of ``world``, shape (V, 36, 9)."""
        return np.concatenate([scan_geometry_features(s) for s in world.scans]).astype(np.float32)


def scan_geometry_features(scan: Scan) -> np.ndarray:
    """Geometry-only features of one scan's viewpoints, shape (n, 36, 9) float32."""
    n = scan.num_viewpoints
    feats = np.zeros((n, NUM_VIEWS, GEOMETRY_DIM), dtype=np.float32)
    feats[:, :, 0] = np.sin(VIEW_HEADINGS)
    feats[:, :, 1] = np.cos(VIEW_HEADINGS)
    feats[:, :, 2] = np.sin(VIEW_ELEVATIONS)
    pos = scan.positions

    # Navigable neighbours: keep the nearest one per (viewpoint, view).
    e = scan.edges.astype(np.int64)
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    if len(src):
        delta = pos[dst] - pos[src]
        dist = np.linalg.norm(delta, axis=1)
        view = view_index(heading_of(delta), elevation_of(delta))
        order = np.lexsort((dist, view, src))  # nearest first within each (src, view)
        src, dst, delta, dist, view = src[order], dst[order], delta[order], dist[order], view[order]
        first = np.ones(len(src), dtype=bool)
        first[1:] = (src[1:] != src[:-1]) | (view[1:] != view[:-1])
        s, d, v = src[first], dst[first], view[first]
        feats[s, v, 3] = 1.0
        feats[s, v, 4] = dist[first]
        feats[s, v, 5] = delta[first, 2]
        feats[s, v, 6] = scan.degree[d] / 10.0

    # Visible viewpoints: how many, and how far the view reaches.
    if len(scan.visible):
        vs, vd = scan.visible[:, 0].astype(np.int64), scan.visible[:, 1].astype(np.int64)
        delta = pos[vd] - pos[vs]
        view = view_index(heading_of(delta), elevation_of(delta))
        flat = vs * NUM_VIEWS + view
        count = np.bincount(flat, minlength=n * NUM_VIEWS).reshape(n, NUM_VIEWS)
        far = np.zeros(n * NUM_VIEWS)
        np.maximum.at(far, flat, np.linalg.norm(delta, axis=1))
        feats[:, :, 7] = count / 10.0
        feats[:, :, 8] = far.reshape(n, NUM_VIEWS) / 10.0
    return feats
