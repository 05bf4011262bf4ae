"""Simulated-perception features of the procedural houses, behind the feature-store interface.

The features of a house are computed by :func:`langnav.world.houses.perception.perception_features`
(see that module for their layout) the first time a world asks for it, then kept, so a second
:meth:`ProceduralFeatures.table` call only concatenates. The visible-object boxes computed on the
way are kept too (:meth:`ProceduralFeatures.boxes`) for tasks such as referring expressions.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from langnav.errors import DataError
from langnav.features.base import FeatureStore
from langnav.world import Scan, World
from langnav.world.houses.house import House, shared_priors
from langnav.world.houses.perception import PERCEPTION_DIM, ViewBoxes, perception_features, raw_features, view_boxes
from langnav.world.houses.priors import Priors


class ProceduralFeatures(FeatureStore):
    """Perception features of procedural houses, matched to a world's scans by name."""

    name = "procedural"

    def __init__(self, houses: Iterable[House], priors: Priors | None = None, *, room_types: bool | None = None, keep_raw: bool = False) -> None:
        self._houses: dict[str, House] = {}
        for h in houses:
            if h.name in self._houses:
                raise ValueError(f"two houses are called {h.name!r}")
            self._houses[h.name] = h
        self._priors = priors or shared_priors(self._houses.values())
        self.room_types = room_types
        """Whether the features hold the image fraction of each room type (see
        :func:`perception_features`; ``False``: surfaces, depth and objects only; ``None``: as the
        prior table says, which is yes without styles and no with them)."""
        self.keep_raw = keep_raw
        """Keep each house's raw vectors once computed (for :meth:`raw` / :meth:`room_fractions`
        after :meth:`table`); off, they are dropped once projected, which saves their memory."""
        self._features: dict[str, np.ndarray] = {}
        self._raw: dict[str, np.ndarray] = {}
        self._boxes: dict[str, ViewBoxes] = {}

    @property
    def dim(self) -> int:
        """Feature size of one view."""
        return PERCEPTION_DIM

    @property
    def house_names(self) -> list[str]:
        """Names of the houses this store knows."""
        return list(self._houses)

    def _house(self, name: str) -> House:
        try:
            return self._houses[name]
        except KeyError:
            raise DataError(
                f"no procedural house for scan {name!r} (the store has {len(self._houses)} houses)", record=name
            ) from None

    def boxes(self, name: str) -> ViewBoxes:
        """Visible-object boxes of every view of house ``name`` (computed once)."""
        if name not in self._boxes:
            self._boxes[name] = view_boxes(self._house(name), self._priors)
        return self._boxes[name]

    def features(self, name: str) -> np.ndarray:
        """Features (n, 36, dim) float32 of house ``name`` in its local viewpoint order (computed once)."""
        if name not in self._features:
            feats = perception_features(self._house(name), priors=self._priors, room_types=self.room_types, raw=self.raw(name))
            feats.setflags(write=False)
            self._features[name] = feats
        return self._features[name]

    def raw(self, name: str) -> np.ndarray:
        """Readable, noise-free per-view vectors of house ``name`` (:func:`raw_features`; kept
        with ``keep_raw``, otherwise computed on each call)."""
        if name in self._raw:
            return self._raw[name]
        raw = raw_features(self._house(name), self.boxes(name), self._priors)
        raw.setflags(write=False)
        if self.keep_raw:
            self._raw[name] = raw
        return raw

    def room_fractions(self, world: World) -> np.ndarray:
        """(V, 36, T) image fraction of each room type in every view of ``world`` (the ground
        truth that room recognition learns from), in the world's viewpoint order."""
        T = len(self._priors.room_types)
        return np.concatenate([self._order(s, self.raw(s.name)[..., :T]) for s in world.scans]).astype(np.float32, copy=False)

    def _aligned(self, scan: Scan) -> np.ndarray:
        """The house features reordered to the scan's viewpoint order."""
        return self._order(scan, self.features(scan.name))

    def _order(self, scan: Scan, per_house: np.ndarray) -> np.ndarray:
        """Rows of ``per_house`` (the house's local viewpoint order) in the scan's viewpoint order."""
        ids = self._house(scan.name).scan.viewpoints
        if len(ids) == len(scan.viewpoints) and np.array_equal(ids, scan.viewpoints):
            return per_house
        local = {str(v): i for i, v in enumerate(ids)}
        order = np.empty(scan.num_viewpoints, dtype=np.int64)
        for k, vp in enumerate(scan.viewpoints):
            if str(vp) not in local:
                raise DataError(f"viewpoint {vp} is not in procedural house {scan.name!r}", record=f"{scan.name}/{vp}")
            order[k] = local[str(vp)]
        return per_house[order]

    def table(self, world: World) -> np.ndarray:
        """Features of every viewpoint of ``world``, shape (V, 36, dim) float32."""
        return np.concatenate([self._aligned(s) for s in world.scans]).astype(np.float32, copy=False)
