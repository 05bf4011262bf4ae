"""House names are unique per (seed, index), and the names of ordinary seeds did not change."""

from __future__ import annotations

import itertools

import pytest

from langnav.errors import LangnavError
from langnav.world.houses.synth import house_name

SEEDS = [0, 1, 9, 10, 99, 999, 9999, 10000, 10001, 19999, 20000, 99999, 100000, 123456789, 10**12]
INDICES = [0, 1, 9, 10, 99999, 100000, 100001, 123456, 999999, 1000000, 10**9]


@pytest.mark.fault("house names", expect="result")
def test_names_unique_over_many_pairs() -> None:
    pairs = list(itertools.product(SEEDS, INDICES)) + [(s, k) for s in range(0, 30000, 37) for k in range(0, 1200, 7)]
    names = {}
    for seed, k in pairs:
        name = house_name(seed, k)
        assert names.setdefault(name, (seed, k)) == (seed, k), f"{name} is the name of both {names[name]} and {(seed, k)}"
    assert len(names) == len(set(pairs))


@pytest.mark.fault("house names", expect="result")
@pytest.mark.parametrize("seed, k, name", [(0, 0, "p0000h00000"), (3, 17, "p0003h00017"), (9999, 99999, "p9999h99999"), (10000, 0, "p10000h00000"), (0, 100000, "p0000h100000")])
def test_names_stable_below_the_old_limits(seed: int, k: int, name: str) -> None:
    """Seeds below 10000 and indices below 100000 keep their 11-character names; beyond, the digits are kept whole."""
    assert house_name(seed, k) == name


@pytest.mark.fault("house names")
@pytest.mark.parametrize("seed, k", [(-1, 0), (0, -1), (1.5, 0), ("3", 0), (True, 0)], ids=["negative seed", "negative index", "fractional seed", "string seed", "bool seed"])
def test_bad_seed_or_index(seed, k) -> None:
    with pytest.raises(LangnavError, match="whole numbers >= 0"):
        house_name(seed, k)


@pytest.mark.fault("house names", expect="result")
def test_datasets_of_colliding_seeds_have_distinct_scans() -> None:
    """Seeds 0 and 10000 used to give identically named houses: merging their data mixed them up."""
    from langnav.world.houses.synth import SynthConfig, build

    a = build(SynthConfig(houses=3, seed=0, train_routes=3, val_routes=1, instructions_per_route=1))
    b = build(SynthConfig(houses=3, seed=10000, train_routes=3, val_routes=1, instructions_per_route=1))
    assert not {h.name for h in a.houses} & {h.name for h in b.houses}
    from langnav.world import World

    World([h.scan for h in a.houses + b.houses])  # no "duplicate scan names"
