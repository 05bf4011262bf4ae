"""RefCOCO in the refer-API layout: a tiny dataset written here (refs pickle, COCO instances, features)
read back as padded referring-expression scenes."""

from __future__ import annotations

import json
import pickle
import struct
from pathlib import Path

import h5py
import numpy as np
import pytest

from langnav.tasks.refexp.data import KINDS, Scenes
from langnav.tasks.refexp.refcoco import load_refcoco, read_features, read_refs

D = 6
IMAGES = [
    {"id": 1, "width": 640, "height": 480, "file_name": "COCO_train2014_000000000001.jpg"},
    {"id": 2, "width": 500, "height": 400, "file_name": "COCO_train2014_000000000002.jpg"},
    {"id": 3, "width": 320, "height": 240, "file_name": "COCO_train2014_000000000003.jpg"},
]
CATEGORIES = [{"id": 44, "name": "bottle"}, {"id": 1, "name": "person"}, {"id": 18, "name": "dog"}, {"id": 3, "name": "car"}]
# (ann_id, image_id, category_id, bbox)
ANNS = [
    (101, 1, 1, [10.0, 20.0, 100.0, 200.0]),
    (102, 1, 1, [300.0, 40.0, 120.0, 300.0]),
    (103, 1, 18, [0.0, 0.0, 640.0, 480.0]),
    (104, 1, 44, [500.5, 100.25, 30.0, 60.0]),
    (201, 2, 3, [0.0, 100.0, 250.0, 150.0]),
    (202, 2, 3, [250.0, 100.0, 250.0, 150.0]),
    (203, 2, 1, [100.0, 50.0, 50.0, 300.0]),
    (301, 3, 18, [10.0, 10.0, 50.0, 50.0]),
    (302, 3, 18, [70.0, 10.0, 50.0, 50.0]),
    (303, 3, 1, [130.0, 10.0, 50.0, 100.0]),
    (304, 3, 44, [200.0, 100.0, 20.0, 40.0]),
    (305, 3, 3, [0.0, 150.0, 320.0, 90.0]),
]


def sentence(sid: int, text: str) -> dict:
    return {"sent": text, "raw": text.capitalize() + ".", "tokens": text.split(), "sent_id": sid}


def make_refs() -> list[dict]:
    rows = [
        (0, 102, 1, "train", 1, [(10, "man on the right"), (11, "guy in red")]),
        (1, 203, 2, "train", 1, [(12, "person between the cars")]),
        (2, 301, 3, "val", 18, [(13, "left dog"), (14, "dog on the far left")]),
        (3, 305, 3, "testA", 3, [(15, "car at the bottom")]),
    ]
    return [
        {
            "ref_id": ref_id,
            "ann_id": ann_id,
            "image_id": image_id,
            "split": split,
            "category_id": cat,
            "sent_ids": [s for s, _ in sents],
            "sentences": [sentence(s, t) for s, t in sents],
            "file_name": f"COCO_train2014_{image_id:012d}_{ann_id}.jpg",
        }
        for ref_id, ann_id, image_id, split, cat, sents in rows
    ]


def make_instances() -> dict:
    return {
        "images": IMAGES,
        "annotations": [
            {"id": a, "image_id": i, "category_id": c, "bbox": b, "area": b[2] * b[3] * 0.7, "iscrowd": 0, "segmentation": []}
            for a, i, c, b in ANNS
        ],
        "categories": CATEGORIES,
    }


def feature_of(ann_id: int) -> np.ndarray:
    """A recognisable feature vector per annotation: ann_id + index / 8."""
    return (ann_id + np.arange(D) / 8.0).astype(np.float32)


def write_tsv(path: Path, ids: list[int], header: bool = False) -> Path:
    lines = ["ann_id\t" + "\t".join(f"f{j}" for j in range(D))] if header else []
    lines += [f"{a}\t" + "\t".join(repr(float(v)) for v in feature_of(a)) for a in ids]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_dataset(root: Path, refs: list | None = None, instances: dict | None = None, dataset: str = "refcoco", split_by: str = "unc") -> Path:
    folder = root / dataset
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"refs({split_by}).p", "wb") as f:
        pickle.dump(make_refs() if refs is None else refs, f, protocol=2)
    (folder / "instances.json").write_text(json.dumps(make_instances() if instances is None else instances))
    return root


@pytest.fixture
def tiny(tmp_path: Path) -> tuple[Path, Path]:
    root = write_dataset(tmp_path / "refer_data")
    feats = write_tsv(tmp_path / "feats.tsv", [a for a, *_ in ANNS])
    return root, feats


SPLITS3 = ("train", "val", "testA")


@pytest.fixture
def loaded(tiny) -> dict[str, Scenes]:
    root, feats = tiny
    return load_refcoco(root, features=feats, splits=SPLITS3)


def candidates_of(image_id: int) -> list[int]:
    return [a for a, i, *_ in ANNS if i == image_id]


# ----- shapes, padding, targets ----------------------------------------------------------------------
def test_splits_and_shapes(loaded) -> None:
    assert list(loaded) == list(SPLITS3)
    train, val, test = loaded["train"], loaded["val"], loaded["testA"]
    assert len(train) == 3 and len(val) == 2 and len(test) == 1  # one scene per sentence
    assert train.visual.shape == (3, 4, D) and train.visual.dtype == np.float32
    assert train.location.shape == (3, 4, 5) and train.location.dtype == np.float32
    assert train.mask.shape == (3, 4) and train.mask.dtype == bool
    assert train.category.dtype == np.int64 and train.target.dtype == np.int64 and train.kind.dtype == np.int64
    assert val.visual.shape == (2, 5, D) and test.visual.shape == (1, 5, D)
    for s in loaded.values():
        assert (s.kind == KINDS.index("sparse")).all()
        assert len(s.expressions) == len(s.ids) == len(s)


def test_padding_and_masks(loaded) -> None:
    train = loaded["train"]
    np.testing.assert_array_equal(train.count, [4, 4, 3])
    np.testing.assert_array_equal(train.mask, [[1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 0]])
    assert train.category[2, 3] == -1
    assert (train.visual[2, 3] == 0).all() and (train.location[2, 3] == 0).all()
    assert (train.category[train.mask] >= 0).all()
    np.testing.assert_array_equal(loaded["val"].count, [5, 5])


def test_one_scene_per_sentence_in_file_order(loaded) -> None:
    assert loaded["train"].ids == ["0_10", "0_11", "1_12"]
    assert loaded["train"].expressions == ["man on the right", "guy in red", "person between the cars"]
    assert loaded["val"].ids == ["2_13", "2_14"] and loaded["testA"].ids == ["3_15"]
    assert loaded["testA"].expressions == ["car at the bottom"]


def test_targets_point_at_the_refs_annotation(loaded) -> None:
    refs = {r["ref_id"]: r for r in make_refs()}
    for s in loaded.values():
        for i, sid in enumerate(s.ids):
            ref = refs[int(sid.split("_")[0])]
            cands = candidates_of(ref["image_id"])
            assert s.target[i] == cands.index(ref["ann_id"])
            assert s.mask[i, s.target[i]]
            np.testing.assert_array_equal(s.visual[i, s.target[i]], feature_of(ref["ann_id"]))
    np.testing.assert_array_equal(loaded["train"].target, [1, 1, 2])


def test_features_aligned_with_annotation_ids(loaded) -> None:
    train = loaded["train"]
    for j, a in enumerate(candidates_of(1)):
        np.testing.assert_array_equal(train.visual[0, j], feature_of(a))
    assert train.visual[1, 3, 2] == pytest.approx(104.25)  # ann 104, index 2
    assert loaded["val"].visual[0, 4, 5] == pytest.approx(305.625)


def test_locations_are_bbox_over_image_size(loaded) -> None:
    sizes = {img["id"]: (img["width"], img["height"]) for img in IMAGES}
    bbox = {a: b for a, _, _, b in ANNS}
    for split, scene, image_id in (("train", 0, 1), ("train", 2, 2), ("val", 0, 3)):
        W, H = sizes[image_id]
        for j, a in enumerate(candidates_of(image_id)):
            x, y, w, h = bbox[a]
            want = [x / W, y / H, (x + w) / W, (y + h) / H, w * h / (W * H)]
            np.testing.assert_allclose(loaded[split].location[scene, j], want, rtol=1e-6)
    np.testing.assert_allclose(loaded["train"].location[0, 2], [0, 0, 1, 1, 1])  # the whole image


def test_category_is_index_among_sorted_category_ids(loaded) -> None:
    order = sorted(c["id"] for c in CATEGORIES)  # [1, 3, 18, 44]
    cat = {a: c for a, _, c, _ in ANNS}
    want = [order.index(cat[a]) for a in candidates_of(1)]
    np.testing.assert_array_equal(loaded["train"].category[0], want)
    np.testing.assert_array_equal(loaded["val"].category[0], [2, 2, 0, 3, 1])


def test_splits_honoured(tiny) -> None:
    root, feats = tiny
    only = load_refcoco(root, features=feats, splits=("val",))
    assert list(only) == ["val"] and only["val"].ids == ["2_13", "2_14"]
    two = load_refcoco(root, features=feats, splits=["testA", "train"])
    assert list(two) == ["testA", "train"] and len(two["train"]) == 3


def test_only_the_requested_splits_need_features(tmp_path: Path) -> None:
    root = write_dataset(tmp_path / "data")
    feats = write_tsv(tmp_path / "val_only.tsv", candidates_of(3))
    out = load_refcoco(root, features=feats, splits=("val", "testA"))
    assert len(out["val"]) == 2 and len(out["testA"]) == 1


def test_other_dataset_and_split_by(tmp_path: Path) -> None:
    refs = make_refs()
    for r in refs:
        r["split"] = {"testA": "test"}.get(r["split"], r["split"])
    root = write_dataset(tmp_path / "data", refs=refs, dataset="refcocog", split_by="umd")
    feats = write_tsv(tmp_path / "f.tsv", [a for a, *_ in ANNS])
    out = load_refcoco(root, "refcocog", "umd", features=feats, splits=("train", "val", "test"))
    assert out["test"].ids == ["3_15"]


# ----- feature layouts -------------------------------------------------------------------------------
def assert_same(a: dict[str, Scenes], b: dict[str, Scenes]) -> None:
    assert list(a) == list(b)
    for k in a:
        for field in ("visual", "location", "mask", "category", "target", "count", "kind"):
            np.testing.assert_array_equal(getattr(a[k], field), getattr(b[k], field), err_msg=f"{k}.{field}")
        assert a[k].ids == b[k].ids and a[k].expressions == b[k].expressions


def test_tsv_with_header_line(tiny, loaded, tmp_path: Path) -> None:
    root, _ = tiny
    feats = write_tsv(tmp_path / "header.tsv", [a for a, *_ in ANNS][::-1], header=True)
    assert_same(load_refcoco(root, features=feats, splits=SPLITS3), loaded)


def test_hdf5_matrix_and_ids(tiny, loaded, tmp_path: Path) -> None:
    root, _ = tiny
    ids = [a for a, *_ in ANNS][::-1] + [999]
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f["ids"] = np.array(ids, np.int64)
        f["features"] = np.stack([feature_of(a) for a in ids]).astype(np.float64)
    assert_same(load_refcoco(root, features=tmp_path / "m.h5", splits=SPLITS3), loaded)


def test_hdf5_dataset_per_annotation(tiny, loaded, tmp_path: Path) -> None:
    root, _ = tiny
    with h5py.File(tmp_path / "d.h5", "w") as f:
        for k, (a, *_) in enumerate(ANNS):
            v = feature_of(a)
            f[str(a)] = v[None] if k % 2 else v  # (D,) and (1, D) both read
    assert_same(load_refcoco(root, features=tmp_path / "d.h5", splits=SPLITS3), loaded)


def test_read_features_keeps_only_the_asked_ids(tmp_path: Path) -> None:
    feats = write_tsv(tmp_path / "f.tsv", [101, 102, 103])
    out = read_features(feats, [103, 101])
    assert sorted(out) == [101, 103] and out[103].dtype == np.float32
    np.testing.assert_array_equal(out[101], feature_of(101))


# ----- the refs pickle -------------------------------------------------------------------------------
def py2_pickle(obj) -> bytes:
    """``obj`` pickled as Python 2's cPickle (protocol 2) does: str as 8-bit byte strings
    (SHORT_BINSTRING / BINSTRING), which Python 3 cannot write itself without a global."""
    out = bytearray(b"\x80\x02")

    def put(o) -> None:
        if o is None:
            out.extend(b"N")
        elif isinstance(o, bool):
            out.extend(b"\x88" if o else b"\x89")
        elif isinstance(o, int):
            out.extend(b"J" + struct.pack("<i", o))
        elif isinstance(o, float):
            out.extend(b"G" + struct.pack(">d", o))
        elif isinstance(o, str):
            raw = o.encode("utf-8")
            out.extend((b"U" + bytes([len(raw)])) if len(raw) < 256 else (b"T" + struct.pack("<i", len(raw))))
            out.extend(raw)
        elif isinstance(o, list):
            out.extend(b"](")
            for v in o:
                put(v)
            out.extend(b"e")
        elif isinstance(o, dict):
            out.extend(b"}(")
            for k, v in o.items():
                put(k), put(v)
            out.extend(b"u")
        else:
            raise TypeError(type(o))

    put(obj)
    out.extend(b".")
    return bytes(out)


def test_python2_pickle_decodes_to_str(tmp_path: Path) -> None:
    refs = make_refs()
    refs[0]["sentences"][1]["sent"] = "the café chair"
    root = write_dataset(tmp_path / "data")
    (root / "refcoco" / "refs(unc).p").write_bytes(py2_pickle(refs))
    back = read_refs(root / "refcoco" / "refs(unc).p")
    assert isinstance(next(iter(back[0])), str)
    assert back[0]["sentences"][1]["sent"] == "the café chair" and back[0]["split"] == "train"
    feats = write_tsv(tmp_path / "f.tsv", [a for a, *_ in ANNS])
    out = load_refcoco(root, features=feats, splits=SPLITS3)
    assert out["train"].expressions[1] == "the café chair" and out["train"].ids[1] == "0_11"


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
def test_python3_pickles_of_any_protocol(tmp_path: Path, protocol: int) -> None:
    path = tmp_path / "refs(unc).p"
    path.write_bytes(pickle.dumps(make_refs(), protocol=protocol))
    assert read_refs(path) == make_refs()
