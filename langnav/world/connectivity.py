"""Read and write Matterport3D connectivity JSON (``<scan>_connectivity.json``).

Each file is a list with one item per viewpoint: ``image_id``, ``pose`` (row-major 4x4, position at
pose[3], pose[7], pose[11]), ``included``, ``unobstructed`` and ``visible`` (one bool per item) and
``height``. As in the Matterport3D Simulator, viewpoints with ``included: false`` are dropped, and
an edge i–j exists when either item marks the other unobstructed and both are included.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from langnav.errors import DataError
from langnav.io import path_error, write_json, write_text
from langnav.world.cache import content_key, load_entry, save_entry
from langnav.world.scan import ARRAY_FIELDS, Scan
from langnav.world.world import World

SUFFIX = "_connectivity.json"
MAX_COORDINATE_M = 1e6
"""Largest viewpoint coordinate accepted, in metres (Matterport buildings span tens of metres;
beyond this, distances between viewpoints lose their precision in float32)."""


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def scan_names(directory: str | Path) -> list[str]:
    """Scans in a connectivity folder: ``scans.txt`` when present, else every ``*_connectivity.json``."""
    directory = Path(directory)
    if not directory.is_dir():
        raise DataError("connectivity folder does not exist", file=directory)
    listing = directory / "scans.txt"
    if listing.exists():
        try:
            lines = [(i, line.strip()) for i, line in enumerate(listing.read_text(encoding="utf-8-sig").splitlines(), 1) if line.strip()]
        except OSError as err:
            raise DataError(f"cannot read the scan list ({err.strerror or err})", file=listing) from None
        except UnicodeDecodeError as err:
            raise DataError(f"not UTF-8 text ({err.reason} at byte {err.start})", file=listing) from None
        first: dict[str, int] = {}
        for line, name in lines:
            if "/" in name or "\\" in name or name in (".", ".."):
                raise DataError(f"scan name {name!r} is a path, not a scan id of this folder", file=listing, record=f"line {line}")
            if name in first:
                raise DataError(f"scan {name!r} is listed twice (also on line {first[name]})", file=listing, record=f"line {line}")
            first[name] = line
        names = [name for _, name in lines]
    else:
        names = sorted(p.name[: -len(SUFFIX)] for p in directory.glob(f"*{SUFFIX}"))
    if not names:
        raise DataError(f"no *{SUFFIX} files found", file=directory)
    return names


def load_world(
    directory: str | Path, scans: Iterable[str] | None = None, *, cache: bool = True
) -> World:
    """Load the scans of a connectivity folder (all of them unless ``scans`` names some)."""
    directory = Path(directory)
    names = list(scans) if scans is not None else scan_names(directory)
    return World([load_scan(directory / f"{name}{SUFFIX}", cache=cache) for name in names])


def load_scan(path: str | Path, *, cache: bool = True) -> Scan:
    """Load one connectivity file, using the array cache when its content hash matches."""
    path = Path(path)
    if not path.name.endswith(SUFFIX):
        raise DataError(f"expected a file named <scan>{SUFFIX}", file=path)
    name = path.name[: -len(SUFFIX)]
    try:
        data = path.read_bytes()
    except OSError as err:
        raise DataError(f"cannot read connectivity file ({err.strerror})", file=path) from None
    key = content_key(data)
    if cache:
        entry = load_entry("graphs", key, check_entry)
        if entry is not None:
            return _scan_from_entry(name, entry)
    scan = parse_connectivity(data, name=name, file=str(path))
    if cache:
        save_entry("graphs", key, _entry_from_scan(scan))
    return scan


def parse_connectivity(data: bytes | str, *, name: str, file: str = "<memory>") -> Scan:
    """Build a :class:`Scan` from connectivity JSON text, validating every item."""
    try:
        items = json.loads(data)
    except json.JSONDecodeError as err:
        raise DataError(f"not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})", file=file) from None
    except UnicodeDecodeError as err:
        raise DataError(f"not valid JSON (not UTF-8 text: {err.reason} at byte {err.start})", file=file) from None
    except RecursionError:
        raise DataError("not valid JSON (nested too deeply)", file=file) from None
    except ValueError as err:  # an integer literal past Python's 4,300-digit limit
        raise DataError(f"not valid JSON ({str(err).split(';')[0]})", file=file) from None
    if not isinstance(items, list) or not items:
        raise DataError("expected a non-empty JSON list of viewpoint items", file=file)
    n = len(items)
    ids: list[str] = []
    poses = np.zeros((n, 16))
    heights = np.zeros(n)
    included = np.zeros(n, dtype=bool)
    unobstructed = np.zeros((n, n), dtype=bool)
    visible = np.zeros((n, n), dtype=bool)
    seen: dict[str, int] = {}
    for i, item in enumerate(items):
        rec = f"item {i}"
        if not isinstance(item, dict):
            raise DataError("expected an object", file=file, record=rec)
        vp = item.get("image_id")
        if not isinstance(vp, str) or not vp:
            raise DataError("missing or non-string 'image_id'", file=file, record=rec)
        rec = f"item {i} (image_id {vp})"
        if vp in seen:
            raise DataError(f"duplicate image_id (also item {seen[vp]})", file=file, record=rec)
        seen[vp] = i
        ids.append(vp)
        pose = item.get("pose")
        if not isinstance(pose, list) or len(pose) != 16 or not all(_is_number(x) for x in pose):
            raise DataError("'pose' must be a list of 16 numbers", file=file, record=rec)
        try:
            poses[i] = pose
        except OverflowError:
            raise DataError("'pose' has a number too large for a float", file=file, record=rec) from None
        if not np.isfinite(poses[i]).all():
            raise DataError("'pose' has a non-finite value", file=file, record=rec)
        if np.abs(poses[i][[3, 7, 11]]).max() > MAX_COORDINATE_M:
            raise DataError(f"'pose' puts the viewpoint more than {MAX_COORDINATE_M:g} m from the origin", file=file, record=rec)
        inc = item.get("included")
        if not isinstance(inc, bool):
            raise DataError("'included' must be true or false", file=file, record=rec)
        included[i] = inc
        for key, target in (("unobstructed", unobstructed), ("visible", visible)):
            flags = item.get(key)
            if not isinstance(flags, list) or len(flags) != n:
                raise DataError(f"'{key}' must be a list of {n} booleans (one per item)", file=file, record=rec)
            # Python bools give a bool array; anything else (0/1, "false", null, lists) does not,
            # so "false" is never read as true.
            try:
                row = np.asarray(flags)
            except (TypeError, ValueError):  # ragged nesting
                row = None
            if row is None or row.dtype != bool or row.shape != (n,):
                raise DataError(f"'{key}' must hold booleans (true / false)", file=file, record=rec)
            target[i] = row
        height = item.get("height", 0.0)
        if not _is_number(height):
            raise DataError("'height' must be a number", file=file, record=rec)
        try:
            heights[i] = height
        except OverflowError:
            raise DataError("'height' is too large for a float", file=file, record=rec) from None
        if not math.isfinite(heights[i]):
            raise DataError("'height' must be a finite number", file=file, record=rec)

    keep = np.flatnonzero(included)
    if len(keep) == 0:
        raise DataError("no viewpoint has included: true", file=file)
    sub = np.ix_(keep, keep)
    nav = unobstructed[sub]
    nav = (nav | nav.T) & ~np.eye(len(keep), dtype=bool)
    u, v = np.nonzero(np.triu(nav, 1))
    vis = visible[sub] & ~np.eye(len(keep), dtype=bool)
    vi, vj = np.nonzero(vis)
    positions = poses[keep][:, [3, 7, 11]]
    return Scan(
        name=name,
        viewpoints=np.asarray([ids[k] for k in keep]),
        positions=positions,
        heights=heights[keep],
        edges=np.stack([u, v], axis=1).astype(np.int32),
        visible=np.stack([vi, vj], axis=1).astype(np.int32),
    )


def dump_connectivity(scan: Scan) -> list[dict]:
    """Connectivity JSON items for a scan (every viewpoint included; pose holds the position)."""
    n = scan.num_viewpoints
    nav = np.zeros((n, n), dtype=bool)
    nav[scan.edges[:, 0], scan.edges[:, 1]] = True
    nav |= nav.T
    vis = np.zeros((n, n), dtype=bool)
    vis[scan.visible[:, 0], scan.visible[:, 1]] = True
    items = []
    for i in range(n):
        x, y, z = (float(c) for c in scan.positions[i])
        pose = [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0]
        items.append(
            {
                "image_id": str(scan.viewpoints[i]),
                "pose": pose,
                "included": True,
                "visible": vis[i].tolist(),
                "unobstructed": nav[i].tolist(),
                "height": float(scan.heights[i]),
            }
        )
    return items


def write_connectivity(scans: Sequence[Scan], directory: str | Path) -> None:
    """Write ``<scan>_connectivity.json`` files (strict JSON) and ``scans.txt``, each atomically."""
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise path_error(directory, err, "cannot create the folder") from None
    for scan in scans:
        write_json(directory / f"{scan.name}{SUFFIX}", dump_connectivity(scan))
    write_text(directory / "scans.txt", "".join(f"{s.name}\n" for s in scans))


ENTRY_LAYOUT: dict[str, tuple[str, str]] = {
    "viewpoints": ("U", "n"),
    "positions": ("float64", "n3"),
    "heights": ("float64", "n"),
    "edges": ("int32", "e2"),
    "visible": ("int32", "v2"),
    "distances": ("float32", "nn"),
    "hops": ("int16", "nn"),
    "next_hop": ("int32", "nn"),
    "neighbours": ("int32", "nk"),
    "nbr_heading": ("float32", "nk"),
    "nbr_elevation": ("float32", "nk"),
    "nbr_distance": ("float32", "nk"),
    "degree": ("int32", "n"),
}
"""dtype (``"U"``: any unicode string) and shape (n viewpoints, k neighbour slots, e / v free) of
every array of a cache entry, as :func:`_entry_from_scan` stores them."""


def check_entry(entry: dict[str, np.ndarray]) -> str | None:
    """What makes a cached entry unusable (a missing array, a wrong dtype or shape, an index out of
    range), or None. Cheap: a few reductions per array, far less than recomputing."""
    missing = [name for name in ENTRY_LAYOUT if name not in entry]
    if missing:
        return f"missing array {missing[0]!r}"
    vp = entry["viewpoints"]
    if vp.ndim != 1 or not len(vp):
        return "'viewpoints' must be a non-empty 1-d array"
    n = len(vp)
    k = entry["neighbours"].shape[1] if entry["neighbours"].ndim == 2 else -1
    for name, (dtype, shape) in ENTRY_LAYOUT.items():
        a = entry[name]
        if (a.dtype.kind != "U") if dtype == "U" else (a.dtype != np.dtype(dtype)):
            return f"{name!r} has dtype {a.dtype}, expected {dtype}"
        want = tuple({"n": n, "k": k, "3": 3, "2": 2}.get(c, a.shape[i] if i < a.ndim else -1) for i, c in enumerate(shape))
        if a.shape != want:
            return f"{name!r} has shape {a.shape}, expected {want}"
    for name, lo in (("edges", 0), ("visible", 0), ("next_hop", -1), ("neighbours", -1)):
        a = entry[name]
        if a.size and (a.min() < lo or a.max() >= n):
            return f"{name!r} holds an index outside {lo}..{n - 1}"
    if not np.isfinite(entry["positions"]).all():
        return "'positions' has a non-finite value"
    if not np.array_equal(entry["degree"], (entry["neighbours"] >= 0).sum(axis=1)):
        return "'degree' does not match 'neighbours'"
    return None


def _entry_from_scan(scan: Scan) -> dict[str, np.ndarray]:
    entry = {name: scan.arrays[name] for name in ARRAY_FIELDS}
    entry.update(
        viewpoints=scan.viewpoints.astype(str),
        positions=scan.positions,
        heights=scan.heights,
        edges=scan.edges,
        visible=scan.visible,
    )
    return entry


def _scan_from_entry(name: str, entry: dict[str, np.ndarray]) -> Scan:
    return Scan(
        name=name,
        viewpoints=entry["viewpoints"],
        positions=entry["positions"],
        heights=entry["heights"],
        edges=entry["edges"],
        visible=entry["visible"],
        arrays={k: entry[k] for k in ARRAY_FIELDS},
    )
