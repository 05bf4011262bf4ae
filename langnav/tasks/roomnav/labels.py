"""Labels of the RoomNav heads, as global tables and per-step functions (no model code).

* :func:`current_room_labels` — SG_CRD's multi-hot (V, T) target: the room type of an inside
  viewpoint; for a doorway or a stair viewpoint, the types of the inside rooms among its graph
  neighbours (standing in a door between the kitchen and the hallway is being at both);
* :func:`sector_labels` — RE's left / front / right targets: the room types that fill at least
  :data:`SECTOR_MIN_FRACTION` of the sector's image (from the ground-truth per-view room fractions);
* :func:`sequence_targets` — CP_RS's teacher-forcing targets: the episode's room sequence reversed
  (target first), cut to ``max_rooms`` keeping the target end, then the end token;
* :func:`passed_questions` — SG_PN's question per episode ("did you pass a <room>?"), its answer
  drawn yes or no with probability 1/2 where both are possible: yes-rooms are those the agent
  stood in (any label of :func:`current_room_labels` along its observed path), no-rooms the other
  types of its house (or of the vocabulary when the house has none left).

The next-room label (CP_Nxt) is :func:`langnav.tasks.roomnav.layout.next_room_types`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from langnav.models.roomnav import sector_pool
from langnav.tasks.roomnav.rooms import NO_ROOM, RoomMap

SECTOR_MIN_FRACTION = 0.1
"""A room type is "seen" in a sector when it covers at least this share of the sector's image."""


def current_room_labels(rooms: RoomMap) -> np.ndarray:
    """(V, T) float32 multi-hot room types of where each viewpoint stands (see the module docstring)."""
    world = rooms.world
    T = len(rooms.types)
    out = np.zeros((world.num_viewpoints, T), dtype=np.float32)
    inside = rooms.vp_type >= 0
    out[np.flatnonzero(inside), rooms.vp_type[inside]] = 1.0
    nbr = world.neighbours
    nbr_type = np.where(nbr >= 0, rooms.vp_type[np.maximum(nbr, 0)], NO_ROOM)
    rows, cols = np.nonzero((nbr_type >= 0) & ~inside[:, None])
    out[rows, nbr_type[rows, cols]] = 1.0
    return out


def sector_labels(room_views: torch.Tensor, rel_heading: torch.Tensor) -> torch.Tensor:
    """(B, 3, T) 0/1 targets of RE's left / front / right heads from the ground-truth room
    fractions of the agents' views (B, 36, T) and the views' relative headings (B, 36)."""
    return (sector_pool(room_views, rel_heading) >= SECTOR_MIN_FRACTION).to(room_views.dtype)


def sequence_targets(rooms: RoomMap, sequences: Sequence[Sequence[str]], max_rooms: int) -> np.ndarray:
    """(B, L) int64 CP_RS targets: each room sequence reversed (target first), at most
    ``max_rooms`` rooms (the ones nearest the target kept), then the end token ``T``; ``-1`` pads."""
    T = len(rooms.types)
    rows = [[rooms.type_id(r) for r in reversed(seq)][:max_rooms] + [T] for seq in sequences]
    out = np.full((len(rows), max(len(r) for r in rows) if rows else 1), -1, dtype=np.int64)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


def passed_questions(passed: np.ndarray, present: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Question room ids (B,) and answers (B,) float32 for SG_PN.

    ``passed`` (B, T) bool: room types the agent stood in; ``present`` (B, T) bool: room types
    of its house. Yes or no with probability 1/2 each where both exist."""
    B, T = passed.shape
    no = present & ~passed
    no[~no.any(1)] = ~passed[~no.any(1)]
    yes_ok, no_ok = passed.any(1), no.any(1)
    answer = np.where(yes_ok & no_ok, rng.random(B) < 0.5, yes_ok)
    pool = np.where(answer[:, None], passed, no)
    pool[~pool.any(1)] = True  # never happens for a real episode; keeps the draw defined
    counts = pool.cumsum(1)  # whole numbers: the draw is exact
    rooms = (counts > (rng.random(B) * counts[:, -1])[:, None]).argmax(1)
    return rooms.astype(np.int64), answer.astype(np.float32)
