"""The ``find`` task's episodes: requests for instances of the split's houses, success where the
target itself is seen within the success distance, starts in the asked distance range, the same
episodes from the same seed, and a category the houses lack refused."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.errors import DataError
from langnav.tasks.find.data import FindDataConfig, build_find_episodes, instance_viewpoints
from langnav.world.houses.synth import SynthConfig, build_houses


@pytest.fixture(scope="module")
def synth():
    return build_houses(SynthConfig(houses=6, seed=2, priors="homes"))


def test_episodes_ask_for_an_instance_seen_from_their_success_viewpoints(synth) -> None:
    cfg = FindDataConfig(train_episodes=40, val_episodes=12)
    eps = build_find_episodes(synth, cfg)
    assert [len(eps[s]) for s in ("train", "val_seen", "val_unseen", "test")] == [40, 12, 12, 12]
    assert {e.scan for e in eps["val_unseen"]} <= set(synth.split_houses["val_unseen"])
    assert {e.scan for e in eps["train"]} <= set(synth.split_houses["train"])
    for e in eps["train"] + eps["test"]:
        house = synth.house(e.scan)
        seen = instance_viewpoints(house, cfg.success_distance_m)[e.request.target]
        assert e.success == tuple(seen.tolist()) and e.request.category in cfg.categories
        d = house.scan.distances[e.start, list(e.success)].min()
        assert cfg.min_distance_m <= d <= cfg.max_distance_m and d == pytest.approx(e.start_dts_m)
    again = build_find_episodes(synth, cfg)
    assert [(e.start, e.text) for e in again["test"]] == [(e.start, e.text) for e in eps["test"]]


def test_distractors_only_asks_for_categories_with_several_instances(synth) -> None:
    eps = build_find_episodes(synth, FindDataConfig(train_episodes=30, val_episodes=10, distractors_only=True))
    for e in eps["train"]:
        house = synth.house(e.scan)
        assert sum(o.category == e.request.category for o in house.objects) > 1
    share = np.mean([e.request.ambiguous for s in eps.values() for e in s])
    assert 0 <= share < 1


def test_a_category_the_houses_lack_is_refused(synth) -> None:
    with pytest.raises(DataError, match=r"data.categories: categories \['unicorn'\] are not in the houses' prior table"):
        build_find_episodes(synth, FindDataConfig(categories=["cup", "unicorn"]))
