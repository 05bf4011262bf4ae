"""RoomNav episodes on the procedural houses: "go to the kitchen" from a random start.

An episode, in a house of its split (the houses of :func:`langnav.world.houses.synth.build_houses`:
``train`` and ``val_seen`` share the training houses, ``val_unseen`` and ``test`` hold their own):

* **start**: a viewpoint inside a room (:mod:`langnav.tasks.roomnav.rooms`: never a doorway or a
  stair flight, so "the start room" is defined), with a heading drawn uniformly in [0, 2π);
* **target**: a room *type* with an inside viewpoint in the house, among the target types of the
  config (every type but ``exclude_targets``, by default the hallway and the stairs, which border
  almost every room), other than the start room's type, reachable from the start;
* **targets**: every inside viewpoint of every room of that type in the house (two bedrooms: both).
  None lies on a border of several rooms, so neither does the chosen goal;
* **goal**: the target viewpoint nearest the start by shortest-path (geodesic) distance;
  ``geodesic_m`` is that distance and ``euclidean_m`` the straight-line (3-d) distance between the
  start and the goal; their ratio is what :mod:`langnav.tasks.roomnav.difficulty` grades;
* **room_sequence**: the room types along the shortest path from the start to the goal
  (:meth:`RoomMap.type_sequence`: doorways skipped, consecutive repeats merged). It starts with the
  start room's type and ends with the target type, which appears nowhere else in it (a target
  viewpoint on the way would be nearer than the goal). The next-room and room-sequence heads train on it;
* **instruction**: "go to the <room>" in one of the paraphrases of
  :func:`langnav.world.houses.annotate.room_command` ("Find the kitchen.", "Head to the bedroom",
  "Could you head over to the office?", ...; the template drawn from the sampling rng). It names
  the target type and nothing else: never a route or a landmark.

Episodes are drawn uniformly among the (start, target type) pairs of each house that meet the
distance range of the config, spread evenly over the split's houses, without repeating a pair in
a house across splits (val_seen asks new questions in the training houses). Everything is a
function of the houses and :class:`RoomNavDataConfig`, so the same config gives the same episodes.

Errors: a house with no possible episode (one room type, no room of a target type, no pair in the
distance range) is a :class:`~langnav.errors.DataError` naming the house and why; asking for more
episodes than a house's pairs allow, or for an unknown room type, is an
:class:`~langnav.errors.InvalidArgumentError` naming the request.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np

from langnav.config import NonNegFloat, Range, Seed, validate
from langnav.errors import DataError, InvalidArgumentError
from langnav.tasks.roomnav.rooms import RoomMap
from langnav.world.houses.annotate import room_command
from langnav.world.houses.priors import load_priors
from langnav.world.houses.synth import MAX_ROUTES, SPLITS, SynthData
from langnav.world.routes import shortest_paths


@dataclass
class RoomNavDataConfig:
    """How many RoomNav episodes, which target types, which distances."""

    train_episodes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 3000
    """Episodes in train (spread evenly over the training houses)."""
    val_episodes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 300
    """Episodes in each of val_seen, val_unseen and test."""
    targets: list[str] = field(default_factory=list)
    """Room types that may be asked for (empty: every type of the vocabulary but ``exclude_targets``)."""
    exclude_targets: list[str] = field(default_factory=lambda: ["hallway", "stairs"])
    """Room types never asked for when ``targets`` is empty."""
    min_distance_m: NonNegFloat = 0.0
    """Shortest geodesic distance (m) from the start to the nearest target viewpoint."""
    max_distance_m: NonNegFloat = 0.0
    """Longest geodesic distance (m) to the nearest target viewpoint (0: no limit)."""
    hidden_target: bool = False
    """Only starts that see no viewpoint of a room of the target type (the house's ``visible``
    pairs): an episode that needs exploring, not just walking to what is in sight."""
    seed: Seed = 0
    """Seed of the episode sampling (starts, targets, headings, instruction paraphrases)."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """A distance range must not be empty."""
        if self.max_distance_m and self.max_distance_m < self.min_distance_m:
            yield "max_distance_m", f"must be 0 (no limit) or >= min_distance_m ({self.min_distance_m:g})"


@dataclass(frozen=True)
class RoomNavEpisode:
    """One RoomNav episode (see the module docstring); viewpoints are global indices of the world."""

    episode_id: str
    """``"<path_id>_0"``, as the instruction ids of R2R results files."""
    split: str
    scan: str
    start: int
    heading: float
    """Start heading, radians from +y, positive turning right."""
    target: str
    """The room type asked for."""
    instruction: str
    targets: tuple[int, ...]
    """Every viewpoint inside a room of the target type in this house (sorted)."""
    goal: int
    """The target viewpoint nearest the start (geodesic)."""
    geodesic_m: float
    euclidean_m: float
    room_sequence: tuple[str, ...]
    """Room types along the shortest path to ``goal``, start room first, target type last."""

    @property
    def ratio(self) -> float:
        """Geodesic over straight-line distance to the goal (>= 1; what difficulty grades)."""
        return distance_ratio(np.array([self.geodesic_m]), np.array([self.euclidean_m]))[0]


@dataclass
class RoomNavData:
    """The houses' room labels and the episodes of every split."""

    rooms: RoomMap
    split_houses: dict[str, list[str]]
    episodes: dict[str, list[RoomNavEpisode]]
    target_types: tuple[str, ...]
    """The room types episodes may ask for."""


def distance_ratio(geodesic: np.ndarray, euclidean: np.ndarray) -> np.ndarray:
    """Geodesic over straight-line distance, elementwise (1 where both are 0)."""
    g = np.asarray(geodesic, dtype=np.float64)
    e = np.asarray(euclidean, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(e > 0, g / np.where(e > 0, e, 1.0), 1.0)


def target_type_ids(rooms: RoomMap, config: RoomNavDataConfig) -> np.ndarray:
    """Type ids that episodes may ask for under ``config`` (unknown names: an error naming them)."""
    excluded = set(rooms.type_ids(config.exclude_targets, what="roomnav exclude_targets").tolist())
    if config.targets:
        ids = rooms.type_ids(config.targets, what="roomnav targets")
    else:
        ids = np.array([k for k in range(len(rooms.types)) if k not in excluded], dtype=np.int64)
    if not len(ids):
        raise InvalidArgumentError("roomnav targets: no room type is left to ask for (every type is excluded)")
    return np.unique(ids)


@dataclass(frozen=True)
class CandidatePairs:
    """Every possible (start, target type) pair of one house, with its nearest target (arrays of one length)."""

    starts: np.ndarray
    """Start viewpoints (global)."""
    types: np.ndarray
    """Target type ids."""
    goals: np.ndarray
    """Nearest target viewpoint of each pair (global)."""
    geodesic: np.ndarray
    """Geodesic distance (m) from the start to that goal."""


def candidate_pairs(rooms: RoomMap, scan: int, targets: np.ndarray, config: RoomNavDataConfig) -> CandidatePairs:
    """The (start, target type) pairs of scan ``scan`` that make episodes under ``config``
    (vectorised over starts and target viewpoints); a :class:`DataError` naming the house and the
    reason when there are none."""
    world = rooms.world
    name = world.scan_names[scan]
    rows = rooms.scan_slice(scan)
    lo = rows.start
    vp_type = rooms.vp_type[rows]
    inside = np.flatnonzero(vp_type >= 0)
    present = np.unique(vp_type[inside])
    asked = np.intersect1d(present, targets)
    if not len(asked):
        raise DataError(
            f"house {name} has no room of a target type (its rooms: {', '.join(rooms.types[k] for k in present) or 'none'}; "
            f"targets: {', '.join(rooms.types[k] for k in targets)})"
        )
    out: list[tuple[np.ndarray, ...]] = []
    if config.hidden_target:
        pairs = world.scans[scan].visible
        sees = np.zeros((len(vp_type), len(vp_type)), dtype=bool)
        sees[pairs[:, 0], pairs[:, 1]] = True
    for t in asked:
        starts = inside[vp_type[inside] != t]
        if not len(starts):
            continue
        goal, near = rooms.nearest(scan, int(t), starts)
        near = near.astype(np.float64)
        ok = np.isfinite(near) & (near >= config.min_distance_m)
        if config.max_distance_m:
            ok &= near <= config.max_distance_m
        if config.hidden_target:
            ok &= ~sees[np.ix_(starts, inside[vp_type[inside] == t])].any(axis=1)
        out.append((starts[ok], np.full(int(ok.sum()), t), goal[ok], near[ok]))
    if not out:
        raise DataError(
            f"house {name} has no RoomNav episode: every inside viewpoint is in a room of the only target type "
            f"{rooms.types[int(asked[0])]!r} (a house needs rooms of at least two types)"
        )
    starts, types, goals, geo = (np.concatenate(c) for c in zip(*out))
    if not len(starts):
        rng_text = f"{config.min_distance_m:g}..{config.max_distance_m:g} m" if config.max_distance_m else f">= {config.min_distance_m:g} m"
        hidden = " that sees none of it (hidden_target)" if config.hidden_target else ""
        raise DataError(f"house {name} has no start {rng_text} from a room of a target type{hidden} (roomnav min_distance_m / max_distance_m / hidden_target)")
    return CandidatePairs(starts + lo, types.astype(np.int64), goals + lo, geo)


def sample_episodes(
    rooms: RoomMap,
    houses: Sequence[str],
    count: int,
    rng: np.random.Generator,
    config: RoomNavDataConfig,
    *,
    split: str,
    used: np.ndarray | None = None,
    first_id: int = 0,
) -> list[RoomNavEpisode]:
    """``count`` episodes spread evenly over ``houses`` (scan names), none of whose (start, target
    type) pairs is marked in ``used``, a (viewpoints, room types) boolean table updated in place
    (pass the same one to every split); ids count up from ``first_id``."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise InvalidArgumentError(f"roomnav {split}: the number of episodes must be a whole number >= 0, not {count!r}")
    if not houses:
        raise InvalidArgumentError(f"roomnav {split}: no houses to sample episodes in")
    world = rooms.world
    used = np.zeros((world.num_viewpoints, len(rooms.types)), dtype=bool) if used is None else used
    targets = target_type_ids(rooms, config)
    quota = np.full(len(houses), count // len(houses), dtype=np.int64)
    quota[: count % len(houses)] += 1
    picked: list[tuple[np.ndarray, ...]] = []
    for name, q in zip(houses, quota.tolist()):
        if q == 0:
            continue
        pairs = candidate_pairs(rooms, world.scan_index(name), targets, config)
        idx = np.flatnonzero(~used[pairs.starts, pairs.types])
        if len(idx) < q:
            raise InvalidArgumentError(
                f"roomnav {split}: house {name} has {len(pairs.starts)} (start, target) pairs, {len(idx)} of them not used by "
                f"an earlier split, fewer than the {q} episodes asked of it: ask for fewer roomnav episodes or more houses"
            )
        take = rng.choice(idx, size=q, replace=False)
        used[pairs.starts[take], pairs.types[take]] = True
        picked.append((pairs.starts[take], pairs.types[take], pairs.goals[take], pairs.geodesic[take]))
    if not picked:
        return []
    starts, types, goals, geo = (np.concatenate(c) for c in zip(*picked))
    headings = rng.uniform(0.0, 2 * math.pi, len(starts))
    euclid = np.linalg.norm(world.positions[starts] - world.positions[goals], axis=1)
    paths = shortest_paths(world, starts, goals)
    episodes = []
    target_sets: dict[tuple[int, int], tuple[int, ...]] = {}
    for k in range(len(starts)):
        scan = int(world.scan_of[starts[k]])
        target = rooms.types[int(types[k])]
        key = (scan, int(types[k]))
        if key not in target_sets:
            rows = rooms.scan_slice(scan)
            target_sets[key] = tuple(int(v) for v in np.flatnonzero(rooms.vp_type[rows] == types[k]) + rows.start)
        episodes.append(
            RoomNavEpisode(
                episode_id=f"{first_id + k}_0",
                split=split,
                scan=world.scan_names[scan],
                start=int(starts[k]),
                heading=round(float(headings[k]), 3),
                target=target,
                instruction=room_command(target, rng),
                targets=target_sets[key],
                goal=int(goals[k]),
                geodesic_m=float(geo[k]),
                euclidean_m=float(euclid[k]),
                room_sequence=tuple(rooms.types[t] for t in rooms.type_sequence(paths[k])),
            )
        )
    return episodes


def build_episodes(data: SynthData, config: RoomNavDataConfig | None = None) -> RoomNavData:
    """Room labels of the houses of ``data`` and the episodes of every split, drawn in the order
    of :data:`~langnav.world.houses.synth.SPLITS` from one rng seeded by ``config.seed``."""
    config = validate(config or RoomNavDataConfig())
    rooms = RoomMap.from_houses(data.world, data.houses, types=load_priors(data.config.priors).room_types)
    rng = np.random.default_rng(config.seed)
    used = np.zeros((rooms.world.num_viewpoints, len(rooms.types)), dtype=bool)
    episodes: dict[str, list[RoomNavEpisode]] = {}
    first = 0
    for split in SPLITS:
        count = config.train_episodes if split == "train" else config.val_episodes
        episodes[split] = sample_episodes(rooms, data.split_houses[split], count, rng, config, split=split, used=used, first_id=first)
        first += count
    targets = tuple(rooms.types[int(k)] for k in target_type_ids(rooms, config))
    return RoomNavData(rooms=rooms, split_houses=dict(data.split_houses), episodes=episodes, target_types=targets)
