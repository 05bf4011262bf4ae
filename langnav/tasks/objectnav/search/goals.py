"""Per-goal lookup tables of object search, for the houses' own objects and for inserted ones.

An agent's goal is a *slot*. Slots ``0 .. C-1`` are the goal categories of the house set: their
tables are indexed by (global viewpoint, category). Slots from ``C`` on are inserted goals (THDA,
:mod:`langnav.tasks.objectnav.search.thda`): one category inserted into one layout of one house, with its
own rows of per-viewpoint tables, so a batch may mix both kinds and every lookup stays one
vectorised gather.

Per (viewpoint, view): the detector's square-root share of the goal (``share``) and the proximity
``1 / (1 + distance)`` of its nearest detection (0: nothing detected). Per viewpoint: whether it is
a success viewpoint, the geodesic distance to the nearest success viewpoint (DTS) and that
viewpoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class InsertedGoals:
    """Tables of inserted goals, stacked: slot ``k`` owns rows ``base[k] .. base[k] + n_k``, one per
    viewpoint of its house, whose first global viewpoint is ``first[k]``."""

    base: np.ndarray
    """(S,) first row of each inserted slot."""
    first: np.ndarray
    """(S,) first global viewpoint of each slot's house."""
    category: np.ndarray
    """(S,) index of each slot's category in the goal vocabulary."""
    share: np.ndarray
    """(R, 36) square-root share of the goal per view."""
    proximity: np.ndarray
    """(R, 36) ``1 / (1 + distance)`` of the nearest detection per view (0: none)."""
    success: np.ndarray
    """(R,) bool: a success viewpoint."""
    dts: np.ndarray
    """(R,) geodesic distance to the nearest success viewpoint (m)."""
    near: np.ndarray
    """(R,) that success viewpoint (global index)."""

    @classmethod
    def empty(cls) -> InsertedGoals:
        """No inserted goals."""
        z = np.zeros(0, np.int64)
        return cls(z, z, z, np.zeros((0, 36), np.float32), np.zeros((0, 36), np.float32), np.zeros(0, bool), np.zeros(0), z)

    @classmethod
    def stack(cls, parts: list[dict[str, np.ndarray]]) -> InsertedGoals:
        """Stack per-slot dicts (keys ``first, category, share, proximity, success, dts, near``)."""
        if not parts:
            return cls.empty()
        sizes = np.array([len(p["success"]) for p in parts], np.int64)
        return cls(
            base=np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64),
            first=np.array([p["first"] for p in parts], np.int64),
            category=np.array([p["category"] for p in parts], np.int64),
            share=np.concatenate([p["share"] for p in parts]).astype(np.float32),
            proximity=np.concatenate([p["proximity"] for p in parts]).astype(np.float32),
            success=np.concatenate([p["success"] for p in parts]).astype(bool),
            dts=np.concatenate([p["dts"] for p in parts]).astype(np.float64),
            near=np.concatenate([p["near"] for p in parts]).astype(np.int64),
        )

    def __len__(self) -> int:
        return len(self.base)


class GoalTables:
    """Lookups by (viewpoint, slot) over the house set's categories and the inserted goals.

    Args:
        share, proximity: (V, 36, C) per view and category; success: (V, C) bool; dts: (V, C);
            near: (V, C) the nearest success viewpoint (-1 where none).
        inserted: the inserted goals (slots ``C ..``).
    """

    def __init__(self, share: np.ndarray, proximity: np.ndarray, success: np.ndarray, dts: np.ndarray, near: np.ndarray, inserted: InsertedGoals | None = None) -> None:
        self.share, self.proximity, self.success, self.dts, self.near = share, proximity, success, dts, near
        self.num_categories = share.shape[2]
        self.inserted = inserted if inserted is not None else InsertedGoals.empty()

    @property
    def num_slots(self) -> int:
        """Category slots plus inserted ones."""
        return self.num_categories + len(self.inserted)

    def category(self, slots: np.ndarray) -> np.ndarray:
        """Index in the goal vocabulary of each slot's category (categories first, then the
        inserted vocabulary)."""
        slots = np.asarray(slots)
        ins = slots >= self.num_categories
        if not ins.any():
            return slots
        return np.where(ins, self.inserted.category[np.where(ins, slots - self.num_categories, 0)], slots)

    def _split(self, viewpoints: np.ndarray, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inserted mask, category index clipped, inserted row clipped) per agent."""
        C = self.num_categories
        ins = slots >= C
        cat = np.where(ins, 0, slots)
        if not ins.any():
            return ins, cat, np.zeros_like(slots)
        k = np.where(ins, slots - C, 0)
        row = np.where(ins, self.inserted.base[k] + viewpoints - self.inserted.first[k], 0)
        return ins, cat, row

    def _views(self, static: np.ndarray, inserted: np.ndarray, viewpoints: np.ndarray, slots: np.ndarray, views: np.ndarray | None) -> np.ndarray:
        ins, cat, row = self._split(viewpoints, slots)
        if views is None:
            out = static[viewpoints, :, cat]
            return np.where(ins[:, None], inserted[row], out) if ins.any() else out
        out = static[viewpoints[:, None], views, cat[:, None]]
        return np.where(ins[:, None], inserted[row[:, None], views], out) if ins.any() else out

    def goal_share(self, viewpoints: np.ndarray, slots: np.ndarray, views: np.ndarray | None = None) -> np.ndarray:
        """Detected square-root share of each agent's goal: (B, 36), or (B, K) at ``views``."""
        return self._views(self.share, self.inserted.share, viewpoints, slots, views)

    def goal_proximity(self, viewpoints: np.ndarray, slots: np.ndarray, views: np.ndarray | None = None) -> np.ndarray:
        """Proximity of each agent's nearest goal detection: (B, 36), or (B, K) at ``views``."""
        return self._views(self.proximity, self.inserted.proximity, viewpoints, slots, views)

    def _point(self, static: np.ndarray, inserted: np.ndarray, viewpoints: np.ndarray, slots: np.ndarray) -> np.ndarray:
        ins, cat, row = self._split(viewpoints, slots)
        out = static[viewpoints, cat]
        return np.where(ins, inserted[row], out) if ins.any() else out

    def is_success(self, viewpoints: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """(B,) bool: each agent's viewpoint is a success viewpoint of its goal."""
        return self._point(self.success, self.inserted.success, viewpoints, slots)

    def distance(self, viewpoints: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """(B,) geodesic distance to the nearest success viewpoint of each agent's goal (DTS)."""
        return self._point(self.dts, self.inserted.dts, viewpoints, slots)

    def nearest(self, viewpoints: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """(B,) the success viewpoint of each agent's goal nearest its viewpoint."""
        return self._point(self.near, self.inserted.near, viewpoints, slots)
