"""RoomNav success and metrics, vectorised over episodes.

Notation. For one episode (:class:`~langnav.tasks.roomnav.data.RoomNavEpisode`): start ``s``,
target room type ``T``, ``G`` the viewpoints inside rooms of type ``T`` in its house (its
``targets``), ``l = min_{g in G} d(s, g)`` the geodesic distance to the nearest of them
(``geodesic_m``; ``d`` is :meth:`World.distance`). ``Q = (q_0 = s, q_1, ..., q_m)`` is the agent's
trajectory as :meth:`BatchNavEnv.trajectory_indices` records it: the start, then one entry per
action that moved or turned (STOP adds none). ``stopped`` says whether the episode ended with STOP
rather than the step limit; by default every trajectory counts as stopped at its last viewpoint,
as in an R2R results file. ``in(q) = 1[q in G]``: the viewpoint lies inside a room of type ``T``
(:mod:`langnav.tasks.roomnav.rooms`: doorways and stair flights are inside no room), and
``e = min {t : in(q_t)}`` is the first entry into such a room.

Per-episode metrics:

* ``SR          = 1[in(q_t) for some t]``       success as the reference (SGN) counts it: the agent
  *enters* a room of the target type at any step (the one success measure, :class:`EnterRoom`)
* ``SR_stop     = stopped * in(q_m)``           STOP inside a room of the target type
* ``TL          = sum_{t<m} d(q_t, q_{t+1})``    trajectory length (m)
* ``SPL         = SR_stop * l / max(TL, l)``     success weighted by path length, success = STOP inside
* ``nonstop_SPL = SR * l / max(TL_e, l)``        with ``TL_e = sum_{t<e} d(q_t, q_{t+1})``, the path
  length up to the first entry: entering counts, whatever the agent does afterwards
* ``steps       = m``                            actions recorded after the start (moves, and turns
  in the low-level action space; the final STOP not counted)

``l = TL = 0`` cannot happen (the start is never in a room of the target type), but would give a
ratio of 1, as in :mod:`langnav.tasks.metrics`. Summary (:func:`roomnav_metrics`, keys exactly
:data:`SUMMARY_KEYS`): ``n`` episodes, the mean of each per-episode metric, and ``SR_easy``,
``SR_medium``, ``SR_hard``, the mean SR over the episodes of each difficulty
(:mod:`langnav.tasks.roomnav.difficulty`); a mean over no episode is NaN, never a misleading 0.

How it is vectorised. The trajectories are concatenated with the episode of each entry; one
:meth:`World.distance` call gives every step's length, a cumulative sum restarted per episode gives
the length walked up to each entry, and ``np.minimum.reduceat`` finds each episode's first entry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from langnav.errors import DataError
from langnav.tasks.measures import spl
from langnav.tasks.roomnav.data import RoomNavEpisode
from langnav.tasks.roomnav.difficulty import LEVELS, Difficulty
from langnav.tasks.roomnav.rooms import RoomMap

EPISODE_KEYS: tuple[str, ...] = ("SR", "SR_stop", "SPL", "nonstop_SPL", "steps")
"""Per-episode metric names (see the module docstring)."""
SUMMARY_KEYS: tuple[str, ...] = ("n", *EPISODE_KEYS, *(f"SR_{level}" for level in LEVELS))
"""Exact keys, in order, of :func:`roomnav_metrics` (the metrics file of ``langnav eval roomnav``)."""


@dataclass(frozen=True)
class EnterRoom:
    """RoomNav's one success measure: the agent stands inside a room of the target type.

    An episode succeeds once this has held at any step (``SR``); training, evaluation and any
    Gymnasium env use this same test."""

    rooms: RoomMap

    def inside(self, viewpoints: np.ndarray, target_types: np.ndarray) -> np.ndarray:
        """Whether each global viewpoint is inside a room of its target type id."""
        return self.rooms.in_type(viewpoints, target_types)


def episode_metrics(
    rooms: RoomMap,
    episodes: Sequence[RoomNavEpisode],
    trajectories: Sequence[np.ndarray] | Sequence[Sequence[int]],
    *,
    stopped: np.ndarray | Sequence[bool] | None = None,
) -> dict[str, np.ndarray]:
    """Per-episode SR, SR_stop, SPL, nonstop_SPL and steps (float64 arrays of shape (N,)).

    A trajectory that does not start at its episode's start, leaves its house or jumps between
    viewpoints that are not neighbours is a :class:`DataError` naming the episode."""
    world = rooms.world
    num = len(episodes)
    if len(trajectories) != num:
        raise DataError(f"{num} episodes but {len(trajectories)} trajectories")
    if num == 0:
        return {key: np.zeros(0, dtype=np.float64) for key in EPISODE_KEYS}
    stop = np.ones(num, dtype=bool) if stopped is None else np.asarray(stopped, dtype=bool).ravel()
    if stop.shape != (num,):
        raise DataError(f"stopped has {stop.size} values for {num} episodes")
    flat, ep, lengths = _flatten(world, episodes, trajectories)
    target = rooms.type_ids(e.target for e in episodes)
    inside = rooms.in_type(flat, target[ep])

    first = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    last = first + lengths - 1
    same = np.zeros(len(flat), dtype=bool)
    same[1:] = ep[1:] == ep[:-1]
    step = np.zeros(len(flat))
    step[1:][same[1:]] = world.distance(flat[:-1][same[1:]], flat[1:][same[1:]])
    walked = np.cumsum(step)
    walked -= walked[first][ep]  # length walked from the episode's start up to each entry

    positions = np.where(inside, np.arange(len(flat)), len(flat))
    entry = np.minimum.reduceat(positions, first)
    sr = entry <= last
    sr_stop = stop & inside[last]
    tl = walked[last]
    tl_entry = np.where(sr, walked[np.minimum(entry, last)], 0.0)
    shortest = np.fromiter((e.geodesic_m for e in episodes), dtype=np.float64, count=num)
    return {
        "SR": sr.astype(np.float64),
        "SR_stop": sr_stop.astype(np.float64),
        "SPL": spl(sr_stop, shortest, tl),
        "nonstop_SPL": spl(sr, shortest, tl_entry),
        "steps": (lengths - 1).astype(np.float64),
    }


def roomnav_metrics(
    rooms: RoomMap,
    episodes: Sequence[RoomNavEpisode],
    trajectories: Sequence[np.ndarray] | Sequence[Sequence[int]],
    difficulty: Difficulty,
    *,
    stopped: np.ndarray | Sequence[bool] | None = None,
) -> dict[str, float]:
    """Summary metrics of a split: keys exactly :data:`SUMMARY_KEYS` (see the module docstring)."""
    per = episode_metrics(rooms, episodes, trajectories, stopped=stopped)
    n = len(episodes)
    out: dict[str, float] = {"n": n}
    for key in EPISODE_KEYS:
        out[key] = float(per[key].mean()) if n else math.nan
    codes = difficulty.grade(episodes) if n else np.zeros(0, dtype=np.int64)
    for k, level in enumerate(LEVELS):
        sel = codes == k
        out[f"SR_{level}"] = float(per["SR"][sel].mean()) if sel.any() else math.nan
    return out


# ----- helpers ---------------------------------------------------------------------------------
def _flatten(world, episodes: Sequence[RoomNavEpisode], trajectories) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trajectories concatenated: (viewpoints, episode of each, length of each), checked."""
    lengths = np.fromiter(map(len, trajectories), dtype=np.int64, count=len(trajectories))
    if np.any(lengths == 0):
        k = int(np.argmax(lengths == 0))
        raise DataError("empty trajectory (it must start at the start viewpoint)", record=f"episode {episodes[k].episode_id}")
    try:
        flat = np.concatenate([np.asarray(t) for t in trajectories])
    except ValueError:
        raise DataError("each trajectory must be a 1-d sequence of global viewpoint indices") from None
    if flat.ndim != 1 or flat.size != lengths.sum() or (flat.size and not np.issubdtype(flat.dtype, np.integer)):
        raise DataError("each trajectory must be a 1-d sequence of global viewpoint indices (integers)")
    flat = flat.astype(np.int64, copy=False)
    ep = np.repeat(np.arange(len(trajectories)), lengths)

    def fail(k: int, fault: str) -> DataError:
        return DataError(fault, record=f"episode {episodes[int(ep[k])].episode_id}")

    bad = (flat < 0) | (flat >= world.num_viewpoints)
    if bad.any():
        k = int(np.argmax(bad))
        raise fail(k, f"viewpoint index {int(flat[k])} is outside [0, {world.num_viewpoints})")
    first = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    starts = np.fromiter((e.start for e in episodes), dtype=np.int64, count=len(episodes))
    wrong = flat[first] != starts
    if wrong.any():
        k = int(np.argmax(wrong))
        raise DataError(
            f"trajectory starts at viewpoint index {int(flat[first[k]])}, not at the episode's start {int(starts[k])}",
            record=f"episode {episodes[k].episode_id}",
        )
    away = world.scan_of[flat] != world.scan_of[starts[ep]]
    if away.any():
        k = int(np.argmax(away))
        raise fail(k, f"trajectory leaves house {world.scan_name_of(int(starts[ep[k]]))} (viewpoint index {int(flat[k])} is in {world.scan_name_of(int(flat[k]))})")
    move = np.flatnonzero((ep[1:] == ep[:-1]) & (flat[1:] != flat[:-1]))
    jump = ~world.adjacent(flat[move], flat[move + 1])
    if jump.any():
        k = int(move[np.argmax(jump)])
        raise fail(k, f"trajectory jumps from viewpoint index {int(flat[k])} to {int(flat[k + 1])}, which are not neighbours")
    return flat, ep, lengths
