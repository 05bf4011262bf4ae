"""``langnav eval r2r --episodes FILE`` in every mode (a baseline agent, a scored results file, a
follower checkpoint, pragmatic re-ranking): the per-episode results of the scored episodes, whose
columns' means are the printed and ``--metrics`` summary, and the checks of the path before any work."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from langnav.tasks.kit.episode_results import read_episodes
from langnav.tasks.metrics import METRIC_KEYS
from langnav.tasks.r2r.commands import CHOSEN_PREFIX, GENERATED_SPLIT
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.tasks.speaker.task import SpeakerTask
from langnav.training import Trainer
from tests.helpers.cli import run_cli
from tests.helpers.tiny import r2r_config, speaker_config

GEN = ["--gen-scans", "3", "--gen-episodes", "40"]
"""Generated graphs and sampled routes (no data files)."""


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    """A tiny procedural dataset exported in the real formats (connectivity, R2R JSON)."""
    from langnav.cli.main import main

    out = tmp_path_factory.mktemp("synth") / "data"
    assert main(["data", "synth", "--out", str(out), "--houses", "4", "--train-routes", "8", "--val-routes", "12"]) == 0
    return out


@pytest.fixture(scope="module")
def follower_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("follower")
    Trainer(R2RFollowerTask(r2r_config(stages=(("teacher", 20, "teacher"),))), run).fit()
    return run


@pytest.fixture(scope="module")
def speaker_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("speaker")
    Trainer(SpeakerTask(speaker_config(iterations=10)), run).fit()
    return run


def eval_r2r(capsys, *flags) -> tuple[str, dict]:
    """``langnav eval r2r FLAGS`` (which must succeed): its stdout and ``--metrics`` JSON."""
    args = [str(a) for a in flags]
    code, out, err = run_cli(["eval", "r2r", *args], capsys)
    assert code == 0, err
    metrics = Path(args[args.index("--metrics") + 1])
    return out, json.loads(metrics.read_text())


def assert_means_are_the_summary(results, summary: dict, prefix: str = "") -> None:
    """Every R2R metric is a column whose mean is the summary's figure; ``n`` is the episode count."""
    assert summary["n"] == len(results)
    for key in METRIC_KEYS:
        assert float(np.mean(results.column(prefix + key))) == pytest.approx(summary[key], rel=0, abs=1e-9), prefix + key


def test_agent_on_generated_graphs(tmp_path, capsys):
    episodes, metrics, results = tmp_path / "e.json", tmp_path / "m.json", tmp_path / "r.json"
    out, summary = eval_r2r(capsys, "--agent", "random", *GEN, "--results", results, "--metrics", metrics, "--episodes", episodes)
    assert f"wrote the per-episode results to {episodes}" in out
    file = read_episodes(episodes, task="r2r")
    assert list(file.splits) == [GENERATED_SPLIT]
    per = file.split(GENERATED_SPLIT)
    assert set(per.metrics) == set(METRIC_KEYS)
    assert per.ids == tuple(r["instr_id"] for r in json.loads(results.read_text()))
    assert_means_are_the_summary(per, summary)
    assert 0 < summary["SR"] < 1  # a random walk: the columns are not constant


def test_scored_results_file_names_its_split_after_the_data_file(synth, tmp_path, capsys):
    data = ["--data", synth / "R2R_val_seen.json", "--connectivity", synth / "connectivity"]
    results = tmp_path / "random.json"
    eval_r2r(capsys, "--agent", "random", *data, "--results", results, "--metrics", tmp_path / "agent.json")
    episodes, metrics = tmp_path / "e.json", tmp_path / "m.json"
    _, summary = eval_r2r(capsys, "--results", results, *data, "--metrics", metrics, "--episodes", episodes)
    per = read_episodes(episodes, task="r2r").split("val_seen")
    items = json.loads((synth / "R2R_val_seen.json").read_text())
    assert per.ids == tuple(f"{it['path_id']}_{k}" for it in items for k in range(len(it["instructions"])))
    assert_means_are_the_summary(per, summary)
    assert summary == json.loads((tmp_path / "agent.json").read_text())  # the same trajectories, scored again


def test_partial_results_keep_the_scored_episodes_only(synth, tmp_path, capsys):
    data = ["--data", synth / "R2R_val_seen.json", "--connectivity", synth / "connectivity"]
    results = tmp_path / "shortest.json"
    eval_r2r(capsys, "--agent", "shortest", *data, "--results", results, "--metrics", tmp_path / "agent.json")
    rows = json.loads(results.read_text())[::2]
    results.write_text(json.dumps(rows))
    episodes, metrics = tmp_path / "e.json", tmp_path / "m.json"
    _, summary = eval_r2r(capsys, "--results", results, *data, "--allow-partial", "--metrics", metrics, "--episodes", episodes)
    per = read_episodes(episodes).split("val_seen")
    assert per.ids == tuple(r["instr_id"] for r in rows)
    assert_means_are_the_summary(per, summary)


def test_checkpoint_gives_the_episodes_the_trainer_kept(follower_run, tmp_path, capsys):
    episodes, metrics = tmp_path / "e.json", tmp_path / "m.json"
    _, summary = eval_r2r(capsys, "--checkpoint", follower_run / "checkpoints" / "best.pt", "--split", "val_unseen", "--metrics", metrics, "--episodes", episodes)
    per = read_episodes(episodes, task="r2r").split("val_unseen")
    assert_means_are_the_summary(per, summary)
    trained = read_episodes(follower_run / "metrics" / "val_unseen.episodes.json").split("val_unseen")
    assert per.ids == trained.ids  # the instr_ids of the split
    for key in METRIC_KEYS:
        assert np.array_equal(per.column(key), trained.column(key), equal_nan=True), key  # the same model, the same rollouts


def test_pragmatic_keeps_the_honest_and_the_chosen_routes_metrics(follower_run, speaker_run, tmp_path, capsys):
    episodes, metrics = tmp_path / "e.json", tmp_path / "m.json"
    out, summary = eval_r2r(
        capsys, "--checkpoint", follower_run / "checkpoints" / "best.pt", "--split", "val_unseen", "--pragmatic", "2",
        "--speaker", speaker_run / "checkpoints" / "best.pt", "--lambda-sweep", "0", "--metrics", metrics, "--episodes", episodes,
    )  # fmt: skip
    per = read_episodes(episodes, task="r2r").split("val_unseen")
    assert set(per.metrics) == {*METRIC_KEYS, *(CHOSEN_PREFIX + k for k in METRIC_KEYS)}  # the sweep has no columns
    assert_means_are_the_summary(per, summary)
    assert_means_are_the_summary(per, summary["chosen_only"], prefix=CHOSEN_PREFIX)
    trained = read_episodes(follower_run / "metrics" / "val_unseen.episodes.json").split("val_unseen")
    assert per.ids == trained.ids
    assert np.all(per.column("TL") >= per.column(CHOSEN_PREFIX + "TL") - 1e-9)  # the exploration is walked too


# ----- the path, checked like --metrics before anything runs -----------------------------------------
def _bad(tmp: Path) -> dict:
    """(flags, what the error names) of bad --episodes paths, by case; ``tmp / "r.json"`` is a results file."""
    folder = tmp / "a_folder"
    return {
        "a folder": (["--agent", "stop", *GEN, "--episodes", folder], ["--episodes", str(folder), "is a folder"]),
        "under a file": (["--agent", "stop", *GEN, "--episodes", tmp / "r.json" / "e.json"], ["--episodes", "is a file, not a folder"]),
        "= --metrics": (["--agent", "stop", *GEN, "--metrics", tmp / "x.json", "--episodes", tmp / "x.json"], ["--metrics and --episodes name one file"]),
        "= --results written": (["--agent", "stop", *GEN, "--results", tmp / "x.json", "--episodes", tmp / "x.json"], ["--episodes and --results name one file"]),
        "= --results scored": (["--results", tmp / "r.json", *GEN, "--episodes", tmp / "r.json"], ["--episodes would overwrite the input --results"]),
        "= --checkpoint": (["--checkpoint", tmp / "missing.pt", "--split", "val_unseen", "--episodes", tmp / "missing.pt"], ["--episodes would overwrite the input --checkpoint"]),
        "folder, checkpoint": (["--checkpoint", tmp / "missing.pt", "--split", "val_unseen", "--episodes", folder], ["--episodes", "is a folder"]),
    }


@pytest.mark.parametrize("case", list(_bad(Path())))
def test_bad_episodes_path_is_one_clear_error_and_writes_nothing(case, tmp_path, capsys):
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "r.json").write_text("[]")
    before = {p: p.read_bytes() if p.is_file() else None for p in tmp_path.rglob("*")}
    flags, said = _bad(tmp_path)[case]
    code, out, err = run_cli(["eval", "r2r", *flags], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("langnav: error: "), err  # not the missing checkpoint: never opened
    assert all(s in lines[0] for s in said), err
    assert {p: p.read_bytes() if p.is_file() else None for p in tmp_path.rglob("*")} == before  # nothing written, nothing changed
