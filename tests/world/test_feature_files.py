"""Precomputed feature files: the R2R TSV layout and the per-viewpoint HDF5 layout."""

from __future__ import annotations

import base64
import csv
from pathlib import Path

import h5py
import numpy as np
import pytest

from langnav.errors import DataError
from langnav.features import FeatureStore, HDF5Features, TSVFeatures, write_hdf5, write_tsv
from langnav.world import Scan, World

D = 8


def make_scan(name: str, ids: list[str]) -> Scan:
    n = len(ids)
    positions = np.stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)], axis=1)
    edges = np.array([[i, i + 1] for i in range(n - 1)], dtype=np.int64).reshape(-1, 2)
    return Scan(
        name=name,
        viewpoints=np.array(ids),
        positions=positions,
        heights=np.full(n, 1.5),
        edges=edges,
        visible=np.zeros((0, 2), dtype=np.int64),
    )


@pytest.fixture
def world() -> World:
    return World([make_scan("scanA", ["a0", "a1", "a2"]), make_scan("scanB", ["b0", "b1"])])


def random_features(world: World, dim: int = D, seed: int = 0) -> dict[tuple[str, str], np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        (scan.name, str(vp)): rng.standard_normal((36, dim)).astype(np.float32)
        for scan in world.scans
        for vp in scan.viewpoints
    }


def expected_table(world: World, feats: dict[tuple[str, str], np.ndarray]) -> np.ndarray:
    """The table built by hand from global indices, independently of the stores."""
    dim = next(iter(feats.values())).shape[1]
    out = np.zeros((world.num_viewpoints, 36, dim), dtype=np.float32)
    for (scan, vp), arr in feats.items():
        out[world.global_index(scan, vp)] = arr
    return out


def shuffled_rows(feats: dict[tuple[str, str], np.ndarray], seed: int = 1) -> list[tuple[str, str, np.ndarray]]:
    rows = [(s, v, a) for (s, v), a in feats.items()]
    order = np.random.default_rng(seed).permutation(len(rows))
    return [rows[i] for i in order]


def hand_line(scan: str, vp: str, arr: np.ndarray, extra: str = "") -> str:
    blob = base64.b64encode(arr.astype(np.float32).tobytes()).decode("ascii")
    return "\t".join([scan, vp, "640", "480", "60", blob]) + extra + "\n"


def write_lines(path: Path, lines: list[str]) -> Path:
    path.write_text("".join(lines))
    return path


# ----- TSV: layout and round trips -----------------------------------------------------------
def test_tsv_writer_round_trip_in_global_order(tmp_path: Path, world: World) -> None:
    feats = random_features(world)
    extra = np.ones((36, D), dtype=np.float32)
    path = tmp_path / "feats.tsv"
    # Rows out of order, plus a scan the world does not have.
    n = write_tsv(path, shuffled_rows(feats) + [("otherScan", "x0", extra)])
    assert n == 6
    store = TSVFeatures(path)
    assert isinstance(store, FeatureStore)
    assert store.dim == D
    assert len(store) == 6 and ("otherScan", "x0") in store
    table = store.table(world)
    assert table.dtype == np.float32 and table.shape == (5, 36, D)
    np.testing.assert_array_equal(table, expected_table(world, feats))
    # Spot-check the global order directly: scanB's second viewpoint is global index 3 + 1.
    np.testing.assert_array_equal(table[4], feats[("scanB", "b1")])
    np.testing.assert_array_equal(table[0], feats[("scanA", "a0")])


def test_tsv_hand_written_layout_loads(tmp_path: Path, world: World) -> None:
    feats = random_features(world, seed=3)
    path = write_lines(tmp_path / "hand.tsv", [hand_line(s, v, a) for (s, v), a in feats.items()])
    store = TSVFeatures(path, dim=D)
    np.testing.assert_array_equal(store.table(world), expected_table(world, feats))


def test_tsv_writer_line_is_exactly_the_r2r_layout(tmp_path: Path) -> None:
    arr = np.random.default_rng(5).standard_normal((36, 4)).astype(np.float32)
    path = tmp_path / "one.tsv"
    write_tsv(path, [("scanA", "a0", arr)])
    assert path.read_text() == hand_line("scanA", "a0", arr)
    fields = path.read_text().rstrip("\n").split("\t")
    assert fields[:5] == ["scanA", "a0", "640", "480", "60"]
    decoded = np.frombuffer(base64.b64decode(fields[5]), dtype=np.float32).reshape(36, 4)
    np.testing.assert_array_equal(decoded, arr)
    write_tsv(path, [("scanA", "a0", arr)], image_w=1280, image_h=1024, vfov=90)
    assert path.read_text().split("\t")[2:5] == ["1280", "1024", "90"]


def test_tsv_float64_input_is_written_as_float32(tmp_path: Path) -> None:
    arr = np.linspace(-1, 1, 36 * 3).reshape(36, 3)
    path = tmp_path / "f64.tsv"
    write_tsv(path, [("scanA", "a0", arr)])
    store = TSVFeatures(path)
    assert store.dim == 3
    np.testing.assert_array_equal(store.features[("scanA", "a0")], arr.astype(np.float32))


def test_tsv_resnet_sized_features_load(tmp_path: Path) -> None:
    # A 36 x 2048 field is past csv's default size limit; start from that default.
    previous = csv.field_size_limit(131072)
    try:
        check_resnet_sized(tmp_path)
    finally:
        csv.field_size_limit(max(previous, csv.field_size_limit()))


def check_resnet_sized(tmp_path: Path) -> None:
    w = World([make_scan("scanA", ["a0", "a1", "a2"])])
    feats = random_features(w, dim=2048, seed=7)
    path = write_lines(tmp_path / "resnet.tsv", [hand_line(s, v, a) for (s, v), a in feats.items()])
    store = TSVFeatures(path)
    assert store.dim == 2048
    table = store.table(w)
    assert table.shape == (3, 36, 2048)
    np.testing.assert_array_equal(table, expected_table(w, feats))


# ----- TSV: faults ---------------------------------------------------------------------------
def good_lines(n: int = 3, dim: int = D) -> list[str]:
    rng = np.random.default_rng(11)
    return [hand_line("scanA", f"a{i}", rng.standard_normal((36, dim))) for i in range(n)]


def tsv_error(path: Path, **kwargs: object) -> str:
    with pytest.raises(DataError) as info:
        TSVFeatures(path, **kwargs)  # type: ignore[arg-type]
    message = str(info.value)
    assert path.name in message
    return message


def test_tsv_missing_file(tmp_path: Path) -> None:
    message = tsv_error(tmp_path / "absent.tsv")
    assert "cannot read" in message


def test_tsv_wrong_column_count(tmp_path: Path) -> None:
    lines = good_lines()
    lines[1] = lines[1].replace("\t640\t480", "\t640")  # one column short
    message = tsv_error(write_lines(tmp_path / "cols.tsv", lines))
    assert "line 2" in message and "found 5" in message


def test_tsv_header_row_is_rejected(tmp_path: Path) -> None:
    lines = ["scanId\tviewpointId\timage_w\timage_h\tvfov\tfeatures\n"] + good_lines()
    message = tsv_error(write_lines(tmp_path / "header.tsv", lines))
    assert "line 1" in message


def test_tsv_bad_base64(tmp_path: Path) -> None:
    lines = good_lines()
    lines[2] = lines[2][:-5] + "!!!!\n"
    message = tsv_error(write_lines(tmp_path / "b64.tsv", lines))
    assert "line 3" in message and "base64" in message


def test_tsv_size_not_a_multiple_of_36_views(tmp_path: Path) -> None:
    lines = good_lines()
    lines[0] = hand_line("scanA", "a0", np.zeros(36 * D + 1))
    message = tsv_error(write_lines(tmp_path / "odd.tsv", lines))
    assert "line 1" in message and f"{(36 * D + 1) * 4} bytes" in message


def test_tsv_size_differs_from_first_row(tmp_path: Path) -> None:
    lines = good_lines()
    lines[1] = hand_line("scanA", "a1", np.zeros((36, D * 2)))
    message = tsv_error(write_lines(tmp_path / "mixed.tsv", lines))
    assert "line 2" in message and f"expected 36 x {D}" in message


def test_tsv_size_differs_from_given_dim(tmp_path: Path) -> None:
    path = write_lines(tmp_path / "dim.tsv", good_lines())
    assert TSVFeatures(path, dim=D).dim == D
    message = tsv_error(path, dim=2048)
    assert "line 1" in message and "expected 36 x 2048" in message


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_tsv_non_finite_values(tmp_path: Path, bad: float) -> None:
    lines = good_lines()
    arr = np.zeros((36, D), dtype=np.float32)
    arr[7, 2] = bad
    lines[1] = hand_line("scanA", "a1", arr)
    message = tsv_error(write_lines(tmp_path / "nan.tsv", lines))
    assert "line 2" in message and "non-finite" in message and "view 7" in message


def test_tsv_duplicate_viewpoint(tmp_path: Path) -> None:
    lines = good_lines()
    lines.append(lines[0])
    message = tsv_error(write_lines(tmp_path / "dup.tsv", lines))
    assert "line 4" in message and "duplicate" in message and "a0" in message and "line 1" in message


def test_tsv_same_viewpoint_in_two_scans_is_not_a_duplicate(tmp_path: Path) -> None:
    arr = np.zeros((36, D))
    path = write_lines(tmp_path / "two.tsv", [hand_line("scanA", "v", arr), hand_line("scanB", "v", arr + 1)])
    store = TSVFeatures(path)
    assert store.features[("scanB", "v")][0, 0] == 1.0


def test_tsv_empty_file_has_no_dim(tmp_path: Path) -> None:
    message = tsv_error(write_lines(tmp_path / "empty.tsv", []))
    assert "no rows" in message


def test_tsv_world_viewpoint_without_features(tmp_path: Path, world: World) -> None:
    feats = random_features(world)
    del feats[("scanA", "a1")]
    del feats[("scanB", "b0")]
    path = tmp_path / "partial.tsv"
    write_tsv(path, [(s, v, a) for (s, v), a in feats.items()])
    store = TSVFeatures(path)
    with pytest.raises(DataError) as info:
        store.table(world)
    message = str(info.value)
    assert "partial.tsv" in message
    assert "scan scanA viewpoint a1" in message
    assert "2 of 5" in message


def test_writers_reject_bad_rows(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="shape"):
        write_tsv(tmp_path / "x.tsv", [("s", "v", np.zeros((35, 4)))])
    with pytest.raises(ValueError, match="D=5"):
        write_tsv(tmp_path / "x.tsv", [("s", "v", np.zeros((36, 4))), ("s", "w", np.zeros((36, 5)))])
    with pytest.raises(ValueError, match="non-finite"):
        write_hdf5(tmp_path / "x.h5", [("s", "v", np.full((36, 4), np.nan))])
    with pytest.raises(ValueError, match="duplicate"):
        write_hdf5(tmp_path / "x.h5", [("s", "v", np.zeros((36, 4))), ("s", "v", np.zeros((36, 4)))])


# ----- HDF5 ----------------------------------------------------------------------------------
def test_hdf5_writer_round_trip_in_global_order(tmp_path: Path, world: World) -> None:
    feats = random_features(world, seed=4)
    path = tmp_path / "feats.h5"
    assert write_hdf5(path, shuffled_rows(feats)) == 5
    with h5py.File(path, "r") as f:
        assert sorted(f.keys()) == ["scanA_a0", "scanA_a1", "scanA_a2", "scanB_b0", "scanB_b1"]
        np.testing.assert_array_equal(f["scanB_b0"][()], feats[("scanB", "b0")])
    store = HDF5Features(path)
    assert isinstance(store, FeatureStore)
    assert store.dim == D
    table = store.table(world)
    assert table.dtype == np.float32 and table.shape == (5, 36, D)
    np.testing.assert_array_equal(table, expected_table(world, feats))
    np.testing.assert_array_equal(table[3], feats[("scanB", "b0")])


def test_tsv_and_hdf5_give_the_same_table(tmp_path: Path, world: World) -> None:
    rows = shuffled_rows(random_features(world, seed=9))
    write_tsv(tmp_path / "f.tsv", rows)
    write_hdf5(tmp_path / "f.h5", rows)
    np.testing.assert_array_equal(TSVFeatures(tmp_path / "f.tsv").table(world), HDF5Features(tmp_path / "f.h5").table(world))


@pytest.mark.parametrize("dtype", [np.float16, np.float64])
def test_hdf5_any_float_dtype_reads_as_float32(tmp_path: Path, world: World, dtype: type) -> None:
    feats = {k: v.astype(dtype) for k, v in random_features(world).items()}
    path = tmp_path / "typed.h5"
    with h5py.File(path, "w") as f:
        for (s, v), arr in feats.items():
            f.create_dataset(f"{s}_{v}", data=arr)
    table = HDF5Features(path).table(world)
    assert table.dtype == np.float32
    np.testing.assert_array_equal(table, expected_table(world, {k: v.astype(np.float32) for k, v in feats.items()}))


def test_hdf5_reads_only_the_world_datasets(tmp_path: Path, world: World) -> None:
    feats = random_features(world)
    path = tmp_path / "extra.h5"
    write_hdf5(path, [(s, v, a) for (s, v), a in feats.items()])
    with h5py.File(path, "a") as f:
        f.create_dataset("zzzScan_x0", data=np.zeros((3, 3)))  # malformed, but not in the world
    np.testing.assert_array_equal(HDF5Features(path).table(world), expected_table(world, feats))


def hdf5_error(path: Path, world: World | None = None) -> str:
    with pytest.raises(DataError) as info:
        store = HDF5Features(path)
        if world is not None:
            store.table(world)
    message = str(info.value)
    assert path.name in message
    return message


def test_hdf5_missing_file(tmp_path: Path) -> None:
    assert "does not exist" in hdf5_error(tmp_path / "absent.h5")


def test_hdf5_not_an_hdf5_file(tmp_path: Path) -> None:
    path = write_lines(tmp_path / "text.h5", good_lines(1))
    assert "HDF5" in hdf5_error(path)


def test_hdf5_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.h5"
    h5py.File(path, "w").close()
    assert "no datasets" in hdf5_error(path)


def test_hdf5_missing_dataset_names_scan_and_viewpoint(tmp_path: Path, world: World) -> None:
    feats = random_features(world)
    del feats[("scanB", "b1")]
    path = tmp_path / "partial.h5"
    write_hdf5(path, [(s, v, a) for (s, v), a in feats.items()])
    message = hdf5_error(path, world)
    assert "scan scanB viewpoint b1" in message and "1 of 5" in message


def test_hdf5_wrong_shape_names_the_dataset(tmp_path: Path, world: World) -> None:
    feats = random_features(world)
    path = tmp_path / "shape.h5"
    with h5py.File(path, "w") as f:
        for (s, v), arr in feats.items():
            f.create_dataset(f"{s}_{v}", data=arr if (s, v) != ("scanB", "b0") else arr[:, :-1])
    message = hdf5_error(path, world)
    assert "dataset scanB_b0" in message and f"(36, {D - 1})" in message and f"expected (36, {D})" in message


def test_hdf5_wrong_shape_of_first_dataset(tmp_path: Path) -> None:
    path = tmp_path / "first.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("scanA_a0", data=np.zeros((18, D)))
    assert "dataset scanA_a0" in hdf5_error(path)


def test_hdf5_non_float_dataset(tmp_path: Path, world: World) -> None:
    path = tmp_path / "ints.h5"
    with h5py.File(path, "w") as f:
        for (s, v), arr in random_features(world).items():
            f.create_dataset(f"{s}_{v}", data=arr.astype(np.int32))
    message = hdf5_error(path)
    assert "dataset scanA_a0" in message and "int32" in message


def test_hdf5_non_finite_values_name_the_dataset(tmp_path: Path, world: World) -> None:
    feats = random_features(world)
    feats[("scanA", "a2")][0, 0] = np.nan
    path = tmp_path / "nan.h5"
    with h5py.File(path, "w") as f:
        for (s, v), arr in feats.items():
            f.create_dataset(f"{s}_{v}", data=arr)
    message = hdf5_error(path, world)
    assert "dataset scanA_a2" in message and "non-finite" in message
