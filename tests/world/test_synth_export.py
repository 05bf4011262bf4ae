"""The procedural benchmark: splits by house, export in the real formats, round trips, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from langnav.cli.main import main
from langnav.features import HDF5Features, ProceduralFeatures, TSVFeatures
from langnav.tasks.r2r.baselines import run_baseline
from langnav.tasks.kit.episodes import load_r2r
from langnav.tasks.kit.evaluate import evaluate_results
from langnav.world import load_world
from langnav.world.houses.synth import SPLITS, SynthConfig, build, export


@pytest.fixture(scope="module")
def small():
    return build(SynthConfig(houses=6, train_routes=40, val_routes=20))


@pytest.fixture(scope="module")
def exported(small, tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    export(small, out, features="both")
    return out


def test_splits_by_house(small):
    train, unseen, test = (set(small.split_houses[s]) for s in ("train", "val_unseen", "test"))
    assert train and unseen and test
    assert not train & unseen and not train & test and not unseen & test
    assert set(small.split_houses["val_seen"]) == train
    for split in SPLITS:
        assert {it["scan"] for it in small.items[split]} <= set(small.split_houses[split])
    train_pairs = {(it["scan"], it["path"][0], it["path"][-1]) for it in small.items["train"]}
    seen_pairs = {(it["scan"], it["path"][0], it["path"][-1]) for it in small.items["val_seen"]}
    assert not train_pairs & seen_pairs, "val_seen has new routes"


def test_same_seed_same_data():
    a = build(SynthConfig(houses=4, train_routes=10, val_routes=5, seed=3))
    b = build(SynthConfig(houses=4, train_routes=10, val_routes=5, seed=3))
    assert a.items == b.items


def test_export_round_trip(small, exported):
    world = load_world(exported / "connectivity", cache=False)
    assert world.scan_names == [h.name for h in small.houses]
    for house, scan in zip(small.houses, world.scans):
        np.testing.assert_array_equal(scan.viewpoints, house.scan.viewpoints)
        np.testing.assert_array_equal(scan.positions, house.scan.positions)
        np.testing.assert_array_equal(scan.edges, house.scan.edges)
        np.testing.assert_allclose(scan.distances, house.scan.distances)
    for split in SPLITS:
        data = load_r2r(exported / f"R2R_{split}.json", world)
        assert len(data) == 3 * len(small.items[split])
    table = ProceduralFeatures(small.houses).table(small.world)
    np.testing.assert_array_equal(TSVFeatures(exported / "features.tsv").table(world), table)
    np.testing.assert_array_equal(HDF5Features(exported / "features.h5").table(world), table)
    ann = json.loads((exported / "annotations" / f"{small.houses[0].name}.json").read_text())
    assert len(ann["viewpoints"]) == small.houses[0].scan.num_viewpoints
    assert {"room_type", "image_id"} <= set(ann["viewpoints"][0])
    assert ann["objects"] and {"category", "colour", "position"} <= set(ann["objects"][0])


def test_oracle_and_random_on_every_split(small):
    world = small.world
    from langnav.tasks.kit.episodes import episodes_from_items

    for split in SPLITS:
        eps = episodes_from_items(small.items[split])
        for agent, check in (("shortest", lambda m: m["SR"] == 1.0), ("random", lambda m: m["SR"] <= 0.2)):
            res = run_baseline(agent, world, eps, seed=0)
            metrics = evaluate_results(world, eps, res, success_radius=3.0).summary
            assert check(metrics), (split, agent, metrics["SR"])


def test_route_and_instruction_statistics(small):
    from langnav.text import tokenize

    world = small.world
    lengths, steps = [], []
    for it in small.items["train"]:
        g = np.array([world.global_index(it["scan"], v) for v in it["path"]])
        lengths.append(world.distance(g[:-1], g[1:]).sum())
        steps.append(len(g) - 1)
    words = [len(tokenize(s)) for it in small.items["train"] for s in it["instructions"]]
    assert 7.0 < np.mean(lengths) < 13.0
    assert 3 <= min(steps) and max(steps) <= 6
    assert 20 < np.mean(words) < 40


def test_cli_synth_stats_eval(tmp_path, capsys):
    out = tmp_path / "synth"
    assert main(["data", "synth", "--houses", "4", "--seed", "1", "--out", str(out), "--train-routes", "20", "--val-routes", "10"]) == 0
    assert (out / "connectivity" / "scans.txt").exists() and (out / "features.tsv").exists()
    assert main(["data", "stats", str(out), "--json", str(tmp_path / "stats.json")]) == 0
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["world"]["houses"] == 4 and stats["train"]["paths"] == 20
    text = capsys.readouterr().out
    assert "instruction_words_mean" in text and "vocabulary" in text
    metrics = tmp_path / "m.json"
    assert main(["eval", "r2r", "--agent", "shortest", "--data", str(out / "R2R_val_unseen.json"), "--connectivity", str(out / "connectivity"), "--metrics", str(metrics)]) == 0
    assert json.loads(metrics.read_text())["SR"] == 1.0


def test_stats_on_real_r2r(connectivity_dir, capsys):
    assert main(["data", "stats", str(connectivity_dir.parent)]) == 0
    text = capsys.readouterr().out
    assert "R2R_train.json" in text and "10567" in text


def test_stats_probes_build_the_set_again_from_its_config(tmp_path, capsys):
    """``langnav data stats --probes`` measures the world probes of any exported procedural set."""
    out = tmp_path / "homes"
    assert main(["data", "synth", "--houses", "12", "--seed", "1", "--priors", "homes", "--out", str(out), "--train-routes", "20", "--val-routes", "10"]) == 0
    assert main(["data", "stats", str(out), "--probes", "--json", str(tmp_path / "stats.json")]) == 0
    probes = json.loads((tmp_path / "stats.json").read_text())["probes"]
    assert set(probes) == {"relation_pairs", "relation_transfer", "appearance_shift", "identity_full", "identity_goalseg"}
    assert probes["identity_full"] > 0.8 and probes["identity_goalseg"] < 0.5
    assert "world probes" in capsys.readouterr().out
    (out / "synth_config.json").unlink()
    assert main(["data", "stats", str(out), "--probes"]) == 2
    assert "synth_config.json" in capsys.readouterr().err
