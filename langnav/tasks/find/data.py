"""Episodes of the ``find`` task: in a house of the split, a request for one object instance in
words (:func:`langnav.world.houses.requests.request_for`) and a start viewpoint.

**Success.** An instance is found from a viewpoint that sees *it* — not another instance of its
category — within ``success_distance_m`` (:func:`instance_viewpoints`: line of sight inside one of
the 36 views, :func:`~langnav.world.houses.perception.view_boxes`); an episode succeeds when the
agent stops at one.

**Targets.** Every object of a category in ``categories`` (default: the small objects people ask
for, :data:`DEFAULT_CATEGORIES`, where the house has them) that some viewpoint sees within the
success distance; ``distractors_only`` keeps the targets whose category has another instance in
the house (the requests that must tell instances apart). A start is drawn among the viewpoints
``min_distance_m`` … ``max_distance_m`` (geodesic) from the nearest success viewpoint, with a
uniform heading.

**Splits.** As every task: ``train`` and ``val_seen`` in the training houses, ``val_unseen`` and
``test`` in the unseen ones (:func:`langnav.world.houses.synth.build_houses`); the episodes of a
split are spread evenly over its houses, each drawn from the data seed and the house's name.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from pathlib import Path
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np

from langnav.config import PosFloat, Range, Seed, validate
from langnav.errors import DataError
from langnav.world.houses.house import House, priors_of
from langnav.world.houses.perception import ViewBoxes, view_boxes
from langnav.world.houses.requests import Request, request_for
from langnav.world.houses.synth import SynthData

SPLITS = ("train", "val_seen", "val_unseen", "test")
DEFAULT_CATEGORIES = ("cup", "book", "remote", "cell phone", "bottle", "vase", "toothbrush", "pillow", "laptop", "clock", "handbag", "shoe",
                      "teddy bear", "scissors", "bowl", "plate", "wine glass", "hat", "backpack", "umbrella")  # fmt: skip
"""The objects people ask a robot to find (those of the prior table that a house has)."""


@dataclass
class FindDataConfig:
    """Which objects are asked for, from how far, and how many episodes."""

    categories: list[str] = field(default_factory=lambda: list(DEFAULT_CATEGORIES))
    """Categories a request may ask for (those the houses have)."""
    distractors_only: bool = False
    """Only targets whose category has another instance in the house."""
    success_distance_m: PosFloat = 1.5
    """The target counts as found from a viewpoint that sees it within this distance (m)."""
    min_distance_m: Annotated[float, Range(ge=0.0)] = 3.0
    """Shortest geodesic distance (m) from the start to the nearest success viewpoint."""
    max_distance_m: PosFloat = 30.0
    """Longest such distance (m)."""
    train_episodes: Annotated[int, Range(ge=1, le=1_000_000)] = 2000
    val_episodes: Annotated[int, Range(ge=1, le=100_000)] = 300
    """Episodes in each of val_seen, val_unseen and test."""
    seed: Seed = 0

    def invalid_fields(self):
        """A non-empty distance range and something to ask for."""
        if self.max_distance_m < self.min_distance_m:
            yield "max_distance_m", f"must be >= min_distance_m ({self.min_distance_m:g})"
        if not self.categories:
            yield "categories", "must name at least one category"


@dataclass(frozen=True)
class FindEpisode:
    """One request and where the agent starts; viewpoints are scan-local."""

    episode_id: str
    split: str
    scan: str
    start: int
    heading: float
    request: Request
    success: tuple[int, ...]
    """The viewpoints that see the target within the success distance."""
    start_dts_m: float
    """Geodesic distance from the start to the nearest of them."""

    @property
    def text(self) -> str:
        return self.request.text


def instance_viewpoints(house: House, distance_m: float, boxes: ViewBoxes | None = None) -> list[np.ndarray]:
    """Per object of ``house``: the local viewpoints that see it within ``distance_m`` (sorted);
    ``boxes``: the house's :func:`view_boxes`, when already computed."""
    boxes = boxes if boxes is not None else view_boxes(house, house.priors)
    owners = boxes.owners() // 36
    near = boxes.distance <= distance_m
    out = [np.zeros(0, np.int64) for _ in house.objects]
    for obj in np.unique(boxes.objects[near]).tolist():
        out[obj] = np.unique(owners[near & (boxes.objects == obj)])
    return out


def house_targets(house: House, config: FindDataConfig, seen: list[np.ndarray]) -> list[int]:
    """The objects of ``house`` a request may ask for (module docstring)."""
    cats = [o.category for o in house.objects]
    wanted = set(config.categories)
    return [
        i for i, c in enumerate(cats)
        if c in wanted and len(seen[i]) and (not config.distractors_only or cats.count(c) > 1)
    ]  # fmt: skip


def build_find_episodes(data: SynthData, config: FindDataConfig | None = None) -> dict[str, list[FindEpisode]]:
    """The episodes of every split (module docstring)."""
    config = validate(config or FindDataConfig())
    known = {c for h in data.houses for c in priors_of(h).categories}
    unknown = sorted(set(config.categories) - known)
    if unknown:
        raise DataError(f"categories {unknown} are not in the houses' prior table (it has {', '.join(sorted(known)[:8])}, ...)", record="data.categories")
    by_name = {h.name: h for h in data.houses}
    out: dict[str, list[FindEpisode]] = {}
    for split in SPLITS:
        names = data.split_houses.get(split, [])
        count = config.train_episodes if split == "train" else config.val_episodes
        out[split] = _split_episodes(split, [by_name[n] for n in names], count, config)
    return out


def _split_episodes(split: str, houses: Sequence[House], count: int, config: FindDataConfig) -> list[FindEpisode]:
    if not houses:
        return []
    per_house = [count // len(houses) + (k < count % len(houses)) for k in range(len(houses))]
    episodes: list[FindEpisode] = []
    for house, n in zip(houses, per_house):
        rng = np.random.default_rng([config.seed, zlib.crc32(f"{split}/{house.name}".encode())])
        seen = instance_viewpoints(house, config.success_distance_m)
        targets = house_targets(house, config, seen)
        dist = house.scan.distances
        pairs = []
        for t in targets:
            d = dist[:, seen[t]].min(axis=1)
            starts = np.flatnonzero((d >= config.min_distance_m) & (d <= config.max_distance_m) & np.isfinite(d) & (np.asarray(house.vp_kind) == "room"))
            if len(starts):
                pairs.append((t, starts, d))
        if not pairs:
            continue
        for k in range(n):
            t, starts, d = pairs[int(rng.integers(len(pairs)))]
            start = int(starts[int(rng.integers(len(starts)))])
            request = request_for(house, t, rng)
            episodes.append(FindEpisode(f"{house.name}_{split}_{k}", split, house.name, start, round(float(rng.uniform(0, 2 * np.pi)), 3), request,
                                        tuple(int(v) for v in seen[t]), float(d[start])))  # fmt: skip
    return episodes


REQUEST_KEYS = ("episode_id", "scan", "start", "request", "target")
"""The keys of a record of a requests file (:func:`read_requests`)."""


def read_requests(path: str | Path, houses: Sequence[House], success_distance_m: float) -> tuple[list[FindEpisode], list[str]]:
    """A person's requests from a JSON file: a list of ``{"episode_id", "scan", "start", "request",
    "target"}`` records — the house, the start viewpoint (its id or local index), the words, and the
    object meant (its index in ``house.objects``). Returns the episodes and a note per record with
    words the agent does not know. A record that cannot be used is a :class:`DataError` naming the
    file, the record and the fault: a missing or unknown key, a house or viewpoint not in the
    world, a target that is no object of the house or that no viewpoint sees, or words that name
    no object, name another category than the target's, or contradict themselves."""
    import json

    from langnav.tasks.find.parse import RequestError, Vocabulary, parse_request

    path = Path(path)
    try:
        records = json.loads(path.read_text())
    except OSError as err:
        raise DataError(f"cannot read it ({err.strerror or err})", file=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(f"not JSON ({err})", file=path) from None
    if not isinstance(records, list) or not records:
        raise DataError("expected a non-empty JSON list of request records", file=path)
    by_name = {h.name: h for h in houses}
    seen_cache: dict[str, list[np.ndarray]] = {}
    episodes, notes = [], []
    for k, rec in enumerate(records):
        where = f"record {k}"
        if not isinstance(rec, dict):
            raise DataError(f"a record must be an object with keys {', '.join(REQUEST_KEYS)}", file=path, record=where)
        missing = [key for key in REQUEST_KEYS if key not in rec]
        extra = sorted(set(rec) - set(REQUEST_KEYS))
        if missing or extra:
            raise DataError(f"{'missing key ' + repr(missing[0]) if missing else 'unknown key ' + repr(extra[0])} (keys: {', '.join(REQUEST_KEYS)})", file=path, record=where)
        where = f"record {k} ({str(rec['episode_id'])[:40]})"
        house = by_name.get(rec["scan"]) if isinstance(rec["scan"], str) else None
        if house is None:
            raise DataError(f"scan {str(rec['scan'])[:60]!r} is not a house of this world ({len(by_name)} houses: {', '.join(list(by_name)[:4])}, ...)", file=path, record=where)
        start = rec["start"]
        if isinstance(start, str) and start in house.scan.index:
            start = house.scan.index[start]
        if isinstance(start, bool) or not isinstance(start, int) or not 0 <= start < house.scan.num_viewpoints:
            raise DataError(f"start {str(rec['start'])[:60]!r} is neither a viewpoint id of {house.name} nor an index in 0..{house.scan.num_viewpoints - 1}", file=path, record=where)
        target = rec["target"]
        if isinstance(target, bool) or not isinstance(target, int) or not 0 <= target < len(house.objects):
            raise DataError(f"target {str(target)[:60]!r} is not an object index of {house.name} (0..{len(house.objects) - 1})", file=path, record=where)
        text = rec["request"]
        if not isinstance(text, str):
            raise DataError("request must be a string of words", file=path, record=where)
        try:
            parsed = parse_request(text, Vocabulary.of(priors_of(house)))
        except RequestError as err:
            raise DataError(f"request {text[:80]!r}: {err}", file=path, record=where) from None
        category = house.objects[target].category
        if parsed.category != category:
            raise DataError(f"request {text[:80]!r} asks for a {parsed.category}; target {target} is a {category}", file=path, record=where)
        seen = seen_cache.get(house.name) or seen_cache.setdefault(house.name, instance_viewpoints(house, success_distance_m))
        if not len(seen[target]):
            raise DataError(f"target {target} ({category}) is seen within {success_distance_m:g} m from no viewpoint: it cannot be found", file=path, record=where)
        d = house.scan.distances[start, seen[target]].min()
        if not np.isfinite(d):
            raise DataError(f"target {target} cannot be reached from start {start}", file=path, record=where)
        if parsed.unknown:
            notes.append(f"{where}: words the agent does not know, left out: {', '.join(parsed.unknown)}")
        request = Request(text, target, parsed.category, parsed.colour, parsed.size, parsed.room, parsed.anchor, (target,))
        episodes.append(FindEpisode(str(rec["episode_id"]), "requests", house.name, int(start), 0.0, request, tuple(int(v) for v in seen[target]), float(d)))
    return episodes, notes
