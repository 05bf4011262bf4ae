"""The procedural benchmark: houses split by building, routes and instructions per split, export.

Splits follow R2R: ``train`` and ``val_seen`` (new routes in the training houses), ``val_unseen``
and ``test`` (houses never seen in training). Routes are shortest paths of ``min_hops``..``max_hops``
edges, as R2R's; each gets ``instructions_per_route`` instructions from the synthetic annotator.
Everything is a pure function of :class:`SynthConfig`, so the same config gives the same data.
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np

from langnav.config import NonNegFloat, Range, Seed, validate
from langnav.errors import LangnavError
from langnav.io import check_writable, write_json
from langnav.world.connectivity import write_connectivity
from langnav.world.houses.annotate import describe_route
from langnav.world.houses.house import House, generate_house
from langnav.world.houses.priors import Priors, load_priors
from langnav.world.routes import shortest_paths
from langnav.world.world import World

SPLITS = ("train", "val_seen", "val_unseen", "test")
"""Split names, in R2R's convention."""
MAX_HOUSES = 1000
"""Most houses a config may ask for: about 20 ms and 1.5 MB of view features each, so 1000 houses
take a minute and 1.5 GB (R2R has 90 buildings)."""
MAX_ROUTES = 200_000
"""Most routes per split: about 1 ms each (R2R's train split has 4675 routes, its augmented data
about 170k)."""
MAX_INSTRUCTIONS = 100
"""Most instructions per route (R2R has 3)."""
MAX_HOPS = 100
"""Most edges of a sampled route (R2R's have 3 to 6)."""


@dataclass
class HouseConfig:
    """Size, seed and split of the procedural houses (the ``world:`` keys of a task,
    :class:`~langnav.world.config.WorldConfig`)."""

    houses: Annotated[int, Range(ge=3, le=MAX_HOUSES)] = 60
    """Houses in all; divided into train / val_unseen / test by ``unseen_fraction`` and ``test_fraction``."""
    seed: Seed = 0
    """Seed of the houses (house k uses seed ``seed * 100003 + k``) and of their routes."""
    unseen_fraction: Annotated[float, Range(ge=0, lt=1)] = 1 / 6
    """Share of houses held out as val_unseen."""
    test_fraction: Annotated[float, Range(ge=0, lt=1)] = 1 / 6
    """Share of houses held out as test."""
    priors: str | None = "homes"
    """Path of the priors YAML the houses are drawn from, or a shipped table's name: ``homes`` (the
    default: houses with real structure, issue 34) or ``shipped`` (the first table, whose houses place
    objects independently; None, what run configs saved before the homes houses were the default
    hold, is this table too)."""
    graph: Literal["sparse", "lattice"] = "sparse"
    """The houses' navigation graph: ``"sparse"`` (R2R's, viewpoints about 2.25 m apart) or
    ``"lattice"`` (a lattice of the free space, :mod:`langnav.world.houses.lattice`); the plan and
    the objects are the same on both."""
    lattice_m: Annotated[float, Range(ge=0.25, le=3.0)] = 1.0
    """Step of the lattice (m; 0.25 to 3), read when ``graph`` is ``"lattice"``."""

    def split_sizes(self) -> tuple[int, int, int]:
        """Houses in (train, val_unseen, test): each held-out split gets at least one."""
        n_unseen = max(1, int(round(self.houses * self.unseen_fraction)))
        n_test = max(1, int(round(self.houses * self.test_fraction)))
        return self.houses - n_unseen - n_test, n_unseen, n_test

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """Training needs a house."""
        if self.split_sizes()[0] < 1:
            yield "houses", f"must leave a training house after unseen_fraction {self.unseen_fraction:g} and test_fraction {self.test_fraction:g}"


@dataclass
class RouteConfig:
    """The route rules of the procedural benchmark (the ``data:`` keys of the tasks whose episodes
    are its routes); the defaults are R2R's."""

    train_routes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 2000
    """Routes in train (spread evenly over the training houses)."""
    val_routes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 300
    """Routes in each of val_seen, val_unseen and test."""
    instructions_per_route: Annotated[int, Range(ge=1, le=MAX_INSTRUCTIONS)] = 3
    """Instructions per route (R2R has 3)."""
    min_hops: Annotated[int, Range(ge=1, le=MAX_HOPS)] = 3
    """Fewest edges of a route (R2R: 3, i.e. 4 viewpoints)."""
    max_hops: Annotated[int, Range(ge=1, le=MAX_HOPS)] = 6
    """Most edges of a route."""
    min_distance_m: NonNegFloat = 6.0
    """Shortest route length in metres (R2R routes average about 10 m)."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """Routes need a length range."""
        if self.max_hops < self.min_hops:
            yield "max_hops", f"must be >= min_hops ({self.min_hops})"


@dataclass
class SynthConfig(HouseConfig, RouteConfig):
    """Everything the procedural benchmark is a function of: its houses and its routes."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """Routes need a length range; training needs a house."""
        yield from RouteConfig.invalid_fields(self)
        yield from HouseConfig.invalid_fields(self)


@dataclass
class SynthData:
    """Generated houses, their world and R2R-format items per split."""

    config: SynthConfig
    houses: list[House]
    split_houses: dict[str, list[str]]
    items: dict[str, list[dict]] = field(default_factory=dict)

    @property
    def world(self) -> World:
        """All houses as one world."""
        return World([h.scan for h in self.houses])

    def house(self, name: str) -> House:
        """The house called ``name``."""
        return next(h for h in self.houses if h.name == name)


def house_name(seed: int, k: int) -> str:
    """Scan id of house k of a seed: ``p<seed>h<k>``, zero-padded to 11 characters like Matterport's.

    Unique per (seed, k): the digits are never cut, so seeds from 10000 and indices from 100000
    give longer names (earlier versions cut them to 11 characters, and seed 10000 was named like
    seed 0). Names of seeds below 10000 and indices below 100000 are unchanged."""
    for value in (seed, k):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise LangnavError(f"house names need a seed and an index that are whole numbers >= 0, not ({seed!r}, {k!r})")
    return f"p{int(seed):04d}h{int(k):05d}"


def build_houses(config: SynthConfig | None = None, *, progress: bool = False) -> SynthData:
    """Generate the houses and split them by building, without routes (``items`` stays empty):
    what tasks that sample their own episodes (RoomNav) need."""
    from tqdm import tqdm

    config = validate(config or SynthConfig())
    priors: Priors = load_priors(config.priors)
    seeds = tqdm(range(config.houses), desc="houses", unit="house", disable=not progress, dynamic_ncols=True)
    try:
        houses = [_generate(house_name(config.seed, k), config.seed * 100003 + k, priors, config) for k in seeds]
    finally:
        seeds.close()  # (at once: an error line printed next is the last line on stderr)
    names = [h.name for h in houses]
    n_train, n_unseen, _ = config.split_sizes()
    split_houses = {
        "train": names[:n_train],
        "val_seen": names[:n_train],
        "val_unseen": names[n_train : n_train + n_unseen],
        "test": names[n_train + n_unseen :],
    }
    return SynthData(config, houses, split_houses)


def _generate(name: str, seed: int, priors: Priors, config: HouseConfig) -> House:
    """One house; a layout that a user's prior table makes impossible (a room with no possible door,
    a graph in pieces) is a :class:`DataError` naming the table (with the shipped one, a bug)."""
    table = config.priors
    try:
        return generate_house(name, seed, priors=priors, graph=config.graph, lattice_m=config.lattice_m)
    except RuntimeError as err:
        if table is None:
            raise
        from langnav.errors import DataError

        raise DataError(f"house {name} cannot be laid out from this prior table ({err})", file=table) from None


def build(config: SynthConfig | None = None, *, progress: bool = False) -> SynthData:
    """Generate the houses, split them and write routes with instructions for every split
    (``progress``: show progress bars on stderr)."""
    from tqdm import tqdm

    data = build_houses(config, progress=progress)
    config, houses, split_houses = data.config, data.houses, data.split_houses
    rng = np.random.default_rng(config.seed)
    by_name = {h.name: h for h in houses}
    used: set[tuple[str, int, int]] = set()
    path_id = 0
    for split in SPLITS:
        count = config.train_routes if split == "train" else config.val_routes
        items = []
        members = split_houses[split]
        for k in tqdm(range(count), desc=f"{split} routes", unit="route", disable=not progress, dynamic_ncols=True):
            house = by_name[members[k % len(members)]]
            route = _sample_route(house, config, rng, used)
            instructions = [describe_route(house, route, rng) for _ in range(config.instructions_per_route)]
            scan = house.scan
            dist = float(sum(scan.distances[a, b] for a, b in zip(route[:-1], route[1:])))
            items.append(
                {
                    "distance": round(dist, 2),
                    "scan": house.name,
                    "path_id": path_id,
                    "path": [str(scan.viewpoints[v]) for v in route],
                    "heading": round(float(rng.uniform(0, 2 * math.pi)), 3),
                    "instructions": instructions,
                }
            )
            path_id += 1
        data.items[split] = items
    return data


def _sample_route(house: House, config: SynthConfig, rng: np.random.Generator, used: set) -> np.ndarray:
    """A shortest path in a house of the configured length, not used before."""
    scan = house.scan
    hops, dist = scan.hops, scan.distances
    ok = (hops >= config.min_hops) & (hops <= config.max_hops) & (dist >= config.min_distance_m)
    starts, goals = np.nonzero(ok)
    if len(starts) == 0:
        raise LangnavError(
            f"house {house.name} has no route of {config.min_hops}-{config.max_hops} edges and at least "
            f"{config.min_distance_m:g} m; relax the route rules (a task's data.min_hops / data.max_hops / data.min_distance_m)"
        )
    for _ in range(100):
        k = int(rng.integers(len(starts)))
        key = (house.name, int(starts[k]), int(goals[k]))
        if key not in used:
            break
    else:  # nearly every route is taken: draw among the free ones, or say the request is impossible
        free = [j for j in range(len(starts)) if (house.name, int(starts[j]), int(goals[j])) not in used]
        if not free:
            raise LangnavError(
                f"house {house.name} has only {len(starts)} distinct routes of {config.min_hops}-{config.max_hops} edges "
                f"and at least {config.min_distance_m:g} m, all taken: ask for fewer train_routes / val_routes or more houses"
            )
        k = free[int(rng.integers(len(free)))]
        key = (house.name, int(starts[k]), int(goals[k]))
    used.add(key)
    world = World([scan])
    return shortest_paths(world, np.array([starts[k]]), np.array([goals[k]]))[0]


def export(data: SynthData, out: str | Path, *, features: str = "tsv") -> dict[str, Path]:
    """Write connectivity, R2R splits, annotations, view features and the config under ``out``.

    Every file is written atomically; when the export fails, the folders it created are removed
    again, so a failed export leaves nothing half-written behind."""
    out = Path(out)
    check_writable(out, folder=True)
    created = out
    while not created.parent.exists() and created.parent != created.parent.parent:
        created = created.parent  # the outermost folder this export creates
    fresh = not created.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        return _export(data, out, features)
    except BaseException:
        if fresh:
            shutil.rmtree(created, ignore_errors=True)
        raise


def _export(data: SynthData, out: Path, features: str) -> dict[str, Path]:
    from langnav.features.hdf5 import write_hdf5
    from langnav.features.procedural import ProceduralFeatures
    from langnav.features.tsv import write_tsv

    write_connectivity([h.scan for h in data.houses], out / "connectivity")
    paths: dict[str, Path] = {}
    for split, items in data.items.items():
        paths[split] = write_json(out / f"R2R_{split}.json", items, indent=1)
    ann = out / "annotations"
    ann.mkdir(exist_ok=True)
    for h in data.houses:
        write_json(ann / f"{h.name}.json", h.annotations())
    world = data.world
    table = ProceduralFeatures(data.houses).table(world)

    def rows():
        for s, scan in enumerate(world.scans):
            for i, vp in enumerate(scan.viewpoints):
                yield scan.name, str(vp), table[world.offsets[s] + i]

    for layout, name, writer in (("tsv", "features.tsv", write_tsv), ("hdf5", "features.h5", write_hdf5)):
        if features in (layout, "both"):
            paths[f"features_{layout}"] = out / name
            # The writers open their own file: write a temporary sibling, then rename it.
            tmp = out / f".{name}.tmp"
            try:
                writer(tmp, rows())
                os.replace(tmp, out / name)
            finally:
                tmp.unlink(missing_ok=True)
    write_json(out / "synth_config.json", {"config": asdict(data.config), "splits": data.split_houses}, indent=1)
    return paths
