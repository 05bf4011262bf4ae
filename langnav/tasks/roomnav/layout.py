"""Layout regularities of the houses: how predictable is the next room on the way to a target room?

Common-sense planning (the next-room head CP_Nxt) can only be learnt if the houses' layouts are
regular. This module measures it. For every inside viewpoint ``v`` of a set of houses and every
target type ``t`` present in its house other than its own room type ``c``, take the shortest path
to the nearest viewpoint inside a room of type ``t`` and the **next room type** ``n`` on it: the
first room whose type differs from ``c`` (doorways skipped, :func:`next_room_types`). Counting the
triples ``(c, t, n)`` over all such pairs gives the empirical distribution ``p(n | c, t)``, and:

* ``conditional_bits = H(N | C, T) = sum_{c,t} p(c, t) H(N | C=c, T=t)``, weighted by frequency;
* ``next_given_current_bits = H(N | C)``: the same without knowing the target;
* ``marginal_bits = H(N)``: the entropy of the next room type alone;
* ``uniform_bits = E[log2 |A_h(r)|]``: chance, i.e. picking uniformly among the room types that can
  be a next room from the current room ``r`` of house ``h`` (the types ever next from it, for any
  target), averaged over the same pairs;
* ``uniform_global_bits = E[log2 |A(c)|]``: picking uniformly among the types that are a next room
  from a room of type ``c`` in any of the houses;
* ``options_conditional_bits = E[-log2 q(n)]`` with ``q = p(. | c, t)`` restricted to ``A_h(r)`` and
  renormalised: common sense used among the options this room really has (an agent that sees the
  doors of its room and knows the type-level regularities). Compare it with ``uniform_bits``.

With ``heldout`` houses, ``heldout_cross_entropy_bits`` is the cross-entropy of their triples under
the first houses' distribution, smoothed so an unseen transition costs bits instead of infinity:
``q(n | c, t) = (N(c, t, n) + prior * q(n | c)) / (N(c, t) + prior)`` with
``q(n | c) = (N(c, n) + alpha) / (N(c) + alpha * K)`` over all ``K`` room types. It is compared with
``heldout_uniform_bits`` and ``heldout_uniform_global_bits``, the two chance levels above in the
held-out houses (the global one with the first houses' ``A(c)``), and
``heldout_options_cross_entropy_bits`` is the same ``q`` restricted to each held-out room's own
options: whether the regularity carries over to unseen houses, which is what val_unseen and SIL need.

Entropies are in bits. Everything is counted exactly over all pairs (no sampling), with one
vectorised walk along the next-hop table per set of houses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from langnav.tasks.roomnav.rooms import NO_ROOM, RoomMap


def next_room_types(rooms: RoomMap, viewpoints: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """For each (viewpoint, goal) pair of global indices, the type id of the first room on the
    shortest path whose type differs from the viewpoint's own room type (viewpoints inside no
    room skipped); :data:`NO_ROOM` when there is none (the goal is in a room of the same type, or
    unreachable). A viewpoint inside no room takes the first room type on the path."""
    world = rooms.world
    cur = np.asarray(viewpoints, dtype=np.int64).copy()
    goal = np.asarray(goals, dtype=np.int64)
    own = rooms.vp_type[cur]
    out = np.full(len(cur), NO_ROOM, dtype=np.int64)
    active = (cur != goal) & (world.hops(cur, goal) >= 0)
    while active.any():
        idx = np.flatnonzero(active)
        cur[idx] = world.next_hop(cur[idx], goal[idx])
        t = rooms.vp_type[cur[idx]]
        hit = (t >= 0) & (t != own[idx])
        out[idx[hit]] = t[hit]
        active[idx[hit | (cur[idx] == goal[idx])]] = False
    return out


def transitions(rooms: RoomMap, scans: Sequence[str], targets: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every (current type, target type, next type) triple of the houses ``scans`` (see the
    module docstring), with the global room each starts in: arrays ``current``, ``target``,
    ``next``, ``room`` of one length. ``targets`` restricts the target type ids (default: all)."""
    world = rooms.world
    starts, goals, tgt_types = [], [], []
    for name in scans:
        s = world.scan_index(name)
        rows = rooms.scan_slice(s)
        vp_type = rooms.vp_type[rows]
        inside = np.flatnonzero(vp_type >= 0)
        present = np.unique(vp_type[inside])
        if targets is not None:
            present = np.intersect1d(present, targets)
        for t in present:
            src = inside[vp_type[inside] != t]
            if not len(src):
                continue
            near, dist = rooms.nearest(s, int(t), src)
            ok = np.isfinite(dist)
            starts.append(src[ok] + rows.start)
            goals.append(near[ok] + rows.start)
            tgt_types.append(np.full(int(ok.sum()), t, dtype=np.int64))
    if not starts:
        empty = np.zeros(0, dtype=np.int64)
        return {"current": empty, "target": empty, "next": empty, "room": empty}
    v = np.concatenate(starts)
    nxt = next_room_types(rooms, v, np.concatenate(goals))
    ok = nxt >= 0  # always, as the goal's own room differs in type; kept so a count never wraps
    return {"current": rooms.vp_type[v][ok], "target": np.concatenate(tgt_types)[ok], "next": nxt[ok], "room": rooms.vp_room[v][ok]}


@dataclass(frozen=True)
class LayoutEntropy:
    """Next-room entropies of a set of houses (see the module docstring); bits."""

    pairs: int
    houses: int
    conditional_bits: float
    next_given_current_bits: float
    marginal_bits: float
    uniform_bits: float
    uniform_global_bits: float
    options_conditional_bits: float
    heldout_pairs: int = 0
    heldout_houses: int = 0
    heldout_cross_entropy_bits: float = float("nan")
    heldout_options_cross_entropy_bits: float = float("nan")
    heldout_uniform_bits: float = float("nan")
    heldout_uniform_global_bits: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-ready figures."""
        return asdict(self)


def layout_entropy(
    rooms: RoomMap,
    scans: Sequence[str],
    *,
    heldout: Sequence[str] = (),
    targets: np.ndarray | None = None,
    alpha: float = 0.5,
    prior: float = 2.0,
) -> LayoutEntropy:
    """The next-room entropies of the houses ``scans`` and, with ``heldout``, the cross-entropy of
    those houses under the distribution of the first (see the module docstring)."""
    k = len(rooms.types)
    tr = transitions(rooms, scans, targets)
    counts = np.zeros((k, k, k), dtype=np.float64)
    np.add.at(counts, (tr["current"], tr["target"], tr["next"]), 1.0)
    n = counts.sum()
    cond = _conditional_entropy(counts.reshape(k * k, k))
    given_current = _conditional_entropy(counts.sum(axis=1))
    marginal = _entropy(counts.sum(axis=(0, 1)))
    options = _options(tr["room"], tr["next"], len(rooms.room_type), k)  # (rooms, K): next types of each room
    uniform = _mean_bits(options.sum(axis=1)[tr["room"]])
    seen = counts.sum(axis=1) > 0  # (current, next): ever next from that type
    uniform_global = _mean_bits(seen.sum(axis=1)[tr["current"]])
    within = _cross_entropy(counts[tr["current"], tr["target"]] * options[tr["room"]], tr["next"])
    out = {
        "pairs": int(n), "houses": len(scans), "conditional_bits": cond, "next_given_current_bits": given_current,
        "marginal_bits": marginal, "uniform_bits": uniform, "uniform_global_bits": uniform_global, "options_conditional_bits": within,
    }
    if heldout:
        ho = transitions(rooms, heldout, targets)
        m = len(ho["next"])
        by_current = counts.sum(axis=1)  # (current, next)
        backoff = (by_current + alpha) / (by_current.sum(axis=1, keepdims=True) + alpha * k)  # q(n | c), add-alpha
        cell = counts[ho["current"], ho["target"]]  # (M, K) training counts of each held-out cell
        q = (cell + prior * backoff[ho["current"]]) / (cell.sum(axis=1, keepdims=True) + prior)  # q(n | c, t), (M, K)
        ho_options = _options(ho["room"], ho["next"], len(rooms.room_type), k)
        out.update(
            heldout_pairs=m, heldout_houses=len(heldout),
            heldout_cross_entropy_bits=_cross_entropy(q, ho["next"]),
            heldout_options_cross_entropy_bits=_cross_entropy(q * ho_options[ho["room"]], ho["next"]),
            heldout_uniform_bits=_mean_bits(ho_options.sum(axis=1)[ho["room"]]),
            heldout_uniform_global_bits=_mean_bits(np.maximum(seen.sum(axis=1)[ho["current"]], 1)),
        )
    return LayoutEntropy(**out)


def _mean_bits(choices: np.ndarray) -> float:
    """Mean of log2(number of choices): the entropy of picking uniformly, averaged (NaN if empty)."""
    return float(np.mean(np.log2(choices))) if len(choices) else float("nan")


def _cross_entropy(weights: np.ndarray, nxt: np.ndarray) -> float:
    """Mean of -log2 q(next) with q each row of ``weights`` (M, K) normalised (NaN if empty)."""
    if not len(nxt):
        return float("nan")
    q = weights[np.arange(len(nxt)), nxt] / weights.sum(axis=1)
    return float(-np.mean(np.log2(q)))


def _options(room: np.ndarray, nxt: np.ndarray, num_rooms: int, k: int) -> np.ndarray:
    """(num_rooms, K) mask of the next types seen from each room over the given pairs."""
    mask = np.zeros((num_rooms, k), dtype=bool)
    mask[room, nxt] = True
    return mask


def _entropy(counts: np.ndarray) -> float:
    total = counts.sum()
    if total <= 0:
        return float("nan")
    p = counts[counts > 0] / total
    return float(-(p * np.log2(p)).sum())


def _conditional_entropy(table: np.ndarray) -> float:
    """``H(column | row)`` of a count table, rows weighted by their counts."""
    total = table.sum()
    if total <= 0:
        return float("nan")
    rows = table.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(table > 0, table / np.where(rows > 0, rows, 1.0)[:, None], 1.0)
    return float(-(table * np.log2(p)).sum() / total)

