"""scripts/probe_houses.py: the world probes of two prior tables, written as a table and JSON."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("probe_houses", REPO / "scripts" / "probe_houses.py")
probe_houses = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = probe_houses
_SPEC.loader.exec_module(probe_houses)


def test_the_probes_of_two_tables(tmp_path: Path, capsys) -> None:
    homes = str(REPO / "langnav" / "world" / "houses" / "priors_homes.yaml")
    assert probe_houses.main(["--tables", f"shipped,{homes}", "--seeds", "0", "--houses", "12", "--out-dir", str(tmp_path)]) == 0
    body = json.loads((tmp_path / "world_probes.json").read_text())
    assert set(body["summary"]) == {"shipped", "homes"}
    for name in ("shipped", "homes"):
        assert {k for k, *_ in probe_houses.PROBES} == set(body["summary"][name])
    assert body["summary"]["homes"]["identity_full"]["mean"] > body["summary"]["shipped"]["identity_full"]["mean"]
    table = (tmp_path / "world_probes.md").read_text()
    assert "| house identity, full features | ≥ 0.90 |" in table and ("passes" in table or "fails" in table)
