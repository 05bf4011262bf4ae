"""Referring expressions on the procedural houses: the scenes (candidates, features, locations,
expressions, splits), the listener's losses, the listener itself, and ``langnav train / eval refexp``
through the CLI."""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.config import apply_overrides, parse_set
from langnav.models.listener import Listener, ListenerConfig
from langnav.tasks.refexp.losses import hinge_loss, softmax_loss, visual_negatives
from langnav.tasks.refexp.data import KINDS, LOCATION_DIM, SceneConfig, house_scenes, to_arrays, visual_dim
from langnav.tasks.refexp.config import RefexpConfig
from langnav.tasks.refexp.task import RefexpTask
from langnav.tasks.stages import StageConfig
from langnav.world.houses.annotate import _plural
from langnav.world.houses.priors import load_priors
from langnav.world.houses.synth import SynthConfig, build_houses
from tests.helpers.tiny import REFEXP, REFEXP_MODEL, REFEXP_WORLD, sets

PRIORS = load_priors(SynthConfig().priors)
C = len(PRIORS.categories)
CATS = list(PRIORS.categories)
METRIC_KEYS = {"n", "accuracy", "accuracy_sparse", "accuracy_dense"}


def cli_train(out: Path, iterations: int, *more: str) -> int:
    every = str(max(1, iterations // 2))
    return main(["train", "refexp", "--out", str(out), *sets(*REFEXP), "--set", f"train.stages=[{{name: listener, iterations: {iterations}}}]", "--set", f"train.eval_every={every}", "--set", f"train.checkpoint_every={every}", "--set", f"train.log_every={every}", *more])


def tiny_task(**overrides) -> RefexpTask:
    cfg = apply_overrides(RefexpConfig(), {**parse_set([*REFEXP_WORLD, *REFEXP_MODEL]), **overrides})  # REFEXP but its batch size
    task = RefexpTask(cfg)
    task.setup(None)
    return task


# ----- scenes ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def synth():
    return build_houses(SynthConfig(houses=4, seed=0))


@pytest.fixture(scope="module")
def houses(synth):
    return {h.name: h for h in synth.houses}


def build(synth, config: SceneConfig, seed: int = 0):
    rng = np.random.default_rng(seed)
    scenes = [s for h in synth.houses for s in house_scenes(h, config, rng, PRIORS)]
    return scenes, to_arrays(scenes, {h.name: h for h in synth.houses}, config, rng, PRIORS)


@pytest.fixture(scope="module")
def built(synth):
    return build(synth, SceneConfig(scenes_per_house=40))


def categories(scene, houses) -> list[str]:
    house = houses[scene["house"]]
    return [house.objects[int(i)].category for i in scene["objects"]]


def test_both_kinds_are_built(built) -> None:
    scenes, arrays = built
    kinds = Counter(s["kind"] for s in scenes)
    assert kinds["sparse"] > 20 and kinds["dense"] > 20
    assert len(arrays) == len(scenes)
    assert [KINDS[k] for k in arrays.kind] == [s["kind"] for s in scenes]


def test_sparse_scenes_have_few_candidates_and_a_same_category_distractor(built, houses) -> None:
    scenes, _ = built
    sparse = [s for s in scenes if s["kind"] == "sparse"]
    cfg = SceneConfig()
    for s in sparse:
        assert 2 <= len(s["objects"]) <= cfg.sparse_max, s["id"]
        cats = categories(s, houses)
        assert cats.count(cats[s["target"]]) >= 2, (s["id"], cats, s["target"])
        assert s["width"] == 640


def test_dense_scenes_have_dense_min_to_dense_max_candidates(built, houses) -> None:
    scenes, _ = built
    cfg = SceneConfig()
    dense = [s for s in scenes if s["kind"] == "dense"]
    counts = [len(s["objects"]) for s in dense]
    assert min(counts) >= cfg.dense_min and max(counts) <= cfg.dense_max
    assert all(s["width"] == 640 * cfg.dense_views for s in dense)


def test_dense_range_and_sparse_max_are_honoured(synth) -> None:
    cfg = SceneConfig(scenes_per_house=10, sparse_max=3, dense_min=6, dense_max=8)
    scenes, arrays = build(synth, cfg)
    for s in scenes:
        lo, hi = (2, 3) if s["kind"] == "sparse" else (6, 8)
        assert lo <= len(s["objects"]) <= hi, s["id"]
    assert arrays.count.max() <= 8


def test_distractor_kinds_empty_allows_unique_targets(synth, houses) -> None:
    """Without the RefCOCO rule some sparse target is the only one of its category."""
    scenes, _ = build(synth, SceneConfig(scenes_per_house=40, kinds=["sparse"], distractor_kinds=[]))
    alone = [s for s in scenes if categories(s, houses).count(categories(s, houses)[s["target"]]) == 1]
    assert alone


def test_dense_distractor_rule_when_asked(synth, houses) -> None:
    scenes, _ = build(synth, SceneConfig(scenes_per_house=20, kinds=["dense"], distractor_kinds=["dense"]))
    assert scenes
    for s in scenes:
        cats = categories(s, houses)
        assert cats.count(cats[s["target"]]) >= 2


def test_no_object_twice_in_a_scene(built) -> None:
    scenes, _ = built
    for s in scenes:
        assert len(set(int(o) for o in s["objects"])) == len(s["objects"]), s["id"]


def test_scene_ids_are_unique_and_per_viewpoint_view_kind(built) -> None:
    scenes, _ = built
    ids = [s["id"] for s in scenes]
    assert len(set(ids)) == len(ids)
    for s in scenes:
        house, kind, v, h = s["id"].split("_")
        assert house == s["house"] and kind == s["kind"] and 0 <= int(h) < 12


def test_scenes_per_house_is_a_cap(synth) -> None:
    scenes, _ = build(synth, SceneConfig(scenes_per_house=3))
    per = Counter((s["house"], s["kind"]) for s in scenes)
    assert max(per.values()) <= 3


def test_expression_names_the_targets_category(built, houses) -> None:
    scenes, arrays = built
    for s, text in zip(scenes, arrays.expressions):
        assert text == s["expression"]
        cat = categories(s, houses)[s["target"]]
        assert cat in text or _plural(cat) in text, (s["id"], cat, text)


def test_locations_are_normalised_boxes_with_their_area(built) -> None:
    _, a = built
    assert a.location.shape[-1] == LOCATION_DIM
    loc = a.location[a.mask].astype(np.float64)
    assert loc.min() >= 0.0 and loc.max() <= 1.0
    assert (loc[:, 0] < loc[:, 2]).all() and (loc[:, 1] < loc[:, 3]).all()
    area = (loc[:, 2] - loc[:, 0]) * (loc[:, 3] - loc[:, 1])
    np.testing.assert_allclose(loc[:, 4], area, atol=1e-6)


def test_locations_match_the_scene_boxes(built) -> None:
    scenes, a = built
    for i in range(0, len(scenes), max(1, len(scenes) // 30)):
        s = scenes[i]
        b = np.asarray(s["boxes"], np.float64)
        k = len(b)
        W, H = s["width"], 480
        np.testing.assert_allclose(a.location[i, :k, :4], b / [W, H, W, H], atol=1e-6)


def test_visual_feature_is_category_colour_size_distance(built, houses) -> None:
    scenes, a = built
    sigma = SceneConfig().colour_noise
    assert a.visual.shape[-1] == visual_dim(PRIORS) == C + 5
    for i, s in enumerate(scenes):
        house = houses[s["house"]]
        for j, oi in enumerate(s["objects"]):
            o = house.objects[int(oi)]
            onehot = a.visual[i, j, :C]
            assert onehot.sum() == 1.0 and onehot[CATS.index(o.category)] == 1.0
            assert a.category[i, j] == CATS.index(o.category)
            rgb = np.array(PRIORS.colours[o.colour]) / 255.0
            noisy = a.visual[i, j, C : C + 3]
            assert ((noisy >= 0) & (noisy <= 1)).all()
            assert np.abs(noisy - rgb).max() <= 5 * sigma, (s["id"], o.colour, noisy, rgb)
            assert a.visual[i, j, C + 3] == pytest.approx(math.log(max(o.extent, 1e-3)), abs=1e-5)
            assert a.visual[i, j, C + 4] == pytest.approx(s["distance"][j] / 10.0, abs=1e-5)


def test_colour_noise_is_noise(built, houses) -> None:
    """The noise is there and about colour_noise wide (unclipped channels)."""
    scenes, a = built
    diffs = []
    for i, s in enumerate(scenes):
        house = houses[s["house"]]
        for j, oi in enumerate(s["objects"]):
            rgb = np.array(PRIORS.colours[house.objects[int(oi)].colour]) / 255.0
            d = a.visual[i, j, C : C + 3] - rgb
            inside = (rgb > 0.3) & (rgb < 0.7)
            diffs.extend(d[inside])
    assert len(diffs) > 200
    assert 0.6 * SceneConfig().colour_noise < np.std(diffs) < 1.4 * SceneConfig().colour_noise


def test_zero_colour_noise_gives_exact_rgb(synth, houses) -> None:
    scenes, a = build(synth, SceneConfig(scenes_per_house=10, colour_noise=0.0))
    for i, s in enumerate(scenes):
        house = houses[s["house"]]
        for j, oi in enumerate(s["objects"]):
            rgb = np.array(PRIORS.colours[house.objects[int(oi)].colour], np.float32) / np.float32(255.0)
            np.testing.assert_allclose(a.visual[i, j, C : C + 3], rgb, atol=1e-7)


def test_padding_rows_are_empty(built) -> None:
    _, a = built
    assert (a.count == a.mask.sum(1)).all()
    assert a.count.min() < a.mask.shape[1]  # some padding to check
    for i, k in enumerate(a.count):
        assert a.mask[i, :k].all() and not a.mask[i, k:].any()
    pad = ~a.mask
    assert (a.visual[pad] == 0).all() and (a.location[pad] == 0).all()
    assert (a.category[pad] == -1).all() and (a.category[a.mask] >= 0).all()
    assert ((a.target >= 0) & (a.target < a.count)).all()


def test_same_seed_same_scenes_other_seed_other_scenes(synth) -> None:
    cfg = SceneConfig(scenes_per_house=15)
    (s1, a1), (s2, a2) = build(synth, cfg, seed=3), build(synth, cfg, seed=3)
    assert a1.ids == a2.ids and a1.expressions == a2.expressions
    for name in ("visual", "location", "mask", "category", "target", "count", "kind"):
        np.testing.assert_array_equal(getattr(a1, name), getattr(a2, name))
    _, a3 = build(synth, cfg, seed=4)
    assert a3.ids != a1.ids or not np.array_equal(a3.visual, a1.visual)


@pytest.fixture(scope="module")
def task() -> RefexpTask:
    return tiny_task()


def test_task_splits_use_disjoint_houses(task) -> None:
    synth = build_houses(SynthConfig(houses=4, seed=0))
    houses = {split: {sid.split("_")[0] for sid in task.splits[split].ids} for split in ("train", "val", "test")}
    assert houses["train"] == set(synth.split_houses["train"])
    assert houses["val"] == set(synth.split_houses["val_unseen"])
    assert houses["test"] == set(synth.split_houses["test"])
    assert not houses["train"] & houses["val"] and not houses["train"] & houses["test"] and not houses["val"] & houses["test"]
    for s in task.splits.values():
        assert len(set(s.ids)) == len(s.ids)


def test_task_setup_is_reproducible(task) -> None:
    again = tiny_task()
    for split in ("train", "val", "test"):
        a, b = task.splits[split], again.splits[split]
        assert a.ids == b.ids and a.expressions == b.expressions
        np.testing.assert_array_equal(a.visual, b.visual)
        np.testing.assert_array_equal(a.target, b.target)
    assert task.tokenizer.hash == again.tokenizer.hash


# ----- losses ----------------------------------------------------------------------------------------
def padded_scores(seed: int = 0, B: int = 6, K: int = 5):
    g = torch.Generator().manual_seed(seed)
    counts = torch.tensor([1, 2, 5, 3, 4, 2][:B])
    mask = torch.arange(K)[None] < counts[:, None]
    raw = torch.rand(B, K, generator=g) * 2 - 1
    target = torch.tensor([int(torch.randint(int(c), (1,), generator=g)) for c in counts])
    return raw, mask, target, counts


def test_softmax_loss_is_masked_log_softmax() -> None:
    raw, mask, target, counts = padded_scores()
    scores = raw.masked_fill(~mask, float("-inf"))
    scale = 7.0
    loss = softmax_loss(scores, target, scale)
    manual = []
    for i, k in enumerate(counts):
        z = scale * raw[i, :k].double()
        manual.append(-(z[target[i]] - torch.logsumexp(z, 0)))
    assert float(loss) == pytest.approx(float(torch.stack(manual).mean()), rel=1e-5)
    # the padding's values are irrelevant
    junk = raw.clone()
    junk[~mask] = 123.0
    assert float(softmax_loss(junk.masked_fill(~mask, float("-inf")), target, scale)) == pytest.approx(float(loss), rel=1e-6)


def test_padding_never_gets_probability_and_gradients_flow() -> None:
    raw, mask, target, _ = padded_scores()
    raw.requires_grad_(True)
    scores = raw.masked_fill(~mask, float("-inf"))
    prob = torch.softmax(scores * 10.0, dim=1)
    assert (prob[~mask] == 0).all()
    torch.testing.assert_close(prob.sum(1), torch.ones(len(prob)))
    loss = softmax_loss(scores, target, 10.0)
    assert torch.isfinite(loss)
    loss.backward()
    assert torch.isfinite(raw.grad).all()
    assert (raw.grad[~mask] == 0).all()
    assert raw.grad[mask].abs().sum() > 0
    # the scene with one candidate has nothing to learn
    assert (raw.grad[0] == 0).all()


def random_scenes(rng: np.random.Generator, B: int = 400, K: int = 6):
    counts = rng.integers(1, K + 1, B)
    mask = np.arange(K)[None] < counts[:, None]
    category = np.where(mask, rng.integers(0, 3, (B, K)), -1)
    target = np.array([rng.integers(c) for c in counts])
    return category, mask, target, counts


def test_visual_negatives_are_other_real_candidates() -> None:
    rng = np.random.default_rng(0)
    category, mask, target, counts = random_scenes(rng)
    seen = np.zeros(mask.shape, bool)
    for _ in range(50):
        neg = visual_negatives(category, mask, target, rng)
        assert neg.shape == target.shape
        single = counts == 1
        assert (neg[single] == -1).all()
        many = ~single
        assert (neg[many] >= 0).all()
        assert (neg[many] != target[many]).all()
        assert mask[np.flatnonzero(many), neg[many]].all()
        seen[np.flatnonzero(many), neg[many]] = True
    # every other candidate is drawn at some point
    others = mask.copy()
    others[np.arange(len(target)), target] = False
    assert (seen == others).all()


def test_visual_negatives_single_candidate_scenes_get_minus_one() -> None:
    mask = np.array([[True, False, False], [True, False, False]])
    category = np.array([[2, -1, -1], [0, -1, -1]])
    neg = visual_negatives(category, mask, np.array([0, 0]), np.random.default_rng(0), 1.0)
    assert neg.tolist() == [-1, -1]


def same_and_other_scenes(B: int):
    """Scenes of 4 candidates: target 0 (category 0), one more of category 0, two of category 1."""
    category = np.tile(np.array([0, 0, 1, 1]), (B, 1))
    mask = np.ones((B, 4), bool)
    return category, mask, np.zeros(B, np.int64)


def test_visual_negatives_same_category_only_when_available() -> None:
    rng = np.random.default_rng(1)
    B = 2000
    # no other candidate of the target's category: never one (there is none), always another
    category = np.tile(np.array([0, 1, 2, 1]), (B, 1))
    mask = np.ones((B, 4), bool)
    neg = visual_negatives(category, mask, np.zeros(B, np.int64), rng, 1.0)
    assert (neg > 0).all()
    # probability 1 with one available: always it
    category, mask, target = same_and_other_scenes(B)
    assert (visual_negatives(category, mask, target, rng, 1.0) == 1).all()


@pytest.mark.parametrize("p", [0.5, 0.0])
def test_visual_negatives_same_category_about_half_the_time(p: float) -> None:
    rng = np.random.default_rng(2)
    category, mask, target = same_and_other_scenes(20000)
    neg = visual_negatives(category, mask, target, rng, p)
    same = float((category[np.arange(len(neg)), neg] == 0).mean())
    assert same == pytest.approx(p, abs=0.02)


def test_visual_negatives_same_category_rate_at_least_half() -> None:
    """What holds today: the same-category share is at least the configured probability."""
    rng = np.random.default_rng(3)
    category, mask, target = same_and_other_scenes(20000)
    neg = visual_negatives(category, mask, target, rng, 0.5)
    same = float((category[np.arange(len(neg)), neg] == 0).mean())
    assert same >= 0.5 - 0.02


def test_visual_negatives_are_reproducible() -> None:
    category, mask, target, _ = random_scenes(np.random.default_rng(0))
    a = visual_negatives(category, mask, target, np.random.default_rng(9))
    b = visual_negatives(category, mask, target, np.random.default_rng(9))
    np.testing.assert_array_equal(a, b)


def unit(v):
    return torch.nn.functional.normalize(torch.as_tensor(v, dtype=torch.float32), dim=-1)


def test_hinge_is_zero_when_positives_win_by_more_than_the_margin() -> None:
    # three scenes, expressions along the axes; the target equals its expression, the others are orthogonal
    e = unit(torch.eye(3))
    cands = torch.stack([torch.stack([e[i], e[(i + 1) % 3], e[(i + 2) % 3]]) for i in range(3)])
    target = torch.zeros(3, dtype=torch.long)
    negative = torch.tensor([1, 2, 1])
    vis, lang = hinge_loss(e, cands, target, negative, margin=0.5)
    assert float(vis) == 0.0 and float(lang) == 0.0


def test_hinge_is_positive_otherwise_with_the_right_value() -> None:
    e = unit([[1.0, 0.0], [0.0, 1.0]])
    # scene 0: target 0 at cosine 0.6, negative 1 at cosine 0.8; scene 1: target 1 at cosine 1, negative 0 at cosine 0
    c0 = unit([[0.6, 0.8], [0.8, 0.6]])
    c1 = unit([[1.0, 0.0], [0.0, 1.0]])
    cands = torch.stack([c0, c1]).requires_grad_(True)
    ex = e.clone().requires_grad_(True)
    target = torch.tensor([0, 1])
    negative = torch.tensor([1, 0])
    m = 0.1
    vis, lang = hinge_loss(ex, cands, target, negative, margin=m)
    assert vis.requires_grad and lang.requires_grad
    # visual: scene 0 relu(0.1 + 0.8 - 0.6) = 0.3; scene 1 relu(0.1 + 0 - 1) = 0 -> mean 0.15
    assert float(vis.detach()) == pytest.approx(0.15, abs=1e-6)
    # language (B = 2: the other scene's expression): scene 0 relu(0.1 + e1.c0[0] - 0.6) = relu(0.1+0.8-0.6) = 0.3;
    # scene 1 relu(0.1 + e0.c1[1] - 1) = 0 -> mean 0.15
    assert float(lang.detach()) == pytest.approx(0.15, abs=1e-6)
    (vis + lang).backward()
    assert ex.grad.abs().sum() > 0 and cands.grad.abs().sum() > 0
    assert torch.isfinite(ex.grad).all() and torch.isfinite(cands.grad).all()


def test_hinge_skips_scenes_without_a_visual_negative() -> None:
    e = unit([[1.0, 0.0], [0.0, 1.0]])
    c = unit([[[0.6, 0.8], [0.8, 0.6]], [[1.0, 0.0], [1.0, 0.0]]])
    vis, _ = hinge_loss(e, c, torch.tensor([0, 0]), torch.tensor([1, -1]), margin=0.1)
    assert float(vis) == pytest.approx(0.3, abs=1e-6)  # the mean over the one scene that has a negative
    vis, lang = hinge_loss(e[:1], c[:1], torch.tensor([0]), torch.tensor([-1]), margin=0.1)
    assert float(vis) == 0.0 and float(lang) == 0.0


def test_hinge_with_several_negatives_is_the_mean_over_them() -> None:
    """``loss.negatives = n``: n visual negatives per scene and the expressions of n other scenes,
    each term the mean over all of them (a scene's missing negatives, −1, skipped)."""
    g = torch.Generator().manual_seed(1)
    e = unit(torch.randn(6, 8, generator=g))
    c = unit(torch.randn(6, 5, 8, generator=g))
    t = torch.tensor([0, 1, 2, 3, 4, 0])
    n = torch.tensor([[1, 2, 3], [0, 0, 4], [4, -1, 1], [2, 1, 0], [3, 3, 3], [4, 2, 1]])
    vis, lang = hinge_loss(e, c, t, n, margin=0.4)
    singles = [hinge_loss(e, c, t, n[:, j], margin=0.4, shift=1 + j) for j in range(3)]
    has = (n >= 0).sum(0).float()
    assert float(vis) == pytest.approx(float(sum(v * h for (v, _), h in zip(singles, has)) / has.sum()), abs=1e-6)
    assert float(lang) == pytest.approx(float(sum(lang_j for _, lang_j in singles) / 3), abs=1e-6)
    _, few = hinge_loss(e[:2], c[:2], t[:2], n[:2], margin=0.4)  # two scenes: one other expression only
    assert float(few) == pytest.approx(float(hinge_loss(e[:2], c[:2], t[:2], n[:2, 0], margin=0.4)[1]), abs=1e-6)


def test_hinge_grows_with_the_margin() -> None:
    g = torch.Generator().manual_seed(0)
    e = unit(torch.randn(5, 8, generator=g))
    c = unit(torch.randn(5, 4, 8, generator=g))
    t = torch.tensor([0, 1, 2, 3, 0])
    n = torch.tensor([1, 2, 3, 0, 2])
    values = [sum(float(x) for x in hinge_loss(e, c, t, n, margin=m)) for m in (0.0, 0.5, 1.0, 3.0)]
    assert values == sorted(values) and values[-1] > values[0]
    # with margin 3 (> any cosine gap of 2) every term is active: exactly margin + s_neg - s_pos
    rows = torch.arange(5)
    pos = (e * c[rows, t]).sum(-1)
    vis = (3.0 + (e * c[rows, n]).sum(-1) - pos).mean()
    assert float(hinge_loss(e, c, t, n, margin=3.0)[0]) == pytest.approx(float(vis), abs=1e-5)


# ----- the listener ----------------------------------------------------------------------------------
def small_listener(vocab: int, vdim: int, seed: int = 0) -> Listener:
    torch.manual_seed(seed)
    model = Listener(ListenerConfig(word_dim=16, lstm_dim=24, joint_dim=20, dropout=0.3), vocab, vdim, LOCATION_DIM)
    return model.eval()


def test_scores_are_cosines_with_minus_inf_on_padding(task) -> None:
    model = small_listener(len(task.tokenizer), task.visual_dim)
    index = np.arange(min(64, len(task.splits["train"])))
    tokens, lengths, visual, location, mask = task.batch("train", index)
    with torch.no_grad():
        scores = model.scores(tokens, lengths, visual, location, mask)
    assert scores.shape == mask.shape
    assert torch.isneginf(scores[~mask]).all()
    valid = scores[mask]
    assert torch.isfinite(valid).all() and (valid.abs() <= 1 + 1e-6).all()
    e = model.encode_expressions(tokens, lengths)
    v = model.encode_candidates(visual, location)
    torch.testing.assert_close(e.norm(dim=-1), torch.ones(len(e)))
    torch.testing.assert_close(v.norm(dim=-1), torch.ones(v.shape[:2]))


def test_mixed_batch_scores_equal_each_scene_alone(task) -> None:
    model = small_listener(len(task.tokenizer), task.visual_dim, seed=1)
    s = task.splits["val"]
    sparse, dense = np.flatnonzero(s.kind == 0)[:6], np.flatnonzero(s.kind == 1)[:6]
    index = np.concatenate([sparse, dense])
    np.random.default_rng(0).shuffle(index)
    assert len(set(s.count[index].tolist())) >= 3
    with torch.no_grad():
        together = model.scores(*task.batch("val", index))
        for row, i in enumerate(index):
            alone = model.scores(*task.batch("val", np.array([i])))
            k = int(s.count[i])
            assert alone.shape == (1, k)
            torch.testing.assert_close(together[row, :k], alone[0], atol=1e-5, rtol=1e-5)
            assert torch.isneginf(together[row, k:]).all()


def test_padding_content_does_not_change_scores() -> None:
    model = small_listener(30, 12)
    g = torch.Generator().manual_seed(0)
    tokens = torch.randint(4, 30, (3, 7), generator=g)
    lengths = torch.tensor([7, 3, 5])
    visual, location = torch.rand(3, 6, 12, generator=g), torch.rand(3, 6, 5, generator=g)
    mask = torch.arange(6)[None] < torch.tensor([6, 2, 4])[:, None]
    with torch.no_grad():
        a = model.scores(tokens, lengths, visual, location, mask)
        tokens2 = tokens.clone()
        tokens2[1, 3:] = 0
        tokens2[2, 5:] = 9
        visual2, location2 = visual.clone(), location.clone()
        visual2[~mask] = 55.0
        location2[~mask] = -3.0
        b = model.scores(tokens2, lengths, visual2, location2, mask)
    torch.testing.assert_close(a, b)


def test_listener_gradients_flow_through_both_losses(task) -> None:
    for kind in ("ce", "hinge", "both"):
        task.config.loss.kind = kind
        try:
            torch.manual_seed(0)
            model = task.build_model()
            terms, info = task.losses(model, StageConfig(name="listener"), np.random.default_rng(0))
            assert set(terms) == set(task.loss_names(StageConfig(name="listener")))
            assert 0.0 <= info["train_accuracy"] <= 1.0
            loss = sum(terms.values())
            assert torch.isfinite(loss) and float(loss.detach()) > 0
            loss.backward()
            grads = {n: p.grad for n, p in model.named_parameters()}
            assert all(g is not None and torch.isfinite(g).all() for n, g in grads.items() if not n.startswith("embedding")), kind
            assert grads["embedding.weight"] is not None
            for part in ("lstm", "language", "vision"):
                assert any(float(g.abs().sum()) > 0 for n, g in grads.items() if n.startswith(part)), (kind, part)
        finally:
            task.config.loss.kind = "ce"


def test_glove_init_copies_vectors_of_known_words(monkeypatch) -> None:
    from langnav.text import embeddings
    from langnav.text.vocab import SPECIALS

    real = embeddings.glove_package_vectors
    loaded = []

    def once(*args, **kwargs):
        if not loaded:
            loaded.append(real(*args, **kwargs))
        return loaded[0]

    monkeypatch.setattr(embeddings, "glove_package_vectors", once)
    task = tiny_task(**{"text.embeddings": "glove", "scenes.scenes_per_house": 5})
    model = task.build_model()
    assert loaded, "GloVe vectors were not loaded"
    kv = loaded[0]
    weight = model.embedding.weight.detach().numpy()
    assert weight.shape == (len(task.tokenizer), 50)
    assert model.lstm.input_size == 50
    assert (weight[task.tokenizer.pad_id] == 0).all()
    words = [t for t in task.tokenizer.tokens if t not in SPECIALS]
    known = [w for w in words if w in kv.key_to_index]
    assert len(known) >= 0.8 * len(words) and known
    for w in known:
        np.testing.assert_allclose(weight[task.tokenizer.index[w]], kv[w], rtol=0, atol=1e-7)
    # without glove the rows are learned from scratch (not GloVe)
    plain = tiny_task(**{"scenes.scenes_per_house": 5}).build_model()
    assert plain.embedding.weight.shape[1] == 16


# ----- the task ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind, names", [("ce", ["softmax"]), ("hinge", ["visual_hinge", "language_hinge"]), ("both", ["softmax", "visual_hinge", "language_hinge"])])
def test_loss_names_per_kind(kind: str, names: list[str]) -> None:
    cfg = apply_overrides(RefexpConfig(), {"loss.kind": kind})
    assert RefexpTask(cfg).loss_names(StageConfig(name="listener")) == names


def test_hinge_weights_scale_the_terms(task) -> None:
    task.config.loss.kind = "hinge"
    try:
        torch.manual_seed(0)
        model = task.build_model().eval()
        with torch.no_grad():
            base, _ = task.losses(model, StageConfig(), np.random.default_rng(5))
            task.config.loss.visual_weight, task.config.loss.language_weight = 2.0, 0.0
            weighted, _ = task.losses(model, StageConfig(), np.random.default_rng(5))
    finally:
        task.config.loss.kind, task.config.loss.visual_weight, task.config.loss.language_weight = "ce", 1.0, 1.0
    assert float(weighted["visual_hinge"]) == pytest.approx(2 * float(base["visual_hinge"]), rel=1e-5)
    assert float(weighted["language_hinge"]) == 0.0


@pytest.fixture(scope="module")
def ce_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("refexp") / "ce"
    assert cli_train(run, 300, "--loss", "ce", "--set", "model.dropout=0") == 0
    return run


def read_metrics(run: Path, split: str) -> dict:
    return json.loads((run / "metrics" / f"{split}.json").read_text())


def test_ce_run_writes_val_and_test_metrics(ce_run) -> None:
    for split in ("val", "test"):
        m = read_metrics(ce_run, split)
        assert set(m) == METRIC_KEYS
        assert m["n"] > 0 and all(0.0 <= m[k] <= 1.0 for k in METRIC_KEYS - {"n"})
    assert (ce_run / "checkpoints" / "best.pt").is_file() and (ce_run / "vocab.txt").is_file()


@pytest.mark.parametrize("loss", ["hinge", "both"])
def test_hinge_and_both_runs_write_metrics(tmp_path, loss: str) -> None:
    run = tmp_path / loss
    assert cli_train(run, 40, "--loss", loss) == 0
    for split in ("val", "test"):
        assert set(read_metrics(run, split)) == METRIC_KEYS
    header = next(csv.reader((run / "log.csv").open()))
    expected = {"hinge": {"visual_hinge_loss", "language_hinge_loss"}, "both": {"softmax_loss", "visual_hinge_loss", "language_hinge_loss"}}[loss]
    assert expected <= set(header)
    assert ("softmax_loss" in header) == (loss == "both")


def test_sparse_only_run_has_no_dense_accuracy(tmp_path) -> None:
    run = tmp_path / "sparse"
    assert cli_train(run, 20, "--scenes", "sparse") == 0
    for split in ("val", "test"):
        assert set(read_metrics(run, split)) == {"n", "accuracy", "accuracy_sparse"}
        m = read_metrics(run, split)
        assert m["accuracy"] == m["accuracy_sparse"]


def test_training_beats_chance(ce_run) -> None:
    task, model = RefexpTask.from_checkpoint(ce_run / "checkpoints" / "best.pt")
    s = task.splits["train"]
    chance = float(np.mean(1.0 / s.count))
    acc = task.evaluate(model, "train")["accuracy"]
    assert acc > chance + 0.2, (acc, chance)
    rows = list(csv.DictReader((ce_run / "log.csv").open()))
    first, last = float(rows[0]["train_accuracy"]), float(rows[-1]["train_accuracy"])
    assert last > max(first, chance + 0.2)


def test_eval_cli_reproduces_the_runs_test_metrics(ce_run, tmp_path, capsys) -> None:
    out = tmp_path / "m.json"
    capsys.readouterr()
    assert main(["eval", "refexp", "--checkpoint", str(ce_run / "checkpoints" / "best.pt"), "--split", "test", "--metrics", str(out)]) == 0
    got = json.loads(out.read_text())
    assert set(got) == {"test"}
    assert got["test"] == read_metrics(ce_run, "test")
    assert "test:" in capsys.readouterr().out


def test_results_file_has_pick_and_target_per_scene(ce_run, tmp_path) -> None:
    task, model = RefexpTask.from_checkpoint(ce_run / "checkpoints" / "best.pt")
    path = tmp_path / "results.json"
    metrics = task.evaluate(model, "test", path)
    results = json.loads(path.read_text())
    s = task.splits["test"]
    assert list(results) == s.ids and len(results) == metrics["n"] == len(s)
    for k, sid in enumerate(s.ids):
        assert set(results[sid]) == {"pick", "target"}
        assert results[sid]["target"] == int(s.target[k])
        assert 0 <= results[sid]["pick"] < s.count[k]
    right = np.mean([r["pick"] == r["target"] for r in results.values()])
    assert right == pytest.approx(metrics["accuracy"])
    for k, kind in enumerate(KINDS):
        sel = [results[sid] for sid, x in zip(s.ids, s.kind) if x == k]
        assert np.mean([r["pick"] == r["target"] for r in sel]) == pytest.approx(metrics[f"accuracy_{kind}"])
    # the run wrote the same file for its best checkpoint
    assert json.loads((ce_run / "metrics" / "test_results.json").read_text()) == results
