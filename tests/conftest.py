"""Shared fixtures: an isolated graph cache for the whole session, the real-data locations and a hand-made hall.

The tiny configuration of each task is in :mod:`tests.helpers.tiny` (test modules need it at import
time: in parametrize lists, CLI argument lists and module-scoped runs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.helpers.paths import REPO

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
def real_views(shared_data: Path) -> Path:
    """``../shared/data/matterport_views``: the 36 real views of one viewpoint (skips when absent)."""
    path = shared_data / "matterport_views"
    if not path.is_dir():
        pytest.skip(f"real views not found at {path}")
    return path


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


@pytest.fixture(scope="module")
def hall():
    """0 at the origin; 1 two metres east, 2 and 3 six and nine metres east (behind 1), 4 six
    metres north (not behind 1), 5 three metres east and 2 m north (not behind 1:
    2 + sqrt(5) > sqrt(13) + SLACK_M), 6 eight metres east but not visible from 0.
    Navigable: 0-1, 0-4, 1-2, 2-3, 1-5, 3-6. 0 sees 1, 2, 3, 4, 5; 1 sees everything."""
    from langnav.world import Scan, World

    pos = np.array([[0, 0, 0], [2, 0, 0], [6, 0, 0], [9, 0, 0], [0, 6, 0], [3, 2, 0], [8, 0, 0]], dtype=np.float64)
    edges = np.array([(0, 1), (0, 4), (1, 2), (2, 3), (1, 5), (3, 6)], dtype=np.int32)
    visible = [(0, j) for j in (1, 2, 3, 4, 5)] + [(1, j) for j in (0, 2, 3, 4, 5, 6)]
    scan = Scan("hall", np.array([f"h{i}" for i in range(7)]), pos, np.full(7, 1.5), edges, np.array(visible, dtype=np.int32))
    return World([scan])
