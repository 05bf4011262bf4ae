"""Shared fixtures: an isolated graph cache for the whole session and the real-data locations."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"
"""Real data (90 Matterport graphs, R2R train / val_seen) lives beside the repository."""


@pytest.fixture(scope="session", autouse=True)
def tmp_cache(tmp_path_factory: pytest.TempPathFactory):
    """Point LANGNAV_CACHE_DIR at a fresh folder for the session (never the user's ~/.cache).

    Set in ``os.environ`` so CLI subprocesses inherit it too. Tests that need an empty cache of
    their own use :func:`fresh_cache`.
    """
    path = tmp_path_factory.mktemp("langnav-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("LANGNAV_CACHE_DIR", str(path))
        yield path


@pytest.fixture
def fresh_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty cache folder for one test."""
    path = tmp_path / "cache"
    monkeypatch.setenv("LANGNAV_CACHE_DIR", str(path))
    return path


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` from the repository root; skips the test when it is absent."""
    if not (SHARED_DATA / "connectivity").is_dir() or not (SHARED_DATA / "r2r").is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA} (needs connectivity/ and r2r/)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def connectivity_dir(shared_data: Path) -> Path:
    """The real Matterport connectivity folder."""
    return shared_data / "connectivity"


@pytest.fixture(scope="session")
def real_world(connectivity_dir: Path):
    """All 90 real Matterport scans, loaded once per session."""
    from langnav.world import load_world

    return load_world(connectivity_dir)


def _r2r_split(shared_data: Path, split: str) -> Path:
    path = shared_data / "r2r" / f"R2R_{split}.json"
    if not path.exists():
        pytest.skip(f"real R2R split not found: {path}")
    return path


@pytest.fixture(scope="session")
def r2r_train(shared_data: Path) -> Path:
    """Real ``R2R_train.json`` (skips when absent)."""
    return _r2r_split(shared_data, "train")


@pytest.fixture(scope="session")
def r2r_val_seen(shared_data: Path) -> Path:
    """Real ``R2R_val_seen.json`` (skips when absent)."""
    return _r2r_split(shared_data, "val_seen")
