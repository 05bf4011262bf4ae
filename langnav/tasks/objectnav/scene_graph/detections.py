"""The detector's reports as object *nodes*: per viewpoint, the detections of its panorama with a box.

Scene-graph policies (:mod:`langnav.models.scene_graph`) reason over detected objects rather than
per-view category shares. A node is one (view, category) the detector reports: its category, its
view (heading and elevation), its square-root share (what :mod:`~langnav.tasks.objectnav.search.detector`
reports), its depth reading and an image box:

* a true detection — the union of the boxes of the category's instances visible in that view
  (:class:`~langnav.world.houses.perception.ViewBoxes`);
* a false positive of the noisy detector — a square box of the reported share, placed uniformly in
  the image (seeded by house, viewpoint and view), since the detector mistook *something* there.

Each viewpoint keeps its :data:`MAX_NODES` largest detections (sorted by share); a panorama of the
procedural houses holds 14.4 on average once capped, and about two thirds have more than 16. Boxes are normalised to [0, 1] by the image size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from langnav.world.geometry import NUM_HEADINGS, NUM_VIEWS
from langnav.world.houses.house import House
from langnav.world.houses.perception import IMAGE_H, IMAGE_W, ViewBoxes

MAX_NODES = 16
"""Detections kept per viewpoint (the largest)."""


@dataclass
class NodeTable:
    """Per-viewpoint detection nodes, padded to ``MAX_NODES`` (category −1 = padding)."""

    category: np.ndarray
    """(V, N) int64 category index (−1: no node)."""
    view: np.ndarray
    """(V, N) int64 view index 0..35 (heading + 12·elevation)."""
    share: np.ndarray
    """(V, N) float32 square-root image share the detector reports."""
    proximity: np.ndarray
    """(V, N) float32 ``1 / (1 + depth reading)``."""
    box: np.ndarray
    """(V, N, 4) float32 x0, y0, x1, y1 in [0, 1]."""

    @classmethod
    def empty(cls, num_viewpoints: int, n: int = MAX_NODES) -> NodeTable:
        """A table with no nodes."""
        return cls(
            np.full((num_viewpoints, n), -1, np.int64), np.zeros((num_viewpoints, n), np.int64), np.zeros((num_viewpoints, n), np.float32),
            np.zeros((num_viewpoints, n), np.float32), np.zeros((num_viewpoints, n, 4), np.float32),
        )

    @property
    def mask(self) -> np.ndarray:
        """(V, N) bool: a node is present."""
        return self.category >= 0


def union_boxes(house: House, boxes: ViewBoxes, categories: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """Keys ``(viewpoint·36 + view)·C + category`` (sorted) of every visible (view, category) and
    the union of its instances' boxes, (M, 4) in pixels."""
    C = len(categories)
    if not len(boxes.objects):
        return np.zeros(0, np.int64), np.zeros((0, 4), np.float32)
    cat = np.array([categories.get(o.category, -1) for o in house.objects], np.int64)[boxes.objects]
    ok = cat >= 0
    keys = (boxes.owners()[ok] * C + cat[ok]).astype(np.int64)
    b = boxes.boxes[ok]
    order = np.argsort(keys, kind="stable")
    keys, b = keys[order], b[order]
    uniq, start = np.unique(keys, return_index=True)
    lo = np.stack([np.minimum.reduceat(b[:, 0], start), np.minimum.reduceat(b[:, 1], start)], 1)
    hi = np.stack([np.maximum.reduceat(b[:, 2], start), np.maximum.reduceat(b[:, 3], start)], 1)
    return uniq, np.concatenate([lo, hi], 1).astype(np.float32)


def house_nodes(house: House, boxes: ViewBoxes, detections: np.ndarray, proximity: np.ndarray, categories: dict[str, int], *, seed: int = 0, n: int = MAX_NODES) -> NodeTable:
    """The node table of one house (local viewpoint order) from its (nv, 36, C) detections (square-
    root shares) and proximities; ``categories`` maps names to the channels of ``detections``."""
    nv, V, C = detections.shape
    out = NodeTable.empty(nv, n)
    vp, view, cat = np.nonzero(detections > 0)
    if not len(vp):
        return out
    share = detections[vp, view, cat]
    keys = (vp * V + view) * C + cat
    known, union = union_boxes(house, boxes, categories)
    pos = np.clip(np.searchsorted(known, keys), 0, max(len(known) - 1, 0))
    true = (known[pos] == keys) if len(known) else np.zeros(len(keys), bool)
    box = np.zeros((len(keys), 4), np.float32)
    box[true] = union[pos[true]]
    for i in np.flatnonzero(~true):  # false positives: a square of the reported share, placed at random
        rng = np.random.default_rng([seed, int(house.seed) % (2**63), int(vp[i]), int(view[i]), int(cat[i])])
        side = float(np.sqrt(share[i] ** 2 * IMAGE_W * IMAGE_H))
        w, h = min(side, IMAGE_W), min(side, IMAGE_H)
        x0, y0 = rng.uniform(0, IMAGE_W - w), rng.uniform(0, IMAGE_H - h)
        box[i] = (x0, y0, x0 + w, y0 + h)
    order = np.lexsort((-share, cat, view % NUM_HEADINGS, vp))  # one node per (heading sector, category): its largest view
    vp, view, cat, share, box = vp[order], view[order], cat[order], share[order], box[order]
    key = (vp * NUM_HEADINGS + view % NUM_HEADINGS) * C + cat
    first = np.r_[True, key[1:] != key[:-1]]
    vp, view, cat, share, box = vp[first], view[first], cat[first], share[first], box[first]
    order = np.lexsort((-share, vp))  # by viewpoint, largest first
    vp, view, cat, share, box = vp[order], view[order], cat[order], share[order], box[order]
    first = np.searchsorted(vp, vp, side="left")
    rank = np.arange(len(vp)) - first
    keep = rank < n
    r, k = vp[keep], rank[keep]
    out.category[r, k] = cat[keep]
    out.view[r, k] = view[keep]
    out.share[r, k] = share[keep]
    out.proximity[r, k] = proximity[r, view[keep], cat[keep]]
    out.box[r, k] = box[keep] / np.array([IMAGE_W, IMAGE_H, IMAGE_W, IMAGE_H], np.float32)
    return out


def stack_tables(parts: list[tuple[int, NodeTable]], num_viewpoints: int, n: int = MAX_NODES) -> NodeTable:
    """One world-order table from (first global viewpoint, house table) pairs (others empty)."""
    out = NodeTable.empty(num_viewpoints, n)
    for first, t in parts:
        rows = slice(first, first + len(t.category))
        out.category[rows], out.view[rows], out.share[rows], out.proximity[rows], out.box[rows] = t.category, t.view, t.share, t.proximity, t.box
    return out


__all__ = ["MAX_NODES", "NUM_VIEWS", "NodeTable", "house_nodes", "stack_tables", "union_boxes"]
