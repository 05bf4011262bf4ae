"""The object→room prior on bad input: broken CSVs, unknown objects, impossible config values and
checkpoints of another task each give one clear line naming the culprit (exit 2), and nothing is
half-written."""

from __future__ import annotations

import json

import pytest

from langnav.errors import DataError
from langnav.tasks.prior.data import PRIOR_ROOMS, read_csv
from langnav.world.houses.priors import load_priors
from langnav.world.houses.synth import HouseConfig
from tests.helpers.tiny import PRIOR, sets

from .conftest import assert_clear_error, assert_nothing_written, run_cli

CATEGORIES = tuple(load_priors(HouseConfig().priors).categories)  # the default houses' objects
HOUSES = sets(*PRIOR)


def one_error_line(code: int, err: str, *culprits: str) -> str:
    """Exit 2 and exactly one ``langnav: error:`` line naming every culprit."""
    assert code == 2, (code, err)
    line = assert_clear_error(code, err, *culprits)
    assert len([x for x in err.strip().splitlines() if x.strip()]) == 1, err
    assert line.startswith("langnav: error: ")
    return line


def train_on(tmp_path, capsys, csv, *more: str):
    run = tmp_path / "run"
    before = {str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")}
    code, out, err = run_cli(["train", "prior", "--out", run, "--set", f"data.csv={csv}", *more], capsys)  # no house is built from a CSV
    return code, out, err, run, before


def check_nothing_written(tmp_path, run, before) -> None:
    assert not run.exists()
    assert_nothing_written(tmp_path, before)


# ----- the CSV ---------------------------------------------------------------------------------------
GOOD = "toothbrush;sink,bathroom\nbed,bedroom\noven,kitchen\n"


@pytest.mark.fault("prior csv")
@pytest.mark.parametrize(
    "text, culprits",
    [
        ("things,room\n" + GOOD, ("line 1", "objects and room", "missing: objects", "got: things, room")),
        ("objects,place\n" + GOOD, ("line 1", "missing: room")),
        ("objects\ntoothbrush\n", ("line 1", "missing: room")),
        ("", ("line 1", "missing: objects, room", "got: nothing")),
    ],
    ids=["no objects column", "no room column", "one column", "empty file"],
)
def test_missing_column(tmp_path, capsys, text: str, culprits) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_text(text)
    code, out, err, run, before = train_on(tmp_path, capsys, csv)
    one_error_line(code, err, str(csv), *culprits)
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv")
@pytest.mark.parametrize(
    "bad, line, hint",
    [
        ("bed;tothbrush", 3, "(did you mean 'toothbrush'?)"),
        ("Wine Glas;plate", 3, "(did you mean 'wine glass'?)"),
        ("bed;qqqzx", 3, None),
    ],
    ids=["misspelt", "misspelt two words", "far from every name"],
)
def test_unknown_object(tmp_path, capsys, bad: str, line: int, hint: str | None) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_text(f"objects,room\ntoothbrush,bathroom\n{bad},bedroom\noven,kitchen\n")
    name = [n.strip().lower() for n in bad.split(";") if n.strip().lower() not in CATEGORIES][0]
    code, out, err, run, before = train_on(tmp_path, capsys, csv)
    msg = one_error_line(code, err, str(csv), f"line {line}", f"unknown object {name!r}")
    if hint:
        assert hint in msg
    else:
        assert "did you mean" not in msg
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv")
def test_line_number_counts_blank_lines(tmp_path) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_text("objects,room\ntoothbrush,bathroom\n\n\noven,kitchen\nbed;teapot,bedroom\n")
    with pytest.raises(DataError) as err:
        read_csv(csv, categories=CATEGORIES)
    assert str(err.value).startswith(f"{csv}: line 6: unknown object 'teapot'")


@pytest.mark.fault("prior csv")
@pytest.mark.parametrize(
    "room, extra",
    [("bathrom", "(did you mean 'bathroom'?)"), ("garage", "rooms: bathroom, bedroom, dining room, living room, office, kitchen"), ("", "unknown room ''")],
    ids=["misspelt", "a house room type the prior lacks", "empty"],
)
def test_unknown_room(tmp_path, capsys, room: str, extra: str) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_text(f"objects,room\ntoothbrush,bathroom\noven,{room}\n")
    code, out, err, run, before = train_on(tmp_path, capsys, csv)
    one_error_line(code, err, str(csv), "line 3", f"unknown room {room!r}", extra, ", ".join(PRIOR_ROOMS))
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv")
@pytest.mark.parametrize("cell", ["", " ; ;", '""'], ids=["empty", "only separators", "quoted empty"])
def test_empty_objects_cell(tmp_path, capsys, cell: str) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_text(f"objects,room\ntoothbrush,bathroom\n{cell},kitchen\n")
    code, out, err, run, before = train_on(tmp_path, capsys, csv)
    one_error_line(code, err, str(csv), "line 3", "no object listed")
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv")
@pytest.mark.parametrize("data", [b"objects,room\ntoothbrush,bathroom\nbed,caf\xe9\n", b"\xff\xfeo\x00b\x00", b"objects,room\n\x80\x81,bedroom\n"], ids=["latin-1", "utf-16", "stray bytes"])
def test_not_utf8(tmp_path, capsys, data: bytes) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_bytes(data)
    code, out, err, run, before = train_on(tmp_path, capsys, csv)
    one_error_line(code, err, str(csv), "not UTF-8 text")
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv")
@pytest.mark.parametrize("text", ["objects,room\n", "objects,room\n\n\n"], ids=["header only", "header and blank lines"])
def test_header_only(tmp_path, capsys, text: str) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_text(text)
    code, out, err, run, before = train_on(tmp_path, capsys, csv)
    one_error_line(code, err, str(csv), "no example rows after the header")
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv")
@pytest.mark.parametrize(
    "rows, fraction, culprit",
    [(3, None, "0.1 of 3 rows holds out no row"), (4, "0.5", "4 rows are too few to hold out 0.5"), (10, "0.04", "0.04 of 10 rows holds out no row")],
    ids=["three rows", "half held out twice", "fraction rounds to no row"],
)
def test_too_few_rows_to_hold_out(tmp_path, capsys, rows: int, fraction, culprit: str) -> None:
    csv = tmp_path / "rooms.csv"
    csv.write_text("objects,room\n" + "".join(f"{['toothbrush', 'bed', 'oven'][k % 3]},{['bathroom', 'bedroom', 'kitchen'][k % 3]}\n" for k in range(rows)))
    more = ["--set", f"data.csv_val_fraction={fraction}"] if fraction else []
    code, out, err, run, before = train_on(tmp_path, capsys, csv, *more)
    one_error_line(code, err, str(csv), culprit)
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv")
def test_missing_csv(tmp_path, capsys) -> None:
    csv = tmp_path / "nope.csv"
    code, out, err, run, before = train_on(tmp_path, capsys, csv)
    one_error_line(code, err, str(csv))
    check_nothing_written(tmp_path, run, before)


@pytest.mark.fault("prior csv", expect="result")
def test_smallest_csv_that_holds_out_a_row_each(tmp_path, capsys) -> None:
    """Five rows at 0.1: round(0.5) = 0 rows held out, an error; at 0.2 one row each for val and test."""
    csv = tmp_path / "rooms.csv"
    csv.write_text("objects,room\n" + GOOD + "desk;laptop,office\ncouch;tv,living room\n")
    code, out, err, run, before = train_on(tmp_path, capsys, csv, "--set", "data.csv_val_fraction=0.2", "--set", "train.stages=[{name: prior, iterations: 5}]", "--set", "train.eval_every=5")
    assert code == 0, err
    n = {s: json.loads((run / "metrics" / f"{s}.json").read_text())["n"] for s in ("train", "val", "test")}
    assert n == {"train": 3, "val": 1, "test": 1}


# ----- objects of ``langnav prior`` ----------------------------------------------------------------------
def known_list(line: str) -> list[str]:
    marker = "known objects (nearest first): "
    assert marker in line, line
    return line.split(marker, 1)[1].split(", ")


@pytest.mark.fault("prior objects")
def test_misspelt_object_lists_the_known_ones_nearest_first(capsys) -> None:
    code, out, err = run_cli(["prior", "toothbrsh"], capsys)
    line = one_error_line(code, err, "unknown object 'toothbrsh'")
    known = known_list(line)
    assert known[0] == "toothbrush" and sorted(known) == sorted(CATEGORIES)
    assert out == ""


@pytest.mark.fault("prior objects")
@pytest.mark.parametrize("objects, bad, nearest", [(["toothbrush", "sinkk"], "sinkk", "sink"), (["refridgerator", "oven"], "refridgerator", "refrigerator"), (["bed", "wine"], "wine", None)], ids=["second", "first", "half a two-word name"])
def test_one_unknown_object_among_several(capsys, objects, bad: str, nearest) -> None:
    code, out, err = run_cli(["prior", *objects], capsys)
    line = one_error_line(code, err, f"unknown object {bad!r}")
    if nearest:
        assert known_list(line)[0] == nearest
    assert out == ""


@pytest.fixture(scope="module")
def prior_checkpoint(tmp_path_factory):
    """A real (tiny) prior checkpoint, trained for a few iterations."""
    from langnav.cli.main import main

    run = tmp_path_factory.mktemp("prior-run") / "run"
    assert main(["train", "prior", "--out", str(run), *HOUSES, "--set", "train.stages=[{name: prior, iterations: 4}]", "--set", "train.eval_every=4"]) == 0
    return run / "checkpoints" / "best.pt"


@pytest.mark.fault("prior objects")
def test_unknown_object_with_a_trained_prior(capsys, prior_checkpoint) -> None:
    code, out, err = run_cli(["prior", "toothbrush", "Toothbrsh", "--checkpoint", prior_checkpoint], capsys)
    line = one_error_line(code, err, "unknown object 'toothbrsh'")
    assert known_list(line)[0] == "toothbrush"
    assert "trained prior" not in out


# ----- config values -------------------------------------------------------------------------------
@pytest.mark.fault("prior config values")
@pytest.mark.parametrize(
    "override, culprits",
    [
        ("model.hidden=[0]", ("'model.hidden'", "positive whole numbers", "[0]")),
        ("model.hidden=[-3]", ("'model.hidden'", "positive whole numbers")),
        ("model.hidden=[8, -1]", ("'model.hidden'", "[8, -1]")),
        ("model.hidden=-4", ("'model.hidden'", "expects a list")),
        ("model.hidden=[2.5]", ("'model.hidden[0]'", "expects an integer")),
        ("data.unit=floor", ("'data.unit'", "'view', 'room'", "'floor'")),
        ("data.csv_val_fraction=1.5", ("'data.csv_val_fraction'", "[0, 1]")),
        ("model.dropout=1.0", ("'model.dropout'",)),
        ("data.seed=-1", ("'data.seed'",)),
    ],
    ids=["hidden zero", "hidden negative", "one hidden negative", "hidden not a list", "hidden fractional", "unit", "fraction", "dropout", "seed"],
)
def test_train_refuses_invalid_config_values(tmp_path, capsys, override: str, culprits) -> None:
    run = tmp_path / "run"
    code, out, err = run_cli(["train", "prior", "--out", run, *HOUSES, "--set", override], capsys)
    one_error_line(code, err, *culprits)
    assert not run.exists()
    assert_nothing_written(tmp_path, set())


# ----- checkpoints ---------------------------------------------------------------------------------
@pytest.fixture
def pointnav_checkpoint(tmp_path):
    from langnav.checkpoints import save_checkpoint

    ckpt = tmp_path / "pointnav.pt"
    save_checkpoint(ckpt, {"task": "pointnav", "model": {}, "config": {}, "extra": {}})
    return ckpt


@pytest.mark.fault("prior checkpoint")
def test_prior_with_a_checkpoint_of_another_task(tmp_path, capsys, pointnav_checkpoint) -> None:
    before = {p.name for p in tmp_path.iterdir()}
    code, out, err = run_cli(["prior", "toothbrush", "--checkpoint", pointnav_checkpoint], capsys)
    one_error_line(code, err, str(pointnav_checkpoint), "not an object→room prior checkpoint", "pointnav")
    assert out == ""
    assert_nothing_written(tmp_path, before)


@pytest.mark.fault("prior checkpoint")
def test_eval_with_a_checkpoint_of_another_task(tmp_path, capsys, pointnav_checkpoint) -> None:
    metrics = tmp_path / "out" / "m.json"
    code, out, err = run_cli(["eval", "prior", "--checkpoint", pointnav_checkpoint, "--split", "test", "--metrics", metrics], capsys)
    one_error_line(code, err, str(pointnav_checkpoint), "not a 'prior' checkpoint")
    assert not (tmp_path / "out").exists()


@pytest.mark.fault("prior checkpoint")
@pytest.mark.parametrize("content, culprit", [(None, "checkpoint not found"), (b"hello", "not a langnav checkpoint")], ids=["missing", "not a checkpoint"])
def test_prior_with_a_broken_checkpoint_file(tmp_path, capsys, content, culprit: str) -> None:
    ckpt = tmp_path / "best.pt"
    if content is not None:
        ckpt.write_bytes(content)
    code, out, err = run_cli(["prior", "toothbrush", "--checkpoint", ckpt], capsys)
    one_error_line(code, err, str(ckpt), culprit)
    assert out == ""


@pytest.mark.fault("prior checkpoint")
def test_prior_checkpoint_of_other_categories(tmp_path, capsys, prior_checkpoint) -> None:
    from langnav.checkpoints import read_checkpoint, save_checkpoint

    payload = read_checkpoint(prior_checkpoint)
    payload["extra"] = {**payload["extra"], "categories": list(payload["extra"]["categories"])[:-1]}
    ckpt = tmp_path / "other.pt"
    save_checkpoint(ckpt, payload)
    code, out, err = run_cli(["prior", "toothbrush", "--checkpoint", ckpt], capsys)
    one_error_line(code, err, str(ckpt), "its weights do not fit the prior model", "size mismatch")
    assert out == ""


@pytest.mark.fault("prior checkpoint")
def test_eval_of_a_split_the_prior_lacks(tmp_path, capsys, prior_checkpoint) -> None:
    metrics = tmp_path / "m.json"
    code, out, err = run_cli(["eval", "prior", "--checkpoint", prior_checkpoint, "--split", "val_unseen", "--metrics", metrics], capsys)
    one_error_line(code, err, "'val_unseen'", "train, val, test")
    assert not metrics.exists()
