"""The procedural benchmark: houses split by building, routes and instructions per split, export.

Splits follow R2R: ``train`` and ``val_seen`` (new routes in the training houses), ``val_unseen``
and ``test`` (houses never seen in training). Routes are shortest paths of ``min_hops``..``max_hops``
edges, as R2R's; each gets ``instructions_per_route`` instructions from the synthetic annotator.
Everything is a pure function of :class:`SynthConfig`, so the same config gives the same data.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from langnav.world.connectivity import write_connectivity
from langnav.world.houses.annotate import describe_route
from langnav.world.houses.house import House, generate_house
from langnav.world.houses.priors import Priors, load_priors
from langnav.world.routes import shortest_paths
from langnav.world.world import World

SPLITS = ("train", "val_seen", "val_unseen", "test")
"""Split names, in R2R's convention."""


@dataclass
class SynthConfig:
    """Size and seed of the procedural benchmark."""

    houses: int = 60
    """Houses in all; divided into train / val_unseen / test by ``unseen_fraction`` and ``test_fraction``."""
    seed: int = 0
    """Seed of everything (house k uses seed ``seed * 100003 + k``)."""
    unseen_fraction: float = 1 / 6
    """Share of houses held out as val_unseen."""
    test_fraction: float = 1 / 6
    """Share of houses held out as test."""
    train_routes: int = 2000
    """Routes in train (spread evenly over the training houses)."""
    val_routes: int = 300
    """Routes in each of val_seen, val_unseen and test."""
    instructions_per_route: int = 3
    """Instructions per route (R2R has 3)."""
    min_hops: int = 3
    """Fewest edges of a route (R2R: 3, i.e. 4 viewpoints)."""
    max_hops: int = 6
    """Most edges of a route."""
    min_distance_m: float = 6.0
    """Shortest route length in metres (R2R routes average about 10 m)."""
    priors: str | None = None
    """Path of a priors YAML (None: the shipped table)."""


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
    """Scan id of house k of a seed, 11 characters like Matterport's."""
    return f"p{seed % 10000:04d}h{k:05d}"[:11]


def build(config: SynthConfig | None = None) -> SynthData:
    """Generate the houses, split them and write routes with instructions for every split."""
    config = config or SynthConfig()
    if config.houses < 3:
        raise ValueError("need at least 3 houses (train, val_unseen, test)")
    priors: Priors = load_priors(config.priors)
    houses = [generate_house(house_name(config.seed, k), config.seed * 100003 + k, priors=priors) for k in range(config.houses)]
    names = [h.name for h in houses]
    n_unseen = max(1, int(round(config.houses * config.unseen_fraction)))
    n_test = max(1, int(round(config.houses * config.test_fraction)))
    n_train = config.houses - n_unseen - n_test
    if n_train < 1:
        raise ValueError("no houses left for training; lower unseen_fraction / test_fraction")
    split_houses = {
        "train": names[:n_train],
        "val_seen": names[:n_train],
        "val_unseen": names[n_train : n_train + n_unseen],
        "test": names[n_train + n_unseen :],
    }
    data = SynthData(config, houses, split_houses)
    rng = np.random.default_rng(config.seed)
    by_name = {h.name: h for h in houses}
    used: set[tuple[str, int, int]] = set()
    path_id = 0
    for split in SPLITS:
        count = config.train_routes if split == "train" else config.val_routes
        items = []
        members = split_houses[split]
        for k in range(count):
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
        raise ValueError(f"house {house.name} has no route of {config.min_hops}-{config.max_hops} edges")
    for _ in range(100):
        k = int(rng.integers(len(starts)))
        key = (house.name, int(starts[k]), int(goals[k]))
        if key not in used:
            break
    used.add(key)
    world = World([scan])
    return shortest_paths(world, np.array([starts[k]]), np.array([goals[k]]))[0]


def export(data: SynthData, out: str | Path, *, features: str = "tsv") -> dict[str, Path]:
    """Write connectivity, R2R splits, annotations, view features and the config under ``out``."""
    from langnav.features.procedural import ProceduralFeatures

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_connectivity([h.scan for h in data.houses], out / "connectivity")
    paths: dict[str, Path] = {}
    for split, items in data.items.items():
        paths[split] = out / f"R2R_{split}.json"
        paths[split].write_text(json.dumps(items, indent=1))
    ann = out / "annotations"
    ann.mkdir(exist_ok=True)
    for h in data.houses:
        (ann / f"{h.name}.json").write_text(json.dumps(h.annotations()))
    world = data.world
    table = ProceduralFeatures(data.houses).table(world)
    from langnav.features.hdf5 import write_hdf5
    from langnav.features.tsv import write_tsv

    def rows():
        for s, scan in enumerate(world.scans):
            for i, vp in enumerate(scan.viewpoints):
                yield scan.name, str(vp), table[world.offsets[s] + i]

    for layout, name, writer in (("tsv", "features.tsv", write_tsv), ("hdf5", "features.h5", write_hdf5)):
        if features in (layout, "both"):
            paths[f"features_{layout}"] = out / name
            writer(out / name, rows())
    (out / "synth_config.json").write_text(json.dumps({"config": asdict(data.config), "splits": data.split_houses}, indent=1))
    return paths
