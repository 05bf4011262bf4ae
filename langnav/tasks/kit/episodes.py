"""Episodes: R2R JSON (one episode per instruction, instr_id ``"<path_id>_<k>"``) and episode sets.

An R2R file is a list of paths: ``scan``, ``path_id``, ``path`` (viewpoint ids, start first),
``heading`` (start heading, radians), ``distance`` (m, optional) and ``instructions``. A test split
whose ``path`` holds only the start viewpoint loads too; its episodes have no reference route.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from langnav.errors import DataError
from langnav.io import read_json, write_text
from langnav.world import World


@dataclass(frozen=True)
class R2REpisode:
    """One instruction of one R2R path."""

    instr_id: str
    scan: str
    path_id: str
    path: tuple[str, ...]
    heading: float
    instruction: str
    distance: float | None = None

    @property
    def has_reference(self) -> bool:
        """Whether the path goes anywhere (test splits give only the start viewpoint)."""
        return len(self.path) > 1


@dataclass
class R2RDataset:
    """Episodes of an R2R file, and (when asked to skip bad records) what was skipped."""

    file: str
    episodes: list[R2REpisode]
    skipped: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.episodes)

    def by_id(self) -> dict[str, R2REpisode]:
        """Episodes keyed by instr_id."""
        return {e.instr_id: e for e in self.episodes}


def load_r2r(path: str | Path, world: World | None = None, *, skip_invalid: bool = False) -> R2RDataset:
    """Load an R2R file, validating every record (and every scan and viewpoint when ``world`` is given).

    With ``skip_invalid`` a bad record is left out and described in ``dataset.skipped`` instead of
    raising; nothing is dropped silently.
    """
    path = Path(path)
    file = str(path)
    items = read_json(path, "R2R file: a list of paths")
    episodes: list[R2REpisode] = []
    skipped: list[str] = []
    seen: set[str] = set()
    for i, item in enumerate(items):
        try:
            eps = _parse_item(item, i, file, world)
            for e in eps:
                if e.instr_id in seen:
                    raise DataError(f"duplicate instr_id {e.instr_id}", file=file, record=f"item {i}")
                seen.add(e.instr_id)
            episodes.extend(eps)
        except DataError as err:
            if not skip_invalid:
                raise
            skipped.append(str(err))
    return R2RDataset(file=file, episodes=episodes, skipped=skipped)


def _finite(x: object) -> bool:
    """A finite number that a float holds (a huge JSON integer is not: float() would overflow)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    return abs(x) <= 1e300 if isinstance(x, int) else math.isfinite(x)


def _parse_item(item: object, i: int, file: str, world: World | None) -> list[R2REpisode]:
    rec = f"item {i}"
    if not isinstance(item, dict):
        raise DataError("expected an object", file=file, record=rec)
    path_id = item.get("path_id")
    if isinstance(path_id, bool) or not isinstance(path_id, (int, str)):
        raise DataError("missing or invalid 'path_id'", file=file, record=rec)
    rec = f"item {i} (path_id {path_id})"
    scan = item.get("scan")
    if not isinstance(scan, str):
        raise DataError("missing or non-string 'scan'", file=file, record=rec)
    route = item.get("path")
    if not isinstance(route, list) or not route or not all(isinstance(v, str) for v in route):
        raise DataError("'path' must be a non-empty list of viewpoint ids", file=file, record=rec)
    heading = item.get("heading", 0.0)
    if not _finite(heading):
        raise DataError("'heading' must be a finite number (radians)", file=file, record=rec)
    distance = item.get("distance")
    if distance is not None and (not _finite(distance) or distance < 0):
        raise DataError(f"'distance' must be a number (finite, metres, >= 0), got {distance!r:.40}", file=file, record=rec)
    instructions = item.get("instructions")
    if instructions is None and isinstance(item.get("instruction"), str):
        instructions = [item["instruction"]]
    if not isinstance(instructions, list) or not instructions or not all(isinstance(s, str) for s in instructions):
        raise DataError("'instructions' must be a non-empty list of strings", file=file, record=rec)
    if world is not None:
        g = np.array([world.global_index(scan, v, file=file, record=rec) for v in route])
        k = world.first_jump(g)
        if k is not None:
            raise DataError(f"path step {k} moves between non-adjacent viewpoints {route[k]} -> {route[k + 1]}", file=file, record=rec)
    return [
        R2REpisode(
            instr_id=f"{path_id}_{k}",
            scan=scan,
            path_id=str(path_id),
            path=tuple(route),
            heading=float(heading),
            instruction=text,
            distance=None if distance is None else float(distance),
        )
        for k, text in enumerate(instructions)
    ]


def episode_indices(world: World, episodes: list[R2REpisode]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Global start viewpoints, goal viewpoints and reference paths of episodes."""
    refs = [np.array([world.global_index(e.scan, v) for v in e.path], dtype=np.int64) for e in episodes]
    starts = np.array([r[0] for r in refs], dtype=np.int64)
    goals = np.array([r[-1] for r in refs], dtype=np.int64)
    return starts, goals, refs


def write_r2r(path: str | Path, items: list[dict]) -> None:
    """Write R2R path records (``scan, path_id, path, heading, distance, instructions``) as JSON
    (atomically)."""
    write_text(path, json.dumps(items, indent=1))


def episodes_from_items(items: list[dict]) -> list[R2REpisode]:
    """R2R records (``path_id``, ``scan``, ``path``, ``heading``, ``instructions``, optional
    ``distance``) as one episode per instruction, ``instr_id`` ``"<path_id>_<k>"``."""
    return [
        R2REpisode(f"{it['path_id']}_{k}", it["scan"], str(it["path_id"]), tuple(it["path"]), float(it["heading"]), text, it.get("distance"))
        for it in items
        for k, text in enumerate(it["instructions"])
    ]


@dataclass
class EpisodeSet:
    """The instruction episodes of one split as arrays ready for batched rollouts: each episode's
    instruction tokens, start viewpoint (global index) and heading, and what it must reach —
    a goal viewpoint (``goals``, route following) or a target class (``targets``, e.g. a room type)."""

    episodes: list
    tokens: np.ndarray
    """(N, L) int64 token ids, 0-padded."""
    lengths: np.ndarray
    """(N,) tokens of each instruction (``<EOS>`` included)."""
    starts: np.ndarray
    headings: np.ndarray
    goals: np.ndarray | None = None
    """(N,) global goal viewpoint of each episode (tasks with a goal viewpoint)."""
    targets: np.ndarray | None = None
    """(N,) target class id of each episode (tasks with a target class)."""

    def __len__(self) -> int:
        return len(self.episodes)
