"""One building as a navigation graph of viewpoints, with its precomputed dense arrays.

A :class:`Scan` is the same object whether it was read from Matterport connectivity JSON or made
by a generator: viewpoint ids, positions, navigable edges and which viewpoints see which. Every
array an agent or a metric needs in a hot loop (all-pairs distances, next hops, padded neighbour
tables with relative headings) is computed once by :func:`precompute` and then only gathered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import networkx as nx
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from langnav.errors import DataError
from langnav.world.geometry import elevation_of, heading_of

ARRAY_FIELDS = (
    "distances",
    "hops",
    "next_hop",
    "neighbours",
    "nbr_heading",
    "nbr_elevation",
    "nbr_distance",
    "degree",
)
"""Names of the precomputed arrays, in the order they are cached."""


@dataclass(eq=False)
class Scan:
    """A building's viewpoint graph (see the module docstring).

    Attributes:
        name: scan id, e.g. ``"17DRP5sb8fy"``.
        viewpoints: viewpoint ids, shape (n,); local index i is position in this array.
        positions: camera positions in metres, shape (n, 3), z up.
        heights: camera height above the floor in metres, shape (n,).
        edges: undirected navigable edges as local index pairs with u < v, shape (m, 2).
        visible: directed "i sees j" pairs, shape (p, 2) (from the connectivity ``visible`` field).
        arrays: the precomputed arrays named in :data:`ARRAY_FIELDS` (see :func:`precompute`).
    """

    name: str
    viewpoints: np.ndarray
    positions: np.ndarray
    heights: np.ndarray
    edges: np.ndarray
    visible: np.ndarray
    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.arrays:
            self.arrays = precompute(self.positions, self.edges)

    @property
    def num_viewpoints(self) -> int:
        """Number of viewpoints."""
        return int(len(self.viewpoints))

    @property
    def distances(self) -> np.ndarray:
        """All-pairs shortest-path distances in metres, (n, n) float32; inf if unreachable."""
        return self.arrays["distances"]

    @property
    def hops(self) -> np.ndarray:
        """Edges on the shortest (by distance) path, (n, n) int16; -1 if unreachable."""
        return self.arrays["hops"]

    @property
    def next_hop(self) -> np.ndarray:
        """``next_hop[i, j]``: the neighbour of i on a shortest path to j (i if i == j; -1 if none)."""
        return self.arrays["next_hop"]

    @property
    def neighbours(self) -> np.ndarray:
        """Navigable neighbours of each viewpoint sorted by heading, (n, k) int32 padded with -1."""
        return self.arrays["neighbours"]

    @property
    def degree(self) -> np.ndarray:
        """Number of navigable neighbours, (n,) int32."""
        return self.arrays["degree"]

    @cached_property
    def index(self) -> dict[str, int]:
        """Map from viewpoint id to local index."""
        return {str(v): i for i, v in enumerate(self.viewpoints)}

    def local_index(self, viewpoint: str, *, file: str | None = None, record: str | None = None) -> int:
        """Local index of ``viewpoint``; a :class:`DataError` naming the scan if it is unknown."""
        try:
            return self.index[viewpoint]
        except (KeyError, TypeError):
            raise DataError(
                f"unknown viewpoint {viewpoint!r} in scan {self.name}", file=file, record=record
            ) from None

    def graph(self) -> nx.Graph:
        """The navigation graph as networkx (nodes are viewpoint ids, edge weight in metres)."""
        g = nx.Graph()
        for i, vp in enumerate(self.viewpoints):
            g.add_node(str(vp), position=self.positions[i])
        for u, v in self.edges:
            w = float(np.linalg.norm(self.positions[u] - self.positions[v]))
            g.add_edge(str(self.viewpoints[u]), str(self.viewpoints[v]), weight=w)
        return g


def precompute(positions: np.ndarray, edges: np.ndarray) -> dict[str, np.ndarray]:
    """Dense per-scan arrays from positions (n, 3) and undirected edges (m, 2).

    Distances are Dijkstra over Euclidean edge lengths. Because the graph is undirected, the first
    step of a shortest path i -> j is the predecessor of i on the path j -> i, so one predecessor
    matrix gives the whole next-hop table.
    """
    n = len(positions)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    u, v = edges[:, 0], edges[:, 1]
    length = np.linalg.norm(positions[u] - positions[v], axis=1)
    # Zero-length edges would vanish from a sparse matrix; keep them with a tiny weight.
    length = np.maximum(length, 1e-6)
    adj = csr_matrix(
        (np.concatenate([length, length]), (np.concatenate([u, v]), np.concatenate([v, u]))),
        shape=(n, n),
    )
    dist, pred = shortest_path(adj, method="D", directed=False, return_predecessors=True)
    next_hop = pred.T.astype(np.int32)
    next_hop[next_hop < 0] = -1
    np.fill_diagonal(next_hop, np.arange(n, dtype=np.int32))
    hops = _hop_counts(pred)

    degree = np.bincount(np.concatenate([u, v]), minlength=n).astype(np.int32)
    k = int(degree.max()) if n else 0
    src = np.concatenate([u, v])
    dst = np.concatenate([v, u])
    delta = positions[dst] - positions[src]
    head = heading_of(delta)
    order = np.lexsort((head, src))  # by source, then by heading
    src, dst, delta, head = src[order], dst[order], delta[order], head[order]
    starts = np.concatenate([[0], np.cumsum(degree)[:-1]])
    slot = np.arange(len(src)) - starts[src]
    neighbours = np.full((n, k), -1, dtype=np.int32)
    nbr_heading = np.zeros((n, k), dtype=np.float32)
    nbr_elevation = np.zeros((n, k), dtype=np.float32)
    nbr_distance = np.zeros((n, k), dtype=np.float32)
    neighbours[src, slot] = dst
    nbr_heading[src, slot] = head
    nbr_elevation[src, slot] = elevation_of(delta)
    nbr_distance[src, slot] = np.linalg.norm(delta, axis=1)
    return {
        "distances": dist.astype(np.float32),
        "hops": hops,
        "next_hop": next_hop,
        "neighbours": neighbours,
        "nbr_heading": nbr_heading,
        "nbr_elevation": nbr_elevation,
        "nbr_distance": nbr_distance,
        "degree": degree,
    }


def _hop_counts(pred: np.ndarray) -> np.ndarray:
    """Number of edges on each shortest path, from a predecessor matrix (vectorised over pairs)."""
    n = pred.shape[0]
    hops = np.full((n, n), -1, dtype=np.int16)
    np.fill_diagonal(hops, 0)
    rows = np.arange(n)[:, None].repeat(n, 1)
    cur = np.arange(n)[None, :].repeat(n, 0)
    reach = pred >= 0
    count = np.zeros((n, n), dtype=np.int16)
    active = reach.copy()
    while active.any():
        count[active] += 1
        cur = np.where(active, pred[rows, np.maximum(cur, 0)], cur)
        active &= cur != rows
        active &= cur >= 0
    hops[reach] = count[reach]
    return hops
