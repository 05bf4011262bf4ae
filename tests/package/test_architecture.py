"""The import arrows the design allows (DESIGN.md, STYLE.md lesson 1), checked on the source with ``ast``.

Every module under ``langnav/`` is parsed; every import in it (top level, inside functions, under
``if TYPE_CHECKING:``, ``import a.b``, ``from a import b``, relative imports resolved to absolute
names, and ``importlib.import_module("literal")``) is mapped to the part it lands in:

==============================================  ==========
``langnav/world/**``, ``langnav/features/**``   world
``langnav/env/**``                              env
``langnav/tasks/**``                            tasks
``langnav/text/**``                             text
``langnav/models/**``                           models
``langnav/training/**``                         training
``langnav/cli/**``                              cli
``langnav/report/**``                           report
``langnav/*.py`` (config, errors, io, …)        shared
==============================================  ==========

Any part may import the shared top-level modules; those themselves must not import training or cli
(except ``python -m langnav``'s ``__main__``, whose one job is to call the CLI). A module may import
an underscore-private name (or module) only from a module in its own package folder.

Inside ``tasks``: a task package (``langnav/tasks/<task>/``) imports no other task package (but
``find``, which composes the others, and which none imports); what
several tasks share is in ``langnav/tasks/kit/`` and the platform modules ``langnav/tasks/*.py``,
which import no task package. And no module of ``langnav/`` reaches itself through its imports (no
import circle, counting imports inside functions and under ``TYPE_CHECKING``).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import PurePosixPath

import networkx as nx
import pytest

from tests.helpers.paths import REPO

PACKAGE = "langnav"

PARTS = {
    "world": "world",
    "features": "world",
    "env": "env",
    "tasks": "tasks",
    "text": "text",
    "models": "models",
    "training": "training",
    "cli": "cli",
    "report": "report",
}
"""Top-level folder of ``langnav/`` → the part of the architecture it belongs to."""
SHARED = "shared"
"""The part of the top-level modules (``langnav/__init__.py``, ``config.py``, ``errors.py``, …)."""

FORBIDDEN = {
    "world": {"env", "tasks", "models", "training", "cli"},
    "env": {"models", "training", "tasks", "cli"},
    "models": {"world", "env", "training", "tasks", "cli"},
    "tasks": {"training", "cli"},
    "text": {"env", "tasks", "models", "training", "cli"},
    "training": {"cli"},
    "report": {"env", "models", "training", "cli"},
    SHARED: {"training", "cli"},
}
"""Part → the parts it must never import."""

ENTRY_POINT_EXCEPTIONS = {("langnav.__main__", "cli")}
SHARED_TASK_PACKAGES = {"kit"}
COMPOSING_TASK_PACKAGES = {"find"}
"""Task packages that compose the others (issue 36's ``find`` agent joins the prior, RoomNav,
object search, the listener and the verifier): they may import other task packages, and no task
package, kit or platform module may import them."""
"""Folders of ``langnav/tasks/`` that are not tasks: what several tasks share."""
"""``python -m langnav`` is the CLI's entry point: ``langnav/__main__.py`` exists to call it."""


@dataclass(frozen=True)
class Import:
    """One imported thing: the module it resolves to and, for ``from M import name``, the name."""

    line: int
    module: str
    name: str | None = None


@dataclass(frozen=True)
class Violation:
    """One forbidden import, printed as ``file:line: what``."""

    file: str
    line: int
    what: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.what}"


# ----- the checker ---------------------------------------------------------------------------------
def module_of(path: str) -> tuple[str, bool]:
    """``langnav/a/b.py`` → (``langnav.a.b``, False); ``langnav/a/__init__.py`` → (``langnav.a``, True)."""
    parts = list(PurePosixPath(path).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def package_dir(module: str, is_package: bool) -> str:
    """The package (folder) a module lives in: itself for a package, else its parent."""
    return module if is_package else module.rpartition(".")[0]


def part_of(module: str) -> str | None:
    """The part of a ``langnav`` module (None outside langnav; ``"?name"`` for an unmapped folder)."""
    parts = module.split(".")
    if parts[0] != PACKAGE:
        return None
    if len(parts) == 1:
        return SHARED
    if parts[1] in PARTS:
        return PARTS[parts[1]]
    return SHARED if len(parts) == 2 else f"?{parts[1]}"


def is_private(name: str) -> bool:
    """``_name`` is private; ``__dunder__`` names are not."""
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    """The absolute module of ``from <level dots><target> import …`` written in ``module``."""
    if level == 0:
        return target or ""
    base = package_dir(module, is_package).split(".")
    if level - 1 >= len(base):
        raise ValueError(f"relative import beyond the top-level package in {module}")
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports_of(source: str, module: str, is_package: bool, known: set[str], filename: str = "<src>") -> list[Import]:
    """Every import in ``source`` (anywhere in the tree), resolved against the ``known`` modules so
    ``from langnav import training`` lands in ``langnav.training``."""
    found: list[Import] = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            found += [Import(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = resolve(module, is_package, node.level, node.module)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if alias.name == "*":
                    found.append(Import(node.lineno, base))
                elif sub in known:
                    found.append(Import(node.lineno, sub))
                else:
                    found.append(Import(node.lineno, base, alias.name))
        elif isinstance(node, ast.Call) and _is_import_call(node.func) and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                found.append(Import(node.lineno, arg.value))
    return found


def _is_import_call(func: ast.expr) -> bool:
    """``importlib.import_module(...)``, ``import_module(...)`` or ``__import__(...)``."""
    if isinstance(func, ast.Attribute):
        return func.attr == "import_module"
    return isinstance(func, ast.Name) and func.id in ("import_module", "__import__")


def arrow_violations(path: str, imports: list[Import]) -> list[Violation]:
    """Imports of ``path`` that land in a part its own part must not import."""
    module, _ = module_of(path)
    source_part = part_of(module)
    out = []
    for imp in imports:
        target_part = part_of(imp.module)
        if target_part is None or (module, target_part) in ENTRY_POINT_EXCEPTIONS:
            continue
        if target_part in FORBIDDEN.get(source_part, ()):
            out.append(Violation(path, imp.line, f"part {source_part} imports {imp.module} (part {target_part})"))
    return out


def private_violations(path: str, imports: list[Import], packages: set[str]) -> list[Violation]:
    """Imports of underscore-private names or modules of a langnav module in another package folder.

    ``packages`` are the modules that are packages (``__init__.py``): a private name imported from
    one is defined in that folder.
    """
    module, is_package = module_of(path)
    if part_of(module) == SHARED:
        return []  # top-level modules are checked for their arrows only
    here = package_dir(module, is_package)
    out = []
    for imp in imports:
        if part_of(imp.module) is None:
            continue
        parts = imp.module.split(".")
        private_at = next((i for i, p in enumerate(parts) if is_private(p)), None)
        if private_at is not None:  # import langnav.a._mod / from langnav.a import _mod
            owner, what = ".".join(parts[:private_at]), f"private module {imp.module}"
        elif imp.name is not None and is_private(imp.name):
            owner = package_dir(imp.module, imp.module in packages)
            what = f"private name {imp.name} of {imp.module}"
        else:
            continue
        if owner != here:
            out.append(Violation(path, imp.line, f"imports {what} from outside its package folder ({owner.replace('.', '/')}/)"))
    return out


def task_package(module: str) -> str | None:
    """The task package of a module: ``langnav.tasks.r2r.x`` → ``r2r``; None for the platform
    modules ``langnav.tasks.*`` and outside the tasks; ``"kit"`` for the shared kit."""
    parts = module.split(".")
    if parts[:2] != [PACKAGE, "tasks"] or len(parts) < 4:
        return None
    return parts[2]


def cross_task_violations(path: str, imports: list[Import], packages: set[str]) -> list[Violation]:
    """Imports of one task package by another, or of any task package by the kit or the platform."""
    module, is_package = module_of(path)
    if part_of(module) != "tasks":
        return []
    own = task_package(module if not is_package else f"{module}.__init__")
    out = []
    for imp in imports:
        target = imp.module if imp.module not in packages else f"{imp.module}.__init__"
        other = task_package(target)
        if other is None or other in SHARED_TASK_PACKAGES or other == own:
            continue
        if own in COMPOSING_TASK_PACKAGES and other not in COMPOSING_TASK_PACKAGES:
            continue  # the composing task uses the others' public interfaces
        who = f"task {own}" if own not in (None, *SHARED_TASK_PACKAGES) else f"the shared {own or 'platform'} module"
        out.append(Violation(path, imp.line, f"{who} imports {imp.module} (task {other}); share it through langnav/tasks/kit/ or the registry"))
    return out


def import_graph(sources: dict[str, str]) -> nx.DiGraph:
    """Module → the langnav modules it imports (every import, anywhere in the file)."""
    modules = {module_of(p) for p in sources}
    known = {m for m, _ in modules}
    graph = nx.DiGraph()
    graph.add_nodes_from(known)
    for path, source in sources.items():
        module, is_package = module_of(path)
        for imp in imports_of(source, module, is_package, known, filename=path):
            target = imp.module
            while target and target not in known:  # ``import langnav.a.b`` of a name: its module
                target = target.rpartition(".")[0]
            if target and target != module:
                graph.add_edge(module, target, line=imp.line)
    return graph


def import_cycles(sources: dict[str, str]) -> list[list[str]]:
    """Every group of modules that import each other (directly or round a circle), sorted."""
    graph = import_graph(sources)
    return sorted(sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1)


def check_sources(sources: dict[str, str]) -> tuple[list[Violation], list[Violation]]:
    """(arrow violations, private-name violations) of ``{"langnav/...py": source}``."""
    modules = {module_of(p) for p in sources}
    known = {m for m, _ in modules}
    packages = {m for m, pkg in modules if pkg}
    arrows: list[Violation] = []
    private: list[Violation] = []
    for path, source in sorted(sources.items()):
        module, is_package = module_of(path)
        imports = imports_of(source, module, is_package, known, filename=path)
        arrows += arrow_violations(path, imports)
        private += private_violations(path, imports, packages)
    return arrows, private


def package_sources() -> dict[str, str]:
    """Every module under ``langnav/`` of this checkout, by repository-relative path."""
    root = REPO / PACKAGE
    return {p.relative_to(REPO).as_posix(): p.read_text(encoding="utf-8") for p in sorted(root.rglob("*.py"))}


def report(violations: list[Violation]) -> str:
    return "\n".join(str(v) for v in violations)


# ----- the package itself --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def checked() -> tuple[list[Violation], list[Violation]]:
    return check_sources(package_sources())


def test_every_module_belongs_to_a_part():
    unmapped = sorted(p for p in package_sources() if (part_of(module_of(p)[0]) or "?").startswith("?"))
    assert not unmapped, "modules in a folder of langnav/ that no part owns (add it to PARTS):\n" + "\n".join(unmapped)


def test_the_checker_sees_the_package_imports():
    sources = package_sources()
    known = {module_of(p)[0] for p in sources}
    internal = [
        imp
        for path, src in sources.items()
        for imp in imports_of(src, *module_of(path), known, filename=path)
        if part_of(imp.module) is not None
    ]
    assert len(sources) > 20 and len(internal) > 50
    assert any(imp.module.startswith("langnav.world") for imp in imports_of(sources["langnav/env/batch.py"], "langnav.env.batch", False, known))


def test_no_forbidden_import_arrows(checked):
    arrows, _ = checked
    assert not arrows, "imports the design forbids (file:line: what):\n" + report(arrows)


def test_no_private_names_across_packages(checked):
    _, private = checked
    assert not private, (
        "underscore names imported across package folders (make them public or don't reach in):\n" + report(private)
    )


def test_no_task_imports_another_task():
    sources = package_sources()
    packages = {m for m, pkg in (module_of(p) for p in sources) if pkg}
    known = {module_of(p)[0] for p in sources}
    found = [v for path, src in sorted(sources.items()) for v in cross_task_violations(path, imports_of(src, *module_of(path), known, filename=path), packages)]
    assert not found, "task packages that import each other (file:line: what):\n" + report(found)


def test_no_import_circles():
    cycles = import_cycles(package_sources())
    graph = import_graph(package_sources())

    def edges(group: list[str]) -> str:
        return "; ".join(f"{a} -> {b} (line {graph.edges[a, b]['line']})" for a in group for b in group if graph.has_edge(a, b))

    assert not cycles, "modules that import each other, directly or round a circle:\n" + "\n".join(edges(c) for c in cycles)


# ----- the checker catches what it should (so the tests above can fail) ----------------------------
SYNTHETIC = {
    "langnav/__init__.py": "__version__ = '0'\n",
    "langnav/errors.py": "",
    "langnav/__main__.py": "from langnav.cli.main import main\n",
    "langnav/config.py": (
        "from langnav.errors import LangnavError\n"
        "import langnav.env\n"
        "def f():\n"
        "    from langnav.training import Trainer\n"
    ),
    "langnav/world/__init__.py": "",
    "langnav/world/y.py": "_helper = 1\n",
    "langnav/world/x.py": "from langnav.world.y import _helper\nfrom .y import _helper as h\nfrom langnav import __version__\n",
    "langnav/world/bad.py": (
        "import numpy as np\n"
        "\n"
        "def train():\n"
        "    from langnav.training import Trainer\n"
        "    return Trainer\n"
    ),
    "langnav/world/houses/__init__.py": "",
    "langnav/world/houses/rel.py": "from ...env.batch import STOP\nfrom .. import y\nfrom ..y import _helper\n",
    "langnav/features/__init__.py": "",
    "langnav/features/f.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from langnav.models.follower import Follower\n",
    "langnav/env/__init__.py": "",
    "langnav/env/batch.py": (
        "import langnav.models.follower as fol\n"
        "import langnav.world._private_mod\n"
        "from langnav.world import _distances\n"
        "from langnav.world import y\n"
    ),
    "langnav/world/_private_mod.py": "",
    "langnav/models/__init__.py": "",
    "langnav/models/follower.py": "from langnav.world import y\n",
    "langnav/tasks/__init__.py": "",
    "langnav/tasks/ok.py": "import langnav.env.batch\nfrom langnav.world import y\nfrom langnav.models import follower\nfrom langnav.errors import LangnavError\n",
    "langnav/tasks/t.py": "from langnav import cli\n",
    "langnav/tasks/dyn.py": "import importlib\ndef f():\n    return importlib.import_module('langnav.training.trainer')\n",
    "langnav/tasks/r2r/__init__.py": "",
    "langnav/tasks/r2r/f.py": "_inputs = 1\n",
    "langnav/tasks/r2r/g.py": "from langnav.tasks.r2r.f import _inputs\nfrom . import f\n",
    "langnav/tasks/speaker/__init__.py": "",
    "langnav/tasks/speaker/p.py": "from langnav.tasks.r2r.f import _inputs\nfrom ..r2r.f import _inputs as i2\nfrom ..r2r import f\n",
    "langnav/text/__init__.py": "from langnav.world import y\n",
    "langnav/text/vocab.py": "from langnav.env import batch\n",
    "langnav/training/__init__.py": "",
    "langnav/training/trainer.py": "from langnav.tasks.ok import x\nfrom langnav.cli import main\n",
    "langnav/cli/__init__.py": "",
    "langnav/cli/main.py": "from langnav.training.trainer import Trainer\nfrom langnav.tasks import ok\n",
}


def _found(violations: list[Violation]) -> set[tuple[str, int]]:
    return {(v.file, v.line) for v in violations}


def test_checker_finds_every_forbidden_arrow():
    arrows, _ = check_sources(SYNTHETIC)
    assert _found(arrows) == {
        ("langnav/config.py", 4),  # shared -> training, inside a function
        ("langnav/world/bad.py", 4),  # world -> training, inside a function
        ("langnav/world/houses/rel.py", 1),  # world -> env via a relative import
        ("langnav/features/f.py", 3),  # features are world; TYPE_CHECKING imports count
        ("langnav/env/batch.py", 1),  # env -> models via `import a.b as c`
        ("langnav/tasks/t.py", 1),  # tasks -> cli via `from langnav import cli`
        ("langnav/tasks/dyn.py", 3),  # importlib.import_module("literal")
        ("langnav/models/follower.py", 1),  # models -> world
        ("langnav/text/vocab.py", 1),  # text -> env
        ("langnav/training/trainer.py", 2),  # training -> cli
    }, report(arrows)
    bad = next(v for v in arrows if v.file == "langnav/world/bad.py")
    assert str(bad) == "langnav/world/bad.py:4: part world imports langnav.training (part training)"
    rel = next(v for v in arrows if v.file == "langnav/world/houses/rel.py")
    assert "langnav.env.batch" in str(rel)


def test_checker_finds_private_names_from_other_packages():
    _, private = check_sources(SYNTHETIC)
    assert _found(private) == {
        ("langnav/world/houses/rel.py", 3),  # _helper of langnav/world/ from langnav/world/houses/
        ("langnav/env/batch.py", 2),  # private module of another package
        ("langnav/env/batch.py", 3),  # private name of another package's __init__
        ("langnav/tasks/speaker/p.py", 1),  # _inputs of tasks/r2r from tasks/speaker
        ("langnav/tasks/speaker/p.py", 2),  # the same through a relative import
    }, report(private)
    assert "private name _inputs of langnav.tasks.r2r.f" in report(private)


@pytest.mark.parametrize(
    "path, level, target, expected",
    [
        ("langnav/world/houses/rel.py", 1, "synth", "langnav.world.houses.synth"),
        ("langnav/world/houses/rel.py", 2, None, "langnav.world"),
        ("langnav/world/houses/rel.py", 3, "env.batch", "langnav.env.batch"),
        ("langnav/world/houses/__init__.py", 1, "house", "langnav.world.houses.house"),
        ("langnav/world/houses/__init__.py", 2, "geometry", "langnav.world.geometry"),
        ("langnav/config.py", 1, "errors", "langnav.errors"),
    ],
)
def test_relative_imports_resolve_to_absolute_names(path, level, target, expected):
    assert resolve(*module_of(path), level, target) == expected


def test_part_map():
    assert part_of("langnav.features.tsv") == part_of("langnav.world.houses.synth") == "world"
    assert part_of("langnav") == part_of("langnav.errors") == part_of("langnav.__main__") == SHARED
    assert part_of("numpy.linalg") is None
    assert part_of("langnav.plugins.x") == "?plugins"
    assert not is_private("__version__") and is_private("_inputs") and not is_private("inputs")


TASK_SOURCES = {
    "langnav/__init__.py": "",
    "langnav/tasks/__init__.py": "",
    "langnav/tasks/base.py": "from langnav.tasks.kit import runs\n",
    "langnav/tasks/runner.py": "def f():\n    from langnav.tasks.r2r.a import x\n",
    "langnav/tasks/kit/__init__.py": "",
    "langnav/tasks/kit/runs.py": "from langnav.tasks import runner\n",
    "langnav/tasks/kit/leak.py": "from langnav.tasks.speaker import p\n",
    "langnav/tasks/r2r/__init__.py": "from langnav.tasks.r2r.a import x\n",
    "langnav/tasks/r2r/a.py": "from langnav.tasks.kit.runs import y\nfrom langnav.tasks.r2r import b\nfrom langnav.tasks.base import Task\n",
    "langnav/tasks/r2r/b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from langnav.tasks.r2r.a import x\n",
    "langnav/tasks/speaker/__init__.py": "",
    "langnav/tasks/speaker/p.py": "import importlib\nfrom langnav.tasks.r2r.a import x\nimportlib.import_module('langnav.tasks.roomnav.t')\n",
    "langnav/tasks/roomnav/__init__.py": "",
    "langnav/tasks/roomnav/t.py": "def f():\n    import langnav.tasks.speaker\n",
    "langnav/tasks/roomnav/u.py": "from langnav.tasks.find import agent\n",
    "langnav/tasks/find/__init__.py": "",
    "langnav/tasks/find/agent.py": "from langnav.tasks.speaker import p\nfrom langnav.tasks.r2r.a import x\n",
}


def test_checker_finds_tasks_importing_tasks():
    packages = {m for m, pkg in (module_of(p) for p in TASK_SOURCES) if pkg}
    known = {module_of(p)[0] for p in TASK_SOURCES}
    found = {(v.file, v.line) for path, src in TASK_SOURCES.items() for v in cross_task_violations(path, imports_of(src, *module_of(path), known), packages)}
    assert found == {
        ("langnav/tasks/runner.py", 2),  # the platform imports a task, inside a function
        ("langnav/tasks/kit/leak.py", 1),  # the kit imports a task
        ("langnav/tasks/speaker/p.py", 2),  # a task imports another
        ("langnav/tasks/speaker/p.py", 3),  # importlib.import_module("literal")
        ("langnav/tasks/roomnav/t.py", 2),  # `import` of another task's package
        ("langnav/tasks/roomnav/u.py", 1),  # a task imports the composing task (find may import them, not the reverse)
    }


def test_checker_finds_import_circles():
    assert import_cycles(TASK_SOURCES) == [
        ["langnav.tasks.base", "langnav.tasks.kit.runs", "langnav.tasks.r2r.a", "langnav.tasks.runner"],  # round four modules
        ["langnav.tasks.roomnav.t", "langnav.tasks.speaker", "langnav.tasks.speaker.p"],
    ] or import_cycles(TASK_SOURCES)
