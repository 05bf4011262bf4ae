"""Referring-expression scenes from the procedural houses: candidates in a view and an expression for one.

A **scene** is what a camera at a viewpoint sees horizontally: the visible objects are the
candidates, one of them the target, and the annotator's referring expression
(:func:`~langnav.world.houses.annotate.refer_to_object`, with left / right from the camera) singles
it out ("the small red mug left of the sink"). Two kinds, as the field's datasets:

* **sparse** (RefCOCO-like, about 3 candidates): one 60° view (640×480) seeing 2–``sparse_max``
  objects;
* **dense** (Visual-Genome-like, about 15): ``dense_views`` (5) neighbouring views side by side (a
  300°-wide 3200×480 image, boxes shifted by 640 per view) seeing ``dense_min``–``dense_max``
  objects (more are cut to the nearest ``dense_max``).

Each candidate carries the simulated perception of the object — a category one-hot, its colour as
RGB in [0, 1] with Gaussian noise (``colour_noise``), the log of its size (extent in metres) and its
distance from the camera (/10 m) — and its 5-d location ``[x1/W, y1/H, x2/W, y2/H, wh/WH]`` in its
image. The target is drawn uniformly among the candidates — in the ``distractor_kinds`` (sparse by
default) among those sharing their category with another candidate, as RefCOCO was collected — at
most one scene per (viewpoint, view, kind), at most ``scenes_per_house`` of each kind per house. Splits follow the houses:
``train`` from the training houses, ``val`` and ``test`` from the unseen ones, so val and test
objects, rooms and layouts are new.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np

from langnav.config import NonNegFloat, Range, Seed
from langnav.errors import DataError
from langnav.world.geometry import NUM_HEADINGS
from langnav.world.houses.annotate import refer_to_object
from langnav.world.houses.house import House, priors_of, shared_priors
from langnav.world.houses.perception import IMAGE_H, IMAGE_W, view_boxes
from langnav.world.houses.priors import Priors

KINDS = ("sparse", "dense")
HORIZON = NUM_HEADINGS  # elevation index 1 (level): views 12..23
LOCATION_DIM = 5


@dataclass
class SceneConfig:
    """How many scenes of which size."""

    scenes_per_house: Annotated[int, Range(ge=1, le=100_000)] = 150
    """Scenes of each kind per house (fewer where the house has fewer views of that size)."""
    kinds: list[str] = field(default_factory=lambda: list(KINDS))
    """Which kinds to build (``sparse``, ``dense``)."""
    sparse_max: Annotated[int, Range(ge=1, le=1000)] = 4
    """Most candidates of a sparse scene (at least 2; at most 1,000, as ``dense_max``)."""
    dense_views: Annotated[int, Range(ge=2, le=12)] = 5
    """Neighbouring horizontal views side by side in a dense scene (5: a 300°-wide image)."""
    dense_min: Annotated[int, Range(ge=1, le=1000)] = 10
    """Fewest candidates of a dense scene."""
    dense_max: Annotated[int, Range(ge=1, le=1000)] = 20
    """Most candidates of a dense scene (the nearest kept; at most 1,000)."""
    distractor_kinds: list[str] = field(default_factory=lambda: ["sparse"])
    """Kinds whose target always has another candidate of its category (RefCOCO's rule: every
    image holds two or more objects of the referred category, so the category alone is not enough)."""
    colour_noise: NonNegFloat = 0.08
    """Standard deviation of the noise on each colour channel (0..1 scale)."""
    seed: Seed = 0
    """Seed of the scene sampling, the targets and the expressions."""

    def invalid_fields(self):
        """Known kinds; a sensible dense range."""
        if any(k not in KINDS for k in self.distractor_kinds):
            yield "distractor_kinds", f"must list some of {', '.join(KINDS)} (or nothing)"
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            yield "kinds", f"must list some of {', '.join(KINDS)}"
        if len(set(self.kinds)) != len(self.kinds):
            yield "kinds", "must not list a kind twice"
        if self.sparse_max < 2:
            yield "sparse_max", "must be at least 2 (a sparse scene has two or more candidates)"
        if self.dense_max < self.dense_min:
            yield "dense_max", f"must be >= dense_min ({self.dense_min})"


@dataclass
class Scenes:
    """Scenes of one split as padded arrays.

    ``visual`` (S, K, Dv), ``location`` (S, K, 5), ``mask`` (S, K) valid candidates, ``category``
    (S, K) category index (-1 padding), ``target`` (S,) position of the target, ``count`` (S,)
    candidates, ``kind`` (S,) index into :data:`KINDS`, ``expressions`` and ``ids``."""

    visual: np.ndarray
    location: np.ndarray
    mask: np.ndarray
    category: np.ndarray
    target: np.ndarray
    count: np.ndarray
    kind: np.ndarray
    expressions: list[str]
    ids: list[str]

    def __len__(self) -> int:
        return len(self.target)


def visual_dim(priors: Priors) -> int:
    """Size of a candidate's visual feature: categories + RGB + log size + distance."""
    return len(priors.categories) + 5


def house_scenes(house: House, config: SceneConfig, rng: np.random.Generator, priors: Priors | None = None) -> list[dict]:
    """The scenes of one house as dicts (candidates' object indices, boxes, distances, target, expression)."""
    priors = priors or priors_of(house)
    boxes = view_boxes(house, priors)
    n = house.scan.num_viewpoints
    out: list[dict] = []
    for kind in config.kinds:
        half = config.dense_views // 2
        spans = (0,) if kind == "sparse" else tuple(range(-half, config.dense_views - half))
        options = []
        for v in range(n):
            for h in range(NUM_HEADINGS):
                objs, bxs, dist = [], [], []
                for k, dh in enumerate(spans):
                    o, b, d = boxes.view(v, HORIZON + (h + dh) % NUM_HEADINGS)
                    shifted = b.astype(np.float64).copy()
                    shifted[:, [0, 2]] += k * IMAGE_W
                    objs.append(o), bxs.append(shifted), dist.append(d)
                o, b, d = np.concatenate(objs), np.concatenate(bxs), np.concatenate(dist)
                _, first = np.unique(o, return_index=True)  # an object seen by two views counts once
                first = np.sort(first)
                o, b, d = o[first], b[first], d[first]
                if kind == "sparse" and not 2 <= len(o) <= config.sparse_max:
                    continue
                if kind == "dense":
                    if len(o) < config.dense_min:
                        continue
                    keep = np.sort(np.argsort(d, kind="stable")[: config.dense_max])
                    o, b, d = o[keep], b[keep], d[keep]
                if kind in config.distractor_kinds:
                    cats = np.array([house.objects[int(i)].category for i in o])
                    shared = np.array([(cats == c).sum() > 1 for c in cats])
                    if not shared.any():
                        continue
                else:
                    shared = np.ones(len(o), dtype=bool)
                options.append((v, h, o, b, d, shared))
        if not options:
            continue
        take = rng.choice(len(options), size=min(config.scenes_per_house, len(options)), replace=False)
        width = IMAGE_W * len(spans)
        for j in np.sort(take):
            v, h, o, b, d, shared = options[j]
            t = int(rng.choice(np.flatnonzero(shared)))
            cam = house.scan.positions[v]
            heading = h * 2 * math.pi / NUM_HEADINGS
            expression = refer_to_object(house, int(o[t]), o, rng, camera=cam, heading=heading)
            out.append({"id": f"{house.name}_{kind}_{v}_{h}", "house": house.name, "kind": kind, "objects": o, "boxes": b, "distance": d, "target": t, "expression": expression, "width": width})
    return out


def to_arrays(scenes: Sequence[dict], houses: dict[str, House], config: SceneConfig, rng: np.random.Generator, priors: Priors | None = None) -> Scenes:
    """Pad scene dicts into :class:`Scenes` (candidate features computed here, colour noise drawn from ``rng``)."""
    priors = priors or shared_priors(houses.values())
    if not scenes:
        raise DataError("no referring-expression scene: no view sees enough objects (scenes.kinds / sparse_max / dense_min)")
    for s in scenes:
        if not len(s["objects"]):
            raise DataError("no candidate object (a scene needs at least one, its target)", record=f"scene {s['id']}")
        if not 0 <= int(s["target"]) < len(s["objects"]):
            raise DataError(f"target {s['target']} is not one of its {len(s['objects'])} candidates", record=f"scene {s['id']}")
    cats = {c: k for k, c in enumerate(priors.categories)}
    C = len(cats)
    S, K = len(scenes), max(len(s["objects"]) for s in scenes)
    visual = np.zeros((S, K, C + 5), np.float32)
    location = np.zeros((S, K, LOCATION_DIM), np.float32)
    mask = np.zeros((S, K), bool)
    category = np.full((S, K), -1, np.int64)
    for i, s in enumerate(scenes):
        house = houses[s["house"]]
        k = len(s["objects"])
        mask[i, :k] = True
        for j, oi in enumerate(s["objects"]):
            o = house.objects[int(oi)]
            category[i, j] = cats[o.category]
            visual[i, j, cats[o.category]] = 1.0
            rgb = np.array(priors.colours[o.colour], np.float64) / 255.0
            visual[i, j, C : C + 3] = np.clip(rgb + rng.normal(0.0, config.colour_noise, 3), 0.0, 1.0) if config.colour_noise else rgb
            visual[i, j, C + 3] = math.log(max(float(o.extent), 1e-3))
            visual[i, j, C + 4] = float(s["distance"][j]) / 10.0
        b = np.asarray(s["boxes"], np.float64)
        W, H = float(s["width"]), float(IMAGE_H)
        location[i, :k] = np.stack([b[:, 0] / W, b[:, 1] / H, b[:, 2] / W, b[:, 3] / H, (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) / (W * H)], axis=1)
    return Scenes(
        visual=visual,
        location=location,
        mask=mask,
        category=category,
        target=np.array([s["target"] for s in scenes], np.int64),
        count=mask.sum(1),
        kind=np.array([KINDS.index(s["kind"]) for s in scenes], np.int64),
        expressions=[s["expression"] for s in scenes],
        ids=[s["id"] for s in scenes],
    )
