"""Data shipped with langnav: config presets and vocabularies, found the same way in every install.

The repository keeps them at its top level, ``configs/<task>/<preset>.yaml`` and ``vocab/<name>.txt``;
``pyproject.toml`` maps those folders to the data-only packages ``langnav.configs`` and
``langnav.vocab``, so a wheel (or ``pip install .``) carries them inside the installed package and
they are read here through :mod:`importlib.resources`, never through paths computed from
``__file__``.

An editable install (``pip install -e .``) cannot import those two packages: setuptools' editable
finder does not resolve a ``package-dir``-mapped folder without ``__init__.py``
(pypa/setuptools#4943). For that case only, the folders are found under the project root that pip
records for an editable install in the distribution's ``direct_url.json`` (PEP 610).

Every function returns real file-system paths (extracted for the life of the process if langnav is
ever imported from a zip), so callers can pass them to :meth:`langnav.text.vocab.Tokenizer.load`
or :func:`langnav.config.load_yaml_overrides` and name them in error messages.
"""

from __future__ import annotations

import atexit
import json
import sys
from contextlib import ExitStack
from importlib import metadata, resources
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlparse
from urllib.request import url2pathname

from langnav.errors import LangnavError

if TYPE_CHECKING:
    if sys.version_info >= (3, 11):
        from importlib.resources.abc import Traversable
    else:
        from importlib.abc import Traversable

PACKAGE_FOLDERS = {"configs": "configs", "vocab": "vocab"}
"""Data package under ``langnav`` → its folder at the repository root (``[tool.setuptools.package-dir]``)."""

PRESET_SUFFIX = ".yaml"
VOCAB_SUFFIX = ".txt"

_extracted = ExitStack()
atexit.register(_extracted.close)


def _editable_root() -> Path | None:
    """The project folder of the editable install langnav is imported from (PEP 610 ``direct_url.json``), else None."""
    import langnav

    package = Path(langnav.__file__).resolve().parent
    # Every record, not just the first: run from a checkout, its langnav.egg-info (no direct_url.json)
    # comes first on sys.path and hides the installed dist-info.
    for dist in metadata.distributions(name="langnav"):
        try:
            record = json.loads(dist.read_text("direct_url.json") or "{}")
        except ValueError:
            continue
        url = urlparse(record.get("url", ""))
        if not record.get("dir_info", {}).get("editable") or url.scheme != "file":
            continue
        root = Path(url2pathname(url.path)).resolve()
        if package.is_relative_to(root):  # the checkout this langnav is imported from, not another one
            return root
    return None


def data_dir(package: str) -> Traversable:
    """The shipped data folder ``langnav.<package>`` (``configs`` or ``vocab``)."""
    if package not in PACKAGE_FOLDERS:
        raise LangnavError(f"no shipped data package {package!r}; known: {', '.join(PACKAGE_FOLDERS)}")
    try:
        return resources.files(f"langnav.{package}")
    except ModuleNotFoundError:
        pass
    root = _editable_root()
    if root is not None and (root / PACKAGE_FOLDERS[package]).is_dir():
        return root / PACKAGE_FOLDERS[package]
    raise LangnavError(
        f"langnav.{package} is missing from this installation; reinstall langnav "
        "(pip install -e . in a checkout, or pip install a wheel built from it)"
    )


def _as_path(item: Traversable) -> Path:
    """A file-system path for a resource, kept until the process exits."""
    if isinstance(item, Path):
        return item
    return _extracted.enter_context(resources.as_file(item))


def _stems(folder: Traversable, suffix: str) -> list[str]:
    if not folder.is_dir():
        return []
    return sorted(f.name[: -len(suffix)] for f in folder.iterdir() if f.is_file() and f.name.endswith(suffix))


def preset_tasks() -> list[str]:
    """Tasks that ship presets (the folders ``configs/<task>/``)."""
    return sorted(d.name for d in data_dir("configs").iterdir() if d.is_dir() and _stems(d, PRESET_SUFFIX))


def preset_names(task: str) -> list[str]:
    """Names of the presets shipped for ``task`` (``configs/<task>/<name>.yaml``), sorted; [] if none."""
    return _stems(data_dir("configs") / task, PRESET_SUFFIX)


def preset_path(task: str, name: str) -> Path:
    """The file of preset ``name`` for ``task``; :class:`LangnavError` listing the known presets if absent."""
    stem = name[: -len(PRESET_SUFFIX)] if name.endswith(PRESET_SUFFIX) else name
    known = preset_names(task)
    if stem not in known:
        hint = f"known: {', '.join(known)}" if known else f"known: none (tasks with presets: {', '.join(preset_tasks()) or 'none'})"
        raise LangnavError(f"unknown preset {name!r} for {task}; {hint}")
    return _as_path(data_dir("configs") / task / f"{stem}{PRESET_SUFFIX}")


def read_preset(task: str, name: str) -> dict[str, Any]:
    """The overrides of preset ``name`` for ``task`` as a mapping (see :func:`langnav.config.load_yaml_overrides`)."""
    from langnav.config import load_yaml_overrides

    return load_yaml_overrides(preset_path(task, name))


def vocab_names() -> list[str]:
    """Names of the shipped vocabularies (``vocab/<name>.txt``), sorted."""
    return _stems(data_dir("vocab"), VOCAB_SUFFIX)


def vocab_file(name: str) -> Path:
    """The file of shipped vocabulary ``name`` (e.g. ``procedural``), for :meth:`Tokenizer.load`."""
    stem = name[: -len(VOCAB_SUFFIX)] if name.endswith(VOCAB_SUFFIX) else name
    known = vocab_names()
    if stem not in known:
        raise LangnavError(f"no shipped vocabulary {name!r}; known: {', '.join(known) or 'none'}")
    return _as_path(data_dir("vocab") / f"{stem}{VOCAB_SUFFIX}")
