"""Tests for ``langnav eval r2r``: in-process via ``main([...])`` plus one console-script run."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from langnav.cli.main import main
from langnav.tasks.metrics import SUMMARY_KEYS
from langnav.tasks.kit.episodes import write_r2r
from langnav.world import write_connectivity
from langnav.world.generated import random_world
from langnav.world.routes import sample_routes

KEYS = {"n", "NE", "SR", "OSR", "SPL", "TL", "nDTW", "SDTW", "CLS"}


@pytest.fixture(scope="module")
def gen_data(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A connectivity folder and an R2R file written from generated graphs (runs without real data)."""
    root = tmp_path_factory.mktemp("gen-data")
    world = random_world(3, seed=21, cells=40)
    write_connectivity(world.scans, root / "connectivity")
    routes = sample_routes(world, 25, np.random.default_rng(21), min_hops=4, max_hops=6)
    items = [
        {
            "scan": world.scan_name_of(int(r[0])),
            "path_id": 500 + k,
            "path": world.viewpoint_ids(r),
            "heading": 0.25 * k,
            "distance": float(world.distance(r[:1], r[-1:])[0]),
            "instructions": ["go", "walk there"] if k % 2 else ["only one"],
        }
        for k, r in enumerate(routes)
    ]
    write_r2r(root / "R2R_gen.json", items)
    return {"world": world, "conn": root / "connectivity", "r2r": root / "R2R_gen.json", "items": items}


def data_args(gen_data: dict) -> list[str]:
    return ["--data", str(gen_data["r2r"]), "--connectivity", str(gen_data["conn"])]


def run(args: list[str], capsys) -> tuple[int, str, str]:
    code = main(["eval", "r2r", *args])
    out, err = capsys.readouterr()
    return code, out, err


def shortest_results(tmp_path: Path, gen_data: dict, capsys) -> tuple[Path, list[dict]]:
    path = tmp_path / "shortest.json"
    code, out, err = run([*data_args(gen_data), "--agent", "shortest", "--results", str(path)], capsys)
    assert code == 0, err
    return path, json.loads(path.read_text())


def expect_error(args: list[str], capsys, *needles: str) -> str:
    code, out, err = run(args, capsys)
    assert code == 2, (out, err)
    assert err.startswith("langnav: error: "), err
    assert len(err.strip().splitlines()) == 1, "one clear line"
    for needle in needles:
        assert needle in err, (needle, err)
    return err


# ----- console script ---------------------------------------------------------------------------
def test_console_script_shortest_generated(tmp_path: Path) -> None:
    exe = shutil.which("langnav", path=str(Path(sys.executable).parent)) or shutil.which("langnav")
    if exe is None:
        pytest.skip("the langnav console script is not installed")
    metrics = tmp_path / "out" / "metrics.json"
    proc = subprocess.run(
        [exe, "eval", "r2r", "--agent", "shortest", "--metrics", str(metrics)],
        capture_output=True,
        text=True,
        timeout=120,
        env=os.environ.copy(),
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(metrics.read_text())
    assert set(summary) == KEYS
    assert list(summary) == list(SUMMARY_KEYS)
    assert summary["SR"] == 1.0 and summary["n"] == 500
    assert "generated graphs" in proc.stdout and "SR" in proc.stdout


# ----- running agents and scoring files --------------------------------------------------------------
def test_agent_shortest_generated_in_process(tmp_path: Path, capsys) -> None:
    metrics = tmp_path / "m.json"
    code, out, err = run(["--agent", "shortest", "--gen-scans", "3", "--gen-episodes", "40", "--metrics", str(metrics)], capsys)
    assert code == 0, err
    s = json.loads(metrics.read_text())
    assert set(s) == KEYS and s["n"] == 40 and s["SR"] == 1.0 and s["nDTW"] == pytest.approx(1.0)
    assert "wrote metrics" in out


@pytest.mark.parametrize("where", ["generated", "files"])
def test_random_results_file_scores_like_agent_run(tmp_path: Path, gen_data: dict, capsys, where: str) -> None:
    extra = ["--gen-scans", "3", "--gen-episodes", "60", "--seed", "4"] if where == "generated" else [*data_args(gen_data), "--seed", "4"]
    results, m1, m2 = tmp_path / "random.json", tmp_path / "m1.json", tmp_path / "m2.json"
    code, out, err = run([*extra, "--agent", "random", "--results", str(results), "--metrics", str(m1)], capsys)
    assert code == 0, err
    assert "wrote" in out and results.exists()
    code, out, err = run([*extra, "--results", str(results), "--metrics", str(m2)], capsys)
    assert code == 0, err
    a, b = json.loads(m1.read_text()), json.loads(m2.read_text())
    assert set(a) == KEYS and a == b
    assert 0.0 <= a["SR"] <= 1.0 and a["TL"] > 0


def test_agent_stop_and_shortest_on_files(tmp_path: Path, gen_data: dict, capsys) -> None:
    n = sum(len(it["instructions"]) for it in gen_data["items"])
    for agent, sr in (("shortest", 1.0), ("stop", 0.0)):
        metrics = tmp_path / f"{agent}.json"
        code, out, err = run([*data_args(gen_data), "--agent", agent, "--metrics", str(metrics)], capsys)
        assert code == 0, err
        s = json.loads(metrics.read_text())
        assert s["n"] == n and s["SR"] == sr, (agent, s)


def test_success_radius_flag(tmp_path: Path, gen_data: dict, capsys) -> None:
    m3, m50 = tmp_path / "r3.json", tmp_path / "r50.json"
    base = [*data_args(gen_data), "--agent", "stop"]
    assert run([*base, "--metrics", str(m3)], capsys)[0] == 0
    assert run([*base, "--metrics", str(m50), "--success-radius", "50"], capsys)[0] == 0
    assert json.loads(m3.read_text())["SR"] == 0.0
    assert json.loads(m50.read_text())["SR"] == 1.0
    with pytest.raises(SystemExit) as info:  # argparse's usage error, naming the flag
        main(["eval", "r2r", *base, "--success-radius", "0"])
    assert info.value.code == 2
    assert "argument --success-radius: must be a finite number > 0, got 0.0" in capsys.readouterr().err


def test_test_split_writes_results_without_scoring(tmp_path: Path, gen_data: dict, capsys) -> None:
    items = [dict(it, path=it["path"][:1]) for it in gen_data["items"]]
    test_file = tmp_path / "R2R_test.json"
    write_r2r(test_file, items)
    results = tmp_path / "test_results.json"
    code, out, err = run(["--data", str(test_file), "--connectivity", str(gen_data["conn"]), "--agent", "random", "--results", str(results)], capsys)
    assert code == 0, err
    assert "nothing to score" in out
    assert len(json.loads(results.read_text())) == sum(len(it["instructions"]) for it in items)
    expect_error(["--data", str(test_file), "--connectivity", str(gen_data["conn"]), "--agent", "shortest"], capsys, "500_0")


# ----- errors ---------------------------------------------------------------------------------------
def test_error_non_adjacent_jump(tmp_path: Path, gen_data: dict, capsys) -> None:
    path, items = shortest_results(tmp_path, gen_data, capsys)
    world = gen_data["world"]
    rec = items[2]
    here = rec["trajectory"][1][0]
    scan = next(s for s in world.scans if here in s.index)
    i = scan.index[here]
    far = next(str(v) for j, v in enumerate(scan.viewpoints) if j != i and j not in scan.neighbours[i])
    rec["trajectory"] = rec["trajectory"][:2] + [[far, 0.0, 0.0]]
    path.write_text(json.dumps(items))
    expect_error([*data_args(gen_data), "--results", str(path)], capsys, str(path), rec["instr_id"], here, far, "non-adjacent")


def test_error_trajectory_not_at_start(tmp_path: Path, gen_data: dict, capsys) -> None:
    path, items = shortest_results(tmp_path, gen_data, capsys)
    rec = items[0]
    start, second = rec["trajectory"][0][0], rec["trajectory"][1][0]
    rec["trajectory"] = rec["trajectory"][1:]
    path.write_text(json.dumps(items))
    expect_error([*data_args(gen_data), "--results", str(path)], capsys, str(path), rec["instr_id"], start, second)


def test_error_missing_instr_ids_and_allow_partial(tmp_path: Path, gen_data: dict, capsys) -> None:
    path, items = shortest_results(tmp_path, gen_data, capsys)
    gone = [items[1]["instr_id"], items[4]["instr_id"]]
    kept = [it for it in items if it["instr_id"] not in gone]
    path.write_text(json.dumps(kept))
    expect_error([*data_args(gen_data), "--results", str(path)], capsys, str(path), *gone, "--allow-partial")
    metrics = tmp_path / "partial.json"
    code, out, err = run([*data_args(gen_data), "--results", str(path), "--allow-partial", "--metrics", str(metrics)], capsys)
    assert code == 0, err
    assert f"scored {len(kept)} trajectories; 2 instr_ids of the data had none, 0 were not in the data" in out
    s = json.loads(metrics.read_text())
    assert s["n"] == len(kept) and s["SR"] == 1.0


def test_error_unknown_instr_id(tmp_path: Path, gen_data: dict, capsys) -> None:
    path, items = shortest_results(tmp_path, gen_data, capsys)
    items.append({"instr_id": "777777_3", "trajectory": items[0]["trajectory"]})
    path.write_text(json.dumps(items))
    expect_error([*data_args(gen_data), "--results", str(path)], capsys, str(path), "777777_3", "not in the data")
    code, out, err = run([*data_args(gen_data), "--results", str(path), "--allow-partial"], capsys)
    assert code == 0, err
    assert "0 instr_ids of the data had none, 1 were not in the data" in out


@pytest.mark.parametrize(
    "content,needles",
    [
        ("[{,", ["not valid JSON"]),
        ('{"instr_id": "1_0"}', ["expected a JSON list"]),
        ('[{"instr_id": "500_0", "trajectory": [["vp", 0.0]]}]', ["item 0 (instr_id 500_0)", "trajectory step 0"]),
        ('[{"instr_id": "500_0"}]', ["item 0", "'trajectory'"]),
    ],
)
def test_error_malformed_results(tmp_path: Path, gen_data: dict, capsys, content: str, needles: list[str]) -> None:
    path = tmp_path / "bad_results.json"
    path.write_text(content)
    expect_error([*data_args(gen_data), "--results", str(path)], capsys, str(path), *needles)


def test_error_unknown_viewpoint_in_results(tmp_path: Path, gen_data: dict, capsys) -> None:
    path, items = shortest_results(tmp_path, gen_data, capsys)
    items[3]["trajectory"][1][0] = "noSuchViewpoint"
    path.write_text(json.dumps(items))
    expect_error([*data_args(gen_data), "--results", str(path)], capsys, str(path), items[3]["instr_id"], "noSuchViewpoint")


def test_error_missing_results_file(tmp_path: Path, gen_data: dict, capsys) -> None:
    missing = tmp_path / "nope.json"
    expect_error([*data_args(gen_data), "--results", str(missing)], capsys, str(missing), "cannot read")


def test_error_missing_data_file(tmp_path: Path, gen_data: dict, capsys) -> None:
    missing = tmp_path / "R2R_missing.json"
    expect_error(["--data", str(missing), "--connectivity", str(gen_data["conn"]), "--agent", "stop"], capsys, str(missing))


def test_error_bad_data_record(tmp_path: Path, gen_data: dict, capsys) -> None:
    items = json.loads(gen_data["r2r"].read_text())
    items[3]["scan"] = "noSuchScan"
    bad = tmp_path / "R2R_bad.json"
    bad.write_text(json.dumps(items))
    args = ["--data", str(bad), "--connectivity", str(gen_data["conn"]), "--agent", "stop"]
    expect_error(args, capsys, str(bad), "item 3", "noSuchScan")
    metrics = tmp_path / "m.json"
    code, out, err = run([*args, "--skip-invalid", "--metrics", str(metrics)], capsys)
    assert code == 0, err
    assert "skipped 1 invalid records" in out and "noSuchScan" in out
    n = sum(len(it["instructions"]) for k, it in enumerate(items) if k != 3)
    assert json.loads(metrics.read_text())["n"] == n


def test_error_flag_combinations(tmp_path: Path, gen_data: dict, capsys) -> None:
    expect_error(["--data", str(gen_data["r2r"]), "--agent", "stop"], capsys, "--data needs --connectivity")
    expect_error(["--connectivity", str(gen_data["conn"]), "--agent", "stop"], capsys, "--connectivity needs --data")
    expect_error([], capsys, "--results", "--agent")
    missing_dir = tmp_path / "no_such_dir"
    expect_error(["--data", str(gen_data["r2r"]), "--connectivity", str(missing_dir), "--agent", "stop"], capsys, str(missing_dir))
    with pytest.raises(SystemExit) as info:
        main(["eval", "r2r", "--agent", "teleporter"])
    assert info.value.code == 2
    capsys.readouterr()


def test_version_and_help(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert "langnav" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:
        main(["eval", "r2r", "--help"])
    assert info.value.code == 0
    assert "--connectivity" in capsys.readouterr().out


# ----- real data -------------------------------------------------------------------------------------
@pytest.mark.realdata
def test_real_val_seen_shortest(tmp_path: Path, connectivity_dir: Path, r2r_val_seen: Path, capsys) -> None:
    metrics = tmp_path / "val_seen.json"
    code, out, err = run(
        ["--data", str(r2r_val_seen), "--connectivity", str(connectivity_dir), "--agent", "shortest", "--metrics", str(metrics)],
        capsys,
    )
    assert code == 0, err
    s = json.loads(metrics.read_text())
    assert set(s) == KEYS
    assert s["n"] == 1021 and s["SR"] == 1.0 and s["SPL"] > 0.999
