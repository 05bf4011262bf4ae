"""Every task keeps its per-episode results (langnav/tasks/kit/episode_results.py): a tiny training run
of each built-in task writes ``metrics/<split>.episodes.json`` beside ``metrics/<split>.json``, with
unique ids that another ``train.seed`` gives again, whose per-episode means are the summary metrics
(and whose extra columns recompute the summary figures that are not means); ``langnav eval TASK
--episodes FILE`` writes the same, and ``--episodes`` is checked like ``--metrics``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.tasks.base import BUILTIN_TASKS, get_task, task_names
from langnav.tasks.kit.episode_results import EpisodeResults, read_episodes
from tests.helpers.cli import run_cli
from tests.helpers.tiny import FIND_POLICY, OBJECTNAV, PRIOR, R2R_WORLD, REFEXP, ROOMNAV, sets

ONE_STAGE = "train.stages=[{{name: {}, iterations: 3}}]"
PPO = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 128, ppo: {num_envs: 4, rollout_steps: 16}}]"
CONFIGS = {
    "r2r": (*R2R_WORLD, "model.hidden=16", "model.view_dim=16", "model.word_dim=16", "train.batch_size=8", ONE_STAGE.format("teacher")),
    "speaker": (*R2R_WORLD, "model.hidden=16", "model.word_dim=16", "model.step_dim=16", "train.batch_size=8", ONE_STAGE.format("speaker")),
    "pointnav": ("world.houses=8", "data.val_routes=40", PPO),
    "roomnav": (*ROOMNAV, "train.batch_size=8", ONE_STAGE.format("teacher")),
    "prior": (*PRIOR, ONE_STAGE.format("prior")),
    "refexp": (*REFEXP, ONE_STAGE.format("listener")),
    "objectnav": (*OBJECTNAV, PPO),
    "verifier": ("data.unseen_episodes=40", ONE_STAGE.format("verifier")),
    "find_policy": (*FIND_POLICY, PPO),
}
"""The smallest run of each task: a few iterations (the results need not be good, only kept)."""
COMMON = ("train.eval_every=1000", "train.checkpoint_every=1000", "train.threads=1")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """``runs(task, seed)``: the run folder of a tiny training run (each trained once, when first asked;
    the verifier's agent is the object-search run of seed 0)."""
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("episodes")
    done: dict[tuple[str, int], Path] = {}

    def get(task: str, seed: int = 0) -> Path:
        if (task, seed) not in done:
            out = root / f"{task}_s{seed}"
            agent = ["--agent", str(get("objectnav") / "checkpoints" / "best.pt")] if task == "verifier" else []
            assert main(["train", task, *agent, "--out", str(out), *sets(*CONFIGS[task], *COMMON, f"train.seed={seed}")]) == 0
            done[task, seed] = out
        return done[task, seed]

    return get


def summaries(run: Path) -> dict[str, dict]:
    """The summary metrics of every split of a run, by split."""
    files = [p for p in (run / "metrics").glob("*.json") if not p.name.endswith((".episodes.json", "_results.json"))]
    return {p.stem: json.loads(p.read_text()) for p in files}


def episodes(run: Path, task: str) -> dict[str, EpisodeResults]:
    """The per-episode results of every split of a run (each file holds its one split)."""
    out = {}
    for split in summaries(run):
        file = read_episodes(run / "metrics" / f"{split}.episodes.json", task=task)
        assert list(file.splits) == [split]
        out[split] = file.split(split)
    return out


def same(a: EpisodeResults, b: EpisodeResults) -> bool:
    return a.ids == b.ids and a.metrics.keys() == b.metrics.keys() and all(np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True) for k in a.metrics)


def test_every_built_in_task_is_covered() -> None:
    assert {name for name in task_names() if get_task(name).__module__ in BUILTIN_TASKS} == set(CONFIGS)


# ----- the trainer's final evaluation -------------------------------------------------------------------
@pytest.mark.parametrize("task", list(CONFIGS))
def test_final_evaluation_keeps_every_episode_and_the_means_are_the_summary(task: str, runs) -> None:
    run = runs(task)
    summary, kept = summaries(run), episodes(run, task)
    assert summary and set(kept) == set(summary)
    for split, m in summary.items():
        per = kept[split]
        assert len(set(per.ids)) == len(per.ids) == m["n"] > 0, split
        means = [k for k in per.metrics if k in m]
        assert means, f"{task} {split}: no per-episode column is a summary mean ({', '.join(per.metrics)})"
        for key in means:
            mean = float(np.mean(per.metrics[key]))
            if m[key] is None:  # not a finite number: neither is the mean of its episodes
                assert not math.isfinite(mean), (split, key)
            else:
                assert abs(mean - m[key]) <= 1e-9, (split, key, mean, m[key])


@pytest.mark.parametrize("task", list(CONFIGS))
def test_another_training_seed_gives_the_same_episode_ids(task: str, runs) -> None:
    a, b = episodes(runs(task, 0), task), episodes(runs(task, 1), task)
    assert a.keys() == b.keys()
    assert all(a[split].ids == b[split].ids for split in a)


def mean_where(values: np.ndarray, mask: np.ndarray) -> float:
    return float(values[mask].mean()) if mask.any() else math.nan


def recomputed(task: str, m: dict, per: EpisodeResults) -> dict[str, float]:
    """The summary figures of ``task`` that are not means, from the extra columns."""
    col = per.column
    if task == "speaker":
        out = {"word_loss": col("nll").sum() / col("words").sum()}
        if "landmarks" in m:
            named = col("landmarks_named").sum()
            out["landmarks"] = col("landmarks_grounded").sum() / named if named else 1.0
        return out
    if task == "roomnav":
        from langnav.tasks.roomnav.difficulty import LEVELS

        return {f"SR_{level}": mean_where(col("SR"), col("difficulty") == k) for k, level in enumerate(LEVELS)}
    if task == "refexp":
        from langnav.tasks.refexp.data import KINDS

        return {f"accuracy_{kind}": mean_where(col("accuracy"), col("kind") == k) for k, kind in enumerate(KINDS) if (col("kind") == k).any()}
    if task == "prior":
        from langnav.tasks.prior.data import PRIOR_ROOMS

        rooms = {f"accuracy_{room.replace(' ', '_')}": mean_where(col("accuracy"), col("room") == r) for r, room in enumerate(PRIOR_ROOMS) if (col("room") == r).any()}
        return {**rooms, "balanced_accuracy": float(np.mean(list(rooms.values())))}
    if task == "verifier":
        pos, neg = mean_where(col("accuracy"), col("label") == 1), mean_where(col("accuracy"), col("label") == 0)
        return {"positive_accuracy": pos, "negative_accuracy": neg, "balanced_accuracy": float(np.nanmean([pos, neg]))}
    if task == "objectnav":
        from langnav.tasks.objectnav.search.metrics import LONG_STEPS

        long = col("optimal_steps") > LONG_STEPS
        return {"SPL_long": mean_where(col("SPL"), long) if long.any() else 0.0, "n_long": int(long.sum())}
    return {}  # r2r, pointnav: every summary figure is a mean


@pytest.mark.parametrize("task", ["speaker", "roomnav", "refexp", "prior", "verifier", "objectnav"])
def test_the_extra_columns_recompute_the_figures_that_are_not_means(task: str, runs) -> None:
    run = runs(task)
    for split, m in summaries(run).items():
        for key, value in recomputed(task, m, episodes(run, task)[split]).items():
            if m[key] is None or (isinstance(value, float) and math.isnan(value)):
                assert m[key] is None and math.isnan(value), (split, key)
            else:
                assert value == pytest.approx(m[key], rel=1e-5, abs=1e-9), (split, key)  # the word loss: float32 sums


# ----- langnav eval TASK --episodes FILE ---------------------------------------------------------------
@pytest.mark.parametrize("task", ["pointnav", "roomnav", "prior", "refexp", "verifier", "objectnav"])
def test_eval_writes_the_per_episode_results_of_every_split(task: str, runs, tmp_path: Path, capsys) -> None:
    run = runs(task)
    out = tmp_path / "eval.episodes.json"
    code, stdout, err = run_cli(["eval", task, "--checkpoint", run / "checkpoints" / "best.pt", "--episodes", out], capsys)
    assert code == 0, err
    assert f"wrote the per-episode results to {out}" in stdout
    written, trained = read_episodes(out, task=task), episodes(run, task)
    assert set(written.splits) == set(trained)  # the default splits: those the trainer evaluates
    for split, results in written.splits.items():
        assert same(results, trained[split]), split  # the same model on the same episodes


def test_gated_eval_keeps_both_runs_on_the_same_episodes(runs, tmp_path: Path, capsys) -> None:
    agent, verifier = runs("objectnav") / "checkpoints" / "best.pt", runs("verifier") / "checkpoints" / "best.pt"
    out, metrics = tmp_path / "gated.episodes.json", tmp_path / "gated.json"
    code, _, err = run_cli(["eval", "objectnav", "--checkpoint", agent, "--verifier", verifier, "--split", "val_unseen", "--episodes", out, "--metrics", metrics], capsys)
    assert code == 0, err
    m, per = json.loads(metrics.read_text())["val_unseen"], read_episodes(out, task="objectnav").split("val_unseen")
    assert per.ids == episodes(runs("objectnav"), "objectnav")["val_unseen"].ids
    for key in ("SR", "SPL", "SoftSPL", "DTS", "SR_without_gate", "SPL_without_gate", "SoftSPL_without_gate", "DTS_without_gate"):
        assert float(np.mean(per.column(key))) == pytest.approx(m[key], abs=1e-9), key
    assert per.column("stop_vetoes").sum() == m["vetoes"] and (per.column("stop_vetoes") > 0).sum() == m["vetoed_episodes"]


@pytest.mark.parametrize(
    ("flags", "said"),
    [
        (lambda ckpt, tmp: ["--metrics", tmp / "x.json", "--episodes", tmp / "x.json"], ["--metrics and --episodes name one file"]),
        (lambda ckpt, tmp: ["--episodes", ckpt], ["--episodes would overwrite the input --checkpoint"]),
        (lambda ckpt, tmp: ["--episodes", tmp / "a_file" / "e.json"], ["e.json: cannot write", "a_file is a file, not a folder"]),
    ],
    ids=["same as --metrics", "the checkpoint", "under a file"],
)
def test_episodes_is_checked_like_metrics_before_anything_runs(flags, said, tmp_path: Path, capsys) -> None:
    missing = tmp_path / "missing.pt"  # never read: the outputs are checked first
    (tmp_path / "a_file").write_text("not a folder")
    for task in ("prior", "objectnav"):
        code, _, err = run_cli(["eval", task, "--checkpoint", missing, *flags(missing, tmp_path)], capsys)
        assert code == 2 and all(s in err for s in said), err  # not the missing checkpoint: it was never opened
        assert not (tmp_path / "x.json").exists()


def test_failures_from_keeps_no_episodes_and_says_so(runs, tmp_path: Path, capsys) -> None:
    results = tmp_path / "res.json"
    results.write_text("[]")
    code, _, err = run_cli(["eval", "objectnav", "--checkpoint", runs("objectnav") / "checkpoints" / "best.pt", "--split", "val_unseen",
                            "--failures", tmp_path / "rep", "--failures-from", results, "--episodes", tmp_path / "e.json"], capsys)  # fmt: skip
    assert code == 2 and "--failures-from" in err and "drop --episodes" in err, err
