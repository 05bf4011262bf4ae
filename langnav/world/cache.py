"""On-disk cache of precomputed scan arrays, keyed by the content hash of the input file.

A changed connectivity file has a different hash, so its stale entry is simply never read again.
The cache folder is ``$LANGNAV_CACHE_DIR`` or ``~/.cache/langnav``.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

CACHE_VERSION = "graph-v1"
"""Bumped whenever the cached arrays change meaning, so old entries are ignored."""


def cache_dir() -> Path:
    """The cache folder (``$LANGNAV_CACHE_DIR`` or ``~/.cache/langnav``)."""
    root = os.environ.get("LANGNAV_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "langnav"


def content_key(data: bytes) -> str:
    """Cache key of a file's bytes (hash of the content and of :data:`CACHE_VERSION`)."""
    h = hashlib.blake2b(data, digest_size=20)
    h.update(CACHE_VERSION.encode())
    return h.hexdigest()


def load_entry(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """The cached arrays for ``key``, or None when absent or unreadable."""
    path = cache_dir() / kind / f"{key}.npz"
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return {name: z[name] for name in z.files}
    except (OSError, ValueError, KeyError):
        return None  # a truncated or foreign file: recompute and overwrite it


def save_entry(kind: str, key: str, arrays: dict[str, np.ndarray]) -> None:
    """Store arrays under ``key`` atomically (write to a temp file, then rename)."""
    folder = cache_dir() / kind
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, folder / f"{key}.npz")
    except OSError:
        pass  # a read-only or full cache folder only costs speed
