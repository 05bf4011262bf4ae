"""On-disk cache of precomputed scan arrays, keyed by the content hash of the input file.

A changed connectivity file has a different hash, so its stale entry is simply never read again;
so has the same file read by changed code (the key covers the source of the modules that compute
the arrays, :data:`GRAPH_CODE`).
The cache folder is ``$LANGNAV_CACHE_DIR`` or ``~/.cache/langnav``.

The cache only ever costs or saves time, never correctness: an entry that cannot be used as it is
(empty, truncated, random bytes, a bad CRC, unreadable, missing arrays, wrong shapes or dtypes —
whatever the caller's ``check`` finds) is reported in one warning line on stderr and recomputed,
and the fresh arrays replace it. A folder where an entry belongs is reported the same way and left
alone (the scan is computed uncached). A cache folder that cannot be written is reported once per
process and the arrays are used uncached.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

CACHE_VERSION = "graph-v1"
"""Bumped whenever the cached arrays change meaning, so old entries are ignored."""

EntryCheck = Callable[[dict[str, np.ndarray]], "str | None"]
"""Checks a loaded entry: None when usable, else what is wrong with it (one phrase)."""

_unwritable: set[str] = set()  # cache folders already reported as unwritable by this process


def cache_dir() -> Path:
    """The cache folder (``$LANGNAV_CACHE_DIR`` or ``~/.cache/langnav``)."""
    root = os.environ.get("LANGNAV_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "langnav"


GRAPH_CODE = ("langnav.world.connectivity", "langnav.world.scan", "langnav.world.geometry", "langnav.world.cache")
"""The code that parses a connectivity file and computes its arrays: part of every key, so arrays
computed by other code are computed again (:func:`langnav.provenance.code_digest`)."""


def content_key(data: bytes) -> str:
    """Cache key of a file's bytes: the hash of the content, of :data:`CACHE_VERSION` and of the
    code that computes the arrays (:data:`GRAPH_CODE`)."""
    from langnav.provenance import code_digest

    h = hashlib.blake2b(data, digest_size=20)
    h.update(CACHE_VERSION.encode())
    h.update(code_digest(*GRAPH_CODE).encode())
    return h.hexdigest()


def entry_path(kind: str, key: str) -> Path:
    """Where the entry ``key`` of ``kind`` lives."""
    return cache_dir() / kind / f"{key}.npz"


def warn(message: str) -> None:
    """One warning line on stderr."""
    print(f"langnav: warning: {message}", file=sys.stderr)


def load_entry(kind: str, key: str, check: EntryCheck | None = None) -> dict[str, np.ndarray] | None:
    """The cached arrays for ``key``, or None when absent or damaged (damage is warned about)."""
    try:
        path = entry_path(kind, key)
    except RuntimeError:  # no home folder to put the cache in
        return None
    if not os.path.lexists(path):
        return None
    if path.is_dir():
        warn(f"{path}: a folder where a graph cache entry belongs; computing the scan uncached (remove the folder to cache it)")
        return None
    reason: str | None
    try:
        with np.load(path, allow_pickle=False) as z:
            entry = {name: z[name] for name in z.files}
        reason = check(entry) if check is not None else None
    except OSError as err:
        reason = f"cannot read it ({err.strerror or err})"
    except Exception as err:  # noqa: BLE001  (whatever np.load makes of damaged bytes: BadZipFile, EOFError, ValueError, zlib.error, ...)
        reason = f"not a readable .npz ({type(err).__name__}: {err})"[:200]
    if reason is None:
        return entry
    warn(f"{path}: damaged graph cache entry ({reason}); recomputing it")
    return None


def save_entry(kind: str, key: str, arrays: dict[str, np.ndarray]) -> bool:
    """Store arrays under ``key`` atomically (temp file, then rename); False when the cache
    folder cannot be written (said once per folder: the arrays are then simply not cached)."""
    tmp: str | None = None
    try:
        folder = cache_dir() / kind
        target = folder / f"{key}.npz"
        folder.mkdir(parents=True, exist_ok=True)
        if target.is_dir():
            return False  # load_entry said so already
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{key}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, target)
        return True
    except (OSError, RuntimeError) as err:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        where = str(os.environ.get("LANGNAV_CACHE_DIR") or "~/.cache/langnav")
        if where not in _unwritable:
            _unwritable.add(where)
            reason = getattr(err, "strerror", None) or str(err)
            warn(f"graph cache {where} cannot be written ({reason}); continuing without caching (set LANGNAV_CACHE_DIR to a writable folder)")
        return False
