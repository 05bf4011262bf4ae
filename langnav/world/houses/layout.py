"""Layouts as homes have them: a prior table's optional ``layout`` section::

    layout:
      hall_width: [1.5, 2.6]          # each floor's corridor width (m), drawn per floor
      depth: [3.0, 5.2]               # each room's depth from the corridor (m), drawn per room
      open:                           # probability that two adjacent rooms open into one space
        kitchen|dining room: 0.6      # (the wall they share is gone but for 0.15 m at each end)
        dining room|living room: 0.4
      nook:                           # optional: rooms that are not rectangles
        p: 0.5                        # probability that a room deeper than its neighbour takes an
        width: [0.4, 0.75]            # L-shaped nook behind it, this share of the neighbour's width

Without the section every floor has the 2 m hallway and each band of rooms one depth
(:mod:`langnav.world.houses.plan`), as the shipped houses do. With it, corridors differ in width,
rooms in depth (the outline is no longer a rectangle), open-plan spaces join a kitchen to its
dining or living room, and with ``nook`` a room reaches behind a shallower neighbour, so that it is
an L (two rectangles: :attr:`langnav.world.houses.plan.Room.extra`).
"""

from __future__ import annotations

from dataclasses import dataclass

from langnav.errors import DataError

OPEN_END_M = 0.15
"""Wall left at each end of an open-plan opening."""
HALL_WIDTH_RANGE_M = (1.5, 6.0)
"""Narrowest and widest corridor a table may ask for (the stairwell opens onto the corridor through a
wall as long as the corridor is wide, and a door needs 1.4 m of wall)."""
DEPTH_RANGE_M = (1.5, 20.0)
"""Shallowest and deepest room a table may ask for."""
NOOK_MIN_M = 1.2
"""A nook is at least this deep and this wide (else the room stays a rectangle)."""


@dataclass(frozen=True)
class Layout:
    """The parsed ``layout`` section."""

    hall_width: tuple[float, float]
    depth: tuple[float, float]
    open: dict[frozenset, float]
    nook_p: float = 0.0
    """Probability that a room deeper than a neighbour takes a nook behind it."""
    nook_width: tuple[float, float] = (0.0, 0.0)
    """The nook's share of the neighbour's width."""


def _range(value, where: str, bounds: tuple[float, float]) -> tuple[float, float]:
    ok = isinstance(value, list) and len(value) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
    if not ok or not bounds[0] <= value[0] <= value[1] <= bounds[1]:
        raise DataError(f"{value!r:.40} must be [low, high] (m) with {bounds[0]:g} <= low <= high <= {bounds[1]:g}", record=where)
    return float(value[0]), float(value[1])


def parse_layout(raw, room_types: set[str]) -> Layout | None:
    """The ``layout`` section (None: the shipped layout); a fault is a :class:`DataError` naming
    the entry (the caller adds the file)."""
    if raw is None:
        return None
    keys = {"hall_width", "depth", "open"}
    if not isinstance(raw, dict) or not keys <= set(raw) <= keys | {"nook"}:
        got = sorted(raw) if isinstance(raw, dict) else type(raw).__name__
        raise DataError(f"needs the keys {sorted(keys)} (and optionally 'nook'), got {got}", record="layout")
    opened = {}
    for key, p in (raw["open"] or {}).items():
        a, _, b = str(key).partition("|")
        a, b = a.strip(), b.strip()
        for t in (a, b):
            if t not in room_types:
                raise DataError(f"unknown room type {t!r}", record=f"layout.open.{key}")
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= float(p) <= 1.0:
            raise DataError(f"probability {p!r:.40} is not in [0, 1]", record=f"layout.open.{key}")
        opened[frozenset((a, b))] = float(p)
    nook_p, nook_width = _nook(raw.get("nook"))
    return Layout(
        _range(raw["hall_width"], "layout.hall_width", HALL_WIDTH_RANGE_M), _range(raw["depth"], "layout.depth", DEPTH_RANGE_M), opened, nook_p, nook_width
    )


def _nook(raw) -> tuple[float, tuple[float, float]]:
    if raw is None:
        return 0.0, (0.0, 0.0)
    if not isinstance(raw, dict) or set(raw) != {"p", "width"}:
        got = sorted(raw) if isinstance(raw, dict) else type(raw).__name__
        raise DataError(f"needs exactly the keys ['p', 'width'], got {got}", record="layout.nook")
    p = raw["p"]
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= float(p) <= 1.0:
        raise DataError(f"probability {p!r:.40} is not in [0, 1]", record="layout.nook.p")
    width = raw["width"]
    ok = isinstance(width, list) and len(width) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in width)
    if not ok or not 0.0 < width[0] <= width[1] < 1.0:
        raise DataError(f"{width!r:.40} must be [low, high], shares of the neighbour's width with 0 < low <= high < 1", record="layout.nook.width")
    return float(p), (float(width[0]), float(width[1]))
