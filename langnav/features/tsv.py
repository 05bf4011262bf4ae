"""Precomputed image features in the R2R TSV layout.

This is the layout of the ``ResNet-152-imagenet.tsv`` family of files: tab-separated, no header,
one line per viewpoint with the columns ``scanId, viewpointId, image_w, image_h, vfov, features``.
``features`` is base64 of the float32 bytes of a (36, D) array, row-major in view-index order (see
:mod:`langnav.world.geometry`). The whole file is read when the store is built.
"""

from __future__ import annotations

import base64
import binascii
import csv
from collections.abc import Iterable
from os import PathLike
from pathlib import Path

import numpy as np

from langnav.errors import DataError
from langnav.features.base import FeatureStore, MissingPolicy
from langnav.io import atomic_open
from langnav.world import World
from langnav.world.geometry import NUM_VIEWS

TSV_COLUMNS = ("scanId", "viewpointId", "image_w", "image_h", "vfov", "features")
"""The columns of one line, in order (the file itself has no header)."""

# A 36 x 2048 float32 field is 393,216 base64 characters, past csv's default 131,072 limit;
# leave headroom for wider features.
_FIELD_LIMIT = 1 << 30

FeatureRow = tuple[str, str, np.ndarray]
"""``(scan, viewpoint, features)`` with features of shape (36, D)."""


class TSVFeatures(FeatureStore):
    """Features read eagerly from an R2R-layout TSV file (see the module docstring)."""

    name = "tsv"

    def __init__(self, path: str | PathLike[str], dim: int | None = None) -> None:
        self.path = Path(path)
        if dim is not None and dim <= 0:
            raise ValueError(f"dim must be positive, got {dim}")
        self._dim = dim
        self.features: dict[tuple[str, str], np.ndarray] = {}
        self._read()

    @property
    def dim(self) -> int:
        """Feature size D of one view."""
        assert self._dim is not None  # set by _read or the constructor
        return self._dim

    def __len__(self) -> int:
        """Number of viewpoints with features in the file."""
        return len(self.features)

    def __contains__(self, key: object) -> bool:
        """Whether the file has features for a ``(scan, viewpoint)`` pair."""
        return key in self.features

    def _read(self) -> None:
        file = str(self.path)
        csv.field_size_limit(max(csv.field_size_limit(), _FIELD_LIMIT))
        lines: dict[tuple[str, str], int] = {}
        try:
            with open(self.path, newline="", encoding="utf-8") as handle:
                reader = csv.reader(handle, delimiter="\t", quoting=csv.QUOTE_NONE)
                try:
                    for row in reader:
                        if not row:
                            continue  # a stray blank line carries no record
                        self._read_row(row, reader.line_num, lines)
                except UnicodeDecodeError:
                    raise DataError("not UTF-8 text", file=file, record=f"line {reader.line_num + 1}") from None
                except csv.Error as err:
                    raise DataError(f"malformed TSV ({err})", file=file, record=f"line {reader.line_num}") from None
        except OSError as err:
            raise DataError(f"cannot read feature file ({err.strerror or err})", file=file) from None
        if self._dim is None:
            raise DataError("feature file has no rows, so the feature size is unknown", file=file)

    def _read_row(self, row: list[str], line: int, lines: dict[tuple[str, str], int]) -> None:
        file = str(self.path)
        record = f"line {line}"
        if len(row) != len(TSV_COLUMNS):
            raise DataError(
                f"expected {len(TSV_COLUMNS)} tab-separated columns ({', '.join(TSV_COLUMNS)}), found {len(row)}",
                file=file,
                record=record,
            )
        scan, viewpoint, blob = row[0], row[1], row[5]
        try:
            raw = base64.b64decode(blob, validate=True)
        except (binascii.Error, ValueError) as err:
            raise DataError(f"features column is not valid base64 ({err})", file=file, record=record) from None
        view_bytes = 4 * NUM_VIEWS
        if len(raw) == 0 or len(raw) % view_bytes:
            raise DataError(
                f"features hold {len(raw)} bytes, not a positive multiple of {NUM_VIEWS} views x 4-byte floats",
                file=file,
                record=record,
            )
        dim = len(raw) // view_bytes
        if self._dim is None:
            self._dim = dim
        elif dim != self._dim:
            raise DataError(
                f"features hold {len(raw)} bytes = {NUM_VIEWS} x {dim} floats, expected {NUM_VIEWS} x {self._dim}",
                file=file,
                record=record,
            )
        feats = np.frombuffer(raw, dtype="<f4").reshape(NUM_VIEWS, dim).astype(np.float32)
        if not np.isfinite(feats).all():
            view = int(np.argmax(~np.isfinite(feats).all(axis=1)))
            raise DataError(f"non-finite feature value (first in view {view})", file=file, record=record)
        key = (scan, viewpoint)
        if key in lines:
            raise DataError(
                f"duplicate features for scan {scan} viewpoint {viewpoint} (first on line {lines[key]})",
                file=file,
                record=record,
            )
        lines[key] = line
        self.features[key] = feats

    def table(self, world: World, missing_policy: MissingPolicy = "error") -> np.ndarray:
        """Features of every viewpoint of ``world`` in global order, shape (V, 36, dim) float32;
        a viewpoint the file lacks is an error or zeros (``missing_policy``)."""
        out = np.zeros((world.num_viewpoints, NUM_VIEWS, self.dim), dtype=np.float32)
        missing: list[tuple[str, str]] = []
        for s, scan in enumerate(world.scans):
            base = int(world.offsets[s])
            for i, vp in enumerate(scan.viewpoints):
                feats = self.features.get((scan.name, str(vp)))
                if feats is None:
                    missing.append((scan.name, str(vp)))
                else:
                    out[base + i] = feats
        self.covered = check_missing(missing, world, self.path, missing_policy)
        return out


def check_missing(missing: list[tuple[str, str]], world: World, file: str | PathLike[str], policy: MissingPolicy) -> int:
    """How many viewpoints of ``world`` a store had features for; raises when any is ``missing``
    and ``policy`` is ``error``, or when the store had none of them (zeros everywhere is no
    feature file: a file of another world)."""
    if policy not in ("error", "zeros"):
        raise ValueError(f"missing-features policy must be 'error' or 'zeros', got {policy!r}")
    if missing and (policy == "error" or len(missing) == world.num_viewpoints):
        raise _missing_error(missing, world, file)
    return world.num_viewpoints - len(missing)


def _missing_error(missing: list[tuple[str, str]], world: World, file: str | PathLike[str]) -> DataError:
    """The error for world viewpoints a store has no features for: how many, and the first."""
    scan, vp = missing[0]
    return DataError(
        f"no features for this viewpoint ({len(missing)} of {world.num_viewpoints} world viewpoints missing)",
        file=file,
        record=f"scan {scan} viewpoint {vp}",
    )


def _as_views(scan: str, viewpoint: str, features: np.ndarray, dim: int | None) -> np.ndarray:
    """Check one writer row's features: finite, shape (36, D) with D equal to ``dim`` if given."""
    arr = np.asarray(features)
    if arr.ndim != 2 or arr.shape[0] != NUM_VIEWS or arr.shape[1] == 0:
        raise ValueError(f"features of scan {scan} viewpoint {viewpoint} have shape {arr.shape}, expected ({NUM_VIEWS}, D)")
    if dim is not None and arr.shape[1] != dim:
        raise ValueError(f"features of scan {scan} viewpoint {viewpoint} have D={arr.shape[1]}, earlier rows have D={dim}")
    if not np.isfinite(arr).all():
        raise ValueError(f"features of scan {scan} viewpoint {viewpoint} have non-finite values")
    return arr


def write_tsv(
    path: str | PathLike[str],
    rows: Iterable[FeatureRow],
    *,
    image_w: int = 640,
    image_h: int = 480,
    vfov: int | float = 60,
) -> int:
    """Write ``(scan, viewpoint, features_36xD)`` rows in the R2R TSV layout; returns the row count."""
    dim: int | None = None
    count = 0
    with atomic_open(path, "w", newline="") as handle:  # a bad row midway leaves no half-written file
        writer = csv.writer(handle, delimiter="\t", lineterminator="\n", quoting=csv.QUOTE_NONE)
        for scan, viewpoint, features in rows:
            arr = _as_views(scan, viewpoint, features, dim)
            dim = arr.shape[1]
            blob = base64.b64encode(np.ascontiguousarray(arr, dtype="<f4").tobytes()).decode("ascii")
            writer.writerow([scan, viewpoint, image_w, image_h, vfov, blob])
            count += 1
    return count
