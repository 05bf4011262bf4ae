"""R2R-style evaluation metrics, vectorised over episodes.

Notation. ``d(a, b)`` is the shortest-path distance in metres from :meth:`World.distance`. For one
episode, ``R = (r_1, ..., r_n)`` is the reference path (start first), ``goal = r_n`` and ``Q`` is
the agent's trajectory (start first) with consecutive repeats removed, since turning in place or
stopping is not a move: ``Q = (q_1, ..., q_m)``. ``rho`` is the success radius, always passed in
by the caller (its default lives in the task configuration, not here).

Per-episode metrics (Anderson et al. 2018, "On Evaluation of Embodied Navigation Agents";
Ilharco et al. 2019, "General Evaluation for Instruction Conditioned Navigation using Dynamic
Time Warping"; Jain et al. 2019, "Stay on the Path: Instruction Fidelity in Vision-and-Language
Navigation"):

* ``NE   = d(q_m, goal)``                                   navigation error
* ``SR   = 1[NE <= rho]``                                   success (the boundary counts)
* ``OSR  = 1[min_t d(q_t, goal) <= rho]``                   oracle success
* ``TL   = sum_t d(q_t, q_{t+1})``                          trajectory length
* ``SPL  = SR * l / max(TL, l)``, ``l = d(r_1, goal)``       success weighted by path length;
  ``SPL = SR`` when ``l = TL = 0`` (start on the goal and never move)
* ``nDTW = exp(-DTW(R, Q) / (n * rho))``                    normalised dynamic time warping, with
  ``DTW(R, Q) = D[n, m]``, ``D[i, j] = d(r_i, q_j) + min(D[i-1, j], D[i, j-1], D[i-1, j-1])``,
  ``D[0, 0] = 0`` and ``D[i, 0] = D[0, j] = inf`` otherwise
* ``SDTW = SR * nDTW``                                      success weighted by nDTW
* ``CLS  = PC * LS``                                        coverage weighted by length score:
  ``PC = (1/n) sum_i exp(-min_t d(r_i, q_t) / rho)``,
  ``LS = EPL / (EPL + |EPL - PL|)`` with ``EPL = PC * L(R)``, ``L(R) = sum_i d(r_i, r_{i+1})`` and
  ``PL = TL``. The ratio is 0/0 only when ``EPL = PL = 0``, i.e. the agent never moved and
  either the reference is a single node (the agent did exactly what was asked) or nothing of it
  was reachable (``PC = 0``, so ``CLS = 0`` anyway); we define ``LS = 1`` there.

Unreachable pairs have ``d = inf``: a trajectory in another component than the goal gets
``NE = inf``, ``SR = OSR = SPL = SDTW = 0`` and ``nDTW = 0`` without NaNs; only a reference that
itself crosses unreachable pairs (``L(R) = inf``) can make ``CLS`` NaN.

How it is vectorised. All episodes are padded to ``Rmax`` reference nodes and ``Qmax``
trajectory nodes by repeating each sequence's last node, so padded steps have length 0, padded
trajectory nodes duplicate the final one and padded reference rows equal the goal. One
:meth:`World.distance` call gathers the cost tensor ``d(r_i, q_j)`` of shape (Rmax, Qmax, N),
``d(q_j, goal)``, the trajectory steps, the reference steps and ``l``. The DTW recurrence is then
a Python loop over the Rmax x Qmax cells whose body is numpy over the N episodes; ``D[n, m]``
depends only on cells ``(i <= n, j <= m)``, so padding never changes it, and it is read off at
each episode's own ``(n, m)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from langnav.tasks import measures
from langnav.tasks.measures import StopWithin
from langnav.world.world import World

METRIC_KEYS: tuple[str, ...] = ("NE", "SR", "OSR", "SPL", "TL", "nDTW", "SDTW", "CLS")
"""Per-episode metric names, in the order every metrics table and JSON file uses."""

SUMMARY_KEYS: tuple[str, ...] = ("n", *METRIC_KEYS)
"""Exact keys, in order, of :func:`summarize` and :meth:`MetricTracker.compute` (public contract)."""

PathBatch = Sequence[np.ndarray] | Sequence[Sequence[int]]


def episode_metrics(
    world: World,
    references: PathBatch,
    trajectories: PathBatch,
    *,
    success_radius: float,
) -> dict[str, np.ndarray]:
    """Per-episode NE, SR, OSR, SPL, TL, nDTW, SDTW and CLS as float64 arrays of shape (N,)."""
    radius = _check_radius(success_radius)
    if len(references) != len(trajectories):
        raise ValueError(f"{len(references)} references but {len(trajectories)} trajectories")
    num = len(references)
    if num == 0:
        return {key: np.zeros(0, dtype=np.float64) for key in METRIC_KEYS}

    ref_flat, ref_ep, ref_len = _flatten(references, "reference", world)
    trj_flat, trj_ep, _ = _flatten(trajectories, "trajectory", world)
    trj_flat, trj_ep, trj_len = _drop_repeats(trj_flat, trj_ep, num)
    _check_same_scan(world, ref_flat, ref_ep, trj_flat, trj_ep, ref_flat[_starts(ref_len)])

    ref = _pad_last(ref_flat, ref_ep, ref_len)  # (Rmax, N)
    trj = _pad_last(trj_flat, trj_ep, trj_len)  # (Qmax, N)
    rmax, qmax = ref.shape[0], trj.shape[0]
    goal = ref[-1]  # padding repeats the last node, so the last row holds every episode's goal

    # One gather for every distance the metrics need (cost tensor, steps, start-to-goal).
    # Each piece is gathered in the orientation its formula states, because float32 Dijkstra
    # distances need not be exactly symmetric and NE is compared with the radius exactly.
    pieces_a = [
        np.broadcast_to(ref[:, None, :], (rmax, qmax, num)),  # d(r_i, q_j)
        trj,  # d(q_j, goal)
        trj[:-1],  # d(q_j, q_j+1)
        ref[:-1],  # d(r_i, r_i+1)
        ref[0],  # d(r_1, goal)
    ]
    pieces_b = [
        np.broadcast_to(trj[None, :, :], (rmax, qmax, num)),
        np.broadcast_to(goal, (qmax, num)),
        trj[1:],
        ref[1:],
        goal,
    ]
    sizes = [p.size for p in pieces_a]
    dist = world.distance(
        np.concatenate([p.ravel() for p in pieces_a]), np.concatenate([p.ravel() for p in pieces_b])
    ).astype(np.float64)
    cost_flat, to_goal, trj_step, ref_step, shortest = np.split(dist, np.cumsum(sizes)[:-1])
    cost = cost_flat.reshape(rmax, qmax, num)
    to_goal = to_goal.reshape(qmax, num)

    with np.errstate(invalid="ignore", divide="ignore"):
        ne = to_goal[-1]  # padding repeats the last node, so the last row is every episode's end
        sr = StopWithin(radius).within(ne).astype(np.float64)  # the one success rule (boundary counts)
        osr = (to_goal.min(axis=0) <= radius).astype(np.float64)
        tl = trj_step.reshape(max(qmax - 1, 0), num).sum(axis=0)
        spl = measures.spl(sr > 0, shortest, tl)  # 0 for a failure, even towards an unreachable goal

        dtw = _dtw(cost, ref_len, trj_len)
        ndtw = np.exp(-dtw / (ref_len * radius))
        sdtw = sr * ndtw

        valid = np.arange(rmax)[:, None] < ref_len[None, :]
        coverage = np.exp(-cost.min(axis=1) / radius)  # (Rmax, N)
        pc = np.where(valid, coverage, 0.0).sum(axis=0) / ref_len
        ref_length = ref_step.reshape(max(rmax - 1, 0), num).sum(axis=0)
        epl = pc * ref_length
        ls_denom = epl + np.abs(epl - tl)
        ls = np.where(ls_denom > 0, epl / np.where(ls_denom > 0, ls_denom, 1.0), 1.0)
        cls = pc * ls

    return {
        "NE": ne,
        "SR": sr,
        "OSR": osr,
        "SPL": spl,
        "TL": tl,
        "nDTW": ndtw,
        "SDTW": sdtw,
        "CLS": cls,
    }


def summarize(per_episode: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Means of per-episode metrics with ``"n"`` first; keys exactly :data:`SUMMARY_KEYS`."""
    missing = [key for key in METRIC_KEYS if key not in per_episode]
    if missing:
        raise KeyError(f"per-episode metrics lack {', '.join(missing)}")
    columns = {key: np.asarray(per_episode[key], dtype=np.float64).ravel() for key in METRIC_KEYS}
    lengths = {len(col) for col in columns.values()}
    if len(lengths) != 1:
        raise ValueError(f"per-episode metrics have different lengths: {sorted(lengths)}")
    n = lengths.pop()
    out: dict[str, float] = {"n": n}
    for key in METRIC_KEYS:
        # An empty evaluation has no mean; NaN says so instead of a misleading 0.
        out[key] = float(columns[key].mean()) if n else math.nan
    return out


class MetricTracker:
    """Accumulates per-episode metrics over batches; ``compute()`` matches :func:`summarize`."""

    def __init__(self, *, success_radius: float) -> None:
        self.success_radius = _check_radius(success_radius)
        self._batches: list[dict[str, np.ndarray]] = []

    def reset(self) -> None:
        """Forget every episode seen so far."""
        self._batches.clear()

    def update(self, world: World, references: PathBatch, trajectories: PathBatch) -> dict[str, np.ndarray]:
        """Score one batch, remember it, and return its per-episode metrics."""
        batch = episode_metrics(world, references, trajectories, success_radius=self.success_radius)
        self._batches.append(batch)
        return batch

    def per_episode(self) -> dict[str, np.ndarray]:
        """Per-episode metrics of every episode since the last reset, in update order."""
        if not self._batches:
            return {key: np.zeros(0, dtype=np.float64) for key in METRIC_KEYS}
        return {key: np.concatenate([b[key] for b in self._batches]) for key in METRIC_KEYS}

    def compute(self) -> dict[str, float]:
        """Summary over every episode since the last reset (keys :data:`SUMMARY_KEYS`)."""
        # Keeping the per-episode values (8 floats each) makes batched and unbatched results
        # identical, which running sums would not guarantee to the last bit.
        return summarize(self.per_episode())

    def __len__(self) -> int:
        return sum(len(b["NE"]) for b in self._batches)


# ----- helpers ---------------------------------------------------------------------------------
def _check_radius(success_radius: float) -> float:
    radius = float(success_radius)
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"success_radius must be a positive finite number, got {success_radius!r}")
    return radius


def _flatten(paths: PathBatch, what: str, world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate paths into (flat nodes, episode of each node, length of each path)."""
    lengths = np.fromiter(map(len, paths), dtype=np.int64, count=len(paths))
    if np.any(lengths == 0):
        raise ValueError(f"{what} of episode {int(np.argmax(lengths == 0))} is empty")
    flat = np.concatenate([np.asarray(p) for p in paths])
    if flat.ndim != 1 or flat.size != lengths.sum():
        raise ValueError(f"each {what} must be a 1-d array of global viewpoint indices")
    if not np.issubdtype(flat.dtype, np.integer):
        raise ValueError(f"{what} viewpoint indices must be integers, got dtype {flat.dtype}")
    flat = flat.astype(np.int64, copy=False)
    episode = np.repeat(np.arange(len(paths)), lengths)
    bad = (flat < 0) | (flat >= world.num_viewpoints)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"{what} of episode {int(episode[k])} has viewpoint index {int(flat[k])} outside "
            f"[0, {world.num_viewpoints})"
        )
    return flat, episode, lengths


def _drop_repeats(
    flat: np.ndarray, episode: np.ndarray, num: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Remove consecutive repeats within each episode (the first node of an episode always stays)."""
    keep = np.ones(len(flat), dtype=bool)
    keep[1:] = (flat[1:] != flat[:-1]) | (episode[1:] != episode[:-1])
    flat, episode = flat[keep], episode[keep]
    return flat, episode, np.bincount(episode, minlength=num).astype(np.int64)


def _starts(lengths: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)


def _check_same_scan(
    world: World,
    ref_flat: np.ndarray,
    ref_ep: np.ndarray,
    trj_flat: np.ndarray,
    trj_ep: np.ndarray,
    starts: np.ndarray,
) -> None:
    """Every node of an episode must lie in the scan of its reference start (distances are per scan)."""
    scan = world.scan_of[starts]
    for what, flat, ep in (("reference", ref_flat, ref_ep), ("trajectory", trj_flat, trj_ep)):
        bad = world.scan_of[flat] != scan[ep]
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"{what} of episode {int(ep[k])} leaves scan {world.scan_names[int(scan[ep[k]])]} "
                f"(viewpoint index {int(flat[k])} is in {world.scan_name_of(int(flat[k]))})"
            )


def _pad_last(flat: np.ndarray, episode: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Paths as a (max length, N) array, each padded by repeating its last node."""
    ends = np.cumsum(lengths) - 1
    out = np.repeat(flat[ends][None, :], int(lengths.max()), axis=0)
    out[np.arange(len(flat)) - _starts(lengths)[episode], episode] = flat
    return out


def _dtw(cost: np.ndarray, ref_len: np.ndarray, trj_len: np.ndarray) -> np.ndarray:
    """DTW(R, Q) per episode from a (Rmax, Qmax, N) cost tensor (recurrence in the module docstring)."""
    rmax, qmax, num = cost.shape
    # D carries the inf border row/column: D[i + 1, j + 1] is the docstring's D[i, j] (1-based).
    acc = np.full((rmax + 1, qmax + 1, num), np.inf)
    acc[0, 0] = 0.0
    best = np.empty(num)
    for i in range(rmax):
        prev, cur = acc[i], acc[i + 1]
        # The two terms from the previous row do not depend on this row, so take them at once.
        from_above = np.minimum(prev[:-1], prev[1:])  # min(D[i-1, j-1], D[i-1, j]) for every j
        cost_i = cost[i]
        for j in range(qmax):
            np.minimum(from_above[j], cur[j], out=best)
            np.add(cost_i[j], best, out=cur[j + 1])
    return acc[ref_len, trj_len, np.arange(num)]
