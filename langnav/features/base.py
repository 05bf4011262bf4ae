"""The one feature-store interface: 36-view features for every viewpoint of a world.

A store turns a :class:`~langnav.world.World` into a dense float32 table of shape
``(world.num_viewpoints, 36, dim)`` aligned with the world's global viewpoint index, so the
environment gathers a whole batch's panoramas with one fancy index.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Literal

import numpy as np

from langnav.world import World


MissingPolicy = Literal["error", "zeros"]
"""What a file store does with a world viewpoint it has no features for: ``error`` (a
:class:`~langnav.errors.DataError` naming the first and how many), or ``zeros`` (zero features
there: images of some viewpoints only, e.g. the 36 real views of one viewpoint; the store's
``covered`` says how many it had)."""


class FeatureStore(ABC):
    """Source of per-viewpoint 36-view features."""

    name: str = "features"
    """Short name used in logs and reports (e.g. ``"geometry"``)."""

    @property
    @abstractmethod
    def dim(self) -> int:
        """Feature size D of one view."""

    @abstractmethod
    def table(self, world: World) -> np.ndarray:
        """Features of every viewpoint of ``world``: float32 array (num_viewpoints, 36, dim).

        The file stores take ``missing`` (:data:`MissingPolicy`, default ``error``) too. Raises :class:`~langnav.errors.DataError` naming the scan and viewpoint when the store has
        no features for a viewpoint of the world, or features of the wrong shape.
        """
