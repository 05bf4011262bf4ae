"""``langnav report``: the page of a tiny run shows its command, config, metrics with intervals,
curves and sample episodes with maps and step-by-step views, checked with an HTML parser and, where
Debian's Chromium is installed, as a person sees it in a headless browser; several seeds give
intervals over seeds, several runs a comparison; ``--tables`` renders a folder of study tables."""

from __future__ import annotations

import base64
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from tests.helpers.tiny import R2R, sets

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
BROWSER_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--hide-scrollbars")  # fmt: skip


class Page(HTMLParser):
    """What a page holds: its tags, images, tables (as rows of cell texts) and visible text."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.images: list[bytes] = []
        self.tables: list[list[list[str]]] = []
        self.text: list[str] = []
        self._row: list[str] | None = None
        self._cell: list[str] | None = None
        self.links: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        if tag == "img":
            src = a.get("src", "")
            assert src.startswith("data:image/png;base64,"), f"an image that is not inline: {src[:60]}"
            self.images.append(base64.b64decode(src.split(",", 1)[1]))
        if tag in ("a", "link", "script") and (a.get("href") or a.get("src")):
            self.links.append(a.get("href") or a.get("src"))
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1].append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        self.text.append(data)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> list[Path]:
    """Two seeds of a tiny R2R run."""
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("report_runs")
    out = []
    for seed in (0, 1):
        run = root / f"tiny_seed{seed}"
        assert main(["train", "r2r", "--out", str(run), *sets(*R2R, f"train.seed={seed}")]) == 0
        out.append(run)
    return out


def _report(args, out: Path) -> Page:
    assert main(["report", *map(str, args), "--out", str(out)]) == 0
    return Page((out / "index.html").read_text())


def test_the_page_of_a_run_shows_its_parts(runs, tmp_path) -> None:
    page = _report([runs[0]], tmp_path / "one")
    text = " ".join(page.text)
    assert "langnav train r2r" in text and "Learning curves" in text and "Episodes of test" in text
    assert not page.links, f"the page reaches outside itself: {page.links}"
    metrics = next(t for t in page.tables if t and t[0][:2] == ["split", "n"])
    splits = [row[0] for row in metrics[1:]]
    assert splits == ["val_seen", "val_unseen", "test"]
    sr = metrics[0].index("SR")
    assert all("[" in row[sr] for row in metrics[1:])  # an interval over the episodes
    # curves and a map per sample, each a real picture (not blank)
    import cv2

    pictures = [cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR) for png in page.images]
    assert len(pictures) >= 2 + 4 and all(p is not None and p.std() > 10 for p in pictures)
    assert page.tags.count("details") >= 5 and any(t and t[0][:3] == ["step", "viewpoint", "room"] for t in page.tables)
    assert page.tags.count("i") >= 6  # each sample's instruction, from the task set up from best.pt


def test_two_seeds_give_intervals_over_seeds_and_two_runs_a_comparison(runs, tmp_path) -> None:
    page = _report(runs, tmp_path / "two")
    text = " ".join(page.text)
    assert "over 2 seeds and the episodes" in text
    comparison = next(t for t in page.tables if t and t[0][:3] == ["run", "task", "split"])
    assert [row[0] for row in comparison[1:]] == [r.name for r in runs]


def test_the_tables_page_renders_every_table(tmp_path) -> None:
    tables = tmp_path / "tables"
    tables.mkdir()
    (tables / "a.md").write_text("Caption with `code`.\n\n| row | SR |\n|---|---|\n| x | 0.5 [0.4, 0.6] |\n\n- a claim -> **holds**\n")
    (tables / "b.md").write_text("| k | v |\n|---|---|\n| 1 | 2 |\n")
    page = _report(["--tables", tables], tmp_path / "t")
    assert [t[0] for t in page.tables] == [["row", "SR"], ["k", "v"]] and page.tables[0][1] == ["x", "0.5 [0.4, 0.6]"]
    assert "holds" in page.text and page.tags.count("code") >= 1


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (.ci/run installs it)")
def test_the_page_looks_right_in_a_browser(runs, tmp_path) -> None:
    """Headless Chromium opens the page from disk and takes a screenshot: the page is not blank,
    its tables, curves and maps are drawn (coloured pixels below the top), and nothing failed to load."""
    import cv2

    _report([runs[0]], tmp_path / "page")
    shot = tmp_path / "shot.png"
    log = tmp_path / "chrome.log"
    proc = subprocess.run(
        [CHROMIUM, *BROWSER_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1300,2400", "--enable-logging=stderr", "--v=0",
         f"--screenshot={shot}", (tmp_path / "page" / "index.html").as_uri()],  # fmt: skip
        capture_output=True, text=True, timeout=120,
    )
    log.write_text(proc.stderr)
    assert proc.returncode == 0 and shot.is_file(), proc.stderr[-2000:]
    assert "Uncaught" not in proc.stderr and "Failed to load resource" not in proc.stderr, proc.stderr[-2000:]
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[1] == 1300
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    assert (gray < 250).mean() > 0.05, "the page is (almost) blank"
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    coloured = (hsv[..., 1] > 80) & (hsv[..., 2] > 60)
    # the curves (blue / orange lines) sit in the upper half, the maps (coloured rooms) lower down
    assert coloured[: img.shape[0] // 2].mean() > 0.001 and coloured[img.shape[0] // 2 :].mean() > 0.01


def test_a_run_writes_its_live_page_and_a_run_in_progress_shows_its_latest_evaluation(runs, tmp_path) -> None:
    from langnav.report.live import write_live

    done = Page((runs[0] / "report.html").read_text())
    assert "finished" in " ".join(done.text) and "meta" in done.tags
    assert not any(t for t in done.tables if t and t[0][:3] == ["step", "viewpoint", "room"])  # no maps while training
    # the same folder as it was before the final evaluation: metrics from the latest row of eval.csv
    live = tmp_path / "live"
    shutil.copytree(runs[0], live, ignore=shutil.ignore_patterns("checkpoints", "metrics", "report.html"))
    text = write_live(live).read_text()
    assert "http-equiv='refresh'" in text and "training, iteration 60" in text
    metrics = next(t for t in Page(text).tables if t and t[0][0] == "split")
    assert [row[0] for row in metrics[1:]] == ["val_seen", "val_unseen"]


def test_an_object_search_run_shows_its_failure_modes_with_a_map_each(tmp_path) -> None:
    """The failure analysis written into the run folder (``--failures RUN/failures``) is part of
    the run's page: its tables and one map per mode."""
    from tests.helpers.tiny import OBJECTNAV

    torch.set_num_threads(1)
    run = tmp_path / "search"
    ppo = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 256, ppo: {num_envs: 4, rollout_steps: 32}}]"
    assert main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV, ppo, "train.eval_every=1000", "train.checkpoint_every=1000", "train.threads=1")]) == 0
    assert main(["eval", "objectnav", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", "val_unseen", "--failures", str(run / "failures")]) == 0
    maps = sorted(p.name for p in (run / "failures").glob("*.png"))
    page = _report([run], tmp_path / "page")
    text = " ".join(page.text)
    assert "Failure modes" in text and maps
    assert sum(text.count(Path(m).stem) > 0 for m in maps) == len(maps)
    figures = page.tags.count("figure")
    assert figures == len(maps)


EVERY_TASK = {
    "roomnav": ["world.houses=4", "world.seed=2", "data.train_episodes=24", "data.val_episodes=4", "train.batch_size=8",
                "train.stages=[{name: teacher, iterations: 4, feedback: teacher}]", "train.eval_every=4", "train.checkpoint_every=4",
                "model.hidden=16", "model.visual_dim=8", "model.instruction_dim=8", "model.word_dim=8"],
    "refexp": ["world.houses=4", "scenes.scenes_per_house=12", "train.stages=[{name: listener, iterations: 20}]", "train.eval_every=10",
               "train.checkpoint_every=10", "train.batch_size=16", "model.word_dim=8", "model.lstm_dim=16", "model.joint_dim=16"],
    "prior": ["world.houses=3", "world.seed=1", "train.stages=[{name: prior, iterations: 40}]", "train.eval_every=20"],
    "speaker": ["world.houses=6", "data.train_routes=150", "data.val_routes=40", "model.hidden=64", "model.word_dim=32", "model.step_dim=32",
                "train.batch_size=16", "train.stages=[{name: speaker, iterations: 20}]", "train.eval_every=20", "train.checkpoint_every=20"],
    "pointnav": ["world.houses=8", "data.val_routes=20", "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 512, ppo: {num_envs: 8, rollout_steps: 16}}]",
                 "train.eval_every=2", "train.log_every=1"],
}  # fmt: skip
"""Tiny runs of the tasks the other tests here do not train (R2R and object search are trained above;
the verifier's runs are read in tests/tasks/objectnav/test_verifier.py)."""


@pytest.mark.parametrize("task", sorted(EVERY_TASK))
def test_the_report_reads_a_run_of_every_task(task: str, tmp_path) -> None:
    torch.set_num_threads(1)
    run = tmp_path / task
    assert main(["train", task, "--out", str(run), *sets(*EVERY_TASK[task], "train.threads=1")]) == 0
    page = _report([run], tmp_path / "page")
    text = " ".join(page.text)
    assert f"({task}, seed 0)" in text and "Learning curves" in text
    metrics = next(t for t in page.tables if t and t[0][0] == "split")
    assert len(metrics) >= 2 and all(len(row) == len(metrics[0]) for row in metrics)


def test_the_live_page_is_drawn_at_most_every_half_minute_and_at_the_end(tmp_path, monkeypatch) -> None:
    """A page takes about a second: a short run evaluated six times draws it at its first evaluation
    and at the end only."""
    import langnav.report.live as live

    calls = []
    real = live.write_live
    monkeypatch.setattr(live, "write_live", lambda run_dir: calls.append(run_dir) or real(run_dir))
    torch.set_num_threads(1)
    run = tmp_path / "run"
    assert main(["train", "r2r", "--out", str(run), *sets(*R2R, "train.eval_every=10")]) == 0
    assert len(list(csv_rows(run / "eval.csv"))) >= 6 and len(calls) == 2
    assert "finished" in (run / "report.html").read_text()


def csv_rows(path: Path):
    import csv

    with open(path, newline="") as f:
        yield from csv.DictReader(f)
