"""The versions a run was measured with: recorded in every run folder, compared with the pins.

Numbers move with the libraries beneath them (a scikit-learn KMeans, a torch kernel, a numpy
generator), so every run folder's ``meta.json`` records :func:`installed` — Python, langnav and the
libraries in :data:`PINNED` — beside the git commit, and the repository's ``constraints.txt`` pins
the versions the documented figures were measured with (``pip install -e . -c constraints.txt``).
The reproduce scripts call :func:`warn_if_unpinned` first: a figure made with other versions may
differ from the docs, and the warning says which library moved.
"""

from __future__ import annotations

import platform
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TextIO

from langnav.errors import LangnavError

PINNED = ("torch", "numpy", "scipy", "scikit-learn", "gensim")
"""The libraries whose versions change the package's numbers (models, generators, clustering, word vectors)."""


def installed() -> dict[str, str]:
    """``{"python": ..., "langnav": ..., <each of PINNED>: ...}`` as installed now ("absent" when not)."""
    out = {"python": platform.python_version()}
    for name in ("langnav", *PINNED):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def read_constraints(path: str | Path) -> dict[str, str]:
    """``name==version`` pins of a pip constraints file (comments and blank lines skipped); a line
    that is not such a pin is an error naming the file and the line."""
    pins: dict[str, str] = {}
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise LangnavError(f"{path}: cannot read the constraints ({err.strerror or err})") from None
    for n, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, pinned = line.partition("==")
        if not sep or not name.strip() or not pinned.strip():
            raise LangnavError(f"{path}: line {n}: expected name==version, got {raw.strip()!r}")
        pins[name.strip().lower()] = pinned.strip()
    return pins


def _same(installed_version: str, pinned: str) -> bool:
    """Whether an installed version is the pinned one (a local label such as ``+cpu`` aside, as pip
    matches ``torch==2.13.0`` to ``2.13.0+cpu``)."""
    return installed_version == pinned or installed_version.split("+", 1)[0] == pinned


def differences(pins: dict[str, str], now: dict[str, str] | None = None) -> list[str]:
    """One line per pinned library of :data:`PINNED` installed in another version than its pin."""
    now = now if now is not None else installed()
    return [
        f"{name} {now.get(name, 'absent')} is installed; the documented figures were measured with {pins[name]}"
        for name in PINNED
        if name in pins and not _same(now.get(name, "absent"), pins[name])
    ]


def warn_if_unpinned(constraints: str | Path, stream: TextIO | None = None) -> list[str]:
    """Print a warning for each pinned library installed in another version (the reproduce
    scripts call this first); returns the lines."""
    lines = differences(read_constraints(constraints))
    stream = stream if stream is not None else sys.stderr
    for line in lines:
        print(f"warning: {line} ({constraints}); figures may differ from the docs", file=stream)
    return lines
