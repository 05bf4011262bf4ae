"""THDA (Treasure Hunt Data Augmentation): object-search episodes for objects inserted into the
training houses, of categories no house has, for pre-training.

A **layout** inserts 1–5 categories of :data:`INSERTED_CATEGORIES` (``min_categories`` ..
``max_categories``), up to ``max_copies`` copies each, into a training house, each copy beside a
distinct free viewpoint (a room viewpoint, not a doorway or stair): ``offset_m`` from it in a
direction no wall blocks, at the category's height above the floor. Every house gets
``layouts_per_house`` layouts, drawn from a generator seeded by (``seed``, house seed, layout).

Each inserted category of a layout is one goal (an *inserted slot* of
:class:`~langnav.tasks.objectnav.search.goals.GoalTables`), with the tables the house's own objects have:
the detector's share and distance per view — the same noisy detector (misses, the share and depth
factors, and false positives of the category at the rate a category not in view gets them), or the
ground truth — and the success viewpoints, which see a copy within the success distance (the relaxed
success of the reference: near *the inserted object*). Episodes start 1–20 m (the data config's
range) from the nearest success viewpoint; a goal with no start in range is skipped and counted.
Only the goal's own channel reaches a GoalSeg agent, so the other inserted categories of a layout
are the goals of other episodes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np

from langnav.config import MAX_EPISODES, PosFloat, Range, Seed, validate
from langnav.errors import InvalidArgumentError
from langnav.tasks.objectnav.search.data import ObjectNavDataConfig, ObjectNavEpisode, goal_distances
from langnav.tasks.objectnav.search.detector import DetectorConfig, true_distances
from langnav.world.houses.house import House, HouseObject
from langnav.world.houses.perception import NUM_VIEWS, category_shares, view_boxes
from langnav.world.houses.plan import FLOOR_HEIGHT_M, segments_blocked
from langnav.world.houses.priors import Category, Priors
from langnav.world.world import World

INSERTED_CATEGORIES: dict[str, tuple[float, float]] = {
    "treasure chest": (0.7, 0.35), "trophy": (0.35, 0.9), "globe": (0.4, 0.85), "guitar": (1.0, 0.5),
    "drum": (0.6, 0.35), "lantern": (0.35, 0.8), "kettle": (0.3, 0.9), "statue": (0.8, 0.6),
    "basket": (0.5, 0.3), "telescope": (1.2, 0.8), "rocking horse": (1.0, 0.5), "birdcage": (0.5, 1.0),
}  # fmt: skip
"""Categories THDA inserts (none of them in the houses): size (m) and height of the centre above
the floor (m)."""


@dataclass
class THDAConfig:
    """Inserted-object episodes."""

    layouts_per_house: Annotated[int, Range(ge=1, le=10_000)] = 32
    """Insertion layouts per training house."""
    min_categories: Annotated[int, Range(ge=1, le=len(INSERTED_CATEGORIES))] = 1
    """Fewest inserted categories in a layout."""
    max_categories: Annotated[int, Range(ge=1, le=len(INSERTED_CATEGORIES))] = 5
    """Most inserted categories in a layout."""
    max_copies: Annotated[int, Range(ge=1, le=20)] = 3
    """Most copies of a category in a layout (1 .. this, uniformly)."""
    offset_m: PosFloat = 0.5
    """Distance (m) of an inserted object from the free viewpoint it stands by."""
    episodes: Annotated[int, Range(ge=1, le=MAX_EPISODES)] = 4000
    """Pre-training episodes (the ``thda`` data of a stage)."""
    seed: Seed = 0
    """Seed of the layouts and episodes."""
    categories: list[str] = field(default_factory=lambda: list(INSERTED_CATEGORIES))
    """Categories to insert (names of :data:`INSERTED_CATEGORIES`)."""

    def invalid_fields(self):
        """Known categories, a non-empty range of categories per layout."""
        unknown = [c for c in self.categories if c not in INSERTED_CATEGORIES]
        if unknown:
            yield "categories", f"has an unknown inserted category {unknown[0]!r} (categories: {', '.join(INSERTED_CATEGORIES)})"
        elif not self.categories:
            yield "categories", "is empty: THDA needs a category to insert"
        if self.max_categories < self.min_categories:
            yield "max_categories", f"must be >= min_categories ({self.min_categories})"
        elif self.min_categories > len(self.categories):
            yield "min_categories", f"is {self.min_categories}, more than the {len(self.categories)} categories to insert"


def extended_priors(priors: Priors, names: list[str]) -> Priors:
    """The priors with the inserted categories added (so perception can place their boxes)."""
    clash = sorted(set(names) & set(priors.categories))
    if clash:
        raise InvalidArgumentError(f"THDA category {clash[0]!r} is already a category of the houses; inserted categories must be new")
    extra = {n: Category(name=n, size=INSERTED_CATEGORIES[n][0], height=INSERTED_CATEGORIES[n][1], placement="any") for n in names}
    return dataclasses.replace(priors, categories={**priors.categories, **extra})


def insert_layout(house: House, config: THDAConfig, rng: np.random.Generator) -> list[HouseObject]:
    """One layout's inserted objects (module docstring)."""
    free = np.flatnonzero(np.asarray(house.vp_kind) == "room")
    names = list(config.categories)
    k = int(rng.integers(config.min_categories, min(config.max_categories, len(names)) + 1))
    chosen = [names[i] for i in rng.choice(len(names), size=k, replace=False)]
    copies = [int(rng.integers(1, config.max_copies + 1)) for _ in chosen]
    spots = rng.choice(free, size=min(sum(copies), len(free)), replace=False)
    pos = house.scan.positions
    objects: list[HouseObject] = []
    it = iter(spots.tolist())
    for name, n in zip(chosen, copies):
        size, height = INSERTED_CATEGORIES[name]
        for _ in range(n):
            vp = next(it, None)
            if vp is None:
                break
            floor = int(house.vp_floor[vp])
            walls = house.plan.walls[house.plan.walls[:, 4] == floor, :4]
            angles = rng.uniform(0, 2 * math.pi) + np.arange(8) * (math.pi / 4)
            ends = pos[vp, :2] + config.offset_m * np.stack([np.sin(angles), np.cos(angles)], 1)
            ok = np.flatnonzero(~segments_blocked(np.repeat(pos[vp : vp + 1, :2], 8, 0), ends, walls))
            x, y = ends[ok[0]] if len(ok) else pos[vp, :2]
            objects.append(HouseObject(len(objects), name, "none", "medium", float(x), float(y), floor * FLOOR_HEIGHT_M + height, size, int(house.vp_room[vp])))
    return objects


def _noisy(share: np.ndarray, dist: np.ndarray, view_depth: np.ndarray, detector: DetectorConfig, rate: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The noisy detector on one inserted category's (n, 36) share and distance tables."""
    visible = share > 0
    keep = visible & (rng.random(share.shape) >= detector.miss_rate)
    out = np.where(keep, share * rng.uniform(0.7, 1.3, share.shape), 0.0)
    far = np.where(keep, dist * rng.uniform(0.85, 1.15, share.shape), np.inf)
    fp = ~visible & (rng.random(share.shape) < rate)
    out = np.where(fp, rng.uniform(0.05, 0.3, share.shape), out)
    far = np.where(fp, view_depth * rng.uniform(0.85, 1.15, share.shape), far)
    return out, far


def build_inserted(
    houses: list[House], world: World, priors: Priors, view_depth: dict[str, np.ndarray], *, vocabulary: list[str], data: ObjectNavDataConfig,
    thda: THDAConfig, detector: DetectorConfig | None,
) -> tuple[list[dict[str, np.ndarray]], list[ObjectNavEpisode], int]:
    """The inserted goals of ``houses`` (per-slot table dicts for
    :meth:`~langnav.tasks.objectnav.search.goals.InsertedGoals.stack`, each with the goal's
    ground-truth ``true_share`` beside the detector's ``share``), ``thda.episodes`` episodes (their
    ``inserted`` field indexes the slots) and how many goals were skipped. ``vocabulary`` is the
    goal vocabulary (inserted categories are looked up in it); ``detector`` None means ground truth;
    ``view_depth[house]`` is (n, 36) mean depth (m) per view."""
    validate(thda)
    names = list(thda.categories)
    ext = extended_priors(priors, names)
    col = {n: list(ext.categories).index(n) for n in names}
    rate = 0.0 if detector is None else detector.false_positive_rate * (1.0 - detector.confusion_share) / len(ext.categories)
    parts: list[dict[str, np.ndarray]] = []
    starts: list[tuple[int, np.ndarray, np.ndarray]] = []
    skipped = 0
    for house in houses:
        s = world.scan_index(house.name)
        lo = int(world.offsets[s])
        for layout in range(thda.layouts_per_house):
            rng = np.random.default_rng([thda.seed, int(house.seed) % (2**63), layout])
            objects = insert_layout(house, thda, rng)
            inserted = dataclasses.replace(house, objects=objects)
            boxes = view_boxes(inserted, ext)
            cats = np.array([col[o.category] for o in objects], np.int64)
            shares = category_shares(boxes, cats, len(ext.categories))
            dists = true_distances(inserted, boxes, ext)
            owners = boxes.owners() // NUM_VIEWS
            for name in dict.fromkeys(o.category for o in objects):
                c = col[name]
                hit = (boxes.distance <= data.success_distance_m) & (cats[boxes.objects] == c)
                success = np.unique(owners[hit])
                d = goal_distances(world, s, success)
                ok = np.flatnonzero(np.isfinite(d) & (d >= data.min_distance_m) & (d <= data.max_distance_m))
                if not len(ok):
                    skipped += 1
                    continue
                true_share = share = shares[..., c]
                dist = dists[..., c].astype(np.float64)
                if detector is not None:
                    share, dist = _noisy(share, dist, view_depth[house.name], detector, rate, rng)
                flags = np.zeros(len(d), bool)
                flags[success] = True
                nearest = success[np.argmin(world.scans[s].distances[:, success], axis=1)] + lo
                parts.append({"first": lo, "category": vocabulary.index(name), "share": share, "proximity": np.where(np.isfinite(dist), 1.0 / (1.0 + dist), 0.0),
                              "success": flags, "dts": d, "near": nearest, "true_share": true_share})  # fmt: skip
                starts.append((layout, ok + lo, d[ok]))
    if not parts:
        raise InvalidArgumentError("THDA: no inserted object is seen within the success distance from a start in range; raise layouts_per_house or the distance range")
    rng = np.random.default_rng([thda.seed, 1])
    episodes = []
    for k in range(thda.episodes):
        slot = int(rng.integers(len(parts)))
        layout, vps, d = starts[slot]
        j = int(rng.integers(len(vps)))
        scan = world.scans[world.scan_of[vps[j]]].name
        episodes.append(ObjectNavEpisode(f"thda_{k}", "thda", scan, int(vps[j]), round(float(rng.uniform(0, 2 * math.pi)), 3), vocabulary[parts[slot]["category"]], float(d[j]), layout=layout, inserted=slot))
    return parts, episodes, skipped
