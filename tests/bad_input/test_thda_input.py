"""THDA on bad input: unknown or clashing inserted categories, impossible layout settings, THDA
with inputs it cannot feed, stages that cannot be split, training data that does not exist and
insertions no episode can use each give one clear error naming the culprit; legitimate edge cases
give a correct result."""

from __future__ import annotations

import numpy as np
import pytest

from langnav.config import ConfigError, validate
from langnav.errors import InvalidArgumentError, LangnavError
from langnav.tasks.objectnav.search.task import ObjectNavTask, thda_stages
from langnav.tasks.objectnav.search.thda import INSERTED_CATEGORIES, THDAConfig, extended_priors, insert_layout
from langnav.tasks.stages import StageConfig
from langnav.world.houses.priors import load_priors
from langnav.world.houses.synth import SynthConfig, build_houses
from tests.helpers.tiny import OBJECTNAV, objectnav_config, sets

FAULT = "objectnav THDA"
THDA = ("thda.layouts_per_house=3", "thda.episodes=20")
THDA_STAGE = "train.stages=[{name: thda, loop: on_policy, data: thda, iterations: 0, env_steps: 64, ppo: {num_envs: 4, rollout_steps: 8}}]"


def _task(*extra: str) -> ObjectNavTask:
    return ObjectNavTask(objectnav_config(*THDA, *extra))


@pytest.mark.fault(FAULT, expect="error")
def test_unknown_inserted_category_lists_the_categories() -> None:
    with pytest.raises(ConfigError, match=r"unknown inserted category 'dragon' \(categories: treasure chest, trophy"):
        validate(THDAConfig(categories=["trophy", "dragon"]))


@pytest.mark.fault(FAULT, expect="error")
def test_no_category_to_insert() -> None:
    with pytest.raises(ConfigError, match="categories.*empty"):
        validate(THDAConfig(categories=[]))


@pytest.mark.fault(FAULT, expect="error")
def test_fewer_max_than_min_categories_names_the_key() -> None:
    with pytest.raises(ConfigError, match=r"max_categories.*>= min_categories \(4\)"):
        validate(THDAConfig(min_categories=4, max_categories=2))


@pytest.mark.fault(FAULT, expect="error")
def test_more_categories_per_layout_than_to_insert() -> None:
    with pytest.raises(ConfigError, match="min_categories.*more than the 2 categories"):
        validate(THDAConfig(categories=["trophy", "globe"], min_categories=3, max_categories=4))


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("key", "value"), [("layouts_per_house", 0), ("max_copies", 0), ("episodes", 0), ("offset_m", -0.5)])
def test_out_of_range_setting_names_the_key(key, value) -> None:
    with pytest.raises(ConfigError, match=key):
        validate(THDAConfig(**{key: value}))


@pytest.mark.fault(FAULT, expect="error")
def test_inserted_category_the_houses_already_have() -> None:
    with pytest.raises(InvalidArgumentError, match="'toilet' is already a category of the houses"):
        extended_priors(load_priors(), ["trophy", "toilet"])


@pytest.mark.fault(FAULT, expect="error")
def test_thda_with_full_inputs_is_refused_at_setup() -> None:
    with pytest.raises(LangnavError, match="needs task.inputs goalseg, not 'full'"):
        _task(THDA_STAGE, "task.inputs=full").setup(None)


@pytest.mark.fault(FAULT, expect="error")
def test_unknown_training_data_is_refused_at_setup() -> None:
    stage = THDA_STAGE.replace("data: thda", "data: augmented")
    with pytest.raises(LangnavError, match=r"train.stages\[0\] \(thda\): objectnav has no training data 'augmented'; available: train, thda"):
        _task(stage).setup(None)


@pytest.mark.fault(FAULT, expect="error")
def test_thda_flag_needs_an_on_policy_first_stage() -> None:
    with pytest.raises(LangnavError, match="on-policy stage sized in env_steps"):
        thda_stages([StageConfig(name="ppo", loop="on_policy", iterations=10)])
    with pytest.raises(LangnavError, match="on-policy stage sized in env_steps"):
        thda_stages([])


@pytest.mark.fault(FAULT, expect="error")
def test_thda_flag_beside_thda_stages() -> None:
    with pytest.raises(LangnavError, match="already trains on data 'thda'"):
        thda_stages([StageConfig(name="pre", loop="on_policy", iterations=0, env_steps=100, data="thda")])


@pytest.mark.fault(FAULT, expect="error")
def test_thda_flag_on_the_command_line_with_a_supervised_stage(tmp_path, capsys) -> None:
    from langnav.cli.main import main

    code = main(["train", "objectnav", "--thda", "--out", str(tmp_path / "run"), *sets(*OBJECTNAV, *THDA), "--set", "train.stages=[{name: sup, loop: supervised, iterations: 3}]"])
    assert code != 0
    assert "--thda splits the first stage" in capsys.readouterr().err
    assert not (tmp_path / "run" / "checkpoints").exists()


@pytest.mark.fault(FAULT, expect="error")
def test_insertions_no_start_can_use() -> None:
    """A distance range no inserted object's success viewpoints meet: a clear error, no empty data."""
    from langnav.tasks.objectnav.search.data import ObjectNavDataConfig
    from langnav.tasks.objectnav.search.thda import build_inserted

    synth = build_houses(SynthConfig(houses=3, seed=5))
    depth = {h.name: np.full((h.scan.num_viewpoints, 36), 3.0) for h in synth.houses}
    with pytest.raises(InvalidArgumentError, match="THDA: no inserted object"):
        build_inserted(synth.houses, synth.world, load_priors(), depth, vocabulary=list(INSERTED_CATEGORIES), data=ObjectNavDataConfig(min_distance_m=900, max_distance_m=1000),
                       thda=THDAConfig(layouts_per_house=2), detector=None)  # fmt: skip


@pytest.mark.fault(FAULT, expect="result")
def test_one_category_one_copy_layouts() -> None:
    house = build_houses(SynthConfig(houses=3, seed=5)).houses[0]
    cfg = THDAConfig(categories=["globe"], min_categories=1, max_categories=1, max_copies=1)
    for seed in range(5):
        objs = insert_layout(house, cfg, np.random.default_rng(seed))
        assert [o.category for o in objs] == ["globe"]


@pytest.mark.fault(FAULT, expect="result")
def test_more_copies_than_free_viewpoints_places_what_fits() -> None:
    house = build_houses(SynthConfig(houses=3, seed=5)).houses[0]
    free = int(np.sum(np.asarray(house.vp_kind) == "room"))
    names = list(INSERTED_CATEGORIES)
    cfg = THDAConfig(min_categories=len(names), max_categories=len(names), max_copies=20)
    objs = insert_layout(house, cfg, np.random.default_rng(0))
    assert 0 < len(objs) <= free
