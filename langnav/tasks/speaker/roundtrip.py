"""Round trip: how well does a trained follower follow the speaker's instructions?

Every route of a split gets one instruction from the speaker; the follower walks it from the
route's start and is scored with the R2R metrics against the route. The same follower on one human
instruction per route (the first) is scored beside it, so the two success rates compare the
instructions, not the follower.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from torch import nn

from langnav.tasks.kit.evaluate import evaluate_results
from langnav.tasks.kit.episodes import EpisodeSet
from langnav.tasks.kit.route_data import RouteFollower


def one_per_route(data: EpisodeSet) -> list:
    """The first episode of every path_id, in order."""
    seen: set[str] = set()
    out = []
    for e in data.episodes:
        if e.path_id not in seen:
            seen.add(e.path_id)
            out.append(e)
    return out


def round_trip(task: RouteFollower, follower: nn.Module, data: EpisodeSet, texts: Mapping[str, str]) -> dict[str, dict[str, float]]:
    """R2R metrics of ``follower`` on the speaker's ``texts`` (by path_id) and on the first human
    instruction of the same routes: ``{"speaker": ..., "human": ...}``."""
    human = one_per_route(data)
    missing = [e.path_id for e in human if e.path_id not in texts]
    if missing:
        raise ValueError(f"no speaker instruction for {len(missing)} routes, e.g. path_id {missing[0]}")
    spoken = [dataclasses.replace(e, instr_id=f"{e.path_id}_speaker", instruction=texts[e.path_id]) for e in human]
    out = {}
    for name, eps in (("speaker", spoken), ("human", human)):
        arrays = task.episode_set(eps)
        results = task.predict(follower, arrays)
        r = task.config.task.success_radius
        out[name] = evaluate_results(task.world, eps, results, success_radius=r, file=f"<round trip, {name} instructions>").summary
    return out
