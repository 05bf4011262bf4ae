"""Navigation over a map of the explored graph, with a global action space (map-based planners).

Map-based VLN planners such as DUET (Chen et al. 2022) let the agent choose any node of the graph
it has explored so far, not only a neighbour, and walk the shortest *known* path there.
:class:`GraphMapEnv` is :class:`~langnav.env.batch.BatchNavEnv` (panoramic action space) with that
action space:

* **The map** of an agent's episode holds every viewpoint it has stood at (*visited*) and every
  neighbour of a visited viewpoint (*seen*). For each seen node it remembers its *observer*, the
  visited viewpoint it was most recently seen from, and the slot it has in the observer's
  neighbour table; the view it was seen in is that (observer, slot)'s view index, the rule of
  ``BatchNavEnv``'s ``cand_view``.
* **The known graph** has the edges the agent knows: every navigable edge with at least one
  visited end, weighted by its length in metres. A known path may pass through a seen node that
  joins two visited ones.
* **Candidates**, up to ``map_size`` map nodes other than the current viewpoint: first the current
  viewpoint's neighbours in ``BatchNavEnv``'s slot order (so actions 1..degree mean what they
  mean there and :meth:`~langnav.env.batch.BatchNavEnv.shortest_path_actions` works unchanged),
  then the other map nodes by known-path distance (ties by viewpoint index), truncated.
* **Actions**: 0 is STOP; action k > 0 goes to candidate k - 1. A neighbour is one hop, as in
  ``BatchNavEnv``; a farther node is a walk along the shortest known path in which every
  viewpoint passed is visited (it joins the map) and recorded in the trajectory, facing the hop
  that reached it at elevation 0; the agent ends facing the last hop. ``steps`` counts decisions
  (one per action, however long the walk) and ``walked`` the metres walked, so path length and
  nDTW of :meth:`~langnav.env.batch.BatchNavEnv.trajectories` count every metre.

Observation keys (B agents, M = ``map_size``, D = feature size):

======================  ==============  =========================================================
key                     shape           meaning
======================  ==============  =========================================================
(BatchNavEnv's)                         ``viewpoint``, ``heading``, ``elevation``, ``view_index``,
                                        ``panorama`` unchanged
``cand_viewpoint``      (B, M) int64    global viewpoint of each candidate, -1 for empty slots
``cand_mask``           (B, M) bool     slot holds a candidate
``cand_features``       (B, M, 6)       :data:`~langnav.env.batch.CANDIDATE_DIM` layout. Neighbours:
                                        exactly ``BatchNavEnv``'s. Farther nodes: heading and
                                        elevation of the straight line from the current position
                                        relative to the agent's pose, known-path distance (m),
                                        degree / 10
``cand_view``           (B, M) int64    view of the current panorama holding a neighbour; -1 for
                                        farther nodes (see ``cand_view_features``)
``cand_visited``        (B, M) bool     the agent has stood at the candidate this episode
``cand_view_features``  (B, M, D)       ``features[observer, view]`` of each candidate (zeros for
                                        empty slots); for neighbours the current panorama's view,
                                        as ``cand_view`` picks it. Only when the env has features
``cand_adjacent``       (B, M) bool     candidate is a neighbour of the current viewpoint
``cand_path_distance``  (B, M) float32  known-path distance (m) from the current viewpoint
``action_mask``         (B, M + 1)      STOP and every filled candidate slot
``cand_beyond``         (B, M, 5 / 10)  with ``config.known_graph`` and / or ``config.seen_beyond``:
                                        what lies beyond each candidate seen from the current
                                        viewpoint (:mod:`langnav.env.known_graph`,
                                        :mod:`langnav.env.seen_beyond`; zeros for empty slots)
======================  ==============  =========================================================

Cost: distances are kept as an all-pairs table over each agent's visited viewpoints, updated by
one vertex insertion per newly visited viewpoint (vectorised over the agents visiting), whose
edges come from a precomputed table of every viewpoint's ≤ 2-hop neighbourhood. Observing
gathers the current row of that table plus one edge to each seen node, a scatter-min and one sort
of the map nodes of the whole batch. Only a walk of several hops plans its path agent by agent.
"""

from __future__ import annotations

import numpy as np

from langnav.env.batch import CANDIDATE_DIM, STOP, BatchNavEnv, EnvConfig
from langnav.errors import InvalidActionError, InvalidArgumentError
from langnav.world import World
from langnav.world.geometry import elevation_of, heading_of

DEFAULT_MAP_SIZE = 32
"""Candidate slots of an observation unless the constructor says otherwise."""
MIN_VISIT_CAPACITY = 32
"""Visited viewpoints per agent the distance table holds before it first grows (it doubles)."""


class GraphMapEnv(BatchNavEnv):
    """B agents choosing any node of their explored map; the env walks the known path there.

    See the module docstring. ``max_candidates`` keeps ``BatchNavEnv``'s meaning (neighbour slots
    of the world, ``world.max_degree``); observations have ``map_size`` candidate slots and
    ``num_actions`` is ``map_size + 1``.

    Args:
        world: the scans agents move in.
        features: per-viewpoint view features, (world.num_viewpoints, 36, D) float32, or None
            (then no ``panorama`` and no ``cand_view_features``).
        config: must use the panoramic action space (None: the default config).
        map_size: candidate slots per observation, at least ``world.max_degree`` so that every
            neighbour of the current viewpoint has its slot.
    """

    def __init__(self, world: World, features: np.ndarray | None = None, config: EnvConfig | None = None, map_size: int = DEFAULT_MAP_SIZE) -> None:
        config = config or EnvConfig()
        if config.action_space != "panoramic":
            raise InvalidArgumentError(
                f"GraphMapEnv: action_space must be 'panoramic' (map nodes are chosen as candidates), "
                f"not {config.action_space!r}; use BatchNavEnv for the low-level action space"
            )
        if isinstance(map_size, (bool, np.bool_)) or not isinstance(map_size, (int, np.integer)):
            raise InvalidArgumentError(f"GraphMapEnv: map_size must be a whole number, not {map_size!r}")
        if map_size < world.max_degree:
            raise InvalidArgumentError(
                f"GraphMapEnv: map_size {map_size} is smaller than the world's largest degree "
                f"{world.max_degree}; every neighbour needs a slot, so use map_size >= {world.max_degree}"
            )
        super().__init__(world, features, config)
        built = set(vars(self))
        self.map_size = int(map_size)
        self.num_actions = self.map_size + 1
        self._nbr_distance = world.nbr_distance.astype(np.float64)
        self._flat_view = self._cand_view.ravel()  # per (viewpoint, slot): view index of the slot
        self._hop2_node, self._hop2_dist, self._hop2_via = two_hop_table(world)
        self._static = self._static | (set(vars(self)) - built)  # built from the world, not episode state
        self._map_batch = 0  # batch size the map tables are allocated for
        self.walked = np.zeros(0)
        """Metres each agent has walked this episode, every hop of every walk counted."""

    # ----- episode control ----------------------------------------------------------------
    def _start_visits(self, agents: np.ndarray, vp: np.ndarray) -> None:
        """Mark the starts visited (as BatchNavEnv does) and give ``agents`` fresh maps holding them.

        Both :meth:`reset` and :meth:`reset_agents` call this once the agents' visited rows are clear.
        """
        super()._start_visits(agents, vp)
        b, w = self.batch_size, self._visit_width
        if self._map_batch != b or len(agents) == b:  # a new batch, or a full restart: start small
            self._map_batch = b
            self._vis_index = np.full(b * w, -1, dtype=np.int64)  # visited order per scan-local viewpoint
            self._seen_from = np.full(b * w, -1, dtype=np.int64)  # observer * K + slot, -1 = not seen
            self._vis_nodes = np.full((b, MIN_VISIT_CAPACITY), -1, dtype=np.int64)
            self._vis_count = np.zeros(b, dtype=np.int64)
            self._dvv = np.full((b, MIN_VISIT_CAPACITY, MIN_VISIT_CAPACITY), np.inf)
            self.walked = np.zeros(b)
        else:
            self._vis_index.reshape(b, w)[agents] = -1
            self._seen_from.reshape(b, w)[agents] = -1
            self._vis_nodes[agents] = -1
            self._vis_count[agents] = 0
            self._dvv[agents] = np.inf
            self.walked = self.walked.copy()  # a walked array read before keeps its values
            self.walked[agents] = 0.0
        self._visit(agents, vp)

    def map_nodes(self, agent: int) -> np.ndarray:
        """Global viewpoints of ``agent``'s map (visited or seen), in index order."""
        self._require_started("map_nodes")
        if isinstance(agent, (bool, np.bool_)) or not isinstance(agent, (int, np.integer)) or not 0 <= agent < self.batch_size:
            raise InvalidArgumentError(f"map_nodes: agent must be an index in 0..{self.batch_size - 1}, not {agent!r}")
        w = self._visit_width
        row = slice(agent * w, (agent + 1) * w)
        local = np.flatnonzero((self._vis_index[row] >= 0) | (self._seen_from[row] >= 0))
        return local + (agent * w - self._visit_shift[agent, 0])

    # ----- map bookkeeping ----------------------------------------------------------------
    def _visit(self, agents: np.ndarray, nodes: np.ndarray) -> None:
        """Distinct ``agents`` stand at ``nodes``: mark them visited and their neighbours seen from them."""
        k = self.max_candidates
        shift = self._visit_shift[agents, 0]
        flat = nodes + shift
        self._visited[flat] = True
        nb = np.take(self.world.neighbours, nodes, axis=0)
        ok = nb >= 0
        self._seen_from[(nb + shift[:, None])[ok]] = (nodes[:, None] * k + np.arange(k))[ok]
        new = self._vis_index[flat] < 0
        if np.count_nonzero(new):
            self._add_visited(agents[new], nodes[new], flat[new], shift[new])

    def _add_visited(self, agents: np.ndarray, nodes: np.ndarray, flat: np.ndarray, shift: np.ndarray) -> None:
        """Insert newly visited ``nodes`` into their agents' all-pairs known-distance tables.

        The new vertex's edges go to the visited viewpoints within two hops of it (directly, or
        through a common neighbour, which is seen from both); its distance to every visited x is
        ``min_j D[x, j] + edge[j]`` and every pair may then shorten through it.
        """
        i = self._vis_count[agents]
        if i.max() >= self._vis_nodes.shape[1]:
            self._grow(int(i.max()) + 1)
        self._vis_nodes[agents, i] = nodes
        self._vis_index[flat] = i
        self._vis_count[agents] = i + 1
        c = int(self._vis_count[agents].max())
        n2 = np.take(self._hop2_node, nodes, axis=0)
        vi = np.where(n2 >= 0, np.take(self._vis_index, n2 + shift[:, None], mode="clip"), -1)
        edge = np.where(vi >= 0, np.take(self._hop2_dist, nodes, axis=0), np.inf)
        rows = np.arange(len(agents))
        dist = self._dvv[agents, :c, :c]  # (n, c, c), a copy
        through = dist[rows[:, None], np.maximum(vi, 0)] + edge[:, :, None]  # (n, K2, c)
        d_new = through.min(axis=1)
        d_new[rows, i] = 0.0
        self._dvv[agents, :c, :c] = np.minimum(dist, d_new[:, :, None] + d_new[:, None, :])

    def _grow(self, needed: int) -> None:
        """Double the visited capacity (up to the largest scan) until ``needed`` viewpoints fit."""
        cap = self._vis_nodes.shape[1]
        while cap < needed:
            cap = min(2 * cap, max(self._visit_width, needed))
        b, old = self.batch_size, self._vis_nodes.shape[1]
        nodes = np.full((b, cap), -1, dtype=np.int64)
        nodes[:, :old] = self._vis_nodes
        dist = np.full((b, cap, cap), np.inf)
        dist[:, :old, :old] = self._dvv
        self._vis_nodes, self._dvv = nodes, dist

    def _candidates(self) -> None:
        """Fill ``_cand_vp``, ``_cand_dist`` and ``_cand_count`` for every agent's current pose."""
        b, w, m, k = self.batch_size, self._visit_width, self.map_size, self.max_candidates
        rows = self._rows
        vp = self.viewpoint
        shift = self._visit_shift[:, 0]
        c = int(self._vis_count.max())
        vis = self._vis_nodes[:, :c]
        known = vis >= 0
        dc = self._dvv[rows, self._vis_index[vp + shift], :c]  # (B, c) from the current viewpoint
        safe = np.where(known, vis, 0)
        nb = np.take(self.world.neighbours, safe, axis=0)  # (B, c, K)
        ok = known[:, :, None] & (nb >= 0)
        via = dc[:, :, None] + np.take(self._nbr_distance, safe, axis=0)
        dist = np.full(b * w, np.inf)
        np.minimum.at(dist, (nb + shift[:, None, None])[ok], via[ok])
        vflat = (vis + shift[:, None])[known]
        dist[vflat] = np.minimum(dist[vflat], dc[known])
        # Neighbours first, in slot order; then the rest of the map by distance.
        cand = np.full((b, m), -1, dtype=np.int64)
        cand_dist = np.zeros((b, m))
        nbv = np.take(self.world.neighbours, vp, axis=0)
        nmask = nbv >= 0
        nflat = np.where(nmask, nbv + shift[:, None], 0)
        cand[:, :k] = nbv
        cand_dist[:, :k] = np.where(nmask, dist[nflat], 0.0)
        dist[vp + shift] = np.inf
        dist[nflat[nmask]] = np.inf
        flat = np.flatnonzero(dist < np.inf)
        agent = flat // w
        order = np.lexsort((dist[flat], agent))  # stable: equal distances stay in index order
        flat, agent = flat[order], agent[order]
        counts = np.bincount(agent, minlength=b)
        deg = self.world.degree[vp]
        slot = deg[agent] + np.arange(len(flat)) - (np.cumsum(counts) - counts)[agent]
        keep = slot < m
        agent, slot, flat = agent[keep], slot[keep], flat[keep]
        cand[agent, slot] = flat - shift[agent]
        cand_dist[agent, slot] = dist[flat]
        self._cand_vp, self._cand_dist = cand, cand_dist
        self._cand_count = np.minimum(deg + counts, m)

    # ----- stepping -------------------------------------------------------------------------
    def _step_panoramic(self, a: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Go to the chosen candidates: neighbours in one hop, farther map nodes along known paths."""
        if self._stale:  # restarts since the last observe: candidates belong to the current poses
            self._candidates()
        n = self._cand_count
        bad = active & ((a < 0) | (a > n))
        if np.count_nonzero(bad):
            i = int(np.argmax(bad))
            valid = f"one of its {n[i]} map candidates (1..{n[i]}; map_size {self.map_size})" if n[i] else "a map candidate (it has none)"
            raise InvalidActionError(f"agent {i} at {self._where(i)}: map action {a[i]} is neither STOP (0) nor {valid}")
        move = active & (a > STOP)
        col = np.clip(a - 1, 0, self.map_size - 1)
        last = self.viewpoint * self.max_candidates + col  # the move record of a neighbour's slot
        walked = self.walked + 0.0
        far = np.flatnonzero(move & (a > self.world.degree[self.viewpoint]))
        if far.size:
            moves, hops = self._plan(far, self._cand_vp[far, col[far]])
            self._walk(far, moves, hops, walked)
            last[far] = moves[np.arange(len(far)), hops - 1]
        self.walked = walked + np.where(move, np.take(self._nbr_distance, last), 0.0)
        self._apply_moves(move, last)
        return move

    def _record(self, moved: np.ndarray) -> None:
        """Record the final poses (BatchNavEnv) and add the viewpoints reached to the maps."""
        super()._record(moved)
        agents = np.flatnonzero(moved)
        if agents.size:
            self._visit(agents, self.viewpoint[agents])

    def _walk(self, agents: np.ndarray, moves: np.ndarray, hops: np.ndarray, walked: np.ndarray) -> None:
        """Take every hop of the planned ``moves`` but the last, hop by hop across ``agents``: record
        each viewpoint passed (facing the hop, elevation 0), visit it and add its length to ``walked``."""
        moved = np.zeros(self.batch_size, dtype=bool)
        for r in range(int(hops.max()) - 1):
            sel = np.flatnonzero(hops > r + 1)
            who = agents[sel]
            rec = np.take(self._move, moves[sel, r])
            vp, head, elev = self.viewpoint.copy(), self.heading.copy(), self.elevation.copy()
            vp[who], head[who], elev[who] = rec["viewpoint"], rec["heading"], 0.0
            moved[:] = False
            moved[who] = True
            self._trajectories.append(moved, vp, head, elev)
            self._visit(who, rec["viewpoint"])
            walked[who] += np.take(self._nbr_distance, moves[sel, r])

    def _plan(self, agents: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shortest known paths of distinct ``agents`` from their viewpoints to ``targets``.

        Returns the move records (viewpoint * K + slot) of each path's hops, (n, H) padded with -1,
        and the number of hops (n,). All agents descend their visited all-pairs tables together:
        from each visited viewpoint the next is the visited one within two hops that stays on a
        shortest path (strictly nearer the target, so the descent ends); a seen, unvisited target
        is one hop from the visited neighbour that gives its known distance.
        """
        rows = np.arange(len(agents))
        shift = self._visit_shift[agents, 0]
        here = self.viewpoint[agents]
        p = self._vis_index[here + shift]
        t = self._vis_index[targets + shift]
        seen = t < 0
        nb = np.take(self.world.neighbours, targets, axis=0)
        vi = np.where(nb >= 0, np.take(self._vis_index, nb + shift[:, None], mode="clip"), -1)
        cost = np.where(vi >= 0, self._dvv[agents[:, None], p[:, None], np.maximum(vi, 0)] + self._nbr_distance[targets], np.inf)
        t = np.where(seen, vi[rows, cost.argmin(axis=1)], t)
        steps = []
        while True:
            go = p != t
            if not np.count_nonzero(go):
                break
            g = self._vis_nodes[agents, p]
            n2 = np.take(self._hop2_node, g, axis=0)
            qi = np.where(n2 >= 0, np.take(self._vis_index, n2 + shift[:, None], mode="clip"), -1)
            dq = self._dvv[agents[:, None], np.maximum(qi, 0), t[:, None]]
            nearer = (qi >= 0) & (dq < self._dvv[agents, p, t][:, None])
            cost = np.where(nearer, np.take(self._hop2_dist, g, axis=0) + dq, np.inf)
            j = cost.argmin(axis=1)
            if not np.isfinite(cost[rows, j][go]).all():  # the tables guarantee a way; this would be a bookkeeping bug
                i = int(agents[go & ~np.isfinite(cost[rows, j])][0])
                raise RuntimeError(f"GraphMapEnv: agent {i} at {self._where(i)} has no known path to a map node")
            q = np.where(go, qi[rows, j], p)
            steps.append(np.where(go, self._hop2_via[g, j], -1))  # the seen viewpoint in between, if any
            steps.append(np.where(go, self._vis_nodes[agents, q], -1))
            p = q
        steps.append(np.where(seen, targets, -1))
        seq = np.stack(steps, axis=1)
        seq = np.take_along_axis(seq, np.argsort(seq < 0, axis=1, kind="stable"), axis=1)  # hops first, gaps last
        hops = np.count_nonzero(seq >= 0, axis=1)
        seq = seq[:, : int(hops.max())]
        valid = seq >= 0
        prev = np.concatenate([here[:, None], seq[:, :-1]], axis=1)
        slot = self.world.candidate_slot(np.where(valid, prev, 0), np.where(valid, seq, 0))
        return np.where(valid, prev * self.max_candidates + slot, -1), hops

    # ----- observations -------------------------------------------------------------------
    def observe(self) -> dict[str, np.ndarray]:
        """Observation of every agent over its map (keys and shapes in the module docstring)."""
        if not self.batch_size:
            raise InvalidArgumentError("observe before reset: call reset(viewpoints) first")
        self._stale = False
        self._candidates()
        b, m, k = self.batch_size, self.map_size, self.max_candidates
        vp = self.viewpoint
        shift = self._visit_shift[:, 0]
        cand = self._cand_vp
        mask = cand >= 0
        adjacent = mask & (np.arange(m) < self.world.degree[vp][:, None])
        f = np.zeros((b, m, CANDIDATE_DIM), dtype=np.float32)
        f[:, :k] = self._neighbour_features(vp)  # neighbour slots exactly as BatchNavEnv's
        view = np.full((b, m), -1, dtype=np.int64)
        view[:, :k] = np.take(self._cand_view, vp, axis=0)
        visited = np.zeros((b, m), dtype=bool)
        visited[mask] = self._visited[(cand + shift[:, None])[mask]]
        fb, fs = np.nonzero(mask & ~adjacent)  # farther map nodes: straight line, known-path distance
        if fb.size:
            g = cand[fb, fs]
            delta = self.world.positions[g] - self.world.positions[vp[fb]]
            rel_h = heading_of(delta) - self.heading[fb]
            rel_e = elevation_of(delta) - self.elevation[fb]
            f[fb, fs] = np.stack(
                [np.cos(rel_h), np.sin(rel_h), np.cos(rel_e), np.sin(rel_e), self._cand_dist[fb, fs], self.world.degree[g] / 10.0],
                axis=-1,
            )
        am = np.empty((b, m + 1), dtype=bool)
        am[:, 0] = True
        am[:, 1:] = mask
        obs = {
            "viewpoint": vp,
            "heading": self.heading,
            "elevation": self.elevation,
            "view_index": self._view,
            "cand_viewpoint": cand,
            "cand_mask": mask,
            "cand_visited": visited,
            "cand_features": f,
            "cand_view": view,
            "cand_adjacent": adjacent,
            "cand_path_distance": np.where(mask, self._cand_dist, 0.0).astype(np.float32),
            "action_mask": am,
        }
        if self._beyond is not None:
            beyond = np.zeros((b, m, self._pairs.dim), dtype=np.float32)
            beyond[:, :k] = np.take(self._beyond, vp, axis=0)
            if fb.size:
                beyond[fb, fs] = self._pairs(vp[fb], cand[fb, fs])
            obs["cand_beyond"] = beyond
        if self.features is not None:
            seen = np.where(mask, np.take(self._seen_from, np.where(mask, cand + shift[:, None], 0)), 0)
            vf = self.features[seen // k, self._flat_view[seen]]
            vf[~mask] = 0.0
            obs["cand_view_features"] = vf
            if self.config.panorama:
                obs["panorama"] = np.take(self.features, vp, axis=0)
        return obs


def two_hop_table(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every viewpoint's ≤ 2-hop neighbourhood: (node, distance, via), each (V, K2) padded with -1.

    Row g lists, once each and in index order, the viewpoints other than g joined to g by an edge
    or by two edges, with the length (m) of the shortest such path and its middle viewpoint (-1
    when the direct edge is shortest). Distances are padded with inf.
    """
    nb = world.neighbours
    v, k = nb.shape
    nd = world.nbr_distance.astype(np.float64)
    safe = np.maximum(nb, 0)
    src = np.broadcast_to(np.arange(v)[:, None, None], (v, k, k))
    two = np.take(nb, safe, axis=0)  # (V, K, K): neighbours of neighbours
    ok2 = (nb >= 0)[:, :, None] & (two >= 0) & (two != src)
    node = np.concatenate([nb.ravel()[(nb >= 0).ravel()], two[ok2]])
    start = np.concatenate([np.repeat(np.arange(v), k)[(nb >= 0).ravel()], src[ok2]])
    dist = np.concatenate([nd[nb >= 0], (nd[:, :, None] + np.take(nd, safe, axis=0))[ok2]])
    via = np.concatenate([np.full(int((nb >= 0).sum()), -1), np.broadcast_to(nb[:, :, None], (v, k, k))[ok2]])
    key = start * max(v, 1) + node
    order = np.lexsort((via, dist, key))  # per (start, node): shortest first, the direct edge on ties
    key, node, start, dist, via = key[order], node[order], start[order], dist[order], via[order]
    first = np.ones(len(key), dtype=bool)
    first[1:] = key[1:] != key[:-1]
    node, start, dist, via = node[first], start[first], dist[first], via[first]
    counts = np.bincount(start, minlength=v)
    width = max(int(counts.max()) if v else 0, 1)
    col = np.arange(len(start)) - (np.cumsum(counts) - counts)[start]
    t_node = np.full((v, width), -1, dtype=np.int64)
    t_dist = np.full((v, width), np.inf)
    t_via = np.full((v, width), -1, dtype=np.int64)
    t_node[start, col], t_dist[start, col], t_via[start, col] = node, dist, via
    return t_node, t_dist, t_via
