"""Every loader whose contract is "a :class:`~langnav.errors.DataError` naming the file" keeps it for
what the operating system and the bytes can do: a folder where the file should be, a missing file,
a symbolic-link loop, a file it may not read (simulated: the suite runs as root), bytes that are not
UTF-8, an empty file and JSON nested past Python's recursion limit. A byte-order mark in front of a
text file is read as the text after it."""

from __future__ import annotations

import builtins
import io
import os
from pathlib import Path

import pytest

from langnav.errors import LangnavError

FAULT = "loader error contracts"


def _scan_list(path: Path):
    from langnav.world.connectivity import scan_names

    return scan_names(path.parent)


def _connectivity(path: Path):
    from langnav.world.connectivity import load_scan

    return load_scan(path, cache=False)


def _r2r(path: Path):
    from langnav.tasks.kit.episodes import load_r2r

    return load_r2r(path)


def _results(path: Path):
    from langnav.tasks.kit.results import load_results

    return load_results(path)


def _prior_csv(path: Path):
    from langnav.tasks.prior.data import read_csv

    return read_csv(path, categories=["bed", "sink"])


def _hzg(path: Path):
    from langnav.tasks.objectnav.scene_graph.hzg import load_hzg

    return load_hzg(path)


def _vocab(path: Path):
    from langnav.text.vocab import Tokenizer

    return Tokenizer.load(path)


def _vectors(path: Path):
    from langnav.text.embeddings import load_vectors

    return load_vectors(path)


def _priors(path: Path):
    from langnav.world.houses.priors import load_priors

    return load_priors(path)


def _tsv(path: Path):
    from langnav.features.tsv import TSVFeatures

    return TSVFeatures(path)


def _hdf5(path: Path):
    from langnav.features.hdf5 import HDF5Features

    return HDF5Features(path)


def _difficulty(path: Path):
    from langnav.tasks.roomnav.difficulty import Difficulty

    return Difficulty.load(path)


# name: (file name, loader)
LOADERS = {
    "connectivity JSON": ("s1_connectivity.json", _connectivity),
    "scans.txt": ("scans.txt", _scan_list),
    "R2R file": ("R2R_val.json", _r2r),
    "results file": ("results.json", _results),
    "prior CSV": ("objects.csv", _prior_csv),
    "zone graph (HZG)": ("hzg.json", _hzg),
    "vocabulary": ("vocab.txt", _vocab),
    "word vectors": ("vectors.txt", _vectors),
    "house priors YAML": ("priors.yaml", _priors),
    "TSV features": ("features.tsv", _tsv),
    "HDF5 features": ("features.h5", _hdf5),
    "RoomNav difficulty": ("difficulty.json", _difficulty),
}


def _deny(path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Reading ``path`` fails with EACCES, as it would for a file of mode 000 (root reads anything)."""
    import h5py

    def denied() -> PermissionError:
        return PermissionError(13, "Permission denied", str(path))

    def guard(real):
        def opener(file, *args, **kwargs):
            if str(file) == str(path):
                raise denied()
            return real(file, *args, **kwargs)

        return opener

    monkeypatch.setattr(builtins, "open", guard(builtins.open))
    monkeypatch.setattr(io, "open", guard(io.open))
    monkeypatch.setattr(os, "open", guard(os.open))
    monkeypatch.setattr(h5py, "File", guard(h5py.File))
    for method in ("read_text", "read_bytes", "open"):
        real = getattr(Path, method)

        def patched(self, *args, _real=real, **kwargs):
            if str(self) == str(path):
                raise denied()
            return _real(self, *args, **kwargs)

        monkeypatch.setattr(Path, method, patched)


def _make(case: str, path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if case == "folder in its place":
        path.mkdir()
    elif case == "missing":
        pass
    elif case == "symlink loop":
        os.symlink(path, path)
    elif case == "permission denied":
        path.write_text("[]")
        _deny(path, monkeypatch)
    elif case == "not UTF-8":
        path.write_bytes(b"\xff\xfe\x00\x80\x81 bad bytes \xc3\x28\n")
    elif case == "empty":
        path.write_bytes(b"")
    elif case == "nested 100,000 deep":
        path.write_text("[" * 100_000)


CASES = ["folder in its place", "missing", "symlink loop", "permission denied", "not UTF-8", "empty", "nested 100,000 deep"]


# A line of brackets is a (strange) scan name, not a fault of the scan list.
PAIRS = [(loader, case) for loader in LOADERS for case in CASES if (loader, case) != ("scans.txt", "nested 100,000 deep")]


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("loader", "case"), PAIRS, ids=[f"{lo}-{c}" for lo, c in PAIRS])
def test_loader_keeps_its_error_contract(loader: str, case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    name, load = LOADERS[loader]
    path = tmp_path / name
    _make(case, path, monkeypatch)
    try:
        load(path)
    except LangnavError as err:
        named = str(path) if loader != "scans.txt" or case not in ("missing", "symlink loop", "empty") else str(tmp_path)
        assert named in str(err), f"{loader}: the error does not name the file: {err}"
        assert "\n" not in str(err).strip()
        return
    # Only a text file that is legitimately empty may load (an empty scans.txt falls back to the folder listing).
    pytest.fail(f"{loader} accepted a file that is {case}")


@pytest.mark.fault(FAULT, expect="error")
def test_scan_list_unreadable_names_scans_txt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    from langnav.errors import DataError
    from langnav.world.connectivity import scan_names

    (tmp_path / "scans.txt").mkdir()
    with pytest.raises(DataError, match=rf"{tmp_path / 'scans.txt'}: cannot read the scan list \(Is a directory\)"):
        scan_names(tmp_path)


BOM = b"\xef\xbb\xbf"


@pytest.mark.fault(FAULT, expect="result")
def test_byte_order_mark_before_a_scan_list(tmp_path: Path):
    from langnav.world.connectivity import scan_names

    (tmp_path / "scans.txt").write_bytes(BOM + b"17DRP5sb8fy\n2n8kARJN3HM\n")
    assert scan_names(tmp_path) == ["17DRP5sb8fy", "2n8kARJN3HM"]


@pytest.mark.fault(FAULT, expect="result")
def test_byte_order_mark_before_a_vocabulary(tmp_path: Path):
    from langnav.text.vocab import SPECIALS, Tokenizer

    path = tmp_path / "vocab.txt"
    path.write_bytes(BOM + "".join(f"{t}\n" for t in (*SPECIALS, "kitchen")).encode())
    plain = tmp_path / "plain.txt"
    plain.write_text("".join(f"{t}\n" for t in (*SPECIALS, "kitchen")))
    assert Tokenizer.load(path).tokens == Tokenizer.load(plain).tokens


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(
    ("distance", "shown"), [(float("nan"), "nan"), (-3.5, "-3.5"), (float("inf"), "inf")], ids=["NaN", "negative", "infinite"]
)
def test_r2r_distance_must_be_finite_and_not_negative(distance: float, shown: str, tmp_path: Path):
    import json

    from langnav.errors import DataError
    from langnav.tasks.kit.episodes import load_r2r

    path = tmp_path / "R2R_val.json"
    item = {"scan": "s", "path_id": 1, "path": ["a", "b"], "heading": 0.0, "distance": distance, "instructions": ["go"]}
    path.write_text(json.dumps([item]))
    with pytest.raises(DataError, match=rf"{path}: item 0 \(path_id 1\): 'distance' must be a number .*got {shown}"):
        load_r2r(path)


def _priors_text() -> str:
    from langnav.world.houses.priors import DEFAULT_PRIORS

    return DEFAULT_PRIORS.read_text()


PRIOR_EDITS = {  # the shipped table with one line changed: (old, new, culprit)
    "room size negative": ("bathroom:     {size: [2.4, 3.6]}", "bathroom:     {size: [-2.4, 3.6]}", "rooms.bathroom: size [-2.4, 3.6]"),
    "room size reversed": ("bathroom:     {size: [2.4, 3.6]}", "bathroom:     {size: [3.6, 2.4]}", "shorter <= longer"),
    "room size a word": ("bathroom:     {size: [2.4, 3.6]}", "bathroom:     {size: [wide, 3.6]}", "malformed prior table (ValueError"),
    "room without a size": ("bathroom:     {size: [2.4, 3.6]}", "bathroom:     {}", "malformed prior table (KeyError"),
    "probability above 1": ("kitchen|dining room: 0.9", "kitchen|dining room: 1.9", "connect.dining room|kitchen: probability 1.9"),
    "probability NaN": ("kitchen|dining room: 0.9", "kitchen|dining room: .nan", "probability nan"),
    "adjacency infinite": ("kitchen|dining room: 5.0", "kitchen|dining room: .inf", "adjacency.dining room|kitchen: inf"),
    "object count negative": ("refrigerator: [0.95, 1]", "refrigerator: [0.95, -2]", "objects.kitchen.refrigerator: max count -2"),
    "object entry a number": ("refrigerator: [0.95, 1]", "refrigerator: 0.95", "malformed prior table (TypeError"),
    "colour out of range": ("red: [200, 40, 40]", "red: [300, 40, 40]", "colours.red: [300, 40, 40]"),
    "size scale zero": ("sizes: {small: 0.75,", "sizes: {small: 0,", "sizes.small: scale 0"),
    "floor section a list": ("  ground:\n    required:", "  ground: [1]\n  old_ground:\n    required:", "malformed prior table"),
}


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("edit", list(PRIOR_EDITS))
def test_house_priors_values_are_checked(edit: str, tmp_path: Path):
    from langnav.errors import DataError
    from langnav.world.houses.priors import load_priors

    old, new, culprit = PRIOR_EDITS[edit]
    text = _priors_text()
    assert old in text, f"the shipped priors.yaml no longer holds {old!r}"
    path = tmp_path / "priors.yaml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(DataError) as err:
        load_priors(path)
    assert str(err.value).startswith(f"{path}: ") and culprit in str(err.value), str(err.value)


@pytest.mark.fault(FAULT, expect="result")
def test_shipped_priors_pass_the_value_checks(tmp_path: Path):
    from langnav.world.houses.priors import DEFAULT_PRIORS, load_priors

    copy = tmp_path / "priors.yaml"
    copy.write_text(_priors_text())
    assert load_priors(copy) == load_priors(DEFAULT_PRIORS)


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("text", "culprit"), [("hello\nworld\n", "vectors of size 0"), ("hello 0.1 nan\nworld 1 2\n", "'hello' has a non-finite value")], ids=["no numbers", "NaN"])
def test_word_vectors_without_numbers_or_with_nan(text: str, culprit: str, tmp_path: Path):
    from langnav.errors import DataError
    from langnav.text.embeddings import load_vectors

    path = tmp_path / "vectors.txt"
    path.write_text(text)
    with pytest.raises(DataError, match=culprit) as err:
        load_vectors(path)
    assert str(path) in str(err.value)


HUGE = "1" + "0" * 400  # a JSON integer no float holds
HUGE_NUMBER_FILES = {  # loader: (file name, text with a huge integer, culprit)
    "connectivity JSON (past the digit limit)": ("s1_connectivity.json", "[" + "9" * 5000 + "]", "Exceeds the limit"),
    "zone graph (past the digit limit)": ("hzg.json", "{\"a\": " + "9" * 5000 + "}", "Exceeds the limit"),
    "R2R heading": ("R2R_val.json", '[{"scan": "s", "path_id": 1, "path": ["a"], "heading": ' + HUGE + ', "instructions": ["go"]}]', "'heading' must be a finite number"),
    "R2R distance": ("R2R_val.json", '[{"scan": "s", "path_id": 1, "path": ["a"], "heading": 0, "distance": ' + HUGE + ', "instructions": ["go"]}]', "'distance' must be a number"),
}
HUGE_LOADERS = {"connectivity JSON (past the digit limit)": _connectivity, "zone graph (past the digit limit)": _hzg, "R2R heading": _r2r, "R2R distance": _r2r}


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize("case", list(HUGE_NUMBER_FILES))
def test_huge_json_integers_name_the_file(case: str, tmp_path: Path):
    """Python refuses int literals past 4,300 digits with a ValueError, and float() of a smaller huge
    int overflows: both were tracebacks."""
    name, text, culprit = HUGE_NUMBER_FILES[case]
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(LangnavError, match=culprit) as err:
        HUGE_LOADERS[case](path)
    assert str(path) in str(err.value)


@pytest.mark.fault(FAULT, expect="error")
@pytest.mark.parametrize(("old", "new"), [("refrigerator: [0.95, 1]", "refrigerator: [0.95, 1.5]"), ("red: [200, 40, 40]", "red: [200.7, 40, 40]")], ids=["object count 1.5", "colour channel 200.7"])
def test_house_priors_whole_numbers_are_not_truncated(old: str, new: str, tmp_path: Path):
    from langnav.errors import DataError
    from langnav.world.houses.priors import load_priors

    path = tmp_path / "priors.yaml"
    path.write_text(_priors_text().replace(old, new, 1))
    with pytest.raises(DataError, match=r"is not a whole number") as err:
        load_priors(path)
    assert str(path) in str(err.value)
