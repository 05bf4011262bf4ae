"""Data of the object→room prior ("where is a toothbrush?"): object-presence vectors and their room.

An example is a 0/1 vector over the object categories (the priors table's order) saying which
categories are present, and the room type it was seen in, one of :data:`PRIOR_ROOMS` (the six rooms
of the reference thesis). Two sources:

* the **procedural houses** (:func:`house_examples`): per *view* — the objects visible in one of a
  viewpoint's 12 horizontal views (:func:`~langnav.world.houses.perception.view_boxes`), for an
  inside viewpoint of a room of a prior room type, views that see no object skipped — or per
  *room* — every object placed in the room. The house splits give train / val / test, so val and
  test houses are unseen;
* a **user CSV** (:func:`read_csv`) with a header ``objects,room``: ``objects`` lists category names
  separated by ``;`` ("toothbrush;sink;mirror"), ``room`` is one of the prior rooms. A row naming an
  unknown object or room, an empty object list, or a missing column is a :class:`DataError` naming
  the file, the line and the fault (with the nearest known name), and nothing is read.
"""

from __future__ import annotations

import csv
import difflib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from langnav.errors import DataError
from langnav.world.geometry import NUM_HEADINGS
from langnav.world.houses.house import House, shared_priors
from langnav.world.houses.perception import view_boxes
from langnav.world.houses.priors import Priors

PRIOR_ROOMS = ("bathroom", "bedroom", "dining room", "living room", "office", "kitchen")
"""The room types the prior predicts (thesis ch. 2), in its order."""
HORIZON_ELEVATION = 1
"""Elevation index of the horizontal views (0 down, 1 level, 2 up)."""


@dataclass
class PriorExamples:
    """Presence vectors ``x`` (N, C) float32, room indices ``y`` (N,) into ``rooms``, where each
    example came from (``source``: house name or ``file:line``) and its stable id (``ids``: what
    defines it, ``<house>/<viewpoint id>/view<k>`` of horizontal view k, ``<house>/room<r>`` of
    the house's room r, or ``line <n>`` of the CSV)."""

    x: np.ndarray
    y: np.ndarray
    source: list[str]
    categories: tuple[str, ...]
    rooms: tuple[str, ...]
    ids: list[str]

    def subset(self, index: np.ndarray) -> PriorExamples:
        """The examples at ``index``."""
        return PriorExamples(self.x[index], self.y[index], [self.source[j] for j in index], self.categories, self.rooms, [self.ids[j] for j in index])

    def __len__(self) -> int:
        return len(self.y)

    def room_counts(self) -> np.ndarray:
        """Examples per room."""
        return np.bincount(self.y, minlength=len(self.rooms))


def _empty(categories: Sequence[str], rooms: Sequence[str]) -> PriorExamples:
    return PriorExamples(np.zeros((0, len(categories)), np.float32), np.zeros(0, np.int64), [], tuple(categories), tuple(rooms), [])


def house_examples(houses: Sequence[House], *, unit: str = "view", rooms: Sequence[str] = PRIOR_ROOMS, priors: Priors | None = None) -> PriorExamples:
    """Presence examples of ``houses`` per ``unit`` ``"view"`` or ``"room"`` (module docstring)."""
    from langnav.world.houses.house import inside_room

    priors = priors or shared_priors(houses)
    categories = tuple(priors.categories)
    cat_index = {c: k for k, c in enumerate(categories)}
    room_index = {r: k for k, r in enumerate(rooms)}
    xs, ys, src, ids = [], [], [], []
    for house in houses:
        kinds = [room_index.get(r.type, -1) for r in house.rooms]
        if unit == "room":
            x = np.zeros((len(house.rooms), len(categories)), np.float32)
            for o in house.objects:
                x[o.room, cat_index[o.category]] = 1.0
            keep = [r for r in range(len(house.rooms)) if kinds[r] >= 0 and x[r].any()]
            xs.append(x[keep])
            ys += [kinds[r] for r in keep]
            src += [house.name] * len(keep)
            ids += [f"{house.name}/room{r}" for r in keep]
            continue
        if unit != "view":
            raise ValueError(f"unit must be 'view' or 'room', not {unit!r}")
        boxes = view_boxes(house, priors)
        room = inside_room(house)
        cats = np.array([cat_index[o.category] for o in house.objects], dtype=np.int64)
        n = house.scan.num_viewpoints
        views = HORIZON_ELEVATION * NUM_HEADINGS + np.arange(NUM_HEADINGS)
        flat = (np.arange(n)[:, None] * 36 + views[None, :]).ravel()  # (n * 12,) rows of the view table
        x = np.zeros((len(flat), len(categories)), np.float32)
        owners = boxes.owners()
        pick = np.isin(owners, flat)
        row_of = np.full(n * 36, -1, dtype=np.int64)
        row_of[flat] = np.arange(len(flat))
        x[row_of[owners[pick]], cats[boxes.objects[pick]]] = 1.0
        vp = flat // 36
        kind = np.array([kinds[r] if r >= 0 else -1 for r in room[vp]], dtype=np.int64)
        keep = (kind >= 0) & x.any(1)
        xs.append(x[keep])
        ys += kind[keep].tolist()
        src += [house.name] * int(keep.sum())
        names = house.scan.viewpoints
        ids += [f"{house.name}/{names[int(v)]}/view{int(k)}" for v, k in zip(vp[keep], (flat % 36)[keep] - HORIZON_ELEVATION * NUM_HEADINGS)]
    if not xs:
        return _empty(categories, rooms)
    return PriorExamples(np.concatenate(xs), np.array(ys, dtype=np.int64), src, categories, tuple(rooms), ids)


def read_csv(path: str | Path, *, categories: Sequence[str], rooms: Sequence[str] = PRIOR_ROOMS) -> PriorExamples:
    """Examples from a user CSV (``objects,room``; module docstring); errors name file, line and fault."""
    path = Path(path)
    cat_index = {c: k for k, c in enumerate(categories)}
    room_index = {r: k for k, r in enumerate(rooms)}
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark (spreadsheet "CSV UTF-8") is not part of the header
    except UnicodeDecodeError:
        raise DataError(f"{path}: not UTF-8 text") from None
    except OSError as err:  # missing, a folder, unreadable, a symlink loop
        raise DataError(f"{path}: cannot read the CSV file ({err.strerror or err})") from None
    reader = csv.DictReader(text.splitlines())
    missing = {"objects", "room"} - set(reader.fieldnames or [])
    if missing:
        raise DataError(f"{path}: line 1: the header needs the columns objects and room (missing: {', '.join(sorted(missing))}; got: {', '.join(reader.fieldnames or []) or 'nothing'})")
    xs, ys, src, ids = [], [], [], []
    for row in reader:
        line = reader.line_num
        names = [n.strip().lower() for n in (row.get("objects") or "").split(";") if n.strip()]
        if not names:
            raise DataError(f"{path}: line {line}: no object listed (objects are ';'-separated category names)")
        x = np.zeros(len(categories), np.float32)
        for name in names:
            if name not in cat_index:
                raise DataError(f"{path}: line {line}: unknown object {name!r}{_hint(name, categories)}")
            x[cat_index[name]] = 1.0
        room = (row.get("room") or "").strip().lower()
        if room not in room_index:
            raise DataError(f"{path}: line {line}: unknown room {room!r}{_hint(room, rooms)}; rooms: {', '.join(rooms)}")
        xs.append(x)
        ys.append(room_index[room])
        src.append(f"{path}:{line}")
        ids.append(f"line {line}")
    if not xs:
        raise DataError(f"{path}: no example rows after the header")
    return PriorExamples(np.stack(xs), np.array(ys, dtype=np.int64), src, tuple(categories), tuple(rooms), ids)


def _hint(name: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def nearest_names(name: str, known: Sequence[str], n: int = 10) -> list[str]:
    """Known names ordered by similarity to ``name`` (most similar first), the first ``n``."""
    scored = sorted(known, key=lambda k: (-difflib.SequenceMatcher(None, name.lower(), k).ratio(), k))
    return scored[:n]
