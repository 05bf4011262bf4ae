"""The ``find`` agent's evaluation: per episode SR (stopped where the described instance is seen
within the success distance), SPL, rooms tried, questions asked and success by stage — the
target's room reached, an instance of its category seen, the target chosen, the choice confirmed —
so that each failure is charged to one stage; and their means."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from langnav.tasks.find.agent import NO_COMPONENTS, AgentConfig, Components, HouseView, RoomOrder, episode_metrics, run_episode
from langnav.tasks.find.data import FindEpisode
from langnav.tasks.find.parse import Vocabulary, parse_request
from langnav.world.houses.house import House, priors_of


def evaluate_agent(houses: Sequence[House], episodes: Sequence[FindEpisode], config: AgentConfig, rooms: RoomOrder, *,
                   success_distance_m: float, parts: Components = NO_COMPONENTS) -> tuple[list[str], dict[str, np.ndarray]]:  # fmt: skip
    """(episode ids, {metric: per-episode values}) of the agent on ``episodes``; each request is
    read from its words (:func:`parse_request`), as a person's would be; ``parts``: the trained
    components the config's stages need."""
    parts.check(config)
    by_name = {h.name: h for h in houses}
    views: dict[str, HouseView] = {}
    vocabularies: dict[int, Vocabulary] = {}
    ids, rows = [], []
    for e in episodes:
        house = by_name[e.scan]
        if e.scan not in views:
            views[e.scan] = HouseView.of(house, success_distance_m)
        priors = priors_of(house)
        vocab = vocabularies.setdefault(id(priors), Vocabulary.of(priors))
        request = parse_request(e.text, vocab)
        out = run_episode(views[e.scan], e, request, config, rooms, parts=parts)
        ids.append(e.episode_id)
        rows.append(episode_metrics(views[e.scan], e, out))
    keys = list(rows[0]) if rows else []
    return ids, {k: np.array([r[k] for r in rows]) for k in keys}


def summary(metrics: dict[str, np.ndarray]) -> dict[str, float]:
    """The mean of every per-episode metric."""
    return {k: float(v.mean()) if len(v) else float("nan") for k, v in metrics.items()}
