"""No file runs code, and no small file stands for an unbounded amount of data.

* **code from a file**: a pickle planted where the verifier keeps its examples (under the cache's
  name, or the old ``.pkl`` name) is never unpickled: the sentinel it would create never appears and
  the examples are built again, the same as without a cache; and no module of the package imports a
  pickle-like decoder or calls ``np.load`` / ``torch.load`` without the safe flags, but for the two
  readers that refuse every global (checked with :mod:`ast`, so a future pickle is caught).
* **verifier cache damage**: the cache (``.npz`` of plain arrays and a JSON header) gives back the
  examples bit for bit; one built with another key, damaged, truncated, compressed or with arrays of
  another shape or dtype is built again with one warning line naming it.
* **shared-reference bombs**: a refs pickle of a few hundred bytes whose nested shared references
  would expand to 2**60 values is refused fast with one clear DataError naming the file.
"""

from __future__ import annotations

import ast
import builtins
import dataclasses
import io
import json
import os
import pickle
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import langnav
from langnav.errors import DataError
from langnav.tasks.objectnav.verifier.data import (
    ARRAY_FIELDS,
    LIST_FIELDS,
    SPLITS,
    VerifierDataConfig,
    VerifierExamples,
    cache_key,
    cached_verifier_data,
)
from langnav.tasks.objectnav.verifier.semantics import CONVERSIONS, SemanticsConfig
from langnav.tasks.refexp.refcoco import REFS_MIN_VALUES, read_refs, refs_value_limit

from .conftest import run_cli

CODE = "code from a file"
DAMAGE = "verifier cache damage"
BOMBS = "shared-reference bombs"


class Evil:
    """Pickles as a call of ``reduce`` (what a planted file would run)."""

    def __init__(self, reduce: tuple) -> None:
        self._reduce = reduce

    def __reduce__(self) -> tuple:
        return self._reduce


def planted_pickle(sentinel: Path) -> bytes:
    """A pickle whose loading creates ``sentinel``."""
    return pickle.dumps({"train": Evil((builtins.open, (str(sentinel), "w")))}, protocol=pickle.HIGHEST_PROTOCOL)


# ----- the verifier's example cache, on made-up examples ------------------------------------------------
def made_up(n: int, seed: int) -> VerifierExamples:
    rng = np.random.default_rng(seed)
    return VerifierExamples(
        {k: rng.random((n, 6)).astype(np.float32) for k in CONVERSIONS}, rng.random((n, 17)).astype(np.float32),
        rng.integers(0, 5, n), rng.integers(0, 2, n), rng.integers(0, 900, n), rng.integers(0, 36, n),
        [f"house_{i % 3}" for i in range(n)], ["positive", "failed_stop"] * (n // 2) + ["truncated"] * (n % 2),
        [f"ep_{i}" if i % 2 else "" for i in range(n)], ["", "false_detection \u00e9\x00"] * (n // 2) + [""] * (n % 2),
    )  # fmt: skip


class Builder:
    """``build()`` for :func:`cached_verifier_data`: made-up examples, counting its calls."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self) -> tuple[dict[str, VerifierExamples], dict[str, dict]]:
        self.calls += 1
        splits = {s: made_up(n, k) for k, (s, n) in enumerate(zip(SPLITS, (9, 4, 7, 5), strict=True))}
        stats = {s: {**ex.balance(), "agent_SR": 1 / 3, "episodes": 20, "none_yet": float("nan")} for s, ex in splits.items()}
        return splits, stats


@pytest.fixture
def setting(tmp_path: Path) -> tuple[Builder, Path, VerifierDataConfig]:
    agent = tmp_path / "agent.pt"
    agent.write_bytes(b"stands for an agent checkpoint")
    return Builder(), agent, VerifierDataConfig(agent=str(agent), cache=str(tmp_path / "cache"))


def cache_file(agent: Path, cfg: VerifierDataConfig) -> Path:
    return Path(cfg.cache) / f"verifier_data_{cache_key(agent, cfg, SemanticsConfig())}.npz"


def assert_same(a: tuple, b: tuple) -> None:
    """The same examples bit for bit (values, dtypes, shapes, order) and the same statistics."""
    assert list(a[0]) == list(b[0]) and json.dumps(a[1]) == json.dumps(b[1])
    for split in a[0]:
        x, y = a[0][split], b[0][split]
        assert list(x.shares) == list(y.shares)
        for name, u, v in [*((k, x.shares[k], y.shares[k]) for k in x.shares), *((f, getattr(x, f), getattr(y, f)) for f in ARRAY_FIELDS)]:
            assert (u.dtype, u.shape) == (v.dtype, v.shape) and u.tobytes() == v.tobytes(), f"{split}.{name}"
        for f in LIST_FIELDS:
            assert getattr(x, f) == getattr(y, f), f"{split}.{f}"


def warnings_about(err: str, path: Path) -> list[str]:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in err, err
    return lines


@pytest.mark.fault(DAMAGE, expect="result")
def test_every_example_field_is_kept() -> None:
    assert {f.name for f in dataclasses.fields(VerifierExamples)} == {"shares", *ARRAY_FIELDS, *LIST_FIELDS}


@pytest.mark.fault(DAMAGE, expect="result")
def test_round_trip_gives_the_same_examples(setting, capsys) -> None:
    build, agent, cfg = setting
    first = cached_verifier_data(build, agent, cfg, SemanticsConfig())
    again = cached_verifier_data(build, agent, dataclasses.replace(cfg, input="argmax"), SemanticsConfig())
    assert build.calls == 1 and capsys.readouterr().err == ""
    assert_same(first, build())
    assert_same(again, first)
    assert [p.name for p in Path(cfg.cache).iterdir()] == [cache_file(agent, cfg).name]
    with np.load(cache_file(agent, cfg), allow_pickle=False) as z:
        header = json.loads(z["header"].tobytes())
    assert header["format"] == "langnav-verifier-data" and header["version"] == 2
    assert header["key"] == cache_key(agent, cfg, SemanticsConfig()) and header["settings"]["data"]["seed"] == 0


@pytest.mark.fault(DAMAGE, expect="result")
def test_examples_built_by_other_code_are_built_again(setting, capsys, monkeypatch) -> None:
    """The key covers the code that builds the examples (langnav.provenance.code_digest): after a
    change to the package a cache of the same settings is not served."""
    import langnav.provenance

    build, agent, cfg = setting
    cached_verifier_data(build, agent, cfg, SemanticsConfig())
    before = cache_file(agent, cfg)
    with np.load(before, allow_pickle=False) as z:
        assert json.loads(z["header"].tobytes())["settings"]["code"] == langnav.provenance.code_digest()
    monkeypatch.setattr(langnav.provenance, "code_digest", lambda *modules: "other-code")
    cached_verifier_data(build, agent, cfg, SemanticsConfig())
    assert build.calls == 2 and cache_file(agent, cfg) != before and len(list(Path(cfg.cache).glob("*.npz"))) == 2


@pytest.mark.fault(DAMAGE, expect="result")
def test_the_code_digest_follows_the_source(tmp_path, monkeypatch) -> None:
    """Another byte in a module of the package gives another digest; the same source the same one."""
    import sys

    from langnav.provenance import code_digest

    package = tmp_path / "toypkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    first = code_digest.__wrapped__("toypkg")
    assert code_digest.__wrapped__("toypkg") == first
    (package / "a.py").write_text("x = 2\n")
    assert code_digest.__wrapped__("toypkg") != first
    sys.modules.pop("toypkg", None)


@pytest.mark.fault(DAMAGE, expect="result")
def test_other_settings_or_agent_build_their_own(setting, capsys) -> None:
    build, agent, cfg = setting
    cached_verifier_data(build, agent, cfg, SemanticsConfig())
    cached_verifier_data(build, agent, dataclasses.replace(cfg, seed=1), SemanticsConfig())
    cached_verifier_data(build, agent, cfg, SemanticsConfig(samples=3))
    other_agent = agent.with_name("other.pt")
    other_agent.write_bytes(agent.read_bytes() + b"!")
    cached_verifier_data(build, other_agent, cfg, SemanticsConfig())
    assert build.calls == 4 and len(list(Path(cfg.cache).glob("*.npz"))) == 4
    cached_verifier_data(build, agent, dataclasses.replace(cfg, cache=""), SemanticsConfig())
    assert build.calls == 5 and capsys.readouterr().err == ""


@pytest.mark.fault(DAMAGE, expect="result")
def test_a_cache_built_with_another_key_is_built_again(setting, capsys) -> None:
    """A cache file renamed to another key's name (or one whose header was edited) is not read."""
    build, agent, cfg = setting
    other = dataclasses.replace(cfg, seed=5)
    cached_verifier_data(build, agent, other, SemanticsConfig())
    cache_file(agent, other).rename(cache_file(agent, cfg))
    out = cached_verifier_data(build, agent, cfg, SemanticsConfig())
    (line,) = warnings_about(capsys.readouterr().err, cache_file(agent, cfg))
    assert "built otherwise" in line and "key does not match" in line and build.calls == 2
    assert_same(out, build())
    assert_same(cached_verifier_data(build, agent, cfg, SemanticsConfig()), out)  # the rebuilt file is read
    assert build.calls == 3 and capsys.readouterr().err == ""


def rewrite(path: Path, change) -> None:
    """Rewrite the cache file's members through ``change(arrays) -> arrays``."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    buf = io.BytesIO()
    np.savez(buf, **change(arrays))
    path.write_bytes(buf.getvalue())


def edit_header(**changes):
    def change(arrays):
        header = json.loads(arrays["header"].tobytes())
        header.update(changes)
        return {**arrays, "header": np.frombuffer(json.dumps(header).encode(), np.uint8)}

    return change


DAMAGES = {
    "empty": lambda p: p.write_bytes(b""),
    "random bytes": lambda p: p.write_bytes(os.urandom(300)),
    "truncated": lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
    "a bad CRC": lambda p: p.write_bytes(p.read_bytes().replace(b"house_1", b"house_9", 1)),
    "a single .npy": lambda p: _save_npy(p),
    "an array of another dtype": lambda p: rewrite(p, lambda a: {**a, "train.label": a["train.label"].astype(np.float64)}),
    "an array of another shape": lambda p: rewrite(p, lambda a: {**a, "val_seen.geometry": a["val_seen.geometry"][:2]}),
    "a missing array": lambda p: rewrite(p, lambda a: {k: v for k, v in a.items() if k != "unseen.shares.weighted"}),
    "an extra array": lambda p: rewrite(p, lambda a: {**a, "extra": np.zeros(1)}),
    "an object array": lambda p: _savez(p, header=np.array([{"a": 1}], dtype=object)),
    "no header": lambda p: rewrite(p, lambda a: {k: v for k, v in a.items() if k != "header"}),
    "a header that is not JSON": lambda p: rewrite(p, lambda a: {**a, "header": np.frombuffer(b"{nope", np.uint8)}),
    "another version": lambda p: rewrite(p, edit_header(version=1)),
    "edited settings": lambda p: rewrite(p, edit_header(settings={"data": {}})),
    "strings missing": lambda p: rewrite(p, edit_header(splits={})),
    "compressed": lambda p: rewrite(p, lambda a: a) or _compress(p),
}


def _save_npy(path: Path) -> None:
    with open(path, "wb") as f:
        np.save(f, np.zeros(3))


def _savez(path: Path, **arrays: np.ndarray) -> None:
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _compress(path: Path) -> None:
    with zipfile.ZipFile(path) as z:
        members = {i.filename: z.read(i) for i in z.infolist()}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)


@pytest.mark.fault(DAMAGE, expect="result")
@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_cache_is_built_again_with_one_warning(setting, capsys, damage: str) -> None:
    build, agent, cfg = setting
    cached_verifier_data(build, agent, cfg, SemanticsConfig())
    path = cache_file(agent, cfg)
    DAMAGES[damage](path)
    out = cached_verifier_data(build, agent, cfg, SemanticsConfig())
    (line,) = warnings_about(capsys.readouterr().err, path)
    assert "verifier-data cache" in line and "building the examples again" in line
    assert build.calls == 2
    assert_same(out, build())
    assert_same(cached_verifier_data(build, agent, cfg, SemanticsConfig()), out)  # replaced by a good one
    assert build.calls == 3 and capsys.readouterr().err == ""


@pytest.mark.fault(DAMAGE, expect="result")
def test_a_folder_where_the_cache_belongs_is_left_alone(setting, capsys) -> None:
    build, agent, cfg = setting
    path = cache_file(agent, cfg)
    path.mkdir(parents=True)
    (path / "mine.txt").write_text("keep")
    out = cached_verifier_data(build, agent, cfg, SemanticsConfig())
    (line,) = warnings_about(capsys.readouterr().err, path)
    assert "uncached" in line and (path / "mine.txt").read_text() == "keep"
    assert_same(out, build())


@pytest.mark.fault(DAMAGE, expect="result")
def test_an_unwritable_cache_folder_means_uncached(setting, capsys) -> None:
    build, agent, cfg = setting
    Path(cfg.cache).write_text("a file where the cache folder should be")
    out = cached_verifier_data(build, agent, cfg, SemanticsConfig())
    (line,) = warnings_about(capsys.readouterr().err, Path(cfg.cache))
    assert "continuing without it" in line
    assert_same(out, build())


@pytest.mark.fault(CODE, expect="result")
def test_a_planted_pickle_at_the_cache_is_never_run(setting, tmp_path: Path, capsys) -> None:
    build, agent, cfg = setting
    sentinel = tmp_path / "pwned"
    path = cache_file(agent, cfg)
    path.parent.mkdir(parents=True)
    path.write_bytes(planted_pickle(sentinel))
    path.with_suffix(".pkl").write_bytes(planted_pickle(sentinel))  # where the old versions kept it
    out = cached_verifier_data(build, agent, cfg, SemanticsConfig())
    assert not sentinel.exists()
    (line,) = warnings_about(capsys.readouterr().err, path)
    assert "never unpickled" in line and build.calls == 1
    assert_same(out, build())
    assert_same(cached_verifier_data(build, agent, cfg, SemanticsConfig()), out)
    assert not sentinel.exists() and path.with_suffix(".pkl").exists()  # not read, not removed


@pytest.mark.fault(CODE, expect="result")
def test_a_pickle_inside_an_npz_at_the_cache_is_never_run(setting, tmp_path: Path, capsys) -> None:
    """An .npz whose members are object arrays (pickles), the header included."""
    build, agent, cfg = setting
    sentinel = tmp_path / "pwned"
    path = cache_file(agent, cfg)
    path.parent.mkdir(parents=True)
    evil = np.array([Evil((builtins.open, (str(sentinel), "w")))], dtype=object)
    _savez(path, header=evil, **{"train.label": evil})
    assert not sentinel.exists()
    out = cached_verifier_data(build, agent, cfg, SemanticsConfig())
    assert not sentinel.exists()
    warnings_about(capsys.readouterr().err, path)
    assert_same(out, build())


# ----- the same through `langnav train verifier`, on a tiny agent ----------------------------------------
from tests.bad_input.test_verifier_input import STAGE  # noqa: E402  (the verifier suite's tiny agent)
from tests.helpers.tiny import OBJECTNAV, sets  # noqa: E402

VERIFIER = ["data.unseen_episodes=40", "train.stages=[{name: verifier, iterations: 20}]"]


@pytest.fixture(scope="module")
def agent(tmp_path_factory) -> Path:
    """A tiny object-search checkpoint (64 env steps)."""
    import torch

    from langnav.cli.main import main

    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("safe-caches-agent") / "run"
    assert main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV), "--set", STAGE, "--set", "train.eval_every=1000"]) == 0
    return run / "checkpoints" / "best.pt"


@pytest.mark.fault(CODE, expect="result")
def test_train_verifier_with_a_planted_cache_trains_as_without_one(agent: Path, tmp_path: Path, capsys) -> None:
    """The real examples: without a cache, through a planted pickle (rebuilt), and read back from
    the rebuilt cache, the examples' statistics and every metric are the same to the bit."""
    from langnav.tasks.objectnav.verifier.data import VerifierDataConfig as Cfg

    cache = tmp_path / "cache"
    sentinel = tmp_path / "pwned"
    path = cache / f"verifier_data_{cache_key(agent, Cfg(agent=str(agent), unseen_episodes=40, cache=str(cache)), SemanticsConfig())}.npz"
    path.parent.mkdir()
    path.write_bytes(planted_pickle(sentinel))
    results = []
    for name, extra in (("plain", []), ("planted", [f"data.cache={cache}"]), ("cached", [f"data.cache={cache}"])):
        run = tmp_path / name
        code, _, err = run_cli(["train", "verifier", "--agent", agent, "--out", run, *sets(*VERIFIER, *extra)], capsys)
        assert code == 0, err
        warned = [line for line in err.splitlines() if "warning" in line]
        if name == "planted":
            assert len(warned) == 1 and str(path) in warned[0] and "never unpickled" in warned[0], err
        else:
            assert warned == [], err
        results.append((json.loads((run / "verifier_data.json").read_text())["splits"], {p.name: p.read_bytes() for p in sorted((run / "metrics").iterdir())}))
        if name == "planted":
            assert path.read_bytes()[:4] == b"PK\x03\x04"
    assert not sentinel.exists()
    assert results[0] == results[1] == results[2]


# ----- no pickle-like decoder in the package -----------------------------------------------------------
UNSAFE_YAML = {"Loader", "UnsafeLoader", "FullLoader", "CLoader", "CUnsafeLoader", "CFullLoader", "Unpickler"}
"""PyYAML's loaders that construct Python objects (and what would subclass them)."""
UNSAFE_MODULES = {"pickle", "_pickle", "cPickle", "dill", "cloudpickle", "joblib", "shelve", "marshal", "copyreg", "pickletools"}
PICKLE_READERS = {"checkpoints.py", "tasks/refexp/refcoco.py"}
"""The two readers that may import pickle: the weights-only checkpoint reader and the refs reader
that resolves no global."""


def _keyword(call: ast.Call, name: str) -> object:
    for kw in call.keywords:
        if kw.arg == name:
            return kw.value.value if isinstance(kw.value, ast.Constant) else kw.value
    return None


def unsafe_uses(source: str, rel: str) -> list[str]:
    """What in one module could decode a file into code (one phrase each, with its line)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and ast.unparse(node.value) == "yaml" and node.attr in UNSAFE_YAML:
            found.append(f"line {node.lineno}: yaml.{node.attr}, a loader that constructs Python objects")
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("yaml") and any(a.name in UNSAFE_YAML for a in node.names):
            found.append(f"line {node.lineno}: imports an unsafe loader from {node.module}")
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            for name in names:
                top = name.split(".")[0]
                if (top in UNSAFE_MODULES or name in ("torch.serialization",)) and not (rel in PICKLE_READERS and top == "pickle"):
                    found.append(f"line {node.lineno}: imports {name}")
                if isinstance(node, ast.ImportFrom) and top in ("numpy", "torch", "yaml") and any(a.name in ("load", "unsafe_load", "full_load") for a in node.names):
                    found.append(f"line {node.lineno}: imports load from {name} (call it through its module, with the safe flag)")
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id in ("eval", "exec", "__import__", "compile"):
            found.append(f"line {node.lineno}: calls {f.id}")
        if isinstance(f, ast.Attribute) and f.attr == "import_module" and node.args and isinstance(node.args[0], ast.Constant) and str(node.args[0].value).split(".")[0] in UNSAFE_MODULES:
            found.append(f"line {node.lineno}: imports {node.args[0].value} by name")
        if not isinstance(f, ast.Attribute):
            continue
        owner = ast.unparse(f.value)
        if f.attr == "load" and owner in ("np", "numpy") and _keyword(node, "allow_pickle") is not False:
            found.append(f"line {node.lineno}: {owner}.load without allow_pickle=False")
        if f.attr == "load" and owner == "torch" and _keyword(node, "weights_only") is not True:
            found.append(f"line {node.lineno}: torch.load without weights_only=True")
        if f.attr == "load" and owner.endswith("jit"):
            found.append(f"line {node.lineno}: {owner}.load (TorchScript)")
        if owner == "yaml" and (f.attr in ("unsafe_load", "full_load", "unsafe_load_all", "full_load_all") or f.attr in ("load", "load_all") and "Safe" not in ast.unparse(_keyword(node, "Loader") or ast.Constant(""))):
            found.append(f"line {node.lineno}: yaml.{f.attr} with an unsafe loader")
        if f.attr in ("read_pickle", "to_pickle"):
            found.append(f"line {node.lineno}: {f.attr}")
    return found


@pytest.mark.fault(CODE, expect="result")
def test_the_scan_catches_each_unsafe_decoder() -> None:
    bad = {
        "import pickle": "imports pickle", "from joblib import load": "imports joblib", "import shelve": "imports shelve",
        "import marshal": "imports marshal", "import dill": "imports dill", "class L(yaml.FullLoader): pass": "constructs Python objects",
        "from yaml import UnsafeLoader": "unsafe loader", "yaml.load(s)": "unsafe loader", "np.load(p)": "without allow_pickle=False",
        "np.load(p, allow_pickle=True)": "without allow_pickle=False", "torch.load(p)": "without weights_only=True",
        "torch.load(p, weights_only=False)": "without weights_only=True", "yaml.load(s, Loader=yaml.Loader)": "unsafe loader",
        "yaml.unsafe_load(s)": "unsafe loader", "eval(s)": "calls eval", "exec(s)": "calls exec", "pd.read_pickle(p)": "read_pickle",
        "importlib.import_module('pickle')": "by name", "from numpy import load": "imports load", "torch.jit.load(p)": "TorchScript",
    }  # fmt: skip
    for source, phrase in bad.items():
        found = unsafe_uses(source, "tasks/x.py")
        assert found and any(phrase in f for f in found), (source, found)
    for source in ("np.load(p, allow_pickle=False)", "torch.load(p, map_location='cpu', weights_only=True)", "yaml.safe_load(s)", "model.eval()", "json.load(f)", "yaml.load(s, Loader=yaml.SafeLoader)"):
        assert unsafe_uses(source, "tasks/x.py") == [], source
    assert unsafe_uses("import pickle", "checkpoints.py") == [] and unsafe_uses("import pickle", "tasks/refexp/refcoco.py") == []


@pytest.mark.fault(CODE, expect="result")
def test_no_module_decodes_a_file_into_code() -> None:
    """Every module of the package, and the repository's scripts (the checkout this test runs in)."""
    root = Path(langnav.__file__).parent
    scripts = Path(__file__).resolve().parents[2] / "scripts"
    files = sorted(root.rglob("*.py")) + sorted(scripts.glob("*.py"))
    assert len(files) > 50
    found = {}
    for path in files:
        rel = path.relative_to(root).as_posix() if path.is_relative_to(root) else f"../scripts/{path.name}"
        uses = unsafe_uses(path.read_text(encoding="utf-8"), rel)
        if uses:
            found[rel] = uses
    assert found == {}, "pickle-like decoding outside the two safe readers:\n" + "\n".join(f"langnav/{k}: {'; '.join(v)}" for k, v in found.items())


# ----- shared-reference bombs in a refs pickle -----------------------------------------------------------
def laughs(levels: int, leaf: object) -> object:
    x = leaf
    for _ in range(levels):
        x = [x, x]
    return x


def bomb_refs(levels: int) -> list[dict]:
    """Ref dicts whose sentences reference one shared list, nested ``levels`` deep."""
    sent = {"sent": "man on the right", "raw": "man on the right", "tokens": ["man", "on", "the", "right"], "sent_id": 10}
    ref = {"ref_id": 0, "ann_id": 102, "image_id": 1, "split": "train", "category_id": 1, "sent_ids": [10], "sentences": laughs(levels, sent)}
    return [ref, ref]


@pytest.mark.fault(BOMBS, expect="error")
@pytest.mark.parametrize("protocol", [0, 2, 4])
@pytest.mark.parametrize("shape", ["nested lists", "nested in the refs"])
def test_a_tiny_refs_pickle_that_expands_hugely_is_refused_fast(tmp_path: Path, protocol: int, shape: str) -> None:
    path = tmp_path / "refs(unc).p"
    data = laughs(60, "lol") if shape == "nested lists" else bomb_refs(60)
    path.write_bytes(pickle.dumps(data, protocol=protocol))
    assert path.stat().st_size < 5000  # 2**60 values once expanded
    start = time.perf_counter()
    with pytest.raises(DataError) as err:
        read_refs(path)
    assert time.perf_counter() - start < 10
    text = str(err.value)
    assert "\n" not in text and str(path) in text and f"more than {refs_value_limit(path.stat().st_size):,} values once shared references are expanded" in text


@pytest.mark.fault(BOMBS, expect="error")
def test_a_bomb_through_load_refcoco_names_the_refs_file(tmp_path: Path) -> None:
    from langnav.tasks.refexp.refcoco import load_refcoco

    folder = tmp_path / "refcoco"
    folder.mkdir()
    (folder / "refs(unc).p").write_bytes(pickle.dumps(bomb_refs(40), protocol=2))
    (folder / "instances.json").write_text(json.dumps({"images": [], "annotations": [], "categories": []}))
    (tmp_path / "f.tsv").write_text("1\t0.5\n")
    with pytest.raises(DataError, match=r"refs\(unc\)\.p: more than [0-9,]+ values once shared references are expanded"):
        load_refcoco(tmp_path, features=tmp_path / "f.tsv")


@pytest.mark.fault(BOMBS, expect="result")
def test_shared_references_within_the_limit_read_as_before(tmp_path: Path) -> None:
    """Sharing itself is no fault: a small file that shares a few lists reads as the plain values."""
    path = tmp_path / "refs(unc).p"
    data = laughs(10, "x")  # 2**11 - 1 + 2**10 values: far below REFS_MIN_VALUES
    path.write_bytes(pickle.dumps(data, protocol=2))
    assert read_refs(path) == data and refs_value_limit(path.stat().st_size) == REFS_MIN_VALUES
