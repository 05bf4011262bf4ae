"""House styles: what a house's surfaces look like, drawn per house, so that a house is
recognisable from its views and an unseen house looks unlike the training ones.

A prior table's optional ``styles`` section::

    styles:
      lighting: [0.6, 1.4]        # range of a house's light level (it scales every colour)
      deviation: 0.06             # per-room deviation of a colour from the house's (0..1 of the range)
      floors:                     # floor material per room type; "*" any room type not listed
        kitchen: {tile: 0.6, stone: 0.2, wood: 0.2}
        "*": {wood: 0.5, carpet: 0.4, tile: 0.1}
      walls:
        bathroom: {tile: 0.7, paint: 0.3}
        "*": {paint: 0.7, wallpaper: 0.2, panel: 0.1}
      palettes:                   # wall colours: a house draws one palette, each room one of its colours
        warm: [[232, 212, 182], [205, 160, 120], [242, 232, 212]]
      finishes:                   # floor colours: a house draws one per material, shared by its rooms
        wood: [[150, 100, 60], [196, 150, 100], [110, 70, 40]]
      objects: {dim: 24, variation: 0.7}   # what objects look like (below)

Every house draws, from its own random stream (seeded by the house seed, so the floor plan and
objects are those of the same house without styles): a light level, a palette and its own tint of
it (each channel moved by ``deviation`` times a standard normal), one finish per floor material,
and per room a floor material, a wall material and a wall colour (a colour of the tinted palette,
moved again by ``deviation`` times a standard normal). Perception appends what a
view shows of them to its raw features (:mod:`langnav.world.houses.perception`: the image fraction
of each floor and wall material, the mean colour of the visible walls and floors, the light
level); a table without the section has no styles and the features keep their layout.

**What objects look like.** A camera does not see category labels: with styles, an object shows in
the perception vector as its *look*, a vector of ``objects.dim`` numbers: its category's prototype
(the same in every house), plus ``variation`` times the house's own version of that category (its
furniture set: every chair of a house alike, the chairs of another house different), plus a fifth
of that again for the instance. So a model can learn what a chair looks like, but an unseen house's
chairs are not the ones it saw (:func:`object_looks`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from langnav.errors import DataError

STYLE_STREAM = 0x57E1E
"""Second entry of a house's style seed (then the house seed): styles never move the plan."""
LOOK_SEED = 0x100C
"""First entry of the seeds of the object looks (then the category, or the house seed)."""
MAX_LOOK_DIM = 256
"""Longest object look (``styles.objects.dim``)."""
ANY_ROOM = "*"
"""Key of the material table used for room types it does not list."""


@dataclass(frozen=True)
class Styles:
    """The parsed ``styles`` section (see the module docstring)."""

    lighting: tuple[float, float]
    deviation: float
    floors: dict[str, dict[str, float]]
    walls: dict[str, dict[str, float]]
    palettes: dict[str, tuple[tuple[int, int, int], ...]]
    finishes: dict[str, tuple[tuple[int, int, int], ...]]
    look_dim: int = 24
    variation: float = 0.7
    min_angle_deg: float = 0.0
    """An object is seen only while it spans at least this angle (degrees): a camera of finite
    resolution sees a mug from nearby only (``min_angle_deg``, optional)."""
    occlusion: float = 0.0
    """An object whose box a nearer object's box covers by at least this share is hidden in that
    view (``occlusion``, optional; 0: objects never hide each other)."""

    @property
    def floor_materials(self) -> list[str]:
        """Floor material names, in first-mention order (the feature layout's order)."""
        return list(dict.fromkeys(m for table in self.floors.values() for m in table))

    @property
    def wall_materials(self) -> list[str]:
        """Wall material names, in first-mention order."""
        return list(dict.fromkeys(m for table in self.walls.values() for m in table))


@dataclass(frozen=True)
class HouseStyle:
    """One house's drawn style: per room (by room index) a floor and a wall material (indices
    into :attr:`Styles.floor_materials` / :attr:`Styles.wall_materials`) and colours (0..1)."""

    palette: str
    lighting: float
    floor_material: np.ndarray
    wall_material: np.ndarray
    floor_colour: np.ndarray
    """(rooms, 3) float64 in 0..1."""
    wall_colour: np.ndarray
    """(rooms, 3) float64 in 0..1."""
    decor: np.ndarray | None = None
    """(rooms, look_dim) what a room's walls carry besides their colour (cabinets, pictures, trim):
    a room's own, unlike any other room's."""

    def as_dict(self) -> dict:
        """JSON-ready (the house annotations' ``style``)."""
        return {
            "palette": self.palette,
            "lighting": self.lighting,
            "floor_material": self.floor_material.tolist(),
            "wall_material": self.wall_material.tolist(),
            "floor_colour": np.round(self.floor_colour, 4).tolist(),
            "wall_colour": np.round(self.wall_colour, 4).tolist(),
        }


def _rgb_list(value, where: str) -> tuple[tuple[int, int, int], ...]:
    if not isinstance(value, list) or not value:
        raise DataError("must be a non-empty list of [r, g, b] colours", record=where)
    out = []
    for i, c in enumerate(value):
        if not isinstance(c, list) or len(c) != 3 or not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= 255 for x in c):
            raise DataError(f"colour {i} {c!r:.40} is not three whole numbers in 0..255", record=where)
        out.append(tuple(c))
    return tuple(out)


def _material_table(raw, where: str, room_types: set[str]) -> dict[str, dict[str, float]]:
    if not isinstance(raw, dict) or ANY_ROOM not in raw:
        raise DataError(f"must map room types (and \"{ANY_ROOM}\" for the others) to {{material: probability}}", record=where)
    out = {}
    for room, table in raw.items():
        if room != ANY_ROOM and room not in room_types:
            raise DataError(f"unknown room type {room!r}", record=where)
        if not isinstance(table, dict) or not table:
            raise DataError("must be a non-empty mapping of material to probability", record=f"{where}.{room}")
        probs = {}
        for m, p in table.items():
            if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= float(p) <= 1.0:
                raise DataError(f"probability {p!r:.40} is not in [0, 1]", record=f"{where}.{room}.{m}")
            probs[str(m)] = float(p)
        if not math.isclose(sum(probs.values()), 1.0, abs_tol=1e-6):
            raise DataError(f"the probabilities add up to {sum(probs.values()):g}, not 1", record=f"{where}.{room}")
        out[str(room)] = probs
    return out


def parse_styles(raw, room_types: set[str]) -> Styles | None:
    """The ``styles`` section (None: no styles); a fault is a :class:`DataError` naming the entry
    (the caller adds the file)."""
    if raw is None:
        return None
    keys = {"lighting", "deviation", "floors", "walls", "palettes", "finishes", "objects"}
    if not isinstance(raw, dict):
        raise DataError(f"must be a mapping of {sorted(keys)} (and optionally min_angle_deg, occlusion), not {type(raw).__name__}", record="styles")
    missing, unknown = sorted(keys - set(raw)), sorted(set(raw) - keys - {"min_angle_deg", "occlusion"})
    if missing or unknown:
        raise DataError(f"missing keys {missing} / unknown keys {unknown}", record="styles")
    light = raw["lighting"]
    if not (isinstance(light, list) and len(light) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in light) and 0 < light[0] <= light[1] <= 10):
        raise DataError(f"{light!r:.40} must be [low, high] with 0 < low <= high <= 10", record="styles.lighting")
    dev = raw["deviation"]
    if isinstance(dev, bool) or not isinstance(dev, (int, float)) or not 0.0 <= float(dev) <= 1.0:
        raise DataError(f"{dev!r:.40} must be a number in [0, 1]", record="styles.deviation")
    floors = _material_table(raw["floors"], "styles.floors", room_types)
    walls = _material_table(raw["walls"], "styles.walls", room_types)
    if not isinstance(raw["palettes"], dict) or not raw["palettes"]:
        raise DataError("must be a non-empty mapping of palette name to colours", record="styles.palettes")
    palettes = {str(k): _rgb_list(v, f"styles.palettes.{k}") for k, v in raw["palettes"].items()}
    if not isinstance(raw["finishes"], dict):
        raise DataError("must map each floor material to its colours", record="styles.finishes")
    finishes = {str(k): _rgb_list(v, f"styles.finishes.{k}") for k, v in raw["finishes"].items()}
    looks = raw["objects"]
    if not isinstance(looks, dict) or set(looks) != {"dim", "variation"}:
        raise DataError(f"{looks!r:.60} must be {{dim, variation}}", record="styles.objects")
    dim, var = looks["dim"], looks["variation"]
    if isinstance(dim, bool) or not isinstance(dim, int) or not 1 <= dim <= MAX_LOOK_DIM:
        raise DataError(f"{dim!r:.40} must be a whole number in 1..{MAX_LOOK_DIM}", record="styles.objects.dim")
    if isinstance(var, bool) or not isinstance(var, (int, float)) or not 0.0 <= float(var) <= 10.0:
        raise DataError(f"{var!r:.40} must be a number in [0, 10]", record="styles.objects.variation")
    angle = raw.get("min_angle_deg", 0.0)
    if isinstance(angle, bool) or not isinstance(angle, (int, float)) or not 0.0 <= float(angle) <= 30.0:
        raise DataError(f"{angle!r:.40} must be a number of degrees in [0, 30]", record="styles.min_angle_deg")
    hide = raw.get("occlusion", 0.0)
    if isinstance(hide, bool) or not isinstance(hide, (int, float)) or not 0.0 <= float(hide) <= 1.0:
        raise DataError(f"{hide!r:.40} must be a share in [0, 1]", record="styles.occlusion")
    styles = Styles((float(light[0]), float(light[1])), float(dev), floors, walls, palettes, finishes, dim, float(var), float(angle), float(hide))
    missing = [m for m in styles.floor_materials if m not in finishes]
    if missing:
        raise DataError(f"floor materials {missing} have no colours", record="styles.finishes")
    return styles


def draw_style(styles: Styles, room_types: list[str], seed: int) -> HouseStyle:
    """A house's style from its own stream (``room_types``: the type of each room, by index)."""
    rng = np.random.default_rng([STYLE_STREAM, int(seed) % (2**63)])
    names = list(styles.palettes)
    palette = names[int(rng.integers(len(names)))]
    lighting = float(rng.uniform(*styles.lighting))
    floor_names, wall_names = styles.floor_materials, styles.wall_materials
    finish = {m: np.array(styles.finishes[m][int(rng.integers(len(styles.finishes[m])))], np.float64) / 255 for m in floor_names}
    tint = rng.normal(0.0, styles.deviation, 3)  # the house's own shade of its palette
    colours = [np.clip(np.array(c, np.float64) / 255 + tint, 0, 1) for c in styles.palettes[palette]]
    n = len(room_types)
    fm, wm = np.zeros(n, np.int64), np.zeros(n, np.int64)
    fc, wc = np.zeros((n, 3)), np.zeros((n, 3))
    for i, t in enumerate(room_types):
        ft = styles.floors.get(t, styles.floors[ANY_ROOM])
        wt = styles.walls.get(t, styles.walls[ANY_ROOM])
        f = list(ft)[int(rng.choice(len(ft), p=np.array(list(ft.values())) / sum(ft.values())))]
        w = list(wt)[int(rng.choice(len(wt), p=np.array(list(wt.values())) / sum(wt.values())))]
        fm[i], wm[i] = floor_names.index(f), wall_names.index(w)
        fc[i] = np.clip(finish[f] + rng.normal(0.0, styles.deviation / 2, 3), 0, 1)
        wc[i] = np.clip(colours[int(rng.integers(len(colours)))] + rng.normal(0.0, styles.deviation, 3), 0, 1)
    decor = rng.standard_normal((n, styles.look_dim)) / np.sqrt(styles.look_dim)
    return HouseStyle(palette, lighting, fm, wm, fc, wc, decor)


def object_looks(styles: Styles, categories: list[str], objects, house_seed: int) -> np.ndarray:
    """(K, dim) the look of each of ``objects`` (anything with ``.category`` and ``.index``):
    prototype + variation × the house's version + variation / 5 × the instance's own (see the
    module docstring); every part has its own seed, so an object inserted later looks as it would
    have."""
    index = {c: i for i, c in enumerate(categories)}
    seed = int(house_seed) % (2**63)
    out = np.zeros((len(objects), styles.look_dim))
    for k, o in enumerate(objects):
        c = index[o.category]
        proto = np.random.default_rng([LOOK_SEED, c]).standard_normal(styles.look_dim)
        own = np.random.default_rng([LOOK_SEED, seed, c]).standard_normal(styles.look_dim)
        inst = np.random.default_rng([LOOK_SEED, seed, c, int(o.index)]).standard_normal(styles.look_dim)
        out[k] = (proto + styles.variation * own + styles.variation / 5 * inst) / np.sqrt(styles.look_dim)
    return out


def appearance_dim(styles: Styles | None) -> int:
    """Raw feature entries a style adds: floor materials, wall materials, wall and floor colour
    (3 each), the light level, the walls' decor and the objects' looks (0 without styles)."""
    return 0 if styles is None else len(styles.floor_materials) + len(styles.wall_materials) + 7 + 2 * styles.look_dim
