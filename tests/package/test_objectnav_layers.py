"""The layers of ``langnav/tasks/objectnav/`` import one way (the order in its ``__init__.py``), checked with ``ast``.

Every module of the package is parsed with the checker of ``tests/package/test_architecture.py``, so every
import counts: top level, inside functions, under ``if TYPE_CHECKING:``, relative imports and
``importlib.import_module("literal")``. A module's layer is its subpackage, in :data:`LAYERS` order
(lowest first), or the top for the modules directly in ``objectnav/`` (the commands, the REPL) and
the package itself. A module may import its own layer and the layers below it, never one above.
"""

from __future__ import annotations

import ast
import re
from pathlib import PurePosixPath

import pytest
from tests.helpers.paths import REPO
from tests.package.test_architecture import Violation, imports_of, module_of, package_sources

PACKAGE = "langnav.tasks.objectnav"
LAYERS = ("scene_graph", "search", "failures", "verifier")
"""The subpackages, lowest first (``langnav/tasks/objectnav/__init__.py`` gives the reasons)."""
TOP = len(LAYERS)
"""The layer of ``objectnav/*.py`` (commands, hzg_command, repl) and of the package itself."""


def layer_of(module: str) -> int | None:
    """The layer of an objectnav module (its index in :data:`LAYERS`, :data:`TOP` for the top), None outside objectnav."""
    parts = module.split(".")
    if parts[:3] != PACKAGE.split("."):
        return None
    if len(parts) > 3 and parts[3] in LAYERS:
        return LAYERS.index(parts[3])
    return TOP


def layer_name(layer: int) -> str:
    return LAYERS[layer] if layer < TOP else "the top"


def upward_imports(sources: dict[str, str]) -> list[Violation]:
    """Imports of an objectnav module into a layer above its own."""
    known = {module_of(p)[0] for p in sources}
    order = " < ".join(LAYERS) + " < the top modules"
    out = []
    for path, source in sorted(sources.items()):
        module, is_package = module_of(path)
        own = layer_of(module)
        if own is None:
            continue
        for imp in imports_of(source, module, is_package, known, filename=path):
            target = layer_of(imp.module)
            if target is not None and target > own:
                out.append(Violation(path, imp.line, f"{layer_name(own)} imports {imp.module} ({layer_name(target)}), a layer above it; the order is {order}"))
    return out


def objectnav_sources() -> dict[str, str]:
    return {p: s for p, s in package_sources().items() if p.startswith("langnav/tasks/objectnav/")}


# ----- the package itself --------------------------------------------------------------------------
def test_every_subpackage_has_a_layer():
    folders = {PurePosixPath(p).parts[3] for p in objectnav_sources() if len(PurePosixPath(p).parts) > 4}
    assert folders == set(LAYERS), f"objectnav subpackages without a layer (add them to LAYERS and to the order in objectnav/__init__.py): {sorted(folders - set(LAYERS))}; layers without a folder: {sorted(set(LAYERS) - folders)}"


def test_the_package_docstring_states_the_same_order():
    doc = ast.get_docstring(ast.parse((REPO / "langnav/tasks/objectnav/__init__.py").read_text(encoding="utf-8"))) or ""
    stated = re.findall(r"^\d+\. ``(\w+)/``", doc, flags=re.M)
    assert tuple(stated) == LAYERS, f"objectnav/__init__.py lists the layers {stated}, this test {list(LAYERS)}"


def test_no_layer_imports_one_above():
    found = upward_imports(objectnav_sources())
    assert not found, "objectnav modules that import a layer above their own (file:line: what):\n" + "\n".join(map(str, found))


def test_the_checker_sees_the_package_imports():
    sources = objectnav_sources()
    known = {module_of(p)[0] for p in package_sources()}
    pairs = {
        (layer_of(module_of(p)[0]), layer_of(imp.module))
        for p, s in sources.items()
        for imp in imports_of(s, *module_of(p), known, filename=p)
        if layer_of(imp.module) is not None
    }
    assert {(1, 0), (2, 1), (3, 1), (3, 2), (TOP, 1), (TOP, 2), (TOP, 3)} <= pairs, sorted(pairs)


# ----- the checker catches what it should ----------------------------------------------------------
SYNTHETIC = {
    "langnav/__init__.py": "",
    "langnav/tasks/__init__.py": "",
    "langnav/tasks/base.py": "",
    "langnav/tasks/objectnav/__init__.py": "",
    "langnav/tasks/objectnav/commands.py": "from langnav.tasks.objectnav.verifier.gate import g\nfrom langnav.tasks.objectnav.failures import cli\n",
    "langnav/tasks/objectnav/repl.py": "from langnav.tasks.objectnav.search.task import T\n",
    "langnav/tasks/objectnav/scene_graph/__init__.py": "",
    "langnav/tasks/objectnav/scene_graph/hzg.py": "from ..search import task\n",
    "langnav/tasks/objectnav/search/__init__.py": "",
    "langnav/tasks/objectnav/search/task.py": (
        "from langnav.tasks.base import Task\n"
        "from langnav.tasks.objectnav.scene_graph.hzg import load_hzg\n"
        "def f():\n"
        "    from langnav.tasks.objectnav.failures.rules import MODES\n"
    ),
    "langnav/tasks/objectnav/search/maps.py": "import importlib\nimportlib.import_module('langnav.tasks.objectnav.repl')\n",
    "langnav/tasks/objectnav/failures/__init__.py": "",
    "langnav/tasks/objectnav/failures/rules.py": "from typing import TYPE_CHECKING\nfrom langnav.tasks.objectnav.search import task\nif TYPE_CHECKING:\n    from langnav.tasks.objectnav.verifier.task import V\n",
    "langnav/tasks/objectnav/failures/cli.py": "from langnav.tasks.objectnav.failures.rules import MODES\nfrom langnav.tasks.objectnav import commands\n",
    "langnav/tasks/objectnav/verifier/__init__.py": "",
    "langnav/tasks/objectnav/verifier/task.py": "from langnav.tasks.objectnav.failures.rules import MODES\nfrom langnav.tasks.objectnav.search.task import T\n",
    "langnav/tasks/objectnav/verifier/gate.py": "from .task import V\nimport langnav.tasks.objectnav\n",
}


def test_checker_finds_every_upward_import():
    found = {(v.file, v.line) for v in upward_imports(SYNTHETIC)}
    assert found == {
        ("langnav/tasks/objectnav/scene_graph/hzg.py", 1),  # scene_graph -> search, relative import
        ("langnav/tasks/objectnav/search/task.py", 4),  # search -> failures, inside a function
        ("langnav/tasks/objectnav/search/maps.py", 2),  # search -> the top, importlib.import_module("literal")
        ("langnav/tasks/objectnav/failures/rules.py", 4),  # failures -> verifier, under TYPE_CHECKING
        ("langnav/tasks/objectnav/failures/cli.py", 2),  # failures -> the top, `from package import module`
        ("langnav/tasks/objectnav/verifier/gate.py", 2),  # verifier -> the package itself (the top)
    }, "\n".join(map(str, upward_imports(SYNTHETIC)))


@pytest.mark.parametrize(
    "module, layer",
    [
        ("langnav.tasks.objectnav.scene_graph.hzg", 0),
        ("langnav.tasks.objectnav.search", 1),
        ("langnav.tasks.objectnav.failures.rules", 2),
        ("langnav.tasks.objectnav.verifier.gate", 3),
        ("langnav.tasks.objectnav.commands", TOP),
        ("langnav.tasks.objectnav", TOP),
        ("langnav.tasks.base", None),
        ("numpy", None),
    ],
)
def test_layer_map(module, layer):
    assert layer_of(module) == layer
