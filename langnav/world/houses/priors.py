"""The layout and object priors of the procedural houses, read from a YAML table.

The default table is ``priors.yaml`` beside this module; pass another file to
:func:`load_priors` to generate other houses. Every key is validated so a typo fails loudly.

A table may start from another: ``extends: OTHER.yaml`` (a path relative to the table's folder)
takes every section of OTHER and lets the table's own sections replace its entries one by one
(``objects.kitchen`` replaces the kitchen's table, ``categories.lamp`` adds a category, a floor
replaces that floor). The optional ``anchors`` section places objects by the furniture they
belong to (:mod:`langnav.world.houses.anchors`), the optional ``styles`` section gives every
house a look of its own (:mod:`langnav.world.houses.styles`), and the optional ``layout``
section varies corridors and room depths and opens rooms into each other
(:mod:`langnav.world.houses.layout`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from langnav.config import YAMLFileError, read_yaml
from langnav.errors import DataError
from langnav.world.houses.anchors import NO_ANCHORS, Anchors, parse_anchors
from langnav.world.houses.layout import Layout, parse_layout
from langnav.world.houses.styles import Styles, parse_styles

DEFAULT_PRIORS = Path(__file__).with_name("priors.yaml")
"""The first table shipped with langnav (``shipped``), the one the library's functions read
without a table; the tasks' houses default to ``homes``, which extends it (:data:`SHIPPED_TABLES`)."""

_KEYS = {"rooms", "floors", "adjacency", "connect", "private", "objects", "categories", "colours", "sizes"}
_OPTIONAL = {"anchors", "extends", "styles", "layout"}
MAX_EXTENDS = 8
"""Longest chain of ``extends`` (a table that extends one that extends ...)."""
ROOM_SIDE_M = (0.5, 100.0)
"""Shortest and longest side of a room type (m): viewpoints and wall pairs grow with the area, so
a 1 KB table of 3 km bedrooms would not finish (the shipped rooms are 1.8 to 6 m)."""
MAX_ROOMS_PER_FLOOR = 64
"""Most rooms a floor lists (required and optional; the shipped floors list 11 and 10)."""
MAX_SIZE_SCALE = 10.0
"""Largest size word scale (``sizes``; the shipped ``large`` is 1.3): sizes are multiplied by it."""
MAX_OBJECTS_PER_ROOM = 1000
"""Most objects a room type may hold: the sum of its categories' max counts (the shipped kitchen's is 40)."""


@dataclass(frozen=True)
class Category:
    """An object category: nominal size (m), centre height (m), placement (wall / center / any)."""

    name: str
    size: float
    height: float
    placement: str


@dataclass(frozen=True)
class Priors:
    """The parsed prior table (see ``priors.yaml`` for the meaning of each part)."""

    room_sizes: dict[str, tuple[float, float]]
    floors: dict[str, tuple[list[str], dict[str, float]]]
    adjacency: dict[frozenset, float]
    connect: dict[frozenset, float]
    private: dict[str, str]
    objects: dict[str, dict[str, tuple[float, int]]]
    categories: dict[str, Category]
    colours: dict[str, tuple[int, int, int]]
    sizes: dict[str, float]
    anchors: Anchors = NO_ANCHORS
    styles: Styles | None = None
    layout: Layout | None = None

    @property
    def room_types(self) -> list[str]:
        """Room type names, in table order."""
        return list(self.room_sizes)

    def pair(self, table: dict[frozenset, float], a: str, b: str) -> float:
        """Value of an unordered room-type pair in ``adjacency`` or ``connect`` (0 if absent)."""
        return table.get(frozenset((a, b)), 0.0)


SHIPPED_TABLES = {"shipped": DEFAULT_PRIORS, "homes": DEFAULT_PRIORS.with_name("priors_homes.yaml")}
"""Prior tables shipped with langnav, by the name ``world.priors`` may give instead of a path:
``homes`` (houses with real structure, issue 34: the tasks' default) and ``shipped`` (the first
table, which :func:`load_priors` reads without a path and the tasks read from run configs saved
before ``homes`` was their default, which hold ``priors: null``)."""


def resolve_priors(path: str | Path | None) -> Path:
    """The file of a prior table: a shipped table's name (:data:`SHIPPED_TABLES`), else the path
    (None: the shipped table)."""
    if path is None:
        return DEFAULT_PRIORS
    name = str(path)
    if name in SHIPPED_TABLES and not Path(name).exists():
        return SHIPPED_TABLES[name]
    return Path(path)


def load_priors(path: str | Path | None = None) -> Priors:
    """Read and validate a prior table (the shipped one by default; a shipped table's name, or a path)."""
    return _load(str(resolve_priors(path)))


@lru_cache(maxsize=8)
def _load(path: str) -> Priors:
    try:
        priors = _parse(path)
    except DataError:
        raise
    except (TypeError, KeyError, ValueError, AttributeError, IndexError, OverflowError) as err:  # a section of the wrong shape
        raise DataError(f"malformed prior table ({type(err).__name__}: {str(err)[:200]}); compare it with the shipped priors.yaml", file=path) from None
    fault = _value_fault(priors)
    if fault:
        raise DataError(fault, file=path)
    return priors


def _whole(x: object) -> int:
    """``x`` as an int; a fraction (2.5 objects, a colour channel of 200.7) is a ValueError, not truncated."""
    if isinstance(x, bool) or not isinstance(x, (int, float, str)) or (isinstance(x, float) and not x.is_integer()):
        raise ValueError(f"{x!r} is not a whole number")
    return int(x)


def _finite(x: float) -> bool:
    return math.isfinite(x)


def _value_fault(p: Priors) -> str | None:
    """The first number of a parsed table outside its range (None: every one is in range)."""
    for name, (lo, hi) in p.room_sizes.items():
        if not (_finite(lo) and _finite(hi) and 0 < lo <= hi):
            return f"rooms.{name}: size [{lo:g}, {hi:g}] must be two finite lengths, 0 < shorter <= longer (m)"
        if not ROOM_SIDE_M[0] <= lo <= hi <= ROOM_SIDE_M[1]:
            return f"rooms.{name}: size [{lo:g}, {hi:g}] is outside {ROOM_SIDE_M[0]:g}..{ROOM_SIDE_M[1]:g} m"
    for fname, (required, optional) in p.floors.items():
        if len(required) + len(optional) > MAX_ROOMS_PER_FLOOR:
            return f"floors.{fname}: {len(required)} required and {len(optional)} optional rooms, more than {MAX_ROOMS_PER_FLOOR}"
        for r, prob in optional.items():
            if not 0.0 <= prob <= 1.0:
                return f"floors.{fname}.optional.{r}: probability {prob:g} is not in [0, 1]"
    for pair, v in p.adjacency.items():
        if not _finite(v):
            return f"adjacency.{'|'.join(sorted(pair))}: {v} is not a finite number"
    for pair, v in p.connect.items():
        if not 0.0 <= v <= 1.0:
            return f"connect.{'|'.join(sorted(pair))}: probability {v:g} is not in [0, 1]"
    for rname, table in p.objects.items():
        for cat, (prob, count) in table.items():
            if not 0.0 <= prob <= 1.0:
                return f"objects.{rname}.{cat}: probability {prob:g} is not in [0, 1]"
            if not 1 <= count <= 1000:
                return f"objects.{rname}.{cat}: max count {count} is not in 1..1000"
        total = sum(count for _, count in table.values())
        if total > MAX_OBJECTS_PER_ROOM:
            return f"objects.{rname}: max counts add up to {total} objects, more than {MAX_OBJECTS_PER_ROOM}"
    for c in p.categories.values():
        if not (_finite(c.size) and c.size > 0 and _finite(c.height) and c.height >= 0):
            return f"categories.{c.name}: size {c.size:g} must be > 0 and height {c.height:g} >= 0 (m), both finite"
        if c.size > ROOM_SIDE_M[1] or c.height > ROOM_SIDE_M[1]:
            return f"categories.{c.name}: size {c.size:g} and height {c.height:g} must be at most {ROOM_SIDE_M[1]:g} m (the longest room side)"
    for name, rgb in p.colours.items():
        if len(rgb) != 3 or not all(0 <= x <= 255 for x in rgb):
            return f"colours.{name}: {list(rgb)} is not three values in 0..255"
    for name, scale in p.sizes.items():
        if not (_finite(scale) and 0 < scale <= MAX_SIZE_SCALE):
            return f"sizes.{name}: scale {scale:g} must be a finite number in (0, {MAX_SIZE_SCALE:g}]"
    return None


def _read(path: str, chain: tuple[str, ...] = ()) -> dict:
    """The table's sections, those of the table it ``extends`` first (see the module docstring)."""
    try:  # bounded like every YAML langnav reads: size, nesting, expanded aliases, UTF-8
        raw = read_yaml(path, "priors")
    except YAMLFileError as err:
        raise DataError(err.fault, file=path) from None
    if not isinstance(raw, dict):
        raise DataError("expected a mapping at the top level", file=path)
    unknown = set(raw) - _KEYS - _OPTIONAL
    if unknown:
        raise DataError(f"unknown sections {sorted(unknown)}", file=path)
    base_name = raw.pop("extends", None)
    if base_name is None:
        return raw
    base = str((Path(path).parent / str(base_name)).resolve())
    if base in chain + (str(Path(path).resolve()),):
        raise DataError(f"extends {base_name!r}, which extends this table again", file=path, record="extends")
    if len(chain) >= MAX_EXTENDS:
        raise DataError(f"a chain of more than {MAX_EXTENDS} tables extending each other", file=path, record="extends")
    merged = dict(_read(base, chain + (str(Path(path).resolve()),)))
    for section, value in raw.items():
        if isinstance(value, dict) and isinstance(merged.get(section), dict):
            merged[section] = {**merged[section], **value}
        else:
            merged[section] = value
    return merged


def _parse(path: str) -> Priors:
    raw = _read(path)
    unknown = set(raw) - _KEYS - _OPTIONAL
    missing = _KEYS - set(raw)
    if unknown or missing:
        raise DataError(f"unknown sections {sorted(unknown)} / missing sections {sorted(missing)}", file=path)
    rooms = {name: (float(v["size"][0]), float(v["size"][1])) for name, v in raw["rooms"].items()}
    categories = {n: Category(n, float(v[0]), float(v[1]), str(v[2])) for n, v in raw["categories"].items()}

    def room(name: str, where: str) -> str:
        if name not in rooms:
            raise DataError(f"unknown room type {name!r}", file=path, record=where)
        return name

    def pairs(section: str) -> dict[frozenset, float]:
        out = {}
        for key, value in (raw[section] or {}).items():
            a, _, b = str(key).partition("|")
            out[frozenset((room(a.strip(), section), room(b.strip(), section)))] = float(value)
        return out

    floors = {}
    for fname, spec in raw["floors"].items():
        req = [room(r, f"floors.{fname}") for r in spec.get("required", [])]
        opt = {room(r, f"floors.{fname}"): float(p) for r, p in (spec.get("optional") or {}).items()}
        floors[fname] = (req, opt)
    if set(floors) != {"ground", "upper"}:
        raise DataError("'floors' needs exactly 'ground' and 'upper'", file=path)
    objects = {}
    for rname, table in raw["objects"].items():
        room(rname, "objects")
        for cat in table:
            if cat not in categories:
                raise DataError(f"unknown object category {cat!r}", file=path, record=f"objects.{rname}")
        objects[rname] = {cat: (float(v[0]), _whole(v[1])) for cat, v in table.items()}
    for c in categories.values():
        if c.placement not in ("wall", "center", "any"):
            raise DataError(f"placement must be wall, center or any, not {c.placement!r}", file=path, record=f"categories.{c.name}")
    return Priors(
        room_sizes=rooms,
        floors=floors,
        adjacency=pairs("adjacency"),
        connect=pairs("connect"),
        private={room(k, "private"): room(v, "private") for k, v in (raw["private"] or {}).items()},
        objects=objects,
        categories=categories,
        colours={k: tuple(_whole(x) for x in v) for k, v in raw["colours"].items()},
        sizes={k: float(v) for k, v in raw["sizes"].items()},
        anchors=_section(parse_anchors, path, raw.get("anchors"), set(categories), max(hi for _, hi in rooms.values())),
        styles=_section(parse_styles, path, raw.get("styles"), set(rooms)),
        layout=_section(parse_layout, path, raw.get("layout"), set(rooms)),
    )


def _section(parse, path: str, *args):
    """An optional section parsed by ``parse``, its faults naming the file."""
    try:
        return parse(*args)
    except DataError as err:
        raise DataError(err.fault, file=path, record=err.record) from None
