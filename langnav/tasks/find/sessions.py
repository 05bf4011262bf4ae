"""Lifelong ``find`` sessions (issue 36, as GOAT-Bench asks of its agents): several requests in the
same house without reset, each starting where the last one ended.

**Sessions.** :func:`build_find_sessions` draws, per house of a split, sessions of ``length``
requests for distinct targets (:func:`~langnav.tasks.find.data.house_targets`), each in the
annotator's words; the first starts at a room viewpoint ``min_distance_m`` … ``max_distance_m``
from its target, the later ones wherever the agent stopped.

**Memory.** With a :class:`~langnav.tasks.find.agent.Memory` the agent keeps, across the requests of a session, every object
instance it has seen (of any category) and every viewpoint it has looked from: a request for
something already seen is tried first, straight from where the agent stands, and viewpoints
already looked from are not searched again. Without one, each request starts from nothing but the
agent's position. :func:`evaluate_sessions` runs both on the same sessions and reports each
request's SR and SPL by its position in the session; the two agents' starts after the first
request are where each of them stopped, so SPL is measured from each agent's own start.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from langnav.config import validate
from langnav.errors import DataError
from langnav.tasks.find.agent import NO_COMPONENTS, AgentConfig, Components, HouseView, Memory, RoomOrder, episode_metrics, run_episode
from langnav.tasks.find.data import SPLITS, FindDataConfig, FindEpisode, house_targets, instance_viewpoints
from langnav.tasks.find.parse import Vocabulary, parse_request
from langnav.world.houses.house import House, priors_of
from langnav.world.houses.requests import Request, request_for
from langnav.world.houses.synth import SynthData


@dataclass(frozen=True)
class FindSession:
    """Requests for distinct instances of one house, in order; viewpoints are scan-local."""

    session_id: str
    split: str
    scan: str
    start: int
    requests: tuple[Request, ...]
    success: tuple[tuple[int, ...], ...]
    """Per request: the viewpoints that see its target within the success distance."""


def build_find_sessions(data: SynthData, config: FindDataConfig | None = None, *, sessions: int = 20,
                        length: tuple[int, int] = (5, 10)) -> dict[str, list[FindSession]]:  # fmt: skip
    """``sessions`` sessions per split of ``length[0]`` … ``length[1]`` requests (module docstring);
    a house with fewer targets gives shorter sessions, one with fewer than two none."""
    config = validate(config or FindDataConfig())
    lo, hi = length
    if not 2 <= lo <= hi:
        raise DataError(f"session length must be 2 <= min <= max, got {lo} … {hi}", record="sessions.length")
    if sessions < 1:
        raise DataError(f"sessions must be >= 1, got {sessions}", record="sessions.count")
    by_name = {h.name: h for h in data.houses}
    out: dict[str, list[FindSession]] = {}
    for split in SPLITS:
        houses = [by_name[n] for n in data.split_houses.get(split, [])]
        out[split] = []
        if not houses:
            continue
        per_house = [sessions // len(houses) + (k < sessions % len(houses)) for k in range(len(houses))]
        for house, n in zip(houses, per_house):
            rng = np.random.default_rng([config.seed, zlib.crc32(f"sessions/{split}/{house.name}".encode())])
            seen = instance_viewpoints(house, config.success_distance_m)
            targets = house_targets(house, config, seen)
            if len(targets) < 2:
                continue
            dist = house.scan.distances
            room_vps = np.asarray(house.vp_kind) == "room"
            for k in range(n):
                size = min(int(rng.integers(lo, hi + 1)), len(targets))
                order = [targets[i] for i in rng.permutation(len(targets))[:size]]
                d = dist[:, seen[order[0]]].min(axis=1)
                starts = np.flatnonzero((d >= config.min_distance_m) & (d <= config.max_distance_m) & np.isfinite(d) & room_vps)
                if not len(starts):
                    continue
                start = int(starts[int(rng.integers(len(starts)))])
                out[split].append(FindSession(f"{house.name}_{split}_session{k}", split, house.name, start,
                                              tuple(request_for(house, t, rng) for t in order),
                                              tuple(tuple(int(v) for v in seen[t]) for t in order)))  # fmt: skip
    return out


def run_session(view: HouseView, session: FindSession, config: AgentConfig, rooms: RoomOrder, vocab: Vocabulary, *,
                memory: bool, parts: Components = NO_COMPONENTS) -> list[tuple[dict[str, float], list[int]]]:  # fmt: skip
    """Per request of ``session``, in order: its metrics (:func:`episode_metrics`) and the path
    walked; each request starts where the previous one stopped."""
    h = view.house
    mem = Memory() if memory else None
    here, heading = session.start, 0.0
    out = []
    for k, (request, success) in enumerate(zip(session.requests, session.success)):
        best = float(h.scan.distances[here, list(success)].min())
        episode = FindEpisode(f"{session.session_id}_{k}", session.split, session.scan, here, heading, request, success, best)
        result = run_episode(view, episode, parse_request(request.text, vocab), config, rooms, memory=mem, parts=parts)
        out.append((episode_metrics(view, episode, result), result.path))
        here, heading = result.path[-1], result.heading
    return out


def evaluate_sessions(houses: Sequence[House], sessions: Sequence[FindSession], config: AgentConfig, rooms: RoomOrder, *,
                      success_distance_m: float, memory: bool, parts: Components = NO_COMPONENTS) -> tuple[list[str], np.ndarray, dict[str, np.ndarray]]:  # fmt: skip
    """(request ids, (N,) position of each request in its session from 0, {metric: (N,) values})
    of the agent over every request of ``sessions``, with or without memory (``parts``: the
    trained components its stages need)."""
    parts.check(config)
    by_name = {h.name: h for h in houses}
    views: dict[str, HouseView] = {}
    vocabularies: dict[int, Vocabulary] = {}
    ids, positions, rows = [], [], []
    for s in sessions:
        house = by_name[s.scan]
        view = views.get(s.scan) or views.setdefault(s.scan, HouseView.of(house, success_distance_m))
        priors = priors_of(house)
        vocab = vocabularies.setdefault(id(priors), Vocabulary.of(priors))
        for k, (metrics, _) in enumerate(run_session(view, s, config, rooms, vocab, memory=memory, parts=parts)):
            ids.append(f"{s.session_id}_{k}")
            positions.append(k)
            rows.append(metrics)
    keys = list(rows[0]) if rows else []
    return ids, np.array(positions, np.int64), {k: np.array([r[k] for r in rows]) for k in keys}
