"""What built a derived file: a digest of the code, to record beside the digest of its settings.

A derived artefact (the verifier's example cache, later the zone graph and the episode files)
depends on the settings it was built with *and* on the code that built it; a cache keyed by the
settings alone would serve a file that today's code would build otherwise. :func:`code_digest`
hashes the source of the named packages or modules (every ``.py`` file under a package, in a fixed
order, with its path), so any change to that code gives another key. It reads the installed files,
so it works in a wheel as in a checkout (no git needed).

A derived file in a format the field fixes (an R2R JSON list, which has no room for a header) gets
its record beside it, ``<file>.built.json`` (:func:`write_record`): the file's SHA-256, the command
and settings that built it, its inputs' SHA-256 and the code digest. :func:`check_record` refuses
a file whose record describes another file or other code; a file without a record is one from
elsewhere (the field's own augmented data, say) and is read as it is.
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


# ----- a record of what built a file, beside it --------------------------------------------------
RECORD_FORMAT = "langnav-built"
"""The ``format`` of a built-by record (``<file>.built.json``)."""


def record_path(path: str | Path) -> Path:
    """Where the built-by record of ``path`` lives: ``<file>.built.json`` beside it."""
    p = Path(path)
    return p.with_name(p.name + ".built.json")


def write_record(path: str | Path, *, command: str, settings: dict, inputs: dict[str, str | Path], code: tuple[str, ...]) -> Path:
    """Write the record of a file just built: its SHA-256, the command and settings that built
    it, the SHA-256 of its inputs and the digest of ``code`` (the modules that build it)."""
    from langnav.digests import file_sha256
    from langnav.io import write_json

    body = {
        "format": RECORD_FORMAT, "version": 1, "file": Path(path).name, "sha256": file_sha256(path), "command": command,
        "settings": settings, "inputs": {k: {"path": str(v), "sha256": file_sha256(v)} for k, v in inputs.items()},
        "code_modules": list(code), "code": code_digest(*code),
    }
    return write_json(record_path(path), body, indent=2)


def check_record(path: str | Path, what: str) -> dict | None:
    """The built-by record of ``path`` (None when there is none: a file from elsewhere), after
    checking that it describes this file and that today's code would build it the same way; else
    a :class:`~langnav.errors.LangnavError` naming the file, both digests and how to rebuild it."""
    import json

    from langnav.digests import file_sha256
    from langnav.errors import DataError, LangnavError

    rec = record_path(path)
    if not rec.is_file():
        return None
    try:
        body = json.loads(rec.read_text())
    except (OSError, ValueError) as err:
        raise DataError(f"cannot read the record of what built {what} ({err})", file=str(rec)) from None
    if not isinstance(body, dict) or body.get("format") != RECORD_FORMAT or not isinstance(body.get("code_modules"), list):
        raise DataError(f"not a record of what built a file (no \"format\": {RECORD_FORMAT!r})", file=str(rec))
    if body.get("sha256") != file_sha256(path):
        raise LangnavError(f"{path}: the record beside it ({rec.name}) describes another file (changed since it was built?); rebuild {what} with `{body.get('command', 'langnav')}`, or delete the record if the file is yours")
    today = code_digest(*body["code_modules"])
    if body.get("code") != today:
        raise LangnavError(f"{path}: {what} was built by other code (code digest {body.get('code')}; today's code is {today}); rebuild it with `{body.get('command', 'langnav')}`")
    return body
