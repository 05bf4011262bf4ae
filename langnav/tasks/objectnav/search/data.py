"""ObjectNav episodes on the procedural houses: "find a toilet" from a random start.

**Success viewpoints.** An object category's success viewpoints in a house are the viewpoints from
which some instance of it is *visible* — on the camera's floor, no wall between, inside one of the
36 views (:func:`~langnav.world.houses.perception.view_boxes`, line of sight) — within
``success_distance_m`` (straight-line, camera to the object's centre). The default, 2.0 m, is
fitted to the graph: its edges are 2.1 m long (median), and 97 % of the objects of the default
houses are seen from some viewpoint within 2 m (28 % within 1 m, the reference's continuous-world
value, which would leave most instances unreachable on a graph).

**Episodes.** In a house of the split, a goal category (among ``categories``, default every category
of the priors) present in the house with at least one *reachable* success viewpoint, and a start
viewpoint whose geodesic distance to the nearest success viewpoint (the episode's ``start_dts_m``)
lies in ``[min_distance_m, max_distance_m]`` (1–20 m by default), with a uniform heading. Pairs
are drawn uniformly among every (start, category) pair that qualifies, spread evenly over the
split's houses. A (house, category) pair with no success viewpoint reachable from a start in that
distance range is skipped and counted (:attr:`ObjectNavData.skipped`), never trained on.

**Goals fixed per house** (``goals_per_house`` k > 0): each house keeps k goal categories, drawn
once from those it can serve (its own stream: the data seed and the house name), and every episode
of that house seeks one of them — the starts vary, the goals stay, as the reference's episodes do,
so that an agent can memorise where a training house keeps its goals. 0 (the default): every
category the house can serve.

**Splits.** The training houses are the first ``train_houses`` of the synth train split (few by
default, so that memorising them is visible); ``train`` and ``val_seen`` episodes are drawn in
them, ``val_unseen`` and ``test`` in the unseen houses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np

from langnav.config import PosFloat, Range, Seed, validate
from langnav.errors import DataError, InvalidArgumentError
from langnav.world.houses.house import House, priors_of
from langnav.world.houses.perception import view_boxes
from langnav.world.houses.priors import Priors, load_priors
from langnav.world.houses.synth import SynthData
from langnav.world.world import World

SPLITS = ("train", "val_seen", "val_unseen", "test")


@dataclass
class ObjectNavDataConfig:
    """Which houses, categories and distances; how many episodes."""

    train_houses: Annotated[int, Range(ge=1, le=1000)] = 8
    """Training houses (the first of the synth train split): few, so memorisation shows."""
    train_episodes: Annotated[int, Range(ge=1, le=1_000_000)] = 4000
    """Episodes in train."""
    val_episodes: Annotated[int, Range(ge=1, le=100_000)] = 300
    """Episodes in each of val_seen, val_unseen and test."""
    categories: list[str] = field(default_factory=list)
    """Goal categories (empty: every category of the priors)."""
    success_distance_m: PosFloat = 2.0
    """An instance counts as found from a viewpoint that sees it within this distance (m)."""
    min_distance_m: Annotated[float, Range(ge=0.0)] = 1.0
    """Shortest geodesic distance (m) from the start to the nearest success viewpoint."""
    max_distance_m: PosFloat = 20.0
    """Longest such distance (m)."""
    goals_per_house: Annotated[int, Range(ge=0, le=1000)] = 0
    """Goal categories each house keeps for all its episodes (0: every category it can serve)."""
    seed: Seed = 0
    """Seed of the episode sampling."""

    def invalid_fields(self):
        """A non-empty distance range."""
        if self.max_distance_m < self.min_distance_m:
            yield "max_distance_m", f"must be >= min_distance_m ({self.min_distance_m:g})"


@dataclass(frozen=True)
class ObjectNavEpisode:
    """One episode; viewpoints are global indices of the world."""

    episode_id: str
    split: str
    scan: str
    start: int
    heading: float
    category: str
    start_dts_m: float
    """Geodesic distance from the start to the nearest success viewpoint (what SPL divides by)."""
    layout: int = -1
    """THDA: the insertion layout of the house (-1: the house as it is)."""
    inserted: int = -1
    """THDA: the inserted goal searched for (a slot of the task's goal tables; -1: the house's own
    objects of ``category``)."""


@dataclass
class ObjectNavData:
    """Success viewpoints of every (house, category) and the episodes of every split.

    ``success[(scan_index, category_index)]`` holds the global viewpoints that see an instance
    within the success distance; ``skipped`` counts (house, category) pairs with instances but no
    reachable success viewpoint from any start."""

    world: World
    categories: tuple[str, ...]
    success: dict[tuple[int, int], np.ndarray]
    episodes: dict[str, list[ObjectNavEpisode]]
    split_houses: dict[str, list[str]]
    skipped: int = 0

    def success_table(self) -> np.ndarray:
        """(V, C) bool: viewpoint v is a success viewpoint of category c in its house."""
        table = np.zeros((self.world.num_viewpoints, len(self.categories)), dtype=bool)
        for (_, c), vps in self.success.items():
            table[vps, c] = True
        return table


def success_viewpoints(house: House, distance_m: float, priors: Priors | None = None) -> dict[str, np.ndarray]:
    """Per category present in ``house``: the local viewpoints that see an instance within
    ``distance_m`` (sorted; possibly empty)."""
    priors = priors or priors_of(house)
    boxes = view_boxes(house, priors)
    owners = boxes.owners() // 36
    near = boxes.distance <= distance_m
    cats = np.array([o.category for o in house.objects])
    out: dict[str, np.ndarray] = {}
    for c in np.unique(cats):
        hit = near & (cats[boxes.objects] == c)
        out[str(c)] = np.unique(owners[hit])
    return out


def goal_distances(world: World, scan: int, targets: np.ndarray) -> np.ndarray:
    """(n,) geodesic distance from every viewpoint of scan ``scan`` to the nearest of ``targets`` (scan-local)."""
    d = world.scans[scan].distances[:, targets]
    return d.min(axis=1) if d.shape[1] else np.full(d.shape[0], np.inf)


def build_episodes(data: SynthData, config: ObjectNavDataConfig | None = None) -> ObjectNavData:
    """Success viewpoints and episodes of every split (module docstring)."""
    config = validate(config or ObjectNavDataConfig())
    priors = load_priors(data.config.priors)
    all_cats = tuple(priors.categories)
    if config.categories:
        unknown = [c for c in config.categories if c not in all_cats]
        if unknown:
            raise InvalidArgumentError(f"objectnav categories: unknown category {unknown[0]!r}; categories: {', '.join(all_cats)}")
        repeated = sorted({c for c in config.categories if config.categories.count(c) > 1})
        if repeated:
            raise InvalidArgumentError(f"objectnav categories: {repeated[0]!r} is listed twice")
        cats = tuple(config.categories)
    else:
        cats = all_cats
    cat_index = {c: k for k, c in enumerate(cats)}
    train_names = list(data.split_houses["train"])[: config.train_houses]
    houses_of = {"train": train_names, "val_seen": train_names, "val_unseen": list(data.split_houses["val_unseen"]), "test": list(data.split_houses["test"])}
    by_name = {h.name: h for h in data.houses}
    world = data.world
    success: dict[tuple[int, int], np.ndarray] = {}
    pairs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    skipped = 0
    for name in dict.fromkeys(n for names in houses_of.values() for n in names):
        s = world.scan_index(name)
        lo = int(world.offsets[s])
        starts, types, dts = [], [], []
        for c, vps in success_viewpoints(by_name[name], config.success_distance_m, priors).items():
            if c not in cat_index:
                continue
            d = goal_distances(world, s, vps)
            ok = np.isfinite(d) & (d >= config.min_distance_m) & (d <= config.max_distance_m)
            if not len(vps) or not ok.any():
                skipped += 1
                continue
            success[(s, cat_index[c])] = vps + lo
            idx = np.flatnonzero(ok)
            starts.append(idx + lo), types.append(np.full(len(idx), cat_index[c])), dts.append(d[idx])
        if not starts:
            which = f"none of the goal categories ({', '.join(cats)})" if config.categories else "no category"
            raise DataError(f"house {name} has no ObjectNav episode: {which} is seen from a viewpoint {config.min_distance_m:g}..{config.max_distance_m:g} m from a start")
        if config.goals_per_house:
            served = sorted({int(t[0]) for t in types})
            own = np.random.default_rng([config.seed, *name.encode()])
            keep = set(own.choice(served, size=min(config.goals_per_house, len(served)), replace=False).tolist())
            chosen = [k for k, t in enumerate(types) if int(t[0]) in keep]
            starts, types, dts = [starts[k] for k in chosen], [types[k] for k in chosen], [dts[k] for k in chosen]
        pairs[name] = (np.concatenate(starts), np.concatenate(types), np.concatenate(dts))
    rng = np.random.default_rng(config.seed)
    used: dict[str, np.ndarray] = {n: np.zeros(len(p[0]), dtype=bool) for n, p in pairs.items()}
    episodes: dict[str, list[ObjectNavEpisode]] = {}
    first = 0
    for split in SPLITS:
        count = config.train_episodes if split == "train" else config.val_episodes
        reuse = split == "train" and config.goals_per_house > 0
        reserve = -(-config.val_episodes // max(1, len(houses_of["val_seen"]))) if reuse else 0  # val_seen's pairs per house
        episodes[split] = _sample(split, houses_of[split], count, pairs, used, rng, cats, world, first, reuse=reuse, reserve=reserve)
        first += count
    return ObjectNavData(world=world, categories=cats, success=success, episodes=episodes, split_houses=houses_of, skipped=skipped)


def _sample(
    split: str, houses: Sequence[str], count: int, pairs, used, rng: np.random.Generator, cats, world: World, first: int, *, reuse: bool = False, reserve: int = 0
) -> list[ObjectNavEpisode]:
    """``count`` episodes spread evenly over ``houses``; a (start, category) pair is used once across
    splits — except that with ``reuse`` (training with goals fixed per house, whose pairs are few) a
    house short of pairs deals its own again, each with a fresh heading, keeping ``reserve`` pairs
    of each house out of it (for val_seen)."""
    quota = np.full(len(houses), count // len(houses), dtype=np.int64)
    quota[: count % len(houses)] += 1
    out: list[ObjectNavEpisode] = []
    for name, q in zip(houses, quota.tolist()):
        starts, types, dts = pairs[name]
        free = np.flatnonzero(~used[name])
        if reuse and len(free) - reserve < q:
            own = rng.permutation(free)[: max(0, len(free) - reserve)]
            if not len(own):
                raise InvalidArgumentError(f"objectnav {split}: house {name} has {len(free)} (start, category) pairs, all kept for val_seen: ask for fewer val_episodes or more goals_per_house")
            take = np.concatenate([own, rng.choice(own, size=q - len(own), replace=True)])
        elif len(free) < q:
            raise InvalidArgumentError(f"objectnav {split}: house {name} has {len(free)} unused (start, category) pairs, fewer than the {q} episodes asked of it: ask for fewer episodes or more houses")
        else:
            take = rng.choice(free, size=q, replace=False)
        used[name][take] = True
        for k in take:
            out.append(
                ObjectNavEpisode(
                    episode_id=f"{first + len(out)}_0",
                    split=split,
                    scan=name,
                    start=int(starts[k]),
                    heading=round(float(rng.uniform(0.0, 2 * math.pi)), 3),
                    category=cats[int(types[k])],
                    start_dts_m=float(dts[k]),
                )
            )
    return out
