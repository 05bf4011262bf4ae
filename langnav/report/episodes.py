"""Sample episodes of a run for the report: the best, the median and the worst by the split's
main per-episode metric (ties broken by the second), and a few drawn at random; each with the
house it ran in, its map and its step-by-step view.

The houses are rebuilt from the run's own ``world`` settings (the procedural generator is
deterministic in them), or loaded from the connectivity folder the run names; when that folder is
not there the report says so and draws no map.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from langnav.report.runs import Run

MAIN_METRICS = ("SR", "success", "accuracy", "SPL", "nDTW", "DTS", "NE")
"""The per-episode metrics that rank episodes, in order of preference (lower is better for DTS, NE)."""
LOWER_IS_BETTER = {"DTS", "NE", "TL"}
RANDOM_EPISODES = 3


@dataclass
class Step:
    """One step of an episode as the view shows it."""

    viewpoint: str
    room: str
    """The room type (procedural houses), else ""."""
    choices: int
    """Neighbours the agent could move to."""
    sees: list[str] = field(default_factory=list)
    """Object categories in its panorama (procedural houses)."""


@dataclass
class Sample:
    """One sampled episode."""

    why: str
    """``best``, ``median``, ``worst`` or ``random``."""
    id: str
    text: str
    """What the episode asked (its instruction, its goal), where the task says."""
    metrics: dict[str, float]
    scan: str
    steps: list[Step]
    png: bytes | None
    """Its map, or None when the world is not at hand."""


def ranking(run: Run, split: str) -> tuple[list[str], np.ndarray, list[str]]:
    """(ids, order best first, the metrics used) of a split's episodes."""
    ep = run.episodes[split]
    used = [m for m in MAIN_METRICS if m in ep.metrics][:2]
    if not used:
        used = sorted(ep.metrics)[:1]
    keys = [(-1.0 if m not in LOWER_IS_BETTER else 1.0) * np.nan_to_num(ep.column(m), nan=np.inf) for m in used]
    order = np.lexsort(tuple(reversed(keys))) if keys else np.arange(len(ep.ids))
    return list(ep.ids), order, used


class Worlds:
    """The houses of a run's world, built once per config."""

    def __init__(self, run: Run) -> None:
        self.run = run
        self.houses: dict[str, object] = {}
        self.scans: dict[str, object] = {}
        self.note = ""
        world = run.config.get("world") or {}
        try:
            if world.get("source", "procedural") == "procedural":
                from langnav.world.houses.synth import SynthConfig, build_houses
                from langnav.world.config import HOUSE_FIELDS

                synth = build_houses(SynthConfig(**{k: world[k] for k in HOUSE_FIELDS if k in world}))
                self.houses = {h.name: h for h in synth.houses}
                self.scans = {h.name: h.scan for h in synth.houses}
            else:
                folder = world.get("connectivity")
                if not folder or not Path(folder).is_dir():
                    self.note = f"no maps: the connectivity folder the run names ({folder}) is not here"
                    return
                from langnav.world import load_world

                self.scans = {s.name: s for s in load_world(folder).scans}
        except Exception as err:  # a config this version cannot rebuild: the report goes on without maps
            self.note = f"no maps: the run's world could not be rebuilt ({type(err).__name__}: {err})"

    def locate(self, viewpoint: str) -> str | None:
        """The scan holding a viewpoint id."""
        for name, scan in self.scans.items():
            if viewpoint in scan.index:
                return name
        return None


def episode_views(run: Run, split: str) -> tuple[dict, str]:
    """What each episode of a split asked (:meth:`langnav.tasks.base.Task.episode_views`, the task
    set up from the run's best checkpoint), and a note when that cannot be had."""
    checkpoint = run.path / "checkpoints" / "best.pt"
    if not checkpoint.is_file():
        return {}, "no requests or reference paths: the run has no checkpoints/best.pt"
    from langnav.tasks.base import load_run

    try:
        task = load_run(checkpoint, run.task).task
        task.setup(None)
        return task.episode_views(split), ""
    except Exception as err:  # a run this version cannot set up: the page goes on without them
        return {}, f"no requests or reference paths: the run's task could not be set up ({type(err).__name__}: {err})"


def samples(run: Run, split: str, worlds: Worlds, *, seed: int = 0, views: dict | None = None) -> list[Sample]:
    """The sampled episodes of a split that has per-episode results and trajectories (``views``:
    what each asked, by id)."""
    if split not in run.episodes:
        return []
    views = views or {}
    ids, order, _ = ranking(run, split)
    picks: list[tuple[str, int]] = []
    if len(order):
        picks = [("best", int(order[0])), ("median", int(order[len(order) // 2])), ("worst", int(order[-1]))]
        rest = [i for i in order.tolist() if i not in {p for _, p in picks}]
        rng = np.random.default_rng(seed)
        picks += [("random", int(i)) for i in rng.choice(rest, size=min(RANDOM_EPISODES, len(rest)), replace=False)] if rest else []
    ep = run.episodes[split]
    trajectories = run.trajectories.get(split, {})
    out = []
    seen: dict[str, list[list[str]]] = {}  # per house, what each viewpoint's panorama shows (drawn once)
    for why, i in picks:
        eid = ids[i]
        metrics = {m: float(ep.column(m)[i]) for m in ep.metrics}
        path = trajectories.get(eid, [])
        scan_name = worlds.locate(path[0]) if path else None
        steps, png = [], None
        view = views.get(eid)
        if scan_name is not None:
            scan = worlds.scans[scan_name]
            local = [scan.index[v] for v in path]
            house = worlds.houses.get(scan_name)
            if house is not None and scan_name not in seen:
                seen[scan_name] = _panorama_objects(house)
            steps = _steps(scan, house, local, seen.get(scan_name))
            reference = [scan.index[v] for v in view.path if v in scan.index] if view else []
            goals = [scan.index[v] for v in view.goals if v in scan.index] if view else []
            png = _map(scan, house, local, reference, goals)
        out.append(Sample(why, eid, view.text if view else "", metrics, scan_name or "", steps, png))
    return out


def _steps(scan, house, local: list[int], seen: list[list[str]] | None) -> list[Step]:
    out = []
    for v in local:
        room = house.room_type(v) if house is not None else ""
        out.append(Step(str(scan.viewpoints[v]), room, int(scan.degree[v]), seen[v] if seen is not None else []))
    return out


def _panorama_objects(house) -> list[list[str]]:
    """Per viewpoint, the categories of the objects visible in any of its 36 views."""
    from langnav.world.houses.perception import view_boxes

    boxes = view_boxes(house, house.priors)
    owners = boxes.owners() // 36
    out: list[set[str]] = [set() for _ in range(house.scan.num_viewpoints)]
    for vp, obj in zip(owners.tolist(), boxes.objects.tolist()):
        out[vp].add(house.objects[obj].category)
    return [sorted(s) for s in out]


def _map(scan, house, local: list[int], reference: list[int], goals: list[int]) -> bytes:
    from langnav.report.figures import graph_map, house_map

    if house is not None:
        return house_map(house, local, reference, goals)
    return graph_map(scan.positions, scan.edges, local, reference, goals)
