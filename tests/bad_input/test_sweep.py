"""Cases found by the adversarial sweep of issue 31 (Build 8: more cases of each class): header sizes
in HDF5 features and prior tables, a scan list naming a scan twice or a path, held-out buildings that
do not exist or leave nothing to train on, eval outputs over a file the run reads (not a flag),
reproduction scripts writing into their run folders or over their inputs, torchrun's environment,
and a huge but finite heading scored without a warning."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import warnings
from pathlib import Path

import h5py
import pytest

from langnav.errors import DataError
from langnav.world.houses.priors import DEFAULT_PRIORS, load_priors

from .conftest import assert_clear_error, assert_nothing_written, run_cli

HUGE = "huge sizes"
OUT = "output paths"
CONTRACTS = "loader error contracts"
CONFIG = "config values"
UNREAD = "options overwritten or unread"
ENVIRON = "environment variables"
SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
TINY_R2R = [
    "--set", "model.hidden=16", "--set", "model.view_dim=16", "--set", "model.word_dim=16", "--set", "train.batch_size=8",
    "--set", "train.stages=[{name: teacher, iterations: 2}]", "--set", "train.eval_every=2", "--set", "train.checkpoint_every=2",
    "--set", "train.threads=1",
]  # fmt: skip


def sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def real(tmp_path_factory) -> Path:
    """A tiny exported dataset in the real formats (connectivity, R2R JSON, HDF5 features)."""
    out = tmp_path_factory.mktemp("sweep") / "data"
    from langnav.cli.main import main

    assert main(["data", "synth", "--out", str(out), "--houses", "4", "--train-routes", "4", "--val-routes", "2", "--features", "hdf5"]) == 0
    return out


def real_flags(data: Path) -> list:
    return ["--r2r-dir", data, "--connectivity", data / "connectivity"]


# ----- huge sizes: a header field that becomes an allocation ------------------------------------------
@pytest.mark.fault(HUGE, expect="error")
def test_hdf5_features_claiming_a_huge_feature_size_are_refused(real, tmp_path, capsys):
    big = tmp_path / "big.h5"
    with h5py.File(real / "features.h5", "r") as src, h5py.File(big, "w") as f:
        for key in src:  # 4 MB of file, 36 x 2^28 floats claimed per viewpoint (chunked, never written)
            f.create_dataset(key, shape=(36, 2**28), dtype="f4", chunks=(36, 1024), compression="gzip")
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "r2r", "--out", run, *real_flags(real), "--features", big, "--set", "world.heldout_count=1", *TINY_R2R], capsys)
    assert_clear_error(code, err, str(big), "dataset p0000h", "feature size 268435456 exceeds 65536")
    assert not run.exists()


def _priors(tmp_path: Path, old: str, new: str) -> Path:
    text = DEFAULT_PRIORS.read_text()
    assert old in text
    path = tmp_path / "priors.yaml"
    path.write_text(text.replace(old, new))
    return path


BEDROOM = "bedroom:      {size: [3.2, 5.0]}"
UPPER = "required: [bedroom, bedroom, bathroom]"
PRIOR_BOMBS = {
    "3 km bedrooms": (BEDROOM, "bedroom:      {size: [3000, 5000]}", "rooms.bedroom: size [3000, 5000] is outside 0.5..100 m"),
    "1 nm bedrooms": (BEDROOM, "bedroom:      {size: [1e-9, 1e-9]}", "rooms.bedroom: size [1e-09, 1e-09] is outside 0.5..100 m"),
    "5000 bedrooms a floor": (UPPER, "required: [" + ", ".join(["bedroom"] * 5000) + "]", "floors.upper: 5000 required and 7 optional rooms, more than 64"),
    "a 1000 km bench": ("  bench: [1.4, 0.25, wall]", "  bench: [1000000, 1e9, wall]", "categories.bench: size 1e+06 and height 1e+09 must be at most 100 m"),
    "large = 1e300": ("large: 1.3}", "large: 1e300}", "sizes.large: scale 1e+300 must be a finite number in (0, 10]"),
    "25000 kitchen objects": ("kitchen:      {", "kitchen:      {" + ", ".join(f"{c}: [1.0, 1000]" for c in ("cup", "bowl", "plate", "bottle", "knife")) + ", xx: 0, ", None),
}


@pytest.mark.fault(HUGE, expect="error")
@pytest.mark.parametrize("case", list(PRIOR_BOMBS))
def test_prior_table_whose_houses_would_not_fit_in_memory_is_refused(case, tmp_path, capsys):
    old, new, says = PRIOR_BOMBS[case]
    if says is None:  # every kitchen category at 1000 (each alone is allowed; together 25 x 1000)
        text = re.sub(r"\[(0\.\d+), \d+\]", "[1.0, 1000]", DEFAULT_PRIORS.read_text())
        path = tmp_path / "priors.yaml"
        path.write_text(text)
        says = "objects.kitchen: max counts add up to"
    else:
        path = _priors(tmp_path, old, new)
    with pytest.raises(DataError) as info:
        load_priors(path)
    assert str(info.value).startswith(f"{path}: ") and says in str(info.value)
    out = tmp_path / "data"
    code, _, err = run_cli(["data", "synth", "--houses", "3", "--train-routes", "2", "--val-routes", "1", "--priors", path, "--out", out], capsys)
    assert_clear_error(code, err, str(path), says)
    assert not out.exists()


@pytest.mark.fault(HUGE, expect="result")
def test_the_shipped_prior_table_is_well_inside_the_limits():
    from langnav.world.houses.priors import MAX_OBJECTS_PER_ROOM, MAX_ROOMS_PER_FLOOR, MAX_SIZE_SCALE, ROOM_SIDE_M

    p = load_priors()
    assert ROOM_SIDE_M[0] <= min(min(s) for s in p.room_sizes.values()) and max(max(s) for s in p.room_sizes.values()) <= ROOM_SIDE_M[1]
    assert max(len(r) + len(o) for r, o in p.floors.values()) <= MAX_ROOMS_PER_FLOOR
    assert max(sum(c for _, c in t.values()) for t in p.objects.values()) <= MAX_OBJECTS_PER_ROOM
    assert max(p.sizes.values()) <= MAX_SIZE_SCALE and max(max(c.size, c.height) for c in p.categories.values()) <= ROOM_SIDE_M[1]


@pytest.mark.fault(CONTRACTS, expect="error")
def test_prior_table_whose_rooms_cannot_get_a_door_is_a_data_error(tmp_path, capsys):
    path = _priors(tmp_path, "bathroom:     {size: [2.4, 3.6]}", "bathroom:     {size: [0.5, 0.5]}")
    path.write_text(path.read_text().replace(BEDROOM, "bedroom:      {size: [0.6, 0.6]}"))
    out = tmp_path / "data"
    code, _, err = run_cli(["data", "synth", "--houses", "6", "--train-routes", "2", "--val-routes", "1", "--priors", path, "--out", out], capsys)
    assert_clear_error(code, err, str(path), "cannot be laid out from this prior table", "has no possible door")
    assert not out.exists()


# ----- connectivity folders: scans.txt ---------------------------------------------------------------
@pytest.mark.fault(CONTRACTS, expect="error")
@pytest.mark.parametrize(
    "listing, says",
    [("p0000h00000\n\np0000h00001\np0000h00000\n", "line 4: scan 'p0000h00000' is listed twice (also on line 1)"),
     ("p0000h00000\n../../elsewhere/p0000h00001\n", "line 2: scan name '../../elsewhere/p0000h00001' is a path")],
    ids=["a scan twice", "a path"],
)  # fmt: skip
def test_scan_list_naming_a_scan_twice_or_a_path_is_one_line(listing, says, real, tmp_path, capsys):
    import shutil

    conn = tmp_path / "connectivity"
    shutil.copytree(real / "connectivity", conn)
    (conn / "scans.txt").write_text(listing)
    code, _, err = run_cli(["eval", "r2r", "--agent", "shortest", "--data", real / "R2R_val_seen.json", "--connectivity", conn], capsys)
    assert_clear_error(code, err, str(conn / "scans.txt"), says)


# ----- held-out buildings of real R2R -------------------------------------------------------------
@pytest.mark.fault(UNREAD, expect="error")
def test_heldout_scan_that_is_no_training_building_is_refused_before_training(real, tmp_path, capsys):
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "r2r", "--out", run, *real_flags(real), "--set", "world.heldout_scans=[p0000h0000O]", *TINY_R2R], capsys)
    assert_clear_error(code, err, "world.heldout_scans", "'p0000h0000O' is not a building of", "R2R_train.json")
    assert not run.exists()


@pytest.mark.fault(CONFIG, expect="error")
def test_heldout_count_that_holds_out_every_building_is_refused(real, tmp_path, capsys):
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "r2r", "--out", run, *real_flags(real), *TINY_R2R], capsys)  # 11 of 2 buildings
    assert_clear_error(code, err, "world.heldout_count 11", "holds out all 2 buildings", "none to train on")
    assert not run.exists()


# ----- outputs over a file the run reads (named by its config, not by a flag) ---------------------------
@pytest.fixture(scope="module")
def prior_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("prior")
    csv = tmp / "rooms.csv"
    csv.write_text("objects,room\n" + "toothbrush;sink,bathroom\nbed,bedroom\noven,kitchen\n" * 8)
    from langnav.cli.main import main

    run = tmp / "run"
    assert main(["train", "prior", "--out", str(run), "--set", f"data.csv={csv}", "--set", "train.stages=[{name: prior, iterations: 4}]", "--set", "train.threads=1"]) == 0
    return run / "checkpoints" / "best.pt", csv


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("alias", ["the same path", "a symlink"])
def test_eval_metrics_over_the_csv_the_run_reads_is_refused(alias, prior_run, tmp_path, capsys):
    ckpt, csv = prior_run
    before = sha(csv)
    target = csv
    if alias == "a symlink":
        target = tmp_path / "metrics.json"
        target.symlink_to(csv)
    code, _, err = run_cli(["eval", "prior", "--checkpoint", ckpt, "--metrics", target], capsys)
    assert_clear_error(code, err, "--metrics", "data.csv")
    assert sha(csv) == before


@pytest.mark.fault(OUT, expect="result")
def test_eval_metrics_beside_the_csv_is_written(prior_run, tmp_path, capsys):
    ckpt, csv = prior_run
    code, _, err = run_cli(["eval", "prior", "--checkpoint", ckpt, "--metrics", tmp_path / "m.json"], capsys)
    assert code == 0, err
    assert "val" in json.loads((tmp_path / "m.json").read_text())


@pytest.mark.fault(OUT, expect="error")
def test_eval_speaker_output_over_the_speaker_runs_r2r_file_is_refused(real, tmp_path, capsys):
    import shutil

    data = tmp_path / "data"
    shutil.copytree(real, data)
    run = tmp_path / "speaker"
    stages = "train.stages=[{name: speaker, iterations: 2}]"
    code, _, err = run_cli(["train", "speaker", "--out", run, *real_flags(data), "--set", "world.heldout_count=1", "--set", stages, "--set", "train.threads=1", "--set", "train.batch_size=8"], capsys)
    assert code == 0, err
    train = data / "R2R_train.json"
    before = sha(train)
    for flag in ("--metrics", "--results"):
        code, _, err = run_cli(["eval", "speaker", "--checkpoint", run / "checkpoints" / "best.pt", flag, train], capsys)
        assert_clear_error(code, err, flag, "data.r2r_dir/R2R_train.json")
        assert sha(train) == before


# ----- scripts ------------------------------------------------------------------------------------
def script(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.mark.fault(OUT, expect="error")
def test_reproduce_prior_out_inside_a_run_folder_is_refused_before_training(tmp_path):
    proc = script(SCRIPTS / "reproduce_prior.py", "--seeds", "0", "--runs", tmp_path / "runs", "--out", tmp_path / "runs" / "prior_s0" / "checkpoints" / "best.pt")
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert "--out is inside the run folder" in proc.stderr
    assert not (tmp_path / "runs").exists()


@pytest.mark.fault(OUT, expect="error")
def test_roomnav_lambda_grid_out_inside_a_run_folder_is_refused_before_training(tmp_path):
    proc = script(SCRIPTS / "roomnav_lambda_grid.py", "--runs", tmp_path / "runs", "--out", tmp_path / "runs" / "cp0.25_sg0.25" / "metrics" / "val_unseen.json")
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert "--out is inside the run folder" in proc.stderr
    assert not (tmp_path / "runs").exists()


@pytest.mark.fault(OUT, expect="error")
@pytest.mark.parametrize("name", ["r2r_failure_points.py", "r2r_first_hop_prior.py"])
def test_script_json_over_its_r2r_data_is_refused(name, real, tmp_path, capsys):
    data = real / "R2R_val_seen.json"
    results = tmp_path / "results.json"
    code, _, err = run_cli(["eval", "r2r", "--agent", "shortest", "--data", data, "--connectivity", real / "connectivity", "--results", results], capsys)
    assert code == 0, err
    before = sha(data)
    args = [results] if name == "r2r_failure_points.py" else []
    proc = script(SCRIPTS / name, *args, "--connectivity", real / "connectivity", "--data", data, "--json", data)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr, proc.stderr
    assert "--json would overwrite the input --data" in proc.stderr
    assert sha(data) == before


@pytest.mark.fault("script inputs", expect="result")
def test_failure_points_of_results_without_a_failure(real, tmp_path, capsys):
    data = real / "R2R_val_seen.json"
    results = tmp_path / "results.json"
    code, _, err = run_cli(["eval", "r2r", "--agent", "shortest", "--data", data, "--connectivity", real / "connectivity", "--results", results], capsys)
    assert code == 0, err
    proc = script(SCRIPTS / "r2r_failure_points.py", results, "--connectivity", real / "connectivity", "--data", data, "--json", tmp_path / "f.json")
    assert proc.returncode == 0, proc.stderr
    figures = json.loads((tmp_path / "f.json").read_text())
    assert figures["SR"] == 1.0 and figures["failures"] == 0 and figures["failure_end_distance_quartiles_m"] is None


# ----- torchrun's environment -----------------------------------------------------------------------
@pytest.mark.fault(ENVIRON, expect="error")
@pytest.mark.parametrize(
    "env, says",
    [({"WORLD_SIZE": "abc"}, "WORLD_SIZE='abc' is not a whole number"), ({"WORLD_SIZE": "2", "RANK": "5"}, "WORLD_SIZE=2 RANK=5"),
     ({"WORLD_SIZE": "2", "RANK": "0"}, "WORLD_SIZE=2: cannot join the process group")],
    ids=["not a number", "rank past the world", "no rendezvous"],
)  # fmt: skip
def test_bad_distributed_environment_is_one_line_and_writes_nothing(env, says, tmp_path, capsys, monkeypatch):
    for name in ("MASTER_ADDR", "MASTER_PORT", "RANK", "WORLD_SIZE"):
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    before = files(tmp_path)
    code, _, err = run_cli(["train", "prior", "--out", tmp_path / "run", "--set", "train.stages=[{name: prior, iterations: 2}]", "--set", "train.threads=1"], capsys)
    assert_clear_error(code, err, says)
    assert_nothing_written(tmp_path, before)


# ----- a huge finite heading ------------------------------------------------------------------------
@pytest.mark.fault("env headings", expect="result")
def test_a_huge_finite_start_heading_is_scored_without_a_warning(real, tmp_path, capsys):
    items = json.loads((real / "R2R_val_seen.json").read_text())
    items[0]["heading"] = 1e308
    data = tmp_path / "data.json"
    data.write_text(json.dumps(items))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code, out, err = run_cli(["eval", "r2r", "--agent", "shortest", "--data", data, "--connectivity", real / "connectivity"], capsys)
    assert code == 0, err
    assert "100.0" in out and "Warning" not in err


# ----- word vectors: a header that is an allocation; a refused file leaves no run ------------------------
VECTOR_RUN = [a for kv in ("model.hidden=16", "model.view_dim=16", "train.batch_size=8", "train.stages=[{name: teacher, iterations: 2}]", "train.threads=1") for a in ("--set", kv)]
"""A tiny follower whose word size comes from its vectors (no model.word_dim)."""


@pytest.mark.fault(HUGE, expect="error")
@pytest.mark.parametrize("name, body", [("vectors.txt", b"100000000 100000000\nthe 0.1 0.2\n"), ("vectors.bin", b"90000000 300\nthe \x00\x00\x80?")], ids=["text", "binary"])
def test_word2vec_header_claiming_more_vectors_than_the_file_holds_is_refused(name, body, real, tmp_path, capsys):
    vectors = tmp_path / name
    vectors.write_bytes(body)
    run = tmp_path / "run"
    args = ["train", "r2r", "--out", run, *real_flags(real), "--set", "world.heldout_count=1", "--set", f"text.embeddings={vectors}"]
    args += VECTOR_RUN
    code, _, err = run_cli(args, capsys)
    assert_clear_error(code, err, str(vectors), "the header claims", "more than the file's")
    assert not run.exists()  # refused while the model is built: the run folder goes too


@pytest.mark.fault("run folders", expect="error")
def test_a_vector_file_refused_while_the_model_is_built_leaves_no_run_folder(real, tmp_path, capsys):
    vectors = tmp_path / "vectors.txt"
    vectors.write_text("3 300\nthe 0.1 0.2\nwalk 0.1 0.2\nleft 0.1 0.2\n" + " " * 2000)  # a header that fits, rows that do not
    run = tmp_path / "run"
    args = ["train", "r2r", "--out", run, *real_flags(real), "--set", "world.heldout_count=1", "--set", f"text.embeddings={vectors}"]
    args += VECTOR_RUN
    code, _, err = run_cli(args, capsys)
    assert_clear_error(code, err, str(vectors), "not a word2vec/GloVe vector file")
    assert not run.exists()


# ----- data stats of an empty split; memory exhausted by an input ---------------------------------------
@pytest.mark.fault(CONTRACTS, expect="result")
def test_stats_of_an_empty_split_are_counts_of_zero(real, tmp_path, capsys):
    import shutil

    data = tmp_path / "data"
    shutil.copytree(real, data)
    (data / "R2R_test.json").write_text("[]")
    code, out, err = run_cli(["data", "stats", data, "--json", tmp_path / "stats.json"], capsys)
    assert code == 0, err
    test = json.loads((tmp_path / "stats.json").read_text())["test"]
    assert test["paths"] == 0 and test["instructions"] == 0 and test["route_m_mean"] is None


@pytest.mark.fault(CONTRACTS, expect="error")
def test_memory_exhausted_by_an_input_is_one_line(real, tmp_path, capsys, monkeypatch):
    import langnav.tasks.kit.results as results

    def endless(*args, **kwargs):  # what reading /dev/zero as a results file ends in
        raise MemoryError

    monkeypatch.setattr(results, "load_results", endless)
    code, _, err = run_cli(["eval", "r2r", "--results", "/dev/zero", "--data", real / "R2R_val_seen.json", "--connectivity", real / "connectivity"], capsys)
    assert_clear_error(code, err, "out of memory")


# ----- an option accepted and not used --------------------------------------------------------------
@pytest.mark.fault("options needing another", expect="error")
@pytest.mark.parametrize("without", ["--checkpoint", "--failures-from"])
def test_objectnav_eval_seed_without_a_baseline_agent_is_refused(without, tmp_path, capsys):
    args = ["eval", "objectnav", "--seed", "4", "--split", "val_unseen"]
    args += ["--checkpoint", tmp_path / "best.pt"] if without == "--checkpoint" else ["--failures-from", tmp_path / "r.json", "--failures", tmp_path / "rep"]
    code, _, err = run_cli(args, capsys)
    assert_clear_error(code, err, "--seed", "--agent")
    assert not (tmp_path / "rep").exists()


@pytest.mark.fault("options needing another", expect="result")
def test_objectnav_eval_default_seed_is_seed_0(tmp_path, capsys):
    metrics = []
    for seed in ([], ["--seed", "0"]):
        path = tmp_path / f"m{len(metrics)}.json"
        code, _, err = run_cli(["eval", "objectnav", "--agent", "random", "--split", "val_unseen", *seed, "--metrics", path], capsys)
        assert code == 0, err
        metrics.append(path.read_bytes())
    assert metrics[0] == metrics[1]


# ----- a marker whose patterns would match the user's files ---------------------------------------------
@pytest.mark.fault("run folders", expect="error")
@pytest.mark.parametrize("pattern", ["*", "**/*", "tb/*"])
def test_force_refuses_a_marker_with_a_pattern_langnav_never_writes(pattern, prior_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(prior_run[0].parents[1], run)
    (run / "notes.txt").write_text("mine")
    (run / "src").mkdir()
    (run / "src" / "main.py").write_text("mine")
    marker = run / ".langnav-run.json"
    data = json.loads(marker.read_text())
    data["patterns"] = [pattern]
    marker.write_text(json.dumps(data))
    before = files(run)
    code, _, err = run_cli(["train", "prior", "--out", run, "--force", "--set", "train.stages=[{name: prior, iterations: 2}]", "--set", "train.threads=1"], capsys)
    assert_clear_error(code, err, str(marker), repr(pattern), "not one langnav writes")
    assert files(run) == before


@pytest.mark.fault(HUGE, expect="error")
def test_verifier_positives_per_negative_is_bounded(tmp_path, capsys):
    # ceil(ratio) permutations of the negatives are drawn: 1e300 would never finish
    code, _, err = run_cli(["train", "verifier", "--out", tmp_path / "run", "--set", "data.positives_per_negative=1e300"], capsys)
    assert_clear_error(code, err, "data.positives_per_negative", "(0, 100]")
    assert not (tmp_path / "run").exists()


@pytest.mark.fault("options needing another", expect="error")
@pytest.mark.parametrize("flag", ["--scan", "--features"])
def test_repl_real_scan_flag_without_connectivity_is_refused(flag, real, tmp_path, capsys, monkeypatch):
    import io

    run = tmp_path / "run"
    code, _, err = run_cli(["train", "r2r", "--out", run, *real_flags(real), "--set", "world.heldout_count=1", *TINY_R2R], capsys)
    assert code == 0, err
    monkeypatch.setattr(sys, "stdin", io.StringIO(":quit\n"))
    value = "p0000h00000" if flag == "--scan" else str(real / "features.h5")
    code, _, err = run_cli(["repl", "--checkpoint", run / "checkpoints" / "best.pt", flag, value], capsys)
    assert_clear_error(code, err, flag, "--connectivity")


# ----- a YAML key given twice ---------------------------------------------------------------------
@pytest.mark.fault("config files", expect="error")
def test_config_key_given_twice_in_one_mapping_is_refused(tmp_path, capsys):
    config = tmp_path / "c.yaml"
    config.write_text("train:\n  seed: 1\n  threads: 1\n  seed: 2\n")
    code, _, err = run_cli(["train", "prior", "--out", tmp_path / "run", "--config", config], capsys)
    assert_clear_error(code, err, str(config), "line 4", "key 'seed' is given twice in one mapping (first on line 2)")
    assert not (tmp_path / "run").exists()


@pytest.mark.fault("config files", expect="result")
def test_a_merged_key_may_still_be_overridden():
    from langnav.config import parse_yaml

    assert parse_yaml("base: &b {seed: 1, threads: 1}\ntrain:\n  <<: *b\n  seed: 2\n", "x")["train"] == {"seed": 2, "threads": 1}
    assert parse_yaml("a: &x {<<: {k: 1}, k: 2}\nb: *x\n", "x") == {"a": {"k": 2}, "b": {"k": 2}}


@pytest.mark.fault(UNREAD, expect="error")
def test_eval_r2r_connectivity_with_a_checkpoint_but_no_r2r_dir_is_refused(tmp_path, capsys):
    """Without ``--r2r-dir`` a checkpoint is evaluated on its run's own world: ``--connectivity`` would be ignored."""
    ckpt = tmp_path / "best.pt"
    ckpt.write_bytes(b"never read")
    code, _, err = run_cli(["eval", "r2r", "--checkpoint", ckpt, "--split", "val_seen", "--connectivity", tmp_path], capsys)
    assert_clear_error(code, err, "--connectivity", "--checkpoint", "--r2r-dir")
