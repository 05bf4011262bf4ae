"""A set of scans behind one global viewpoint index, so a batch can span many buildings.

Global viewpoint index ``g = offset[s] + i`` for local index i of scan s. Per-viewpoint tables
(positions, padded neighbours with their relative geometry) are concatenated; per-pair tables
(distances, next hops, hop counts) are stored flat, one dense block per scan, and gathered with
``block_start[s] + i * n[s] + j``. Every lookup below takes arrays and does no Python loop.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from langnav.errors import DataError
from langnav.world.scan import Scan


class World:
    """Scans concatenated into global arrays (see the module docstring)."""

    def __init__(self, scans: Sequence[Scan]) -> None:
        if not scans:
            raise ValueError("a World needs at least one scan")
        self.scans: list[Scan] = list(scans)
        self.scan_names: list[str] = [s.name for s in self.scans]
        self._scan_index = {name: k for k, name in enumerate(self.scan_names)}
        if len(self._scan_index) != len(self.scans):
            raise ValueError("duplicate scan names in World")
        sizes = np.array([s.num_viewpoints for s in self.scans], dtype=np.int64)
        self.sizes = sizes
        self.offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self.block_starts = np.concatenate([[0], np.cumsum(sizes**2)[:-1]]).astype(np.int64)
        self.num_viewpoints = int(sizes.sum())
        self.max_degree = max(int(s.degree.max()) if s.num_viewpoints else 0 for s in self.scans)
        self.scan_of = np.repeat(np.arange(len(self.scans)), sizes)
        self.local_of = np.arange(self.num_viewpoints) - self.offsets[self.scan_of]
        self.positions = np.concatenate([s.positions for s in self.scans]).astype(np.float64)
        self.degree = np.concatenate([s.degree for s in self.scans]).astype(np.int64)

        k = self.max_degree
        self.neighbours = np.full((self.num_viewpoints, k), -1, dtype=np.int64)
        self.nbr_heading = np.zeros((self.num_viewpoints, k), dtype=np.float32)
        self.nbr_elevation = np.zeros((self.num_viewpoints, k), dtype=np.float32)
        self.nbr_distance = np.zeros((self.num_viewpoints, k), dtype=np.float32)
        for s, scan in enumerate(self.scans):
            rows = slice(self.offsets[s], self.offsets[s] + scan.num_viewpoints)
            kk = scan.neighbours.shape[1]
            nb = scan.neighbours.astype(np.int64)
            self.neighbours[rows, :kk] = np.where(nb >= 0, nb + self.offsets[s], -1)
            self.nbr_heading[rows, :kk] = scan.arrays["nbr_heading"]
            self.nbr_elevation[rows, :kk] = scan.arrays["nbr_elevation"]
            self.nbr_distance[rows, :kk] = scan.arrays["nbr_distance"]
        self.nbr_mask = self.neighbours >= 0
        self._distances = np.concatenate([s.distances.ravel() for s in self.scans])
        self._next_hop = np.concatenate(
            [np.where(s.next_hop >= 0, s.next_hop + self.offsets[k], -1).ravel() for k, s in enumerate(self.scans)]
        ).astype(np.int64)
        self._hops = np.concatenate([s.hops.ravel() for s in self.scans])
        self._vp_index: dict[tuple[str, str], int] | None = None

    # ----- names <-> indices -------------------------------------------------------------
    def scan(self, name: str) -> Scan:
        """The scan called ``name`` (a :class:`DataError` if unknown)."""
        return self.scans[self.scan_index(name)]

    def scan_index(self, name: str, *, file: str | None = None, record: str | None = None) -> int:
        """Index of scan ``name``; a :class:`DataError` naming it if this world lacks it."""
        try:
            return self._scan_index[name]
        except (KeyError, TypeError):
            raise DataError(f"unknown scan {name!r} (not among the {len(self.scans)} loaded scans)", file=file, record=record) from None

    def global_index(self, scan: str, viewpoint: str, *, file: str | None = None, record: str | None = None) -> int:
        """Global index of a viewpoint of a scan, with an error naming both if unknown."""
        s = self.scan_index(scan, file=file, record=record)
        return int(self.offsets[s] + self.scans[s].local_index(viewpoint, file=file, record=record))

    def viewpoint_id(self, g: int) -> str:
        """Viewpoint id of global index ``g``."""
        s = int(self.scan_of[g])
        return str(self.scans[s].viewpoints[g - self.offsets[s]])

    def viewpoint_ids(self, g: np.ndarray) -> list[str]:
        """Viewpoint ids of an array of global indices."""
        return [self.viewpoint_id(int(x)) for x in np.asarray(g).ravel()]

    def scan_name_of(self, g: int) -> str:
        """Name of the scan holding global index ``g``."""
        return self.scan_names[int(self.scan_of[g])]

    # ----- vectorised pair lookups -------------------------------------------------------
    def _pair(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        s = self.scan_of[a]
        if np.any(s != self.scan_of[b]):
            raise ValueError("pair lookups need both viewpoints in the same scan")
        return self.block_starts[s] + self.local_of[a] * self.sizes[s] + self.local_of[b]

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Shortest-path distance in metres between global viewpoints (inf if unreachable)."""
        return self._distances[self._pair(a, b)]

    def distance_rows(self, viewpoints: np.ndarray) -> np.ndarray:
        """Shortest-path distances (m) from each global viewpoint to every viewpoint of its scan,
        (N, largest scan) float32 indexed by scan-local viewpoint; inf past the scan's end."""
        g = np.asarray(viewpoints, dtype=np.int64).ravel()
        s = self.scan_of[g]
        col = np.arange(int(self.sizes.max()))
        inside = col < self.sizes[s, None]
        flat = self.block_starts[s, None] + self.local_of[g, None] * self.sizes[s, None] + col
        return np.where(inside, self._distances[np.where(inside, flat, 0)], np.inf).astype(np.float32)

    @property
    def max_distance(self) -> float:
        """The longest finite shortest-path distance between two viewpoints of one scan (m)."""
        finite = self._distances[np.isfinite(self._distances)]
        return float(finite.max()) if finite.size else 0.0

    def next_hop(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Global index of the neighbour of ``a`` on a shortest path to ``b`` (a if a == b)."""
        return self._next_hop[self._pair(a, b)]

    def hops(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Number of edges on the shortest path from ``a`` to ``b`` (-1 if unreachable)."""
        return self._hops[self._pair(a, b)]

    def adjacent(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each pair of global viewpoints is joined by a navigable edge."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        return (self.neighbours[a] == b[..., None]).any(axis=-1)

    def first_jump(self, path: np.ndarray, *, allow_repeats: bool = False) -> int | None:
        """Index k of the first move path[k] → path[k+1] that is not a navigable edge, or None.

        With ``allow_repeats`` staying on a viewpoint (turning in place) is not a move.
        """
        path = np.asarray(path, dtype=np.int64)
        if len(path) < 2:
            return None
        bad = ~self.adjacent(path[:-1], path[1:])
        if allow_repeats:
            bad &= path[1:] != path[:-1]
        return int(np.argmax(bad)) if bad.any() else None

    def candidate_slot(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Slot of neighbour ``b`` in ``a``'s neighbour table (-1 when not adjacent)."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        hit = self.neighbours[a] == b[..., None]
        return np.where(hit.any(axis=-1), hit.argmax(axis=-1), -1)

    def __repr__(self) -> str:
        return f"World({len(self.scans)} scans, {self.num_viewpoints} viewpoints, max degree {self.max_degree})"
