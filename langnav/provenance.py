"""What built a derived file: a digest of the code, to record beside the digest of its settings.

A derived artefact (the verifier's example cache, later the zone graph and the episode files)
depends on the settings it was built with *and* on the code that built it; a cache keyed by the
settings alone would serve a file that today's code would build otherwise. :func:`code_digest`
hashes the source of the named packages or modules (every ``.py`` file under a package, in a fixed
order, with its path), so any change to that code gives another key. It reads the installed files,
so it works in a wheel as in a checkout (no git needed).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
from pathlib import Path


@functools.cache
def code_digest(*modules: str) -> str:
    """The SHA-256 (first 20 hex digits) of the source of ``modules`` (dotted names; a package
    stands for every ``.py`` file under it; default: the whole ``langnav`` package)."""
    h = hashlib.sha256()
    for name in modules or ("langnav",):
        module = importlib.import_module(name)
        path = Path(module.__file__)
        root = path.parent if path.name == "__init__.py" else path
        files = sorted(root.rglob("*.py")) if root.is_dir() else [root]
        for file in files:
            h.update(f"{name}:{file.relative_to(root.parent) if root.is_dir() else file.name}\0".encode())
            h.update(file.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:20]
