"""What lies beyond a candidate among the viewpoints the agent can see from where it stands.

The pre-explored features of :mod:`langnav.env.known_graph` read the whole navigation graph. An
agent that knows only what it has seen still sees, from its standpoint ``s``, the viewpoints the
connectivity data marks ``visible`` from ``s`` (line of sight): an agent with images would see
those places in its panorama. Without the graph it cannot know paths, so "beyond" is judged by
straight lines. The *seen-beyond set* of a candidate ``c`` is every viewpoint ``j`` visible from
``s``, other than ``c``, that lies behind ``c``:

    e(s, c) + e(c, j) <= e(s, j) + :data:`SLACK_M`,   e = straight-line distance (m),

an ellipse around the ray from ``s`` through ``c`` (for a neighbour 2 m away and ``j`` 6 m away,
within about 34° of that ray). Its features have the layout of
:data:`~langnav.env.known_graph.BEYOND_DIM`, with straight-line distances, except feature 1, which
is the share of the viewpoints visible from ``s`` (the agent does not know the building's size):

====  ===========================================================================
0     log(1 + size of the seen-beyond set)
1     size of the set / viewpoints visible from ``s``
2     largest e(s, j) over the set, / 10 (m; 0 when empty)
3     log(1 + viewpoints of the set within :data:`~langnav.env.known_graph.NEAR_M` of ``s``)
4     mean e(s, j) over the set, / 10 (m; 0 when empty)
====  ===========================================================================

Everything here is seen from the current viewpoint, so an agent that reads these features is
still an agent that knows only what it has seen (a single-run result).
"""

from __future__ import annotations

import numpy as np

from langnav.env.known_graph import PairTable, fill_beyond
from langnav.world import World

SLACK_M = 0.5
"""How far (m) a straight line through the candidate may exceed the direct one for a seen
viewpoint to count as lying behind it."""


class SeenPairTable(PairTable):
    """Seen-beyond features (see the module docstring) of every ordered pair of viewpoints of
    each scan, computed once: the same row-major n × n blocks as :class:`PairTable`."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.table = np.zeros((int((world.sizes**2).sum()), PairTable.dim), dtype=np.float32)
        chunk = 32
        for k, scan in enumerate(world.scans):
            n = scan.num_viewpoints
            pos = scan.positions.astype(np.float64)
            e = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
            seen = np.zeros((n, n), dtype=bool)
            if len(scan.visible):
                seen[scan.visible[:, 0], scan.visible[:, 1]] = True
            np.fill_diagonal(seen, False)
            total = seen.sum(axis=1).astype(np.float64)
            block = self.table[world.block_starts[k] : world.block_starts[k] + n * n].reshape(n, n, PairTable.dim)
            for lo in range(0, n, chunk):
                es = e[lo : lo + chunk]  # (c, n): e(s, j) for the chunk's s
                behind = seen[lo : lo + chunk, None, :] & (es[:, :, None] + e[None, :, :] <= es[:, None, :] + SLACK_M)  # (s, cand, j)
                behind[:, np.arange(n), np.arange(n)] = False  # j = cand
                fill_beyond(block[lo : lo + chunk], behind, es[:, None, :], np.maximum(total[lo : lo + chunk, None], 1.0))
