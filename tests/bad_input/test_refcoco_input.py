"""RefCOCO (refer-API layout) on bad input: missing files, unsafe or broken pickles, refs that do not
match instances.json, bad boxes and broken feature files each give one clear DataError naming the
file, the record and the fault; a malicious pickle is refused before anything in it runs."""

from __future__ import annotations

import builtins
import json
import os
import pickle
from pathlib import Path

import h5py
import numpy as np
import pytest

from langnav.errors import DataError, InvalidArgumentError
from langnav.tasks.refexp.refcoco import load_refcoco, read_refs

D = 4
SPLITS3 = ("train", "val", "testA")


def refs() -> list[dict]:
    def ref(ref_id, ann_id, image_id, split, sents):
        return {
            "ref_id": ref_id,
            "ann_id": ann_id,
            "image_id": image_id,
            "split": split,
            "category_id": 1,
            "sent_ids": [s for s, _ in sents],
            "sentences": [{"sent": t, "raw": t, "tokens": t.split(), "sent_id": s} for s, t in sents],
        }

    return [
        ref(0, 102, 1, "train", [(10, "man on the right"), (11, "guy in red")]),
        ref(1, 203, 2, "train", [(12, "person between the cars")]),
        ref(2, 301, 3, "val", [(13, "left dog")]),
        ref(3, 302, 3, "testA", [(14, "right dog")]),
    ]


def instances() -> dict:
    anns = [
        (101, 1, [10, 20, 100, 200]),
        (102, 1, [300, 40, 120, 300]),
        (103, 1, [0, 0, 640, 480]),
        (201, 2, [0, 100, 250, 150]),
        (202, 2, [250, 100, 250, 150]),
        (203, 2, [100, 50, 50, 300]),
        (301, 3, [10, 10, 50, 50]),
        (302, 3, [70, 10, 50, 50]),
        (303, 3, [130, 10, 50, 100]),
    ]
    return {
        "images": [
            {"id": 1, "width": 640, "height": 480, "file_name": "a.jpg"},
            {"id": 2, "width": 500, "height": 400, "file_name": "b.jpg"},
            {"id": 3, "width": 320, "height": 240, "file_name": "c.jpg"},
        ],
        "annotations": [{"id": a, "image_id": i, "category_id": 1 + a % 3, "bbox": b, "area": b[2] * b[3]} for a, i, b in anns],
        "categories": [{"id": 1, "name": "person"}, {"id": 2, "name": "dog"}, {"id": 3, "name": "car"}],
    }


ANN_IDS = [a["id"] for a in instances()["annotations"]]


def tsv_lines(ids=ANN_IDS) -> list[str]:
    return [f"{a}\t" + "\t".join(str(a + j / 4) for j in range(D)) for a in ids]


class Tiny:
    """A tiny refer-layout dataset in a temporary folder, rewritten piece by piece by each test."""

    def __init__(self, tmp: Path) -> None:
        self.root = tmp / "refer_data"
        self.folder = self.root / "refcoco"
        self.folder.mkdir(parents=True)
        self.refs_path = self.folder / "refs(unc).p"
        self.instances_path = self.folder / "instances.json"
        self.features = tmp / "feats.tsv"
        self.write_refs(refs())
        self.write_instances(instances())
        self.write_features(tsv_lines())

    def write_refs(self, data) -> None:
        self.refs_path.write_bytes(pickle.dumps(data, protocol=2))

    def write_instances(self, data) -> None:
        self.instances_path.write_text(json.dumps(data))

    def write_features(self, lines: list[str]) -> None:
        self.features.write_text("\n".join(lines) + "\n")

    def load(self, **kw):
        kw.setdefault("features", self.features)
        kw.setdefault("splits", SPLITS3)
        return load_refcoco(self.root, **kw)


@pytest.fixture
def tiny(tmp_path: Path) -> Tiny:
    return Tiny(tmp_path)


def one_line(err: pytest.ExceptionInfo, *culprits: object) -> str:
    text = str(err.value)
    assert "\n" not in text, text
    assert "Traceback" not in text
    for c in culprits:
        assert str(c) in text, f"{c!r} not in {text!r}"
    return text


def fails(tiny: Tiny, *culprits: object, error: type = DataError, **kw) -> str:
    with pytest.raises(error) as err:
        tiny.load(**kw)
    return one_line(err, *culprits)


# ----- files and layout -----------------------------------------------------------------------------
@pytest.mark.fault("refcoco files")
def test_missing_refs_file_lists_the_layout(tiny) -> None:
    tiny.refs_path.rename(tiny.folder / "refs(google).p")
    fails(tiny, "refs(unc).p", "missing", "<root>/<dataset>/refs(<split_by>).p", "instances.json", "refs(google).p")


@pytest.mark.fault("refcoco files")
def test_missing_instances(tiny) -> None:
    tiny.instances_path.unlink()
    fails(tiny, tiny.instances_path, "missing", "refer layout")


@pytest.mark.fault("refcoco files")
def test_missing_root_folder(tmp_path) -> None:
    with pytest.raises(DataError) as err:
        load_refcoco(tmp_path / "nowhere", features=tmp_path / "f.tsv")
    one_line(err, "refs(unc).p", "instances.json", "is not a folder")


@pytest.mark.fault("refcoco files")
def test_wrong_dataset_name(tiny) -> None:
    fails(tiny, "refcoco+", "has no refcoco+/ folder", dataset="refcoco+")


@pytest.mark.fault("refcoco files")
def test_missing_feature_file(tiny) -> None:
    tiny.features.unlink()
    fails(tiny, tiny.features, "feature file does not exist")


@pytest.mark.fault("refcoco files")
def test_unknown_split_lists_the_present_ones(tiny) -> None:
    fails(tiny, "no split 'testB'", "'train', 'val', 'testA'", tiny.refs_path, splits=("train", "testB"))


@pytest.mark.fault("refcoco files")
def test_default_splits_on_a_dataset_without_testB(tiny) -> None:
    with pytest.raises(DataError) as err:
        load_refcoco(tiny.root, features=tiny.features)
    one_line(err, "'testB'", "'testA'")


@pytest.mark.fault("refcoco files")
def test_empty_split_list(tiny) -> None:
    fails(tiny, "splits is empty", error=InvalidArgumentError, splits=())


@pytest.mark.fault("refcoco files")
def test_ref_annotation_not_in_instances(tiny) -> None:
    data = refs()
    data[2]["ann_id"] = 999
    tiny.write_refs(data)
    fails(tiny, tiny.refs_path, "ref_id 2", "ann_id 999", "instances.json")


@pytest.mark.fault("refcoco files")
def test_ref_image_not_in_instances(tiny) -> None:
    data = refs()
    data[1]["image_id"] = 77
    tiny.write_refs(data)
    fails(tiny, "ref_id 1", "image_id 77", "not among the images")


@pytest.mark.fault("refcoco files")
def test_image_without_annotations(tiny) -> None:
    inst = instances()
    inst["images"].append({"id": 4, "width": 100, "height": 100, "file_name": "d.jpg"})
    tiny.write_instances(inst)
    data = refs()
    data[3]["image_id"] = 4
    tiny.write_refs(data)
    fails(tiny, "ref_id 3", "image 4 has no annotations")


@pytest.mark.fault("refcoco files")
def test_ref_annotation_of_another_image(tiny) -> None:
    data = refs()
    data[0]["ann_id"] = 301
    tiny.write_refs(data)
    fails(tiny, "ref_id 0", "ann_id 301 belongs to image 3", "not to image 1")


@pytest.mark.fault("refcoco files")
def test_ref_without_sentences_field(tiny) -> None:
    data = refs()
    del data[1]["sentences"]
    tiny.write_refs(data)
    fails(tiny, "ref_id 1", "no 'sentences' field")


@pytest.mark.fault("refcoco files")
def test_sentence_without_text(tiny) -> None:
    data = refs()
    del data[0]["sentences"][1]["sent"]
    tiny.write_refs(data)
    fails(tiny, "ref_id 0 sentences[1]", "no 'sent' field")


@pytest.mark.fault("refcoco files")
@pytest.mark.parametrize("bbox, fault", [([10, 10, 0, 20], "non-positive size"), ([10, 10, 20, -5], "non-positive size")])
def test_bbox_of_non_positive_size(tiny, bbox, fault) -> None:
    inst = instances()
    inst["annotations"][4]["bbox"] = bbox  # ann 202, a candidate (not the target) of ref 1
    tiny.write_instances(inst)
    fails(tiny, tiny.instances_path, "annotation 202 (image 2)", fault)


@pytest.mark.fault("refcoco files")
@pytest.mark.parametrize("bbox", [[600, 10, 60, 20], [-20, 10, 20, 20], [10, 400, 20, 100]])
def test_bbox_outside_the_image(tiny, bbox) -> None:
    inst = instances()
    inst["annotations"][0]["bbox"] = bbox  # ann 101 in the 640 x 480 image 1
    tiny.write_instances(inst)
    fails(tiny, "annotation 101 (image 1)", "outside the 640 x 480 image")


@pytest.mark.fault("refcoco files", expect="result")
def test_bbox_overhanging_by_rounding_is_clipped(tiny) -> None:
    inst = instances()
    inst["annotations"][0]["bbox"] = [600.0, 0.0, 40.5, 480.3]
    tiny.write_instances(inst)
    out = tiny.load()
    np.testing.assert_allclose(out["train"].location[0, 0], [600 / 640, 0, 1, 1, 40 / 640], rtol=1e-6)


@pytest.mark.fault("refcoco files")
def test_malformed_bbox(tiny) -> None:
    inst = instances()
    inst["annotations"][1]["bbox"] = [1, 2, 3]
    tiny.write_instances(inst)
    fails(tiny, "annotation 102", "bbox must be [x, y, w, h]")


@pytest.mark.fault("refcoco files")
def test_annotation_of_unknown_category(tiny) -> None:
    inst = instances()
    inst["annotations"][3]["category_id"] = 90
    tiny.write_instances(inst)
    fails(tiny, "annotation 201", "category_id 90")


@pytest.mark.fault("refcoco files")
def test_instances_not_json(tiny) -> None:
    tiny.instances_path.write_text('{"images": [')
    fails(tiny, tiny.instances_path, "not valid JSON")


@pytest.mark.fault("refcoco files")
def test_instances_without_annotations_list(tiny) -> None:
    inst = instances()
    del inst["annotations"]
    tiny.write_instances(inst)
    fails(tiny, "'annotations'", "COCO instances layout")


# ----- the refs pickle ------------------------------------------------------------------------------
class Evil:
    def __init__(self, reduce):
        self._reduce = reduce

    def __reduce__(self):
        return self._reduce


@pytest.mark.fault("refcoco pickle")
@pytest.mark.parametrize("protocol", [0, 2, 4])
def test_malicious_pickle_is_refused_before_it_runs(tiny, tmp_path, protocol) -> None:
    pwned = tmp_path / "pwned"
    data = refs()
    data[1]["sentences"] = Evil((builtins.open, (str(pwned), "w")))
    tiny.refs_path.write_bytes(pickle.dumps(data, protocol=protocol))
    text = fails(tiny, tiny.refs_path, "refused", f"global {builtins.open.__module__}.open")  # io.open
    assert "nothing in it was run" in text
    assert not pwned.exists()


@pytest.mark.fault("refcoco pickle")
def test_hand_written_builtins_open_pickle_is_refused(tiny, tmp_path) -> None:
    pwned = tmp_path / "pwned"
    tiny.refs_path.write_bytes(b"cbuiltins\nopen\n(V" + str(pwned).encode() + b"\nVw\ntR.")
    fails(tiny, tiny.refs_path, "refused", "global builtins.open")
    assert not pwned.exists()


@pytest.mark.fault("refcoco pickle")
def test_os_system_pickle_is_refused(tiny, tmp_path) -> None:
    pwned = tmp_path / "pwned_by_shell"
    tiny.refs_path.write_bytes(pickle.dumps([Evil((os.system, (f"touch {pwned}",)))], protocol=2))
    with pytest.raises(DataError) as err:
        read_refs(tiny.refs_path)
    one_line(err, tiny.refs_path, "refused", f"{os.system.__module__}.system")
    assert not pwned.exists()


@pytest.mark.fault("refcoco pickle")
def test_numpy_in_the_pickle_is_refused(tiny) -> None:
    data = refs()
    data[0]["ann_id"] = np.int64(102)
    tiny.write_refs(data)
    fails(tiny, "refused", "global numpy")


@pytest.mark.fault("refcoco pickle")
def test_persistent_id_is_refused(tiny) -> None:
    import io

    buf = io.BytesIO()
    pickler = pickle.Pickler(buf, protocol=2)
    pickler.persistent_id = lambda obj: "ext" if obj == "man on the right" else None
    pickler.dump(refs())
    tiny.refs_path.write_bytes(buf.getvalue())
    fails(tiny, "refused", "persistent object")


@pytest.mark.fault("refcoco pickle")
def test_truncated_pickle(tiny) -> None:
    tiny.refs_path.write_bytes(pickle.dumps(refs(), protocol=2)[:-40])
    fails(tiny, tiny.refs_path, "not a readable pickle")


@pytest.mark.fault("refcoco pickle")
def test_not_a_pickle(tiny) -> None:
    tiny.refs_path.write_text("ref_id,ann_id\n0,102\n")
    fails(tiny, tiny.refs_path, "not a readable pickle")


@pytest.mark.fault("refcoco pickle")
def test_pickle_of_a_dict_not_a_list(tiny) -> None:
    tiny.write_refs({"refs": refs()})
    fails(tiny, "expected a list of ref dicts, found dict")


@pytest.mark.fault("refcoco pickle")
def test_ref_that_is_not_a_dict(tiny) -> None:
    tiny.write_refs(refs() + [[1, 2, 3]])
    fails(tiny, "refs[4]", "expected a dict")


@pytest.mark.fault("refcoco pickle")
def test_non_integer_ann_id(tiny) -> None:
    data = refs()
    data[0]["ann_id"] = "102"
    tiny.write_refs(data)
    fails(tiny, "ref_id 0", "ann_id must be an integer")


# ----- features -------------------------------------------------------------------------------------
@pytest.mark.fault("refcoco features")
def test_missing_feature_row_names_the_id(tiny) -> None:
    tiny.write_features(tsv_lines([a for a in ANN_IDS if a != 202]))
    fails(tiny, tiny.features, "ann_id 202", "no feature row for annotation id 202")


@pytest.mark.fault("refcoco features")
def test_rows_of_different_lengths(tiny) -> None:
    lines = tsv_lines()
    lines[5] += "\t1.0"
    tiny.write_features(lines)
    fails(tiny, tiny.features, "line 6", f"{D + 1} feature values", f"line 1 has {D}")


@pytest.mark.fault("refcoco features")
def test_nan_feature(tiny) -> None:
    lines = tsv_lines()
    lines[6] = "301\t0.1\tnan\t0.3\t0.4"
    tiny.write_features(lines)
    fails(tiny, tiny.features, "ann_id 301", "non-finite", "index 1")


@pytest.mark.fault("refcoco features")
def test_non_numeric_feature(tiny) -> None:
    lines = tsv_lines()
    lines[0] = "101\t0.1\tabc\t0.3\t0.4"
    tiny.write_features(lines)
    fails(tiny, "line 1", "annotation 101", "not a number")


@pytest.mark.fault("refcoco features")
def test_non_integer_annotation_id(tiny) -> None:
    lines = tsv_lines()
    lines[2] = "x103\t0.1\t0.2\t0.3\t0.4"
    tiny.write_features(lines)
    fails(tiny, "line 3", "integer annotation id", "'x103'")


@pytest.mark.fault("refcoco features")
def test_duplicate_feature_row(tiny) -> None:
    tiny.write_features(tsv_lines() + tsv_lines([202]))
    fails(tiny, "duplicate row for annotation 202", "first on line 5")


@pytest.mark.fault("refcoco features")
def test_empty_feature_file(tiny) -> None:
    tiny.features.write_text("")
    fails(tiny, tiny.features, "no rows")


@pytest.mark.fault("refcoco features")
def test_binary_feature_file(tiny) -> None:
    tiny.features.write_bytes(b"\xff\xfe\x00garbage")
    fails(tiny, "neither an HDF5 file nor UTF-8 TSV")


@pytest.mark.fault("refcoco features")
def test_hdf5_matrix_missing_an_id(tiny, tmp_path) -> None:
    ids = [a for a in ANN_IDS if a != 303]
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f["ids"] = np.array(ids)
        f["features"] = np.ones((len(ids), D), np.float32)
    fails(tiny, "m.h5", "ann_id 303", features=tmp_path / "m.h5")


@pytest.mark.fault("refcoco features")
def test_hdf5_matrix_shape_mismatch(tiny, tmp_path) -> None:
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f["ids"] = np.array(ANN_IDS)
        f["features"] = np.ones((len(ANN_IDS) - 1, D), np.float32)
    fails(tiny, "dataset features", "to match 'ids'", features=tmp_path / "m.h5")


@pytest.mark.fault("refcoco features")
def test_hdf5_infinite_feature(tiny, tmp_path) -> None:
    feats = np.ones((len(ANN_IDS), D), np.float32)
    feats[ANN_IDS.index(203), 2] = np.inf
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f["ids"] = np.array(ANN_IDS)
        f["features"] = feats
    fails(tiny, "ann_id 203", "non-finite", features=tmp_path / "m.h5")


@pytest.mark.fault("refcoco features")
def test_hdf5_datasets_of_different_lengths(tiny, tmp_path) -> None:
    with h5py.File(tmp_path / "d.h5", "w") as f:
        for a in ANN_IDS:
            f[str(a)] = np.ones(D + (a == 202), np.float32)
    fails(tiny, "dataset 202", "rows of different lengths", features=tmp_path / "d.h5")


@pytest.mark.fault("refcoco features")
def test_hdf5_integer_dataset(tiny, tmp_path) -> None:
    with h5py.File(tmp_path / "d.h5", "w") as f:
        for a in ANN_IDS:
            f[str(a)] = np.ones(D, np.int32)
    fails(tiny, "dtype int32 is not a float type", features=tmp_path / "d.h5")
