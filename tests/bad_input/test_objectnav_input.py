"""ObjectNav data and detector on bad input: unknown categories, empty distance ranges, requests the
houses cannot meet, malformed confusable pairs and out-of-range rates each give one clear error
naming the culprit; legitimate edge cases give a correct result."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from langnav.config import ConfigError, validate
from langnav.errors import DataError, InvalidArgumentError, LangnavError
from langnav.features.procedural import ProceduralFeatures
from langnav.tasks.objectnav.search.data import SPLITS, ObjectNavDataConfig, build_episodes
from langnav.tasks.objectnav.search.detector import DetectorConfig, confusion_partners, noisy_detections, true_detections
from langnav.tasks.objectnav.search.metrics import episode_metrics
from langnav.world.houses.priors import load_priors
from langnav.world.houses.synth import SynthConfig, build_houses
from langnav.world.routes import shortest_path
from tests.helpers.tiny import OBJECTNAV, sets

EPISODES = "objectnav episodes"
DETECTOR = "objectnav detector"
SMALL = ObjectNavDataConfig(train_houses=2, train_episodes=20, val_episodes=6, seed=1)


@pytest.fixture(scope="module")
def synth():
    return build_houses(SynthConfig(houses=4, seed=5))


@pytest.fixture(scope="module")
def categories():
    return list(load_priors().categories)


@pytest.fixture(scope="module")
def truth(synth):
    house = synth.houses[0]
    return house, true_detections(ProceduralFeatures([house]).raw(house.name))


def one_line(err: pytest.ExceptionInfo, *culprits: str) -> str:
    text = str(err.value)
    assert "\n" not in text, text
    for c in culprits:
        assert c in text, f"{c!r} not in {text!r}"
    return text


# ----- episodes ------------------------------------------------------------------------------------
@pytest.mark.fault(EPISODES, expect="error")
def test_unknown_category_lists_the_categories(synth, categories) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, categories=["sofa", "Toilet"]))
    text = one_line(err, "'Toilet'", "categories:")
    assert all(c in text for c in categories)


@pytest.mark.fault(EPISODES, expect="error")
def test_empty_category_name(synth) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, categories=[""]))
    one_line(err, "unknown category ''", "toilet")


@pytest.mark.fault(EPISODES, expect="error")
def test_max_distance_below_min_distance_names_the_key() -> None:
    with pytest.raises(ConfigError) as err:
        validate(dataclasses.replace(SMALL, min_distance_m=5.0, max_distance_m=2.0))
    one_line(err, "'max_distance_m'", "min_distance_m (5)", "2.0")


@pytest.mark.fault(EPISODES, expect="error")
def test_build_episodes_validates_the_config(synth) -> None:
    with pytest.raises(ConfigError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, min_distance_m=5.0, max_distance_m=2.0))
    one_line(err, "'max_distance_m'")
    with pytest.raises(ConfigError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, success_distance_m=0.0))
    one_line(err, "'success_distance_m'", "> 0")
    with pytest.raises(ConfigError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, min_distance_m=-1.0))
    one_line(err, "'min_distance_m'")


@pytest.mark.fault(EPISODES, expect="error")
def test_too_many_train_episodes_for_the_houses(synth) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, train_houses=1, train_episodes=1_000_000))
    name = synth.split_houses["train"][0]
    one_line(err, "objectnav train", name, "unused (start, category) pairs", "fewer episodes or more houses")


@pytest.mark.fault(EPISODES, expect="error")
def test_too_many_val_episodes_for_the_unseen_house(synth) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, val_episodes=100_000))
    # val_seen shares the training houses and is drawn first
    one_line(err, "objectnav val_seen", "episodes asked of it")


@pytest.mark.fault(EPISODES, expect="error")
def test_category_missing_from_a_house(synth, categories) -> None:
    """A real category that some split house lacks: the error names that house."""
    present = [{o.category for o in h.objects} for h in synth.houses]
    absent = next(c for c in categories if any(c not in p for p in present))
    first = next(h.name for h, p in zip(synth.houses, present) if absent not in p)
    with pytest.raises(DataError) as err:
        build_episodes(synth, dataclasses.replace(SMALL, categories=[absent]))
    one_line(err, first, "no ObjectNav episode")


@pytest.mark.fault(EPISODES, expect="result")
def test_more_train_houses_than_exist_uses_all_of_them(synth) -> None:
    data = build_episodes(synth, dataclasses.replace(SMALL, train_houses=50))
    assert data.split_houses["train"] == synth.split_houses["train"]
    assert {e.scan for e in data.episodes["train"]} == set(synth.split_houses["train"])


@pytest.mark.fault(EPISODES, expect="result")
def test_zero_min_distance_allows_starts_at_the_goal(synth) -> None:
    data = build_episodes(synth, dataclasses.replace(SMALL, min_distance_m=0.0, max_distance_m=0.5, categories=["chair", "sink"]))
    eps = [e for s in SPLITS for e in data.episodes[s]]
    assert all(e.start_dts_m <= 0.5 for e in eps)
    at_goal = [e for e in eps if e.start_dts_m == 0.0]
    assert at_goal
    per = episode_metrics(data, at_goal, [np.array([e.start]) for e in at_goal], np.ones(len(at_goal), dtype=bool))
    np.testing.assert_array_equal(per["SR"], 1.0)
    np.testing.assert_array_equal(per["SPL"], 1.0)
    np.testing.assert_array_equal(per["SoftSPL"], 1.0)
    per = episode_metrics(data, at_goal, [np.array([e.start]) for e in at_goal], np.zeros(len(at_goal), dtype=bool))
    np.testing.assert_array_equal(per["SR"], 0.0)
    np.testing.assert_array_equal(per["SoftSPL"], 0.0)


@pytest.mark.fault(EPISODES, expect="result")
def test_repeated_category_is_rejected_or_merged(synth) -> None:
    try:
        data = build_episodes(synth, dataclasses.replace(SMALL, categories=["chair", "sink", "chair"]))
    except LangnavError as err:  # a clear error is a fine answer too
        assert "chair" in str(err) and "\n" not in str(err)
        return
    table = data.success_table()
    cols = [k for k, c in enumerate(data.categories) if c == "chair"]
    assert len(cols) == 1 or all(np.array_equal(table[:, cols[0]], table[:, k]) for k in cols)
    # the episodes and their metrics stay right either way
    eps = data.episodes["test"]
    world = data.world
    trajs = []
    for e in eps:
        s = world.scan_index(e.scan)
        targets = data.success[(s, data.categories.index(e.category))]
        trajs.append(shortest_path(world, e.start, int(targets[np.argmin(world.distance(np.full(len(targets), e.start), targets))])))
    assert episode_metrics(data, eps, trajs, np.ones(len(eps), dtype=bool))["SR"].all()


# ----- detector ------------------------------------------------------------------------------------
@pytest.mark.fault(DETECTOR, expect="error")
@pytest.mark.parametrize("pair", ["sofa/unicorn", "unicorn/sofa", "sofa/"])
def test_confusable_pair_with_an_unknown_category(categories, pair) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        confusion_partners(["cup/bowl", pair], categories)
    bad = pair.split("/")[1] if pair.startswith("sofa") else "unicorn"
    text = one_line(err, repr(pair), f"unknown category {bad!r}", "categories:")
    assert all(c in text for c in categories)


@pytest.mark.fault(DETECTOR, expect="error")
@pytest.mark.parametrize("pair", ["sofa-couch", "sofa/couch/bed", "", "sofa couch"])
def test_confusable_pair_in_a_bad_format(categories, pair) -> None:
    with pytest.raises(InvalidArgumentError) as err:
        confusion_partners([pair], categories)
    one_line(err, repr(pair), "'a/b'")


@pytest.mark.fault(DETECTOR, expect="error")
def test_noisy_detections_checks_the_confusable_pairs(truth) -> None:
    house, t = truth
    with pytest.raises(InvalidArgumentError) as err:
        noisy_detections(house, t, DetectorConfig(confusable=["sofa/couch", "cup-bowl"]))
    one_line(err, "'cup-bowl'")


@pytest.mark.fault(DETECTOR, expect="error")
@pytest.mark.parametrize(("key", "value"), [("miss_rate", 1.5), ("false_positive_rate", -0.1), ("confusion_share", 2.0), ("miss_rate", float("nan"))])
def test_rate_outside_zero_one_names_the_key(key, value) -> None:
    with pytest.raises(ConfigError) as err:
        validate(DetectorConfig(**{key: value}))
    one_line(err, repr(key), "[0, 1]")


@pytest.mark.fault(DETECTOR, expect="result")
def test_no_confusable_pairs_gives_random_false_positives(truth) -> None:
    house, t = truth
    out = noisy_detections(house, t, DetectorConfig(confusable=[], miss_rate=0.0, false_positive_rate=1.0))
    visible = t > 0
    false = (out > 0) & ~visible
    assert false.sum(-1).min() == 1 and false.sum(-1).max() == 1  # exactly one per view
    np.testing.assert_array_equal((out > 0) & visible, visible)


@pytest.mark.fault("damaged checkpoint", expect="error")
def test_checkpoint_of_another_input_layout_is_one_clear_error(tmp_path, capsys) -> None:
    """An object-search checkpoint whose weights no longer fit the inputs (an older version's)."""
    import torch

    from langnav.checkpoints import read_checkpoint, save_checkpoint
    from langnav.cli.main import main

    run = tmp_path / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 1, ppo: {num_envs: 4, rollout_steps: 8}}]"
    assert main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV, "train.eval_every=1000", stage)]) == 0
    path = run / "checkpoints" / "best.pt"
    ckpt = read_checkpoint(path)
    w = ckpt["model"]["goal.0.weight"]
    ckpt["model"]["goal.0.weight"] = torch.zeros(w.shape[0], w.shape[1] - 12)  # the goal vector before THDA's vocabulary
    old = tmp_path / "old.pt"
    save_checkpoint(old, ckpt)
    capsys.readouterr()
    assert main(["eval", "objectnav", "--checkpoint", str(old), "--split", "val_unseen"]) != 0
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert str(old) in err and "do not fit the objectnav model" in err and "size mismatch" in err and "retrain it" in err
