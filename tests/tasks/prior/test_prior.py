"""The object→room prior: presence examples of the procedural houses (per view and per room) checked
against a direct computation, the user CSV reader, the zero-shot GloVe prior, the room-balanced
batches, and ``langnav train / eval prior`` and ``langnav prior OBJECT`` through the CLI."""

from __future__ import annotations

import json
import types
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.config import apply_overrides, parse_set
from langnav.errors import LangnavError
from langnav.tasks.prior import task as prior_task_module
from langnav.tasks.prior.data import PRIOR_ROOMS, house_examples, nearest_names, read_csv
from langnav.tasks.prior.glove import glove_prior
from langnav.text.embeddings import name_vector
from langnav.tasks.prior.config import PriorConfig
from langnav.tasks.prior.task import PriorTask
from langnav.world.houses.house import inside_room
from langnav.world.geometry import NUM_HEADINGS
from langnav.world.houses.perception import view_boxes
from langnav.world.houses.priors import load_priors
from langnav.world.config import synth_config
from langnav.world.houses.synth import SynthConfig, build_houses
from tests.helpers.cli import run_cli

CATEGORIES = tuple(load_priors(SynthConfig().priors).categories)
HOUSES = ["--set", "world.houses=6", "--set", "world.seed=0"]
TRAIN = [*HOUSES, "--set", "train.stages=[{name: prior, iterations: 300}]", "--set", "train.eval_every=100", "--set", "train.checkpoint_every=100"]
METRIC_KEYS = {"n", "accuracy", "balanced_accuracy", *(f"accuracy_{r.replace(' ', '_')}" for r in PRIOR_ROOMS)}


def ranking(out: str) -> tuple[str, list[tuple[str, float]]]:
    """(header, [(room, probability), ...]) of ``langnav prior`` output."""
    lines = [line for line in out.splitlines() if line.strip()]
    rows = []
    for line in lines[1:]:
        room, prob = line.strip().rsplit(maxsplit=1)
        rows.append((room.strip(), float(prob)))
    return lines[0], rows


# ----- examples of the houses ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def synth():
    return build_houses(SynthConfig(houses=3, seed=4))


def direct_view_rows(houses) -> Counter:
    """(house, categories seen, room) of every horizontal view of an inside viewpoint of a prior room
    type that sees an object, computed view by view."""
    priors = load_priors(SynthConfig().priors)
    rows: Counter = Counter()
    for house in houses:
        boxes = view_boxes(house, priors)
        room = inside_room(house)
        for vp in range(house.scan.num_viewpoints):
            if room[vp] < 0 or house.rooms[room[vp]].type not in PRIOR_ROOMS:
                continue
            for heading in range(NUM_HEADINGS):
                objs = boxes.view(vp, NUM_HEADINGS + heading)[0]  # elevation index 1: the horizontal views
                cats = frozenset(house.objects[int(o)].category for o in objs)
                if cats:
                    rows[(house.name, cats, house.rooms[room[vp]].type)] += 1
    return rows


def library_rows(ex) -> Counter:
    return Counter((src, frozenset(ex.categories[k] for k in np.flatnonzero(x)), ex.rooms[y]) for x, y, src in zip(ex.x, ex.y, ex.source))


def test_view_examples_are_presence_vectors_of_prior_rooms(synth) -> None:
    ex = house_examples(synth.houses, unit="view")
    assert ex.x.dtype == np.float32 and ex.x.shape == (len(ex), len(CATEGORIES)) and ex.categories == CATEGORIES
    assert len(ex) > 100 and len(ex.source) == len(ex)
    assert set(np.unique(ex.x).tolist()) == {0.0, 1.0}
    assert (ex.x.sum(1) >= 1).all()
    assert ex.rooms == PRIOR_ROOMS and ex.y.min() >= 0 and ex.y.max() < len(PRIOR_ROOMS)
    assert ex.room_counts().sum() == len(ex)
    assert set(ex.source) == {h.name for h in synth.houses}


def test_view_examples_match_a_direct_computation(synth) -> None:
    ex = house_examples(synth.houses, unit="view")
    expected = direct_view_rows(synth.houses)
    assert library_rows(ex) == expected
    assert sum(expected.values()) == len(ex)


def test_view_examples_skip_viewpoints_of_other_room_types(synth) -> None:
    """Some viewpoints inside hallways, closets, ... see objects, and none of their views is kept."""
    priors = load_priors(SynthConfig().priors)
    other_views = 0
    for house in synth.houses:
        boxes = view_boxes(house, priors)
        room = inside_room(house)
        for vp in np.flatnonzero(room >= 0):
            if house.rooms[room[vp]].type not in PRIOR_ROOMS:
                other_views += sum(len(boxes.view(vp, NUM_HEADINGS + h)[0]) > 0 for h in range(NUM_HEADINGS))
    assert other_views > 0  # the exclusion matters for these houses
    ex = house_examples(synth.houses, unit="view")
    kept = sum(direct_view_rows(synth.houses).values())
    assert len(ex) == kept


def test_view_examples_of_one_house_follow_that_house(synth) -> None:
    one = house_examples(synth.houses[:1], unit="view")
    allx = house_examples(synth.houses, unit="view")
    assert set(one.source) == {synth.houses[0].name}
    assert len(one) == sum(s == synth.houses[0].name for s in allx.source)
    np.testing.assert_array_equal(one.x, allx.x[: len(one)])


def test_room_examples_are_the_categories_placed_in_each_room(synth) -> None:
    ex = house_examples(synth.houses, unit="room")
    expected: Counter = Counter()
    excluded_types = set()
    for house in synth.houses:
        for r, room in enumerate(house.rooms):
            cats = frozenset(o.category for o in house.objects if o.room == r)
            if room.type not in PRIOR_ROOMS:
                excluded_types.add(room.type)
                continue
            if cats:
                expected[(house.name, cats, room.type)] += 1
    assert excluded_types & {"hallway", "closet", "garage", "entryway", "laundry room", "stairs", "porch"}
    assert library_rows(ex) == expected
    assert set(np.unique(ex.x).tolist()) == {0.0, 1.0} and (ex.x.sum(1) >= 1).all()
    assert {ex.rooms[y] for y in ex.y} <= set(PRIOR_ROOMS)
    assert not excluded_types & {ex.rooms[y] for y in ex.y}


def test_examples_with_a_subset_of_rooms(synth) -> None:
    rooms = ("kitchen", "bedroom")
    ex = house_examples(synth.houses, unit="room", rooms=rooms)
    assert ex.rooms == rooms and set(ex.y.tolist()) <= {0, 1}
    full = house_examples(synth.houses, unit="room")
    assert len(ex) == int(((full.y == PRIOR_ROOMS.index("kitchen")) | (full.y == PRIOR_ROOMS.index("bedroom"))).sum())


def test_examples_of_no_house_and_of_an_unknown_unit(synth) -> None:
    empty = house_examples([], unit="view")
    assert len(empty) == 0 and empty.x.shape == (0, len(load_priors(None).categories))  # no house: the library's table, the first
    with pytest.raises(ValueError, match="unit must be 'view' or 'room'"):
        house_examples(synth.houses, unit="floor")


# ----- the user CSV --------------------------------------------------------------------------------
def test_read_csv_parses_objects_rooms_and_two_word_names(tmp_path) -> None:
    path = tmp_path / "rooms.csv"
    path.write_text(
        "objects,room,note\n"
        "toothbrush;sink;mirror,bathroom,first\n"
        "\n"
        " Wine Glass ; Dining Table ,Dining Room,x\n"
        "BED,bedroom,\n"
        "oven;oven;refrigerator; ,  kitchen ,\n",
        encoding="utf-8",
    )
    ex = read_csv(path, categories=CATEGORIES)
    assert len(ex) == 4 and ex.rooms == PRIOR_ROOMS
    got = [sorted(ex.categories[k] for k in np.flatnonzero(x)) for x in ex.x]
    assert got == [["mirror", "sink", "toothbrush"], ["dining table", "wine glass"], ["bed"], ["oven", "refrigerator"]]
    assert [PRIOR_ROOMS[y] for y in ex.y] == ["bathroom", "dining room", "bedroom", "kitchen"]
    assert ex.source == [f"{path}:2", f"{path}:4", f"{path}:5", f"{path}:6"]
    assert set(np.unique(ex.x).tolist()) == {0.0, 1.0} and ex.x.dtype == np.float32


def test_read_csv_with_windows_line_ends(tmp_path) -> None:
    path = tmp_path / "crlf.csv"
    path.write_bytes(b"objects,room\r\ntoothbrush,bathroom\r\nlaptop;desk,office\r\n")
    ex = read_csv(path, categories=CATEGORIES)
    assert [PRIOR_ROOMS[y] for y in ex.y] == ["bathroom", "office"]
    assert ex.x[1, CATEGORIES.index("laptop")] == 1 and ex.x[1, CATEGORIES.index("desk")] == 1 and ex.x[1].sum() == 2


def test_nearest_names_puts_the_close_name_first() -> None:
    assert nearest_names("toothbrsh", CATEGORIES, 3)[0] == "toothbrush"
    assert nearest_names("WINE GLAS", CATEGORIES)[0] == "wine glass"
    assert len(nearest_names("x", CATEGORIES, 5)) == 5
    assert sorted(nearest_names("x", CATEGORIES, len(CATEGORIES))) == sorted(CATEGORIES)


# ----- the GloVe prior -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def vectors():
    from langnav.text.embeddings import glove_package_vectors

    kv = glove_package_vectors(limit=100_000)  # "nightstand" is word 91,218
    needed = {w for name in (*CATEGORIES, *PRIOR_ROOMS) for w in name.split()}
    assert needed <= set(kv.key_to_index), sorted(needed - set(kv.key_to_index))
    return kv


def test_glove_prior_rows_are_distributions(vectors) -> None:
    p = glove_prior(list(CATEGORIES), PRIOR_ROOMS, vectors)
    assert p.shape == (len(CATEGORIES), len(PRIOR_ROOMS))
    assert (p > 0).all()
    np.testing.assert_allclose(p.sum(1), 1.0, atol=1e-5)


@pytest.mark.parametrize(
    "obj, room",
    [("toothbrush", "bathroom"), ("bathtub", "bathroom"), ("toilet", "bathroom"), ("refrigerator", "kitchen"), ("oven", "kitchen"), ("microwave", "kitchen"), ("dining table", "dining room")],
)
def test_glove_prior_puts_objects_in_their_room(vectors, obj: str, room: str) -> None:
    p = glove_prior([obj], PRIOR_ROOMS, vectors)[0]
    assert PRIOR_ROOMS[int(p.argmax())] == room, dict(zip(PRIOR_ROOMS, p.round(3)))
    assert p.max() > 0.4


def test_glove_prior_of_a_bed(vectors) -> None:
    """GloVe 50-d alone does not put a bed in the bedroom first (bathroom 0.24, bedroom 0.21): only
    assert that the bedroom is among its two most likely rooms."""
    p = glove_prior(["bed"], PRIOR_ROOMS, vectors)[0]
    assert PRIOR_ROOMS.index("bedroom") in np.argsort(-p)[:2]


def test_glove_name_vectors_and_temperature(vectors) -> None:
    np.testing.assert_allclose(name_vector("Dining Room", vectors), (vectors["dining"] + vectors["room"]) / 2, rtol=1e-6)
    np.testing.assert_allclose(name_vector("teddy-bear", vectors), (vectors["teddy"] + vectors["bear"]) / 2, rtol=1e-6)
    np.testing.assert_allclose(name_vector("toothbrush qqqzzzxx", vectors), vectors["toothbrush"], rtol=1e-6)
    with pytest.raises(LangnavError, match="qqqzzzxx"):
        name_vector("qqqzzzxx", vectors)
    cold = glove_prior(["toothbrush"], PRIOR_ROOMS, vectors, temperature=0.02)[0]
    warm = glove_prior(["toothbrush"], PRIOR_ROOMS, vectors, temperature=1.0)[0]
    assert cold.max() > 0.99 and warm.max() < 0.3 and cold.argmax() == warm.argmax()


# ----- the task: balanced batches -------------------------------------------------------------------
@pytest.fixture(scope="module")
def task() -> PriorTask:
    t = PriorTask(apply_overrides(PriorConfig(), parse_set(HOUSES[1::2])))
    t.setup(None)
    return t


def test_setup_splits_by_house(task) -> None:
    synth = build_houses(synth_config(task.config.world))
    assert set(task.splits) == {"train", "val", "test"}
    assert set(task.splits["train"].source) <= set(synth.split_houses["train"])
    assert set(task.splits["val"].source) <= set(synth.split_houses["val_unseen"])
    assert set(task.splits["test"].source) <= set(synth.split_houses["test"])
    assert (task.splits["train"].room_counts() > 0).all()


def test_batches_are_balanced_by_room(task, monkeypatch) -> None:
    train = task.splits["train"]
    natural = train.room_counts() / len(train)
    assert natural.max() - natural.min() > 0.15  # the training examples themselves are far from balanced
    examples = {(row.tobytes(), int(y)) for row, y in zip(train.x, train.y)}
    seen: list[np.ndarray] = []
    inputs: list[np.ndarray] = []

    def cross_entropy(logits, y):
        seen.append(y.numpy().copy())
        return torch.nn.functional.cross_entropy(logits, y)

    monkeypatch.setattr(prior_task_module, "F", types.SimpleNamespace(cross_entropy=cross_entropy))
    model = task.build_model()

    def record(module, args):
        inputs.append(args[0].numpy().copy())

    model.register_forward_pre_hook(record)
    rng = np.random.default_rng(3)
    stage = task.config.train.stages[0]
    for _ in range(200):
        terms, logs = task.losses(model, stage, rng)
        assert set(terms) == {"room"} and terms["room"].ndim == 0 and 0 <= logs["train_accuracy"] <= 1
    y = np.concatenate(seen)
    assert len(y) == 200 * task.config.train.batch_size
    shares = np.bincount(y, minlength=len(PRIOR_ROOMS)) / len(y)
    np.testing.assert_allclose(shares, 1 / len(PRIOR_ROOMS), atol=0.03)
    x = np.concatenate(inputs)
    assert all((row.tobytes(), int(label)) in examples for row, label in zip(x, y))  # each (x, y) is a training example


def test_batches_skip_rooms_without_examples(task, monkeypatch) -> None:
    """A room with no training example is never drawn (the other rooms share the batch)."""
    bedroom = PRIOR_ROOMS.index("bedroom")
    by_room = [idx if r != bedroom else idx[:0] for r, idx in enumerate(task._by_room)]
    monkeypatch.setattr(task, "_by_room", by_room)
    seen = []
    monkeypatch.setattr(prior_task_module, "F", types.SimpleNamespace(cross_entropy=lambda logits, y: (seen.append(y.numpy().copy()), logits.sum() * 0)[1]))
    model = task.build_model()
    rng = np.random.default_rng(0)
    for _ in range(60):
        task.losses(model, task.config.train.stages[0], rng)
    y = np.concatenate(seen)
    assert bedroom not in y
    shares = np.bincount(y, minlength=len(PRIOR_ROOMS)) / len(y)
    np.testing.assert_allclose(np.delete(shares, bedroom), 1 / 5, atol=0.04)


def test_evaluate_counts_every_room(task) -> None:
    model = task.build_model()
    m = task.evaluate(model, "val")
    assert set(m) == METRIC_KEYS and m["n"] == len(task.splits["val"])
    per = [m[f"accuracy_{r.replace(' ', '_')}"] for r in PRIOR_ROOMS]
    assert m["balanced_accuracy"] == pytest.approx(np.mean(per))
    ex = task.splits["val"]
    with torch.no_grad():
        pred = model.eval()(torch.from_numpy(ex.x)).argmax(1).numpy()
    assert m["accuracy"] == pytest.approx(float((pred == ex.y).mean()))


# ----- the CLI ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("prior") / "run"
    assert main(["train", "prior", "--out", str(out), *TRAIN]) == 0
    return out


def test_train_writes_metrics_of_every_split(run) -> None:
    sizes = {}
    for split in ("train", "val", "test"):
        m = json.loads((run / "metrics" / f"{split}.json").read_text())
        assert set(m) <= METRIC_KEYS and {"n", "accuracy", "balanced_accuracy"} <= set(m)
        assert all(0 <= m[k] <= 1 for k in m if k != "n")
        sizes[split] = m["n"]
    train = json.loads((run / "metrics" / "train.json").read_text())
    assert set(train) == METRIC_KEYS
    assert train["accuracy"] > 1 / 6 + 0.1 and train["balanced_accuracy"] > 1 / 6 + 0.1, train
    assert sizes["train"] > sizes["val"] > 0 and sizes["test"] > 0
    assert (run / "checkpoints" / "best.pt").is_file()


def test_cli_glove_prior_ranks_bathroom_first_for_a_toothbrush(capsys, vectors) -> None:
    code, out, err = run_cli(["prior", "toothbrush"], capsys, fresh=True)
    assert code == 0, err
    header, rows = ranking(out)
    assert "toothbrush" in header and "GloVe" in header
    assert sorted(r for r, _ in rows) == sorted(PRIOR_ROOMS) and len(rows) == 6
    assert rows[0][0] == "bathroom"
    probs = [p for _, p in rows]
    assert probs == sorted(probs, reverse=True) and sum(probs) == pytest.approx(1, abs=0.01)
    expected = dict(zip(PRIOR_ROOMS, glove_prior(["toothbrush"], PRIOR_ROOMS, vectors)[0]))
    for room, p in rows:
        assert p == pytest.approx(expected[room], abs=1e-3)


def test_cli_glove_prior_of_several_objects_is_their_mean(capsys, vectors) -> None:
    code, out, err = run_cli(["prior", "Toothbrush", "sink", "wine glass"], capsys, fresh=True)
    assert code == 0, err
    header, rows = ranking(out)
    assert "Toothbrush + sink + wine glass" in header
    expected = dict(zip(PRIOR_ROOMS, glove_prior(["toothbrush", "sink", "wine glass"], PRIOR_ROOMS, vectors).mean(0)))
    assert len(rows) == 6
    for room, p in rows:
        assert p == pytest.approx(expected[room], abs=1e-3)


def test_cli_trained_prior_ranks_six_rooms(run, capsys) -> None:
    ckpt = run / "checkpoints" / "best.pt"
    task, model = PriorTask.from_checkpoint(ckpt)
    for objects in (["toothbrush"], ["toothbrush", "sink"]):
        code, out, err = run_cli(["prior", *objects, "--checkpoint", ckpt], capsys, fresh=True)
        assert code == 0, err
        header, rows = ranking(out)
        assert " + ".join(objects) in header and str(ckpt) in header
        assert sorted(r for r, _ in rows) == sorted(PRIOR_ROOMS)
        probs = [p for _, p in rows]
        assert probs == sorted(probs, reverse=True) and sum(probs) == pytest.approx(1, abs=0.01)
        expected = dict(zip(task.rooms, task.rank(model, objects)))
        for room, p in rows:
            assert p == pytest.approx(float(expected[room]), abs=1e-3)
    single = task.rank(model, ["toothbrush"])
    both = task.rank(model, ["toothbrush", "sink"])
    assert not np.allclose(single, both)  # several objects are one input, not one object


def test_cli_eval_writes_the_metrics_of_the_best_checkpoint(run, tmp_path, capsys) -> None:
    metrics = tmp_path / "out" / "m.json"
    code, out, err = run_cli(["eval", "prior", "--checkpoint", run / "checkpoints" / "best.pt", "--split", "test", "--metrics", metrics], capsys, fresh=True)
    assert code == 0, err
    got = json.loads(metrics.read_text())
    assert list(got) == ["test"]
    saved = json.loads((run / "metrics" / "test.json").read_text())
    assert got["test"] == pytest.approx(saved)
    assert {"n", "accuracy", "balanced_accuracy"} <= set(got["test"])


# ----- training on a CSV -----------------------------------------------------------------------------
SIGNS = {
    "bathroom": ["toothbrush", "sink", "toilet", "bathtub", "shower"],
    "bedroom": ["bed", "teddy bear", "clock"],
    "kitchen": ["oven", "refrigerator", "microwave", "toaster", "blender"],
    "dining room": ["dining table", "plate", "wine glass", "fork"],
    "living room": ["couch", "tv", "remote", "fireplace"],
    "office": ["desk", "laptop", "keyboard", "mouse"],
}


def write_csv(path: Path, rows: int = 60, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    lines = ["objects,room"]
    for i in range(rows):
        room = PRIOR_ROOMS[i % len(PRIOR_ROOMS)]
        objs = rng.choice(SIGNS[room], size=2, replace=False)
        lines.append(f"{';'.join(objs)},{room}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_csv_split_is_seeded_disjoint_and_80_10_10(tmp_path) -> None:
    csv = write_csv(tmp_path / "d.csv")

    def splits(seed: int) -> dict[str, list[str]]:
        t = PriorTask(apply_overrides(PriorConfig(), {"data.csv": str(csv), "data.seed": seed}))
        t.setup(None)
        return {s: ex.source for s, ex in t.splits.items()}

    a, b, c = splits(0), splits(0), splits(1)
    assert {s: len(v) for s, v in a.items()} == {"train": 48, "val": 6, "test": 6}
    assert sorted(a["train"] + a["val"] + a["test"]) == sorted(f"{csv}:{k}" for k in range(2, 62))
    assert a == b and a != c


def test_csv_training_through_the_cli(tmp_path, capsys) -> None:
    csv = write_csv(tmp_path / "data.csv")
    run = tmp_path / "run"
    code, out, err = run_cli(
        ["train", "prior", "--out", run, "--set", f"data.csv={csv}",
         "--set", "train.stages=[{name: prior, iterations: 400}]", "--set", "train.eval_every=50"],
        capsys,
    )
    assert code == 0, err
    n = {s: json.loads((run / "metrics" / f"{s}.json").read_text())["n"] for s in ("train", "val", "test")}
    assert n == {"train": 48, "val": 6, "test": 6}
    train = json.loads((run / "metrics" / "train.json").read_text())
    assert train["balanced_accuracy"] > 0.5, train  # the rooms are separable from these objects
    # the trained prior (best.pt is chosen on 6 val rows, which the prior can classify long before it has learned every object)
    code, out, err = run_cli(["prior", "oven", "--checkpoint", run / "checkpoints" / "last.pt"], capsys, fresh=True)
    assert code == 0, err
    assert ranking(out)[1][0][0] == "kitchen"
