"""The room of every viewpoint of a world, as global arrays: what RoomNav's episodes, success and
layout statistics are computed from.

A viewpoint is **inside** a room when it is an ordinary room viewpoint of a procedural house
(``House.vp_kind == "room"``) and its floor position lies in exactly one room's outline, that of
its own room. Doorway viewpoints (on the wall between two rooms) and the viewpoints of a stair
flight (between two floors) are inside no room: their room is -1. Only inside viewpoints count as
being *in* a room, so they are the possible starts and targets of an episode, and stepping onto one
in a room of the target type is what *entering* it means (:mod:`langnav.tasks.roomnav.metrics`).
A path's room sequence skips the -1 viewpoints, so crossing a doorway is a change of room, not a
room of its own.

Room types are numbered by a vocabulary, by default the room types of the priors table in table
order (:attr:`Priors.room_types`); a type id is a position in :attr:`RoomMap.types`.

Real Matterport scans and the fixture graphs of :mod:`langnav.world.generated` carry no room
labels: building a :class:`RoomMap` over them is a :class:`~langnav.errors.DataError` naming the
scan.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from langnav.errors import DataError, InvalidArgumentError
from langnav.world.houses.house import NO_ROOM, House, inside_room
from langnav.world.houses.priors import load_priors
from langnav.world.world import World

@dataclass(frozen=True, eq=False)
class RoomMap:
    """Room labels of every viewpoint of a world (see the module docstring).

    Attributes:
        world: the world the global viewpoint indices refer to.
        types: the room-type vocabulary; a type id is a position in it.
        vp_room: (V,) global room id of each viewpoint, :data:`NO_ROOM` outside every room.
        vp_type: (V,) type id of each viewpoint's room, :data:`NO_ROOM` outside every room.
        room_type: (R,) type id of each global room.
        room_scan: (R,) scan index of each global room.
        room_local: (R,) index of each global room in its house's ``plan.rooms``.
    """

    world: World
    types: tuple[str, ...]
    vp_room: np.ndarray
    vp_type: np.ndarray
    room_type: np.ndarray
    room_scan: np.ndarray
    room_local: np.ndarray

    @classmethod
    def from_houses(cls, world: World, houses: Iterable[House], *, types: Sequence[str] | None = None) -> RoomMap:
        """Labels of every scan of ``world`` from the procedural houses of the same names.

        ``types`` is the vocabulary (default: the shipped priors' room types). A scan with no
        house (a real Matterport scan, a fixture graph), a house whose graph is not the scan's,
        or a room type outside the vocabulary is a :class:`DataError` naming the scan."""
        by_name: dict[str, House] = {}
        for h in houses:
            by_name[h.name] = h
        vocab = tuple(types) if types is not None else tuple(load_priors().room_types)
        type_id = {t: k for k, t in enumerate(vocab)}
        vp_room = np.full(world.num_viewpoints, NO_ROOM, dtype=np.int64)
        room_type: list[int] = []
        room_scan: list[int] = []
        room_local: list[int] = []
        for s, scan in enumerate(world.scans):
            house = by_name.get(scan.name)
            if house is None:
                raise DataError(
                    f"scan {scan.name} has no room labels: RoomNav needs the room of every viewpoint, which the "
                    "procedural houses carry and a real Matterport scan or a fixture graph does not"
                )
            if house.scan.num_viewpoints != scan.num_viewpoints or not np.array_equal(house.scan.viewpoints, scan.viewpoints):
                raise DataError(f"house {house.name}: its viewpoints are not those of the world's scan {scan.name}")
            for r in house.rooms:
                if r.type not in type_id:
                    raise DataError(
                        f"house {house.name}: room {r.index} has type {r.type!r}, which is not among the "
                        f"{len(vocab)} room types ({', '.join(vocab)})"
                    )
            base = len(room_type)
            local = inside_room(house)
            rows = slice(int(world.offsets[s]), int(world.offsets[s]) + scan.num_viewpoints)
            vp_room[rows] = np.where(local >= 0, local + base, NO_ROOM)
            room_type += [type_id[r.type] for r in house.rooms]
            room_scan += [s] * len(house.rooms)
            room_local += [r.index for r in house.rooms]
        room_type_a = np.array(room_type, dtype=np.int64)
        vp_type = np.full(world.num_viewpoints, NO_ROOM, dtype=np.int64)
        labelled = vp_room >= 0
        vp_type[labelled] = room_type_a[vp_room[labelled]]
        return cls(
            world=world,
            types=vocab,
            vp_room=vp_room,
            vp_type=vp_type,
            room_type=room_type_a,
            room_scan=np.array(room_scan, dtype=np.int64),
            room_local=np.array(room_local, dtype=np.int64),
        )

    # ----- names <-> ids ---------------------------------------------------------------------
    def type_id(self, name: str, *, what: str = "room type") -> int:
        """Id of room type ``name``; an :class:`InvalidArgumentError` with the nearest valid name
        and the list of types when it is unknown."""
        try:
            return self.types.index(name)
        except ValueError:
            close = difflib.get_close_matches(str(name), self.types, n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise InvalidArgumentError(f"{what}: unknown room type {name!r}{hint}; room types: {', '.join(self.types)}") from None

    def type_ids(self, names: Iterable[str], *, what: str = "room type") -> np.ndarray:
        """Ids of several room types (errors as :meth:`type_id`)."""
        return np.array([self.type_id(n, what=what) for n in names], dtype=np.int64)

    # ----- per scan --------------------------------------------------------------------------
    def scan_slice(self, scan: int) -> slice:
        """Global viewpoint indices of scan ``scan`` (an index into ``world.scans``)."""
        lo = int(self.world.offsets[scan])
        return slice(lo, lo + int(self.world.sizes[scan]))

    def types_in(self, scan: int) -> np.ndarray:
        """Sorted type ids with at least one inside viewpoint in scan ``scan``."""
        t = self.vp_type[self.scan_slice(scan)]
        return np.unique(t[t >= 0])

    def type_names_in(self, scan: int) -> list[str]:
        """Names of :meth:`types_in` (what a user may ask for in that house)."""
        return [self.types[int(k)] for k in self.types_in(scan)]

    def in_type(self, viewpoints: np.ndarray, types: np.ndarray) -> np.ndarray:
        """Whether each global viewpoint is inside a room of the matching type id (broadcasting)."""
        return self.vp_type[np.asarray(viewpoints, dtype=np.int64)] == np.asarray(types, dtype=np.int64)

    def nearest(self, scan: int, type_id: int, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For scan-local viewpoints ``sources`` of scan ``scan``: the scan-local viewpoint inside a
        room of type ``type_id`` nearest each by geodesic distance (the lowest index among equals)
        and that distance (inf where none is reachable). The house must have such a room."""
        targets = np.flatnonzero(self.vp_type[self.scan_slice(scan)] == type_id)
        d = self.world.scans[scan].distances[np.ix_(sources, targets)]
        k = np.argmin(d, axis=1)
        return targets[k], d[np.arange(len(sources)), k]

    def nearest_of_type(self) -> np.ndarray:
        """(V, T) table: for each viewpoint and type id, the global viewpoint inside a room of that
        type nearest it by geodesic distance in its house (the lowest index among equals, as the
        episodes choose their goal), or :data:`NO_ROOM` where the house has no reachable one.

        A viewpoint inside a room of type t is its own nearest of type t. One block per house."""
        world = self.world
        out = np.full((world.num_viewpoints, len(self.types)), NO_ROOM, dtype=np.int64)
        for s in range(len(world.scans)):
            rows = self.scan_slice(s)
            vp_type = self.vp_type[rows]
            for t in np.unique(vp_type[vp_type >= 0]):
                near, dist = self.nearest(s, int(t), np.arange(len(vp_type)))
                out[rows, t] = np.where(np.isfinite(dist), near + rows.start, NO_ROOM)
        return out

    def type_sequence(self, path: np.ndarray) -> tuple[int, ...]:
        """Type ids of the rooms a path of global viewpoints passes through, in order: viewpoints
        inside no room skipped, consecutive repeats merged."""
        t = self.vp_type[np.asarray(path, dtype=np.int64)]
        t = t[t >= 0]
        if not len(t):
            return ()
        keep = np.ones(len(t), dtype=bool)
        keep[1:] = t[1:] != t[:-1]
        return tuple(int(x) for x in t[keep])
