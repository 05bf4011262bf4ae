"""Damaged entries of the on-disk graph cache are recomputed (one warning line), never a traceback;
an unwritable cache folder means running uncached, said once."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

from langnav.world import cache
from langnav.world.connectivity import ENTRY_LAYOUT, load_scan, load_world, write_connectivity
from langnav.world.generated import random_world

from .conftest import run_cli


@pytest.fixture
def conn(tmp_path: Path, monkeypatch) -> Path:
    """A connectivity folder of two small generated scans, with an empty cache folder."""
    monkeypatch.setenv("LANGNAV_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(cache, "_unwritable", set())
    folder = tmp_path / "conn"
    write_connectivity(random_world(2, seed=1, cells=12).scans, folder)
    return folder


def entry_of(conn: Path, name: str) -> Path:
    data = (conn / f"{name}_connectivity.json").read_bytes()
    return cache.entry_path("graphs", cache.content_key(data))


def fresh_arrays(conn: Path, name: str) -> dict[str, np.ndarray]:
    scan = load_scan(conn / f"{name}_connectivity.json", cache=False)
    return {"distances": scan.distances, "hops": scan.hops, "neighbours": scan.neighbours, "edges": scan.edges, "viewpoints": scan.viewpoints}


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def good_entry(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def damage(kind: str, path: Path) -> None:
    """Replace a good cache entry by one kind of damage."""
    good = path.read_bytes()
    arrays = good_entry(path)
    n = len(arrays["viewpoints"])
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif kind == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(len(good)))
    elif kind == "flipped byte":  # inside an array: the zip CRC catches it
        data = bytearray(good)
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    elif kind == "not a zip":
        path.write_text("this is not an npz file\n")
    elif kind == "missing key":
        del arrays["next_hop"]
        path.write_bytes(npz_bytes(arrays))
    elif kind == "wrong shape":
        arrays["distances"] = arrays["distances"][:-1]
        path.write_bytes(npz_bytes(arrays))
    elif kind == "wrong dtype":
        arrays["hops"] = arrays["hops"].astype(np.float64)
        path.write_bytes(npz_bytes(arrays))
    elif kind == "index out of range":
        arrays["neighbours"][0, 0] = n + 5
        path.write_bytes(npz_bytes(arrays))
    elif kind == "degree mismatch":
        arrays["degree"] = arrays["degree"] + 1
        path.write_bytes(npz_bytes(arrays))
    elif kind == "object array":
        buf = io.BytesIO()
        np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        with zipfile.ZipFile(path, "w") as z:
            for k, v in arrays.items():
                if k == "viewpoints":
                    continue
                inner = io.BytesIO()
                np.save(inner, v)
                z.writestr(f"{k}.npy", inner.getvalue())
            z.writestr("viewpoints.npy", buf.getvalue())
    elif kind == "non-finite positions":
        arrays["positions"][0, 0] = np.nan
        path.write_bytes(npz_bytes(arrays))
    elif kind == "folder":
        path.unlink()
        path.mkdir()
        (path / "x").write_text("x")
    elif kind == "broken symlink":
        path.unlink()
        path.symlink_to(path.parent / "nowhere.npz")
    else:
        raise AssertionError(kind)


DAMAGE = [
    "empty", "truncated", "random bytes", "flipped byte", "not a zip", "missing key", "wrong shape", "wrong dtype",
    "index out of range", "degree mismatch", "object array", "non-finite positions", "folder", "broken symlink",
]


@pytest.mark.fault("graph cache damage", expect="result")
@pytest.mark.parametrize("kind", DAMAGE)
def test_damaged_entry_is_recomputed(conn: Path, kind: str, capsys) -> None:
    name = "gen1_000"
    reference = fresh_arrays(conn, name)
    load_world(conn)  # fills the cache
    path = entry_of(conn, name)
    assert path.is_file()
    damage(kind, path)
    capsys.readouterr()
    world = load_world(conn)
    err = capsys.readouterr().err
    scan = world.scan(name)
    np.testing.assert_array_equal(scan.distances, reference["distances"])
    np.testing.assert_array_equal(scan.neighbours, reference["neighbours"])
    np.testing.assert_array_equal(scan.viewpoints, reference["viewpoints"])
    if kind != "broken symlink":  # a dangling link is simply an absent entry
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and "warning" in lines[0] and str(path) in lines[0], err
        assert ("uncached" if kind == "folder" else "recomputing") in lines[0]
    assert "Traceback" not in err
    if kind != "folder":  # the fresh arrays replaced the damage: the next load is silent and cached
        assert path.is_file()
        load_world(conn)
        assert capsys.readouterr().err == ""
    else:  # a folder in the way is not removed: the scan is computed uncached, with a warning
        assert path.is_dir()


@pytest.mark.fault("graph cache damage", expect="result")
def test_unreadable_entry_is_recomputed(conn: Path, monkeypatch, capsys) -> None:
    """(Simulated: the suite may run as root, for whom permissions do not stop reading.)"""
    load_world(conn)
    real_load = np.load

    def denied(path, *a, **kw):
        if str(path).endswith(".npz"):
            raise PermissionError(13, "Permission denied", str(path))
        return real_load(path, *a, **kw)

    monkeypatch.setattr(cache.np, "load", denied)
    capsys.readouterr()
    world = load_world(conn)
    err = capsys.readouterr().err
    assert len(world.scans) == 2
    assert err.count("Permission denied") == 2 and err.count("\n") == 2 and "Traceback" not in err


@pytest.mark.fault("graph cache damage", expect="result")
@pytest.mark.parametrize("where", ["a file", "inside a file", "/proc"], ids=["cache dir is a file", "cache dir under a file", "read-only file system"])
def test_unwritable_cache_folder_runs_uncached(tmp_path: Path, monkeypatch, capsys, where: str) -> None:
    folder = tmp_path / "conn"
    write_connectivity(random_world(3, seed=2, cells=12).scans, folder)
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    root = {"a file": blocker, "inside a file": blocker / "sub", "/proc": Path("/proc/langnav-cache")}[where]
    monkeypatch.setenv("LANGNAV_CACHE_DIR", str(root))
    monkeypatch.setattr(cache, "_unwritable", set())
    world = load_world(folder)
    reference = load_world(folder, cache=False)
    err = capsys.readouterr().err
    for a, b in zip(world.scans, reference.scans):
        np.testing.assert_array_equal(a.distances, b.distances)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err  # said once, not once per scan
    assert str(root) in lines[0] and "without caching" in lines[0] and "Traceback" not in err
    assert blocker.read_text() == "not a folder"
    assert not list(tmp_path.glob("**/*.tmp"))


@pytest.mark.fault("graph cache damage", expect="result")
def test_cli_with_a_damaged_cache(conn: Path, tmp_path: Path, capsys) -> None:
    """``langnav eval r2r`` over real-format files with a damaged cache entry: scores, warns once."""
    from langnav.tasks.r2r.synthetic import routes_to_episodes
    from langnav.world.routes import sample_routes

    world = load_world(conn)
    rng = np.random.default_rng(0)
    episodes = routes_to_episodes(world, sample_routes(world, 6, rng, min_hops=2, max_hops=4), rng)
    data = tmp_path / "R2R_x.json"
    import json

    data.write_text(json.dumps([{"scan": e.scan, "path_id": k, "path": list(e.path), "heading": 0.0, "distance": 1.0, "instructions": ["go"]} for k, e in enumerate(episodes)]))
    damage("truncated", entry_of(conn, "gen1_001"))
    capsys.readouterr()
    code, out, err = run_cli(["eval", "r2r", "--agent", "shortest", "--connectivity", conn, "--data", data], capsys)
    assert code == 0, err
    assert "SR" in out and err.count("damaged graph cache entry") == 1 and "Traceback" not in err


@pytest.mark.fault("graph cache damage", expect="result")
def test_layout_matches_what_is_stored(conn: Path) -> None:
    """The checker's table is the layout the writer produces (a clean entry passes)."""
    from langnav.world.connectivity import check_entry

    load_world(conn)
    arrays = good_entry(entry_of(conn, "gen1_000"))
    assert set(arrays) == set(ENTRY_LAYOUT)
    assert check_entry(arrays) is None


@pytest.mark.fault("graph cache damage", expect="result")
def test_arrays_computed_by_other_code_are_computed_again(conn, monkeypatch):
    """The key covers the code that computes the arrays: after a change to it, the entry of the
    same file is another one (the old one is never read), and the scan is computed afresh."""
    import langnav.provenance

    name = sorted(p.name[: -len("_connectivity.json")] for p in conn.glob("*_connectivity.json"))[0]
    load_scan(conn / f"{name}_connectivity.json")
    before = entry_of(conn, name)
    assert before.is_file()
    monkeypatch.setattr(langnav.provenance, "code_digest", lambda *modules: "other-code")
    after = entry_of(conn, name)
    assert after != before and not after.exists()
    scan = load_scan(conn / f"{name}_connectivity.json")
    assert after.is_file() and np.array_equal(scan.distances, fresh_arrays(conn, name)["distances"])
