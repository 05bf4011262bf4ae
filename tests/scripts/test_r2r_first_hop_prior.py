"""Language-free guesses of an R2R route's first hop (scripts/r2r_first_hop_prior.py)."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from langnav.world.connectivity import write_connectivity
from langnav.world.generated import random_world
from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("r2r_first_hop_prior", REPO / "scripts" / "r2r_first_hop_prior.py")
fh = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(fh)


def test_ties_share_the_credit():
    score = np.array([[1.0, 1.0, 0.0], [2.0, 1.0, -np.inf], [0.0, 0.0, 0.0]])
    assert fh.argmax_credit(score, np.array([0, 1, 2])) == pytest.approx([0.5, 0.0, 1 / 3])


def test_scores_of_a_hall(hall):
    scores = fh.first_hop_scores(hall, np.array([0]))
    slots = {int(v): k for k, v in enumerate(hall.neighbours[0]) if v >= 0}
    assert set(slots) == {1, 4}
    g, s = scores["graph_beyond"][0], scores["seen_beyond"][0]
    # the graph: 2, 3, 5 and 6 lie beyond 1, nothing beyond the dead end 4
    assert np.exp(g[slots[1]]) - 1 == pytest.approx(4) and g[slots[4]] == 0
    # what 0 sees: 2 and 3 behind 1 (5 lies off the ray, 6 is hidden)
    assert np.exp(s[slots[1]]) - 1 == pytest.approx(2) and s[slots[4]] == 0
    assert np.all(np.isneginf(g[hall.nbr_mask[0] == 0]))


def test_the_script_reports_every_score(tmp_path):
    w = random_world(3, seed=2, cells=40)
    write_connectivity(w.scans, tmp_path / "conn")
    rng = np.random.default_rng(0)
    items = []
    for k, scan in enumerate(w.scans):
        for i in range(5):
            a = int(rng.integers(scan.num_viewpoints))
            nb = [int(e[1]) if e[0] == a else int(e[0]) for e in scan.edges if a in e]
            if nb:
                items.append({"scan": scan.name, "path_id": 100 * k + i, "path": [scan.viewpoints[a], scan.viewpoints[nb[0]]], "heading": 0.0, "distance": 1.0, "instructions": ["go"]})
    (tmp_path / "r2r.json").write_text(json.dumps(items))
    out = tmp_path / "prior.json"
    assert fh.main(["--connectivity", str(tmp_path / "conn"), "--data", str(tmp_path / "r2r.json"), "--all-buildings", "--json", str(out)]) == 0
    got = json.loads(out.read_text())
    assert got["paths"] == len(items)
    for k in fh.SCORES:
        assert 0 <= got[k]["ci"][0] <= got[k]["accuracy"] <= got[k]["ci"][1] <= 100
