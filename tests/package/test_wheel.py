"""A wheel of the checkout carries every module, the presets and the vocabularies, and trains from them.

``configs/`` and ``vocab/`` live at the repository root and are installed as the data packages
``langnav.configs`` and ``langnav.vocab`` (``pyproject.toml``); these tests install a wheel into a
fresh venv and run langnav from outside the checkout, so nothing can be found through the source
tree. The venv sees torch and the other dependencies through a ``.pth`` line naming this
environment's site-packages, so nothing is downloaded.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
import yaml

from tests.helpers.paths import REPO

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

DATA_PACKAGES = {"langnav.configs": "configs", "langnav.vocab": "vocab"}
"""Data-only packages → their folder at the repository root (as in pyproject's package-dir)."""

NOT_SOURCE = shutil.ignore_patterns(
    ".git", ".venv", "venv", "build", "dist", "runs", "*.egg-info", "__pycache__", "*.pyc", ".pytest_cache"
)
"""What a build must not see: VCS data, environments, earlier build output, run folders, byte code."""

TRAIN_SET = [
    "world.source=procedural",  # the fast preset is for real R2R; the default procedural houses keep their shipped vocabulary
    "model.hidden=64",
    "train.batch_size=16",
    "train.stages=[{name: teacher, iterations: 5}]",
    "train.eval_every=5",
    "train.checkpoint_every=5",
    "train.threads=1",
]
"""``--set`` overrides on top of ``--preset fast`` for a run of a few seconds."""


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def _source_packages() -> set[str]:
    """Dotted names of every folder under langnav/ that holds Python modules."""
    return {
        ".".join(p.parent.relative_to(REPO).parts)
        for p in (REPO / "langnav").rglob("*.py")
        if "__pycache__" not in p.parts
    }


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["OMP_NUM_THREADS"] = "1"
    return env


def _run(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=timeout)


def test_pyproject_lists_every_langnav_package():
    # package-dir cannot be combined with packages.find, so the list is explicit; a new subpackage
    # missing from it would silently be left out of every wheel.
    setuptools_cfg = _pyproject()["tool"]["setuptools"]
    listed = set(setuptools_cfg["packages"])
    missing, stale = _source_packages() - listed, listed - set(DATA_PACKAGES) - _source_packages()
    assert not missing and not stale, f"[tool.setuptools] packages in pyproject.toml: add {sorted(missing)}, remove {sorted(stale)}"
    assert setuptools_cfg["package-dir"] == DATA_PACKAGES
    assert set(DATA_PACKAGES) <= listed


def test_this_install_finds_presets_and_vocab(tmp_path: Path):
    # The environment the tests run in (an editable install in CI), in-process with the checkout as
    # working directory and in a process started elsewhere.
    from langnav.errors import LangnavError
    from langnav.resources import preset_names, preset_path, read_preset, vocab_file
    from langnav.text.vocab import Tokenizer

    presets = sorted(p.stem for p in (REPO / "configs" / "r2r").glob("*.yaml"))
    assert preset_names("r2r") == presets and "fast" in presets
    assert preset_path("r2r", "fast").read_text() == (REPO / "configs" / "r2r" / "fast.yaml").read_text()
    assert read_preset("r2r", "fast") == yaml.safe_load((REPO / "configs" / "r2r" / "fast.yaml").read_text())
    assert Tokenizer.load(vocab_file("procedural")).tokens == Tokenizer.load(REPO / "vocab" / "procedural.txt").tokens
    with pytest.raises(LangnavError, match=f"unknown preset 'nosuch' for r2r; known: {', '.join(presets)}"):
        preset_path("r2r", "nosuch")
    with pytest.raises(LangnavError, match="no shipped vocabulary 'nosuch'; known: .*procedural"):
        vocab_file("nosuch")
    script = "import json, langnav.resources as r; print(json.dumps([r.preset_names('r2r'), r.vocab_names()]))"
    proc = _run([sys.executable, "-c", script], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout) == [presets, sorted(p.stem for p in (REPO / "vocab").glob("*.txt"))]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A wheel built from a copy of the checkout (setuptools writes build/ and *.egg-info into its source)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=NOT_SOURCE)
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp / "dist"), str(src)]
    if int(metadata.version("setuptools").split(".")[0]) >= 68:  # the build requirement; else let pip fetch it
        cmd.insert(5, "--no-build-isolation")
    proc = _run(cmd, cwd=tmp)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (whl,) = (tmp / "dist").glob("langnav-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(python, site-packages) of a fresh venv with only the wheel installed (+ this env's deps)."""
    root = tmp_path_factory.mktemp("venv") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True, timeout=120)
    python = root / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=root).stdout.strip())
    # Install before the .pth exists, so pip never sees (or tries to replace) this env's langnav.
    proc = _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--quiet", str(wheel)], cwd=root)
    assert proc.returncode == 0, proc.stderr[-3000:]
    deps = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (site / "zz_langnav_test_deps.pth").write_text("".join(f"{p}\n" for p in deps))
    return python, site


@pytest.mark.slow
def test_wheel_holds_every_module_and_data_file(wheel: Path):
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {
        p.relative_to(REPO).as_posix()
        for p in (REPO / "langnav").rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"
    }
    assert "langnav/py.typed" in expected and "langnav/world/houses/priors.yaml" in expected
    for package, folder in DATA_PACKAGES.items():
        base = "/".join(package.split("."))
        files = [p for p in (REPO / folder).rglob("*") if p.is_file() and p.suffix in (".yaml", ".txt")]
        assert files, folder
        expected |= {f"{base}/{p.relative_to(REPO / folder).as_posix()}" for p in files}
    assert expected - names == set()
    assert not [n for n in names if n.startswith(("configs/", "vocab/"))], "data must live inside langnav/"


@pytest.mark.slow
def test_installed_wheel_reads_presets_and_vocab_from_site_packages(venv: tuple[Path, Path], tmp_path: Path):
    python, site = venv
    script = (
        "import json, langnav, langnav.resources as r; print(json.dumps({"
        "'init': langnav.__file__, 'tasks': r.preset_tasks(), 'r2r': r.preset_names('r2r'),"
        "'fast': str(r.preset_path('r2r', 'fast')), 'fast_data': r.read_preset('r2r', 'fast'),"
        "'vocabs': r.vocab_names(), 'procedural': str(r.vocab_file('procedural'))}))"
    )
    proc = _run([str(python), "-c", script], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout)
    assert Path(got["init"]).is_relative_to(site)
    assert got["r2r"] == sorted(p.stem for p in (REPO / "configs" / "r2r").glob("*.yaml")) and "fast" in got["r2r"]
    assert got["tasks"] == sorted(d.name for d in (REPO / "configs").iterdir() if any(d.glob("*.yaml")))
    assert got["vocabs"] == sorted(p.stem for p in (REPO / "vocab").glob("*.txt"))
    fast, procedural = Path(got["fast"]), Path(got["procedural"])
    assert fast == site / "langnav" / "configs" / "r2r" / "fast.yaml"
    assert procedural == site / "langnav" / "vocab" / "procedural.txt"
    assert got["fast_data"] == yaml.safe_load((REPO / "configs" / "r2r" / "fast.yaml").read_text())
    assert procedural.read_text() == (REPO / "vocab" / "procedural.txt").read_text()


@pytest.mark.slow
def test_installed_wheel_trains_with_a_preset(venv: tuple[Path, Path], tmp_path: Path):
    # Needs the CLI to read presets (and the follower its shipped vocabulary) through
    # langnav.resources; with paths from __file__ the wheel finds no presets at all.
    python, site = venv
    run = tmp_path / "run"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    args = [str(python), "-m", "langnav", "train", "r2r", "--preset", "fast", "--out", str(run)]
    proc = _run([*args, *[a for kv in TRAIN_SET for a in ("--set", kv)]], cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert set(json.loads((run / "metrics" / "val_unseen.json").read_text())) >= {"SR", "SPL", "NE"}
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    preset = yaml.safe_load((site / "langnav" / "configs" / "r2r" / "fast.yaml").read_text())
    assert cfg["text"]["embeddings"] == preset["text"]["embeddings"]  # the preset was applied
    assert cfg["train"]["time_limit_min"] == preset["train"]["time_limit_min"]
    assert (run / "vocab.txt").read_text() == (site / "langnav" / "vocab" / "procedural_homes.txt").read_text()  # the default houses' vocabulary
