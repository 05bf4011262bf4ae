"""ObjectNav data: success viewpoints checked against the visible boxes, episodes that obey every
rule of the module docstring, the metrics against hand-made trajectories, and the simulated
detector's ground truth, noise rates and determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from langnav.errors import InvalidArgumentError
from langnav.features.procedural import ProceduralFeatures
from langnav.tasks.objectnav.search.data import (
    SPLITS,
    ObjectNavDataConfig,
    build_episodes,
    success_viewpoints,
)
from langnav.tasks.objectnav.search.detector import (
    DEFAULT_CONFUSABLE,
    DetectorConfig,
    confusion_partners,
    noisy_detections,
    true_detections,
)
from langnav.tasks.objectnav.search.metrics import episode_metrics, objectnav_metrics
from langnav.world.houses.perception import IMAGE_H, IMAGE_W, NUM_VIEWS, view_boxes
from langnav.world.houses.priors import load_priors
from langnav.world.houses.synth import SynthConfig, build_houses
from langnav.world.routes import shortest_path

CONFIG = ObjectNavDataConfig(train_houses=2, train_episodes=60, val_episodes=20, seed=4)


@pytest.fixture(scope="module")
def synth():
    return build_houses(SynthConfig(houses=6, seed=3))


@pytest.fixture(scope="module")
def data(synth):
    return build_episodes(synth, dataclasses.replace(CONFIG))


@pytest.fixture(scope="module")
def priors():
    return load_priors(SynthConfig().priors)


@pytest.fixture(scope="module")
def store(synth):
    return ProceduralFeatures(synth.houses)


def all_episodes(data):
    return [e for split in SPLITS for e in data.episodes[split]]


def seen_within(house, distance_m: float) -> dict[str, set[int]]:
    """Category -> local viewpoints that see an instance within distance_m, one view at a time."""
    boxes = view_boxes(house)
    out: dict[str, set[int]] = {}
    for v in range(house.scan.num_viewpoints):
        for view in range(NUM_VIEWS):
            objs, _, dist = boxes.view(v, view)
            for o, d in zip(objs.tolist(), dist.tolist()):
                if d <= distance_m:
                    out.setdefault(house.objects[o].category, set()).add(v)
    return out


def nearest_success(data, episode):
    """(global viewpoint, geodesic distance) of the success viewpoint nearest the start."""
    world = data.world
    s = world.scan_index(episode.scan)
    targets = data.success[(s, data.categories.index(episode.category))]
    d = world.distance(np.full(len(targets), episode.start), targets)
    k = int(np.argmin(d))
    return int(targets[k]), float(d[k])


def path_length(world, traj) -> float:
    traj = np.asarray(traj)
    return float(world.distance(traj[:-1], traj[1:]).sum()) if len(traj) > 1 else 0.0


# ----- success viewpoints --------------------------------------------------------------------------
@pytest.mark.parametrize("house_index", [0, 4])
def test_success_viewpoints_are_exactly_those_that_see_an_instance(synth, house_index):
    house = synth.houses[house_index]
    for distance in (1.0, 2.0):
        listed = success_viewpoints(house, distance)
        expected = seen_within(house, distance)
        assert set(listed) == {o.category for o in house.objects}  # every category present, nothing else
        for cat, vps in listed.items():
            assert np.all(np.diff(vps) > 0), f"{cat}: viewpoints not sorted/unique"
            assert set(vps.tolist()) == expected.get(cat, set()), cat
        assert any(len(v) for v in listed.values())


def test_success_viewpoints_distance_check_is_real(synth):
    """Each listed viewpoint has an entry of the category at <= distance; independent check on the raw arrays."""
    house = synth.houses[1]
    boxes = view_boxes(house)
    owners = boxes.owners()
    cats = np.array([o.category for o in house.objects])
    for cat, vps in success_viewpoints(house, 1.5).items():
        for v in vps.tolist():
            mine = (owners // NUM_VIEWS == v) & (cats[boxes.objects] == cat)
            assert mine.any() and boxes.distance[mine].min() <= 1.5


def test_larger_success_distance_gives_a_superset(synth):
    house = synth.houses[2]
    small, large = success_viewpoints(house, 1.0), success_viewpoints(house, 2.5)
    assert set(small) == set(large)
    grew = False
    for cat in small:
        assert set(small[cat].tolist()) <= set(large[cat].tolist()), cat
        grew |= len(large[cat]) > len(small[cat])
    assert grew, "2.5 m sees no more than 1 m: the distance is ignored"


def test_success_table_matches_success_viewpoints(synth, data):
    table = data.success_table()
    world = data.world
    assert table.shape == (world.num_viewpoints, len(data.categories))
    checked = 0
    for (s, c), vps in data.success.items():
        house = synth.house(world.scan_names[s])
        lo = int(world.offsets[s])
        local = success_viewpoints(house, CONFIG.success_distance_m)[data.categories[c]]
        np.testing.assert_array_equal(vps, local + lo)
        rows = slice(lo, lo + house.scan.num_viewpoints)
        np.testing.assert_array_equal(np.flatnonzero(table[rows, c]), local)
        checked += 1
    assert checked > 50


def test_skipped_counts_the_present_categories_without_episode(synth, data):
    """skipped + kept (house, category) pairs = every category present in a used house."""
    present = 0
    for name in dict.fromkeys(n for split in SPLITS for n in data.split_houses[split]):
        present += len({o.category for o in synth.house(name).objects})
    assert data.skipped + len(data.success) == present
    # a tight distance window skips more pairs, and they are counted
    narrow = build_episodes(synth, dataclasses.replace(CONFIG, min_distance_m=1.0, max_distance_m=2.5, train_episodes=10, val_episodes=2))
    assert narrow.skipped > data.skipped
    assert narrow.skipped + len(narrow.success) == present


# ----- episodes ------------------------------------------------------------------------------------
def test_episode_counts_per_split(data):
    assert {s: len(data.episodes[s]) for s in SPLITS} == {"train": 60, "val_seen": 20, "val_unseen": 20, "test": 20}
    ids = [e.episode_id for e in all_episodes(data)]
    assert len(set(ids)) == len(ids)
    for split in SPLITS:
        assert all(e.split == split for e in data.episodes[split])


def test_episodes_are_in_their_split_houses(synth, data):
    train_houses = synth.split_houses["train"][: CONFIG.train_houses]
    assert len(synth.split_houses["train"]) > CONFIG.train_houses  # the cut is visible
    assert data.split_houses["train"] == data.split_houses["val_seen"] == train_houses
    assert data.split_houses["val_unseen"] == synth.split_houses["val_unseen"]
    assert data.split_houses["test"] == synth.split_houses["test"]
    for split in SPLITS:
        scans = [e.scan for e in data.episodes[split]]
        assert set(scans) == set(data.split_houses[split]), split  # every house used, no other
        # spread evenly: counts differ by at most one
        counts = [scans.count(h) for h in data.split_houses[split]]
        assert max(counts) - min(counts) <= 1
    world = data.world
    for e in all_episodes(data):
        assert world.scan_name_of(e.start) == e.scan


def test_no_start_category_pair_repeats_across_splits(synth, data):
    keys = [(e.scan, e.start, e.category) for e in all_episodes(data)]
    assert len(set(keys)) == len(keys)
    # scarce pairs: one category, one training house whose pairs train and val_seen use up entirely
    name = synth.split_houses["train"][0]
    n = qualifying_pairs(synth, data, name, categories={"chair"})
    assert n > 20
    tight = build_episodes(synth, dataclasses.replace(CONFIG, categories=["chair"], train_houses=1, train_episodes=n - 10, val_episodes=10))
    keys = [(e.scan, e.start, e.category) for e in all_episodes(tight)]
    assert len(set(keys)) == len(keys)
    mine = {k for k in keys if k[0] == name}
    assert len(mine) == n  # every pair of the house used exactly once


def test_start_dts_is_the_geodesic_distance_to_the_nearest_success_viewpoint(synth, data):
    world = data.world
    for e in all_episodes(data):
        house = synth.house(e.scan)
        s = world.scan_index(e.scan)
        lo = int(world.offsets[s])
        # independent: the success viewpoints from the boxes, the distances from the world
        targets = np.array(sorted(seen_within(house, CONFIG.success_distance_m)[e.category])) + lo
        d = world.distance(np.full(len(targets), e.start), targets)
        assert e.start_dts_m == pytest.approx(float(d.min()), abs=1e-5)
        assert CONFIG.min_distance_m <= e.start_dts_m <= CONFIG.max_distance_m
        assert e.category in {o.category for o in house.objects}
        assert 0.0 <= e.heading < 2 * math.pi


def test_episodes_draw_from_every_qualifying_pair(synth, data):
    """Starts are not all at one distance or one category: the sample covers the range."""
    eps = data.episodes["train"]
    assert len({e.category for e in eps}) >= 15
    d = np.array([e.start_dts_m for e in eps])
    assert d.max() - d.min() > 3.0
    headings = np.array([e.heading for e in eps])
    assert headings.std() > 1.0


def test_same_config_same_episodes_other_seed_other_episodes(synth, data):
    again = build_episodes(synth, dataclasses.replace(CONFIG))
    assert again.episodes == data.episodes
    other = build_episodes(synth, dataclasses.replace(CONFIG, seed=CONFIG.seed + 1))
    assert other.episodes["train"] != data.episodes["train"]


def test_categories_restrict_the_goals(synth):
    cats = ["bed", "toilet", "sink", "chair"]
    present = {c for h in synth.houses for o in h.objects for c in [o.category]}
    assert set(cats) <= present
    data = build_episodes(synth, dataclasses.replace(CONFIG, categories=cats, train_episodes=30, val_episodes=8))
    assert data.categories == tuple(cats)
    got = {e.category for e in all_episodes(data)}
    assert got <= set(cats) and len(got) >= 2
    assert data.success_table().shape[1] == len(cats)
    assert {c for _, c in data.success} <= set(range(len(cats)))


def test_unknown_category_is_an_error_listing_the_categories(synth, priors):
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, dataclasses.replace(CONFIG, categories=["toilet", "unicorn"]))
    text = str(err.value)
    assert "'unicorn'" in text
    for c in ("toilet", "sofa", "refrigerator", "stool"):
        assert c in text
    assert text.count(",") >= len(priors.categories) - 1


def qualifying_pairs(synth, data, name: str, categories=None) -> int:
    """(start, category) pairs of a house with a start distance in range (computed independently)."""
    world = data.world
    s = world.scan_index(name)
    lo = int(world.offsets[s])
    house = synth.house(name)
    n = 0
    for cat, vps in seen_within(house, CONFIG.success_distance_m).items():
        if categories is not None and cat not in categories:
            continue
        targets = np.array(sorted(vps)) + lo
        starts = np.arange(house.scan.num_viewpoints) + lo
        d = world.distance(np.repeat(starts, len(targets)), np.tile(targets, len(starts))).reshape(len(starts), -1).min(1)
        n += int(((d >= CONFIG.min_distance_m) & (d <= CONFIG.max_distance_m)).sum())
    return n


def test_too_many_episodes_for_a_house_is_a_clear_error(synth, data):
    name = synth.split_houses["train"][0]
    n = qualifying_pairs(synth, data, name)
    assert 100 < n < 100_000
    one = dataclasses.replace(CONFIG, train_houses=1, val_episodes=1)
    # exactly every pair of the house fits in train ...
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, dataclasses.replace(one, train_episodes=n))
    text = str(err.value)
    assert "val_seen" in text and name in text and "has 0 unused" in text
    # ... one more does not
    with pytest.raises(InvalidArgumentError) as err:
        build_episodes(synth, dataclasses.replace(one, train_episodes=n + 1))
    text = str(err.value)
    assert "objectnav train" in text and name in text and f"has {n} unused" in text and f"{n + 1} episodes" in text
    # and n - 1 in train leaves one for val_seen
    ok = build_episodes(synth, dataclasses.replace(one, train_episodes=n - 1))
    assert len(ok.episodes["train"]) == n - 1 and len(ok.episodes["val_seen"]) == 1


# ----- metrics -------------------------------------------------------------------------------------
def test_oracle_scores_one_one_one_zero(data):
    eps = data.episodes["val_unseen"] + data.episodes["test"]
    trajs = [shortest_path(data.world, e.start, nearest_success(data, e)[0]) for e in eps]
    m = objectnav_metrics(data, eps, trajs, np.ones(len(eps), dtype=bool))
    assert m["n"] == len(eps)
    assert m["SR"] == 1.0
    assert m["SPL"] == pytest.approx(1.0, abs=1e-5)
    assert m["SoftSPL"] == pytest.approx(1.0, abs=1e-5)
    assert m["DTS"] == 0.0


def test_stopping_at_the_start_fails_at_start_distance(data):
    eps = data.episodes["val_seen"]
    per = episode_metrics(data, eps, [np.array([e.start]) for e in eps], np.ones(len(eps), dtype=bool))
    np.testing.assert_array_equal(per["SR"], 0.0)
    np.testing.assert_array_equal(per["SPL"], 0.0)
    np.testing.assert_array_equal(per["SoftSPL"], 0.0)
    np.testing.assert_allclose(per["DTS"], [e.start_dts_m for e in eps], atol=1e-5)
    assert per["DTS"].min() >= CONFIG.min_distance_m


def test_truncated_path_at_a_success_viewpoint_does_not_succeed(data):
    eps = data.episodes["test"]
    trajs = []
    for e in eps:
        path = shortest_path(data.world, e.start, nearest_success(data, e)[0])
        detour = np.concatenate([[e.start, data.world.neighbours[e.start, 0], e.start], path[1:]])
        trajs.append(detour)
    per = episode_metrics(data, eps, trajs, np.zeros(len(eps), dtype=bool))
    np.testing.assert_array_equal(per["SR"], 0.0)
    np.testing.assert_array_equal(per["SPL"], 0.0)
    np.testing.assert_array_equal(per["DTS"], 0.0)
    for e, t, soft in zip(eps, trajs, per["SoftSPL"]):
        p = path_length(data.world, t)
        assert p > e.start_dts_m + 1.0
        assert soft == pytest.approx(e.start_dts_m / p, rel=1e-5)  # progress 1 times the length ratio


def test_detour_lowers_spl_by_exactly_d0_over_p(data):
    eps = data.episodes["val_unseen"]
    world = data.world
    trajs, lengths = [], []
    for e in eps:
        path = shortest_path(world, e.start, nearest_success(data, e)[0])
        nb = int(world.neighbours[e.start, 0])
        t = np.concatenate([[e.start, nb, e.start], path[1:]])
        trajs.append(t)
        lengths.append(path_length(world, t))
        assert lengths[-1] == pytest.approx(e.start_dts_m + 2 * float(world.distance([e.start], [nb])[0]), rel=1e-5)
    per = episode_metrics(data, eps, trajs, np.ones(len(eps), dtype=bool))
    np.testing.assert_array_equal(per["SR"], 1.0)
    np.testing.assert_array_equal(per["DTS"], 0.0)
    expected = np.array([e.start_dts_m for e in eps]) / np.array(lengths)
    assert expected.max() < 0.99
    np.testing.assert_allclose(per["SPL"], expected, rtol=1e-5)
    np.testing.assert_allclose(per["SoftSPL"], expected, rtol=1e-5)


def test_softspl_of_a_path_ending_halfway(data):
    world = data.world
    eps, trajs, halves = [], [], []
    for e in all_episodes(data):
        path = shortest_path(world, e.start, nearest_success(data, e)[0])
        if len(path) < 5:
            continue
        walked = np.concatenate([[0.0], np.cumsum(world.distance(path[:-1], path[1:]))])
        k = int(np.argmin(np.abs(walked - e.start_dts_m / 2)))
        eps.append(e)
        trajs.append(path[: k + 1])
        halves.append(walked[k] / e.start_dts_m)
    assert len(eps) >= 10
    per = episode_metrics(data, eps, trajs, np.ones(len(eps), dtype=bool))
    np.testing.assert_array_equal(per["SR"], 0.0)
    for e, t, h, soft, dts in zip(eps, trajs, halves, per["SoftSPL"], per["DTS"]):
        d0, p = e.start_dts_m, path_length(world, t)
        # along a shortest path to the nearest target, what is left is d0 - p
        assert dts == pytest.approx(d0 - p, abs=1e-4)
        assert soft == pytest.approx((1 - dts / d0) * d0 / max(p, d0), abs=1e-5)
        assert soft == pytest.approx(h, abs=1e-4)
        assert 0.2 < soft < 0.8
    assert np.mean(per["SoftSPL"]) == pytest.approx(0.5, abs=0.1)


def test_softspl_is_clipped_when_the_agent_walks_away(data):
    world = data.world
    eps = data.episodes["train"][:20]
    trajs, expect = [], []
    for e in eps:
        s = world.scan_index(e.scan)
        targets = data.success[(s, data.categories.index(e.category))]
        nbrs = world.neighbours[e.start][world.neighbours[e.start] >= 0]
        d = np.array([world.distance(np.full(len(targets), n), targets).min() for n in nbrs])
        trajs.append(np.array([e.start, int(nbrs[int(np.argmax(d))])]))
        expect.append(d.max() > e.start_dts_m + 1e-4)
    per = episode_metrics(data, eps, trajs, np.ones(len(eps), dtype=bool))
    assert any(expect)
    assert np.all(per["SoftSPL"] >= 0.0)
    assert np.all(per["SoftSPL"][np.array(expect)] == 0.0)


def test_empty_episode_list_gives_zeros(data):
    m = objectnav_metrics(data, [], [], np.zeros(0, dtype=bool))
    assert m == {"n": 0, "SR": 0.0, "SPL": 0.0, "SoftSPL": 0.0, "DTS": 0.0, "SPL_long": 0.0, "n_long": 0}


# ----- detector ------------------------------------------------------------------------------------
def boxes_shares(house, priors) -> np.ndarray:
    """(n, 36, C) sqrt image share per category, recomputed from the boxes."""
    boxes = view_boxes(house, priors)
    index = {c: k for k, c in enumerate(priors.categories)}
    n, C = house.scan.num_viewpoints, len(priors.categories)
    area = np.zeros((n * NUM_VIEWS, C))
    b = boxes.boxes.astype(np.float64)
    for flat, o, (x0, y0, x1, y1) in zip(boxes.owners(), boxes.objects, b):
        area[flat, index[house.objects[o].category]] += (x1 - x0) * (y1 - y0) / (IMAGE_W * IMAGE_H)
    return np.sqrt(area).reshape(n, NUM_VIEWS, C)


def test_true_detections_are_the_object_channels(synth, store, priors):
    house = synth.houses[0]
    raw = store.raw(house.name)
    truth = true_detections(raw, priors)
    T, C = len(priors.room_types), len(priors.categories)
    assert truth.shape == (house.scan.num_viewpoints, NUM_VIEWS, C) and truth.dtype == np.float32
    np.testing.assert_array_equal(truth, raw[..., T + 15 : T + 15 + C])  # the appearance of the styles follows
    np.testing.assert_allclose(truth, boxes_shares(house, priors), atol=1e-5)
    assert (truth > 0).sum() > 500


def test_noise_free_detector_keeps_exactly_the_visible_set(synth, store):
    house = synth.houses[1]
    truth = true_detections(store.raw(house.name))
    out = noisy_detections(house, truth, DetectorConfig(miss_rate=0.0, false_positive_rate=0.0))
    visible = truth > 0
    np.testing.assert_array_equal(out > 0, visible)
    ratio = out[visible] / truth[visible]
    assert ratio.min() >= 0.7 - 1e-6 and ratio.max() <= 1.3 + 1e-6
    assert ratio.std() > 0.1  # the factor is drawn, not constant
    assert ratio.min() < 0.8 and ratio.max() > 1.2


def test_miss_rate_one_detects_nothing_visible(synth, store):
    house = synth.houses[1]
    truth = true_detections(store.raw(house.name))
    out = noisy_detections(house, truth, DetectorConfig(miss_rate=1.0, false_positive_rate=0.0))
    assert not out.any()
    out = noisy_detections(house, truth, DetectorConfig(miss_rate=1.0, false_positive_rate=0.3))
    visible = truth > 0
    assert not (out[visible] > 0).any()
    assert (out > 0).sum(-1).max() == 1  # at most one false positive per view
    assert 0.25 < (out > 0).any(-1).mean() < 0.35


@pytest.mark.parametrize(("miss", "fp"), [(0.2, 0.1), (0.5, 0.4)])
def test_recall_and_false_positive_rate_match_the_config(synth, store, miss, fp):
    hit = vis = fp_views = views = 0
    for house in synth.houses[:3]:
        truth = true_detections(store.raw(house.name))
        out = noisy_detections(house, truth, DetectorConfig(miss_rate=miss, false_positive_rate=fp))
        v, d = truth > 0, out > 0
        hit += int((v & d).sum())
        vis += int(v.sum())
        false = d & ~v
        assert false.sum(-1).max() <= 1
        fp_views += int(false.any(-1).sum())
        views += v.shape[0] * v.shape[1]
        assert np.all((out[false] >= 0.05) & (out[false] <= 0.3))
    assert vis > 2000 and views > 5000
    assert hit / vis == pytest.approx(1 - miss, abs=0.03)
    assert fp_views / views == pytest.approx(fp, abs=0.02)


@pytest.mark.parametrize("share", [0.7, 0.0])
def test_false_positives_are_mostly_confusable_partners(synth, store, priors, share):
    cats = list(priors.categories)
    partners = confusion_partners(DEFAULT_CONFUSABLE, cats)
    with_partner = confused = 0
    for house in synth.houses[:4]:
        truth = true_detections(store.raw(house.name))
        out = noisy_detections(house, truth, DetectorConfig(miss_rate=0.2, false_positive_rate=0.6, confusion_share=share))
        visible = truth > 0
        for i, v in zip(*np.nonzero(((out > 0) & ~visible).any(-1))):
            seen = set(np.flatnonzero(visible[i, v]).tolist())
            options = {p for c in seen for p in partners[c]} - seen
            if not options:
                continue
            (c,) = np.flatnonzero((out[i, v] > 0) & ~visible[i, v])
            with_partner += 1
            confused += int(c) in options
    assert with_partner > 300
    rate = confused / with_partner
    if share:
        assert share - 0.06 < rate < share + 0.12, rate  # plus the odd random pick that is a partner
    else:
        assert rate < 0.15, rate


def test_detector_is_deterministic_per_seed(synth, store):
    house = synth.houses[2]
    truth = true_detections(store.raw(house.name))
    a = noisy_detections(house, truth, DetectorConfig(seed=0))
    b = noisy_detections(house, truth.copy(), DetectorConfig(seed=0))
    np.testing.assert_array_equal(a, b)
    c = noisy_detections(house, truth, DetectorConfig(seed=1))
    assert not np.array_equal(a, c)
    # per viewpoint: the first rows alone give the same detections (independent of the batch)
    part = noisy_detections(house, truth[:5], DetectorConfig(seed=0))
    np.testing.assert_array_equal(part, a[:5])


def test_confusion_partners_are_symmetric(priors):
    cats = list(priors.categories)
    partners = confusion_partners(["sofa/couch", " sink / toilet "], cats)
    i = cats.index
    assert partners[i("sofa")] == [i("couch")] and partners[i("couch")] == [i("sofa")]
    assert partners[i("sink")] == [i("toilet")] and partners[i("toilet")] == [i("sink")]
    assert sum(len(p) for p in partners) == 4
    full = confusion_partners(DEFAULT_CONFUSABLE, cats)
    assert set(full[i("couch")]) == {i("sofa"), i("bed")}


@pytest.mark.parametrize("pair", ["sofa-couch", "sofa/couch/bed", "sofa"])
def test_confusion_partners_rejects_a_bad_format(priors, pair):
    with pytest.raises(InvalidArgumentError, match="write two categories as 'a/b'") as err:
        confusion_partners(["cup/bowl", pair], list(priors.categories))
    assert repr(pair) in str(err.value)


def test_confusion_partners_rejects_an_unknown_category(priors):
    cats = list(priors.categories)
    with pytest.raises(InvalidArgumentError) as err:
        confusion_partners(["sofa/unicorn"], cats)
    text = str(err.value)
    assert "'sofa/unicorn'" in text and "unknown category 'unicorn'" in text
    assert all(c in text for c in cats)


def test_spl_long_averages_only_episodes_whose_optimal_path_is_long(data):
    """SPL_long is SPL over the episodes whose shortest path to success has more than 5 edges."""
    from langnav.tasks.objectnav.search.metrics import LONG_STEPS, episode_metrics

    eps = [e for split in ("val_seen", "val_unseen") for e in data.episodes[split]][:80]
    world = data.world
    best, hops = [], []
    for e in eps:
        s = world.scan_index(e.scan)
        lo = int(world.offsets[s])
        targets = data.success[(s, data.categories.index(e.category))] - lo
        b = targets[np.argmin(world.scans[s].distances[e.start - lo, targets])]
        best.append(lo + b)
        hops.append(world.scans[s].hops[e.start - lo, b])
    long = np.array(hops) > LONG_STEPS
    assert long.any() and (~long).any()
    # succeed on the short episodes only (straight to the nearest success viewpoint), fail the long ones
    trajs = [np.array([e.start]) if lg else np.array([e.start, b]) for e, b, lg in zip(eps, best, long)]
    stopped = np.ones(len(eps), dtype=bool)
    per = episode_metrics(data, eps, trajs, stopped)
    assert list(per["optimal_steps"]) == hops
    m = objectnav_metrics(data, eps, trajs, stopped)
    assert m["n_long"] == int(long.sum()) and m["SPL_long"] == 0.0 and m["SPL"] == pytest.approx((~long).mean())
    trajs = [np.array([e.start, b]) if lg else np.array([e.start]) for e, b, lg in zip(eps, best, long)]
    m = objectnav_metrics(data, eps, trajs, stopped)
    assert m["SPL_long"] == pytest.approx(1.0) and m["SPL"] == pytest.approx(long.mean())
