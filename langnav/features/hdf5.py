"""Precomputed image features in the HDF5 layout: one dataset per viewpoint.

Each viewpoint's features are a root-level dataset named ``"{scan}_{viewpoint}"`` of shape
(36, D) in view-index order, of any float dtype (read as float32). Only the datasets a world needs
are read, when :meth:`HDF5Features.table` is called.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from os import PathLike
from pathlib import Path

import h5py
import numpy as np

from langnav.errors import DataError
from langnav.features.base import FeatureStore, MissingPolicy
from langnav.features.tsv import FeatureRow, _as_views, check_missing
from langnav.world import World
from langnav.world.geometry import NUM_VIEWS

MAX_FEATURE_DIM = 1 << 16
"""Largest feature size D of one view (ResNet features are 2048): a dataset's shape is a header
field, so a tiny file may claim any size and the table of every viewpoint is allocated from it."""


def dataset_name(scan: str, viewpoint: str) -> str:
    """Name of the dataset holding one viewpoint's features."""
    return f"{scan}_{viewpoint}"


class HDF5Features(FeatureStore):
    """Features read lazily from an HDF5 file with one (36, D) dataset per viewpoint."""

    name = "hdf5"

    def __init__(self, path: str | PathLike[str]) -> None:
        self.path = Path(path)
        with self._open() as f:
            first = next((key for key in f if isinstance(f[key], h5py.Dataset)), None)
            if first is None:
                raise DataError("HDF5 file holds no datasets, so the feature size is unknown", file=self.path)
            self._dim = _check_dataset(f[first], first, None, self.path)

    @property
    def dim(self) -> int:
        """Feature size D of one view (from the first dataset)."""
        return self._dim

    def _open(self) -> h5py.File:
        if not self.path.is_file():
            raise DataError("feature file does not exist", file=self.path)
        try:
            return h5py.File(self.path, "r")
        except OSError as err:
            raise DataError(f"not a readable HDF5 file ({err})", file=self.path) from None

    def table(self, world: World, missing_policy: MissingPolicy = "error") -> np.ndarray:
        """Features of every viewpoint of ``world`` in global order, shape (V, 36, dim) float32;
        a viewpoint the file lacks is an error or zeros (``missing_policy``)."""
        out = np.zeros((world.num_viewpoints, NUM_VIEWS, self.dim), dtype=np.float32)
        missing: list[tuple[str, str]] = []
        with self._open() as f:
            for s, scan in enumerate(world.scans):
                base = int(world.offsets[s])
                for i, vp in enumerate(scan.viewpoints):
                    key = dataset_name(scan.name, str(vp))
                    ds = f.get(key)
                    if ds is None:
                        missing.append((scan.name, str(vp)))
                        continue
                    _check_dataset(ds, key, self.dim, self.path)
                    if not missing or missing_policy == "zeros":  # an error: once anything is missing only the count matters
                        out[base + i] = ds[()]
        self.covered = check_missing(missing, world, self.path, missing_policy)
        bad = ~np.isfinite(out).all(axis=(1, 2))
        if bad.any():
            g = int(np.argmax(bad))
            key = dataset_name(world.scan_name_of(g), world.viewpoint_id(g))
            raise DataError("non-finite feature value", file=self.path, record=f"dataset {key}")
        return out


def _check_dataset(ds: object, key: str, dim: int | None, file: Path) -> int:
    """Check that ``ds`` is a float (36, D) dataset (D equal to ``dim`` if given); return D."""
    record = f"dataset {key}"
    if not isinstance(ds, h5py.Dataset):
        raise DataError("expected a dataset, found a group", file=file, record=record)
    shape = ds.shape
    if shape is None or len(shape) != 2 or shape[0] != NUM_VIEWS or shape[1] == 0 or (dim is not None and shape[1] != dim):
        want = f"({NUM_VIEWS}, {dim})" if dim is not None else f"({NUM_VIEWS}, D)"
        raise DataError(f"shape {shape}, expected {want}", file=file, record=record)
    if shape[1] > MAX_FEATURE_DIM:
        raise DataError(f"shape {shape}: feature size {shape[1]} exceeds {MAX_FEATURE_DIM}", file=file, record=record)
    if not np.issubdtype(ds.dtype, np.floating):
        raise DataError(f"dtype {ds.dtype} is not a float type", file=file, record=record)
    return int(shape[1])


def write_hdf5(path: str | PathLike[str], rows: Iterable[FeatureRow]) -> int:
    """Write ``(scan, viewpoint, features_36xD)`` rows as float32 datasets; returns the row count.
    The file appears whole or not at all: it is written beside ``path`` and moved there at the end,
    so a bad row midway leaves any earlier file as it was."""
    dim: int | None = None
    count = 0
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(tmp, "w") as f:
            for scan, viewpoint, features in rows:
                arr = _as_views(scan, viewpoint, features, dim)
                dim = arr.shape[1]
                key = dataset_name(scan, viewpoint)
                if key in f:
                    raise ValueError(f"duplicate features for scan {scan} viewpoint {viewpoint}")
                f.create_dataset(key, data=arr.astype(np.float32))
                count += 1
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return count
