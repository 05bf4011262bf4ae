"""Episode difficulty: easy / medium / hard by how winding the way to the target room is.

The measure is ``ratio = geodesic / straight-line distance`` from the start to the nearest target
viewpoint (:attr:`RoomNavEpisode.ratio`, >= 1: 1 when the target is in plain sight along the
graph, larger when the way turns through doors, halls and stairs). The thresholds are the
terciles of the ratio over the *training* episodes, ``easy_max = Q(1/3)`` and
``medium_max = Q(2/3)`` (numpy's linear quantiles), and every split is graded with the same
thresholds:

* ``easy``   ratio <= easy_max
* ``medium`` easy_max < ratio <= medium_max
* ``hard``   ratio > medium_max

So the training episodes fall into thirds (up to ties at a threshold), and a split of more winding
houses has more hard episodes. A run folder keeps the thresholds as ``difficulty.json``
(:meth:`Difficulty.save` / :meth:`Difficulty.load`) so evaluation grades as training did.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from langnav.errors import DataError, InvalidArgumentError
from langnav.io import read_json, write_json
from langnav.tasks.roomnav.data import RoomNavEpisode, distance_ratio

LEVELS: tuple[str, ...] = ("easy", "medium", "hard")
"""Difficulty names; a level code is a position in this tuple."""
MEASURE = "geodesic / straight-line distance from the start to the nearest target viewpoint"
"""What the thresholds bound (written into the JSON file so it explains itself)."""
FILE_NAME = "difficulty.json"
"""Name of the thresholds file in a run folder."""


@dataclass(frozen=True)
class Difficulty:
    """Tercile thresholds of the distance ratio (see the module docstring)."""

    easy_max: float
    medium_max: float
    episodes: int = 0
    """Training episodes the thresholds were estimated from."""

    def __post_init__(self) -> None:
        for name in ("easy_max", "medium_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InvalidArgumentError(f"difficulty: {name} must be a finite number, not {v!r}")
        if self.easy_max > self.medium_max:
            raise InvalidArgumentError(f"difficulty: easy_max {self.easy_max:g} > medium_max {self.medium_max:g}")

    @classmethod
    def fit(cls, episodes: Sequence[RoomNavEpisode]) -> Difficulty:
        """Terciles of the distance ratio over (training) episodes."""
        if not len(episodes):
            raise InvalidArgumentError("difficulty: no training episodes to estimate the terciles from")
        ratios = episode_ratios(episodes)
        q1, q2 = np.quantile(ratios, [1 / 3, 2 / 3])
        return cls(float(q1), float(q2), len(episodes))

    def codes(self, ratios: np.ndarray) -> np.ndarray:
        """Level code (0 easy, 1 medium, 2 hard) of each ratio."""
        r = np.asarray(ratios, dtype=np.float64)
        return (r > self.easy_max).astype(np.int64) + (r > self.medium_max).astype(np.int64)

    def grade(self, episodes: Sequence[RoomNavEpisode]) -> np.ndarray:
        """Level code of each episode."""
        return self.codes(episode_ratios(episodes))

    def levels(self, episodes: Sequence[RoomNavEpisode]) -> list[str]:
        """Level name of each episode."""
        return [LEVELS[int(c)] for c in self.grade(episodes)]

    # ----- files -----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-ready thresholds (with what they measure)."""
        return {"measure": MEASURE, "easy_max": self.easy_max, "medium_max": self.medium_max, "episodes": self.episodes}

    def save(self, path: str | PathLike[str]) -> Path:
        """Write the thresholds as JSON (atomically); returns the path."""
        return write_json(path, self.to_dict(), indent=1)

    @classmethod
    def load(cls, path: str | PathLike[str]) -> Difficulty:
        """Read thresholds written by :meth:`save`; a :class:`DataError` naming the file and the
        fault for anything else."""
        raw = read_json(path, "RoomNav difficulty thresholds", expect=dict)
        values = {}
        for key in ("easy_max", "medium_max"):
            v = raw.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DataError(f"{key!r} must be a finite number, got {v!r}", file=str(path))
            values[key] = float(v)
        episodes = raw.get("episodes", 0)
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 0:
            raise DataError(f"'episodes' must be a whole number >= 0, got {episodes!r}", file=str(path))
        if values["easy_max"] > values["medium_max"]:
            raise DataError(f"easy_max {values['easy_max']:g} > medium_max {values['medium_max']:g}", file=str(path))
        return cls(values["easy_max"], values["medium_max"], episodes)


def episode_ratios(episodes: Sequence[RoomNavEpisode]) -> np.ndarray:
    """Distance ratio of each episode, as an array."""
    geo = np.fromiter((e.geodesic_m for e in episodes), dtype=np.float64, count=len(episodes))
    euc = np.fromiter((e.euclidean_m for e in episodes), dtype=np.float64, count=len(episodes))
    return distance_ratio(geo, euc)
