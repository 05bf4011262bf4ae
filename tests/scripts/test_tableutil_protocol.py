"""The experiment protocol in the reproduce scripts' shared table code (scripts/tableutil.py): row
intervals over seeds and episodes from per-episode results, paired claims with verdicts and
preconditions, episodes nested in seeds, and the refusal of a row chosen on the split it reports."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from langnav.stats import Precondition, paired_interval, row_interval
from langnav.tasks.kit.episode_results import EpisodeResults, write_episodes
from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("tableutil", REPO / "scripts" / "tableutil.py")
tableutil = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(tableutil)

IDS = [f"ep{i}" for i in range(200)]


def _rows(p: float, seed_shift: list[float], rng: np.random.Generator, ids=IDS) -> dict:
    """{seed: EpisodeResults} of a success column with a seed effect."""
    return {s: EpisodeResults.of(ids, {"SR": (rng.random(len(ids)) < p + d).astype(float), "hard": np.arange(len(ids)) % 2}) for s, d in enumerate(seed_shift)}


def test_a_rows_interval_is_the_two_way_interval_of_its_episode_grid() -> None:
    rng = np.random.default_rng(0)
    rows = _rows(0.5, [0.0, 0.05, -0.05], rng)
    grid = np.stack([rows[s].column("SR") for s in range(3)])
    ours = tableutil.interval(rows, "SR")
    ref = row_interval(grid)
    assert (ours.mean, ours.low, ours.high, ours.seeds, ours.episodes) == (ref.mean, ref.low, ref.high, 3, 200)
    # a subset of the episodes
    hard = {i for i in IDS if int(i[2:]) % 2}
    sub = tableutil.interval(rows, "SR", hard)
    assert sub.episodes == 100 and sub.mean == pytest.approx(grid[:, 1::2].mean())
    assert tableutil.icell(rows, "SR", 1, 100.0) == ref.format(1, 100.0)


def test_a_claim_is_judged_on_the_paired_difference_with_its_precondition() -> None:
    rng = np.random.default_rng(1)
    a, b = _rows(0.7, [0.0, 0.02, -0.02], rng), _rows(0.4, [0.0, 0.02, -0.02], rng)
    c = tableutil.claim("A > B", a, b, "SR", seed_direction="A > B", reference="ref")
    diff = paired_interval(np.stack([a[s].column("SR") for s in range(3)]), np.stack([b[s].column("SR") for s in range(3)]))
    assert c["difference"]["low"] == pytest.approx(diff.low) and c["verdict"] == "holds"
    assert c["seeds"] == [0, 1, 2] and c["episodes"] == 200 and c["method"].startswith("paired, seeds × episodes")
    flipped = tableutil.claim("B > A", b, a, "SR", seed_direction="B > A")
    assert flipped["verdict"] == "reversed"
    absent = Precondition("property", 0.02, 0.10, why="because")
    c = tableutil.claim("A > B", a, b, "SR", seed_direction="A > B", precondition=absent)
    assert c["verdict"] == "untestable here" and c["precondition"] == {"name": "property", "figure": 0.02, "threshold": 0.10, "needs": ">=", "met": False, "why": "because"}
    same = tableutil.claim("A > A'", a, _rows(0.7, [0.0, 0.02, -0.02], np.random.default_rng(9)), "SR", seed_direction="A > B")
    assert same["verdict"] == "inconclusive"
    line = tableutil.claim_line(c)
    assert "untestable here" in line and "3 seeds × 200 episodes" in line


def test_episodes_nested_in_seeds_use_the_seed_means() -> None:
    """Each seed on its own episodes (the verifier's examples come from each seed's agent)."""
    rng = np.random.default_rng(2)
    a = {s: EpisodeResults.of([f"s{s}e{i}" for i in range(100)], {"SR": (rng.random(100) < 0.6).astype(float)}) for s in range(4)}
    b = {s: EpisodeResults.of([f"s{s}e{i}" for i in range(100)], {"SR": (rng.random(100) < 0.3).astype(float)}) for s in range(4)}
    assert not tableutil.crossed(a)
    iv = tableutil.interval(a, "SR")
    means = np.array([a[s].column("SR").mean() for s in range(4)])
    assert iv.mean == pytest.approx(means.mean()) and iv.method.startswith("episodes nested in seeds") and iv.episodes == 100
    assert iv.low < means.min() + 1e-9 or iv.high > means.max() - 1e-9  # t with 3 df: not the range
    c = tableutil.claim("A > B", a, b, "SR", seed_direction="A > B")
    assert c["verdict"] == "holds" and "nested" in c["method"]


def test_run_episodes_reads_the_trainers_file_and_names_a_missing_one(tmp_path) -> None:
    run = tmp_path / "run"
    (run / "metrics").mkdir(parents=True)
    write_episodes(run / "metrics" / "test.episodes.json", "refexp", {"test": EpisodeResults.of(["a", "b"], {"accuracy": [1, 0]})})
    assert tableutil.run_episodes(run, "test").column("accuracy").tolist() == [1.0, 0.0]
    with pytest.raises(SystemExit, match=r"val.episodes.json: no per-episode results of 'val'"):
        tableutil.run_episodes(run, "val")


def test_a_row_chosen_on_its_reported_split_is_refused(tmp_path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("train:\n  select_metric: val_unseen/SR\n")
    assert tableutil.selection_of(run) == "val_unseen"
    tableutil.check_selection("row", tableutil.selection_of(run), "test")
    with pytest.raises(SystemExit, match=r"row: chosen on 'val_unseen' and reported on 'val_unseen'"):
        tableutil.check_selection("row", tableutil.selection_of(run), "val_unseen")
    with pytest.raises(SystemExit, match="chosen on 'test'"):
        tableutil.check_selection("row", ["val_seen", "test"], "test")
    (run / "config.yaml").write_text("model: {}\n")
    with pytest.raises(SystemExit, match="cannot read the run's train.select_metric"):
        tableutil.selection_of(run)


def test_the_published_tables_never_report_the_split_they_chose_on() -> None:
    """Every docs table that records its selection and report splits keeps them apart, and every
    claim's verdict follows from its interval and precondition."""
    from langnav.stats import VERDICTS

    seen = 0
    for path in sorted((REPO / "docs" / "tables").glob("*.json")):
        body = json.loads(path.read_text())
        if not isinstance(body, dict) or "report" not in body:
            continue
        seen += 1
        chosen = body["selection"] if isinstance(body["selection"], list) else [body["selection"]]
        assert body["report"] not in [c.split("/")[0] for c in chosen], path.name
        for c in body.get("claims", []):
            assert c["verdict"] in VERDICTS, (path.name, c["claim"])
            d, pre = c["difference"], c["precondition"]
            expect = "untestable here" if pre and not pre["met"] else "holds" if d["low"] > 0 else "reversed" if d["high"] < 0 else "inconclusive"
            assert c["verdict"] == expect, (path.name, c["claim"])
    assert seen >= 1, "no table records its selection and report splits"


def test_the_claims_page_is_generated_from_the_tables() -> None:
    """docs/claims.md is what scripts/claims_table.py makes of docs/tables/*.json (it cannot go stale)."""
    spec = importlib.util.spec_from_file_location("claims_table", REPO / "scripts" / "claims_table.py")
    claims_table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(claims_table)
    assert claims_table.main(["--check"]) == 0
    page = (REPO / "docs" / "claims.md").read_text()
    for _, c in claims_table.gather():
        assert c["claim"] in page and f"**{c['verdict']}**" in page


NO_CHOICE = {"world.md", "reliability.md"}
"""Pages whose figures involve no choice on a split (benchmarks, the bad-input suite)."""


def test_every_headline_follows_the_protocol() -> None:
    """A headline figure of docs/results.md (the index) rests on a page with a table written under
    the protocol (its JSON records selection and report splits); no headline is left marked
    *before the protocol* or *stale* (issue 33 re-measured them all)."""
    import re

    index = (REPO / "docs" / "results.md").read_text().splitlines()
    page, unmarked = None, []
    for line in index:
        link = re.match(r"- \[.*?\]\(results/([a-z0-9-]+\.md)\)", line)
        if link:
            page = link.group(1)
            continue
        if page is None or not line.startswith("  - ") or not re.search(r"\d\.\d", line) or page in NO_CHOICE:
            continue
        assert "*before the protocol*" not in line and "*stale*" not in line, f"{page}: a headline still marked: {line.strip()}"
        text = (REPO / "docs" / "results" / page).read_text()
        tables = re.findall(r"<!-- table: docs/tables/([A-Za-z0-9_]+)\.md", text)
        protocol = [t for t in tables if (REPO / "docs" / "tables" / f"{t}.json").is_file() and "report" in json.loads((REPO / "docs" / "tables" / f"{t}.json").read_text())]
        if not protocol:
            unmarked.append(f"{page}: {line.strip()}")
    assert not unmarked, "headlines not under the protocol:\n" + "\n".join(unmarked)


def test_the_readme_headlines_rest_on_protocol_tables() -> None:
    """Each headline bullet of the README gives its figures with intervals that a table written
    under the protocol holds (a benchmark, which chooses nothing, is exempt); none is marked
    *Stale* / *Before the protocol* any more."""
    import re

    readme = (REPO / "README.md").read_text()
    block = readme[readme.index("Headlines (2 CPU cores)."): readme.index("## Benchmark")]
    bullets = [b.replace("\n", " ") for b in re.split(r"\n- ", block)[1:]]
    assert bullets, "no headline bullets found"
    protocol_text = ""
    for path in sorted((REPO / "docs" / "tables").glob("*.json")):
        body = json.loads(path.read_text())
        md = path.with_suffix(".md")
        if isinstance(body, dict) and "report" in body and md.is_file():
            protocol_text += md.read_text()
    for b in bullets:
        assert not b.startswith(("*Stale*", "*Before the protocol*")), f"a headline still marked: {b[:120]}"
        if "agent-steps/s" in b:
            continue
        intervals = re.findall(r"\d+\.\d+ %? ?\[\d+\.\d+, \d+\.\d+\]", b)
        assert intervals, f"an unmarked headline without an interval: {b[:120]}"
        for iv in intervals:
            assert iv.replace(" %", "") in protocol_text, f"{iv!r} of the headline {b[:80]!r} is in no table written under the protocol"


def test_runs_with_the_same_ids_but_other_episodes_are_never_paired() -> None:
    """The per-episode results record what defines the episodes; the same ids over other episodes
    (another generator, other settings) are refused, in a row and in a claim."""
    rng = np.random.default_rng(4)
    a = {s: EpisodeResults.of(IDS, {"SR": (rng.random(200) < 0.5).astype(float)}, definition="aaaa") for s in range(3)}
    b = dict(a)
    b[2] = EpisodeResults.of(IDS, {"SR": a[2].column("SR")}, definition="bbbb")
    assert tableutil.interval(a, "SR").seeds == 3
    with pytest.raises(SystemExit, match=r"same ids but other definitions \(0: aaaa, 1: aaaa, 2: bbbb\)"):
        tableutil.interval(b, "SR")
    c = {s: EpisodeResults.of(IDS, {"SR": a[s].column("SR")}, definition="cccc") for s in range(3)}
    with pytest.raises(SystemExit, match="A > B: the runs' episodes have the same ids but other definitions"):
        tableutil.claim("A > B", a, c, "SR", seed_direction="A > B")


def test_a_tasks_split_definition_follows_its_episodes() -> None:
    from langnav.tasks.kit.episode_results import definition_digest
    from tests.helpers.tiny import objectnav_task

    task = objectnav_task()
    d = task.split_definition("test")
    assert d == definition_digest(task.splits["test"]) and d != task.split_definition("val_unseen")
    moved = list(task.splits["test"])
    moved[0], moved[1] = moved[1], moved[0]
    assert definition_digest(moved) != d


SELECTION_EVIDENCE = {"roomnav_lambda_grid"}
"""Tables that show a choice being made (the λ grid on val_unseen): they report the split they
choose on by design, and no figure of them is a result."""


def test_every_results_page_follows_the_protocol() -> None:
    """Every table a page of docs/results/ includes was written under the protocol (its JSON
    records the selection and report splits), and no page opens with a banner saying otherwise."""
    import re

    loose = []
    for page in sorted((REPO / "docs" / "results").glob("*.md")):
        text = page.read_text()
        head = "\n".join(text.splitlines()[:8])
        assert not re.search(r"\*\*(Measured before the experiment protocol|Stale)", head), f"{page.name} still opens with a banner"
        if page.name in NO_CHOICE:
            continue
        tables = set(re.findall(r"<!-- table: docs/tables/([A-Za-z0-9_]+)\.md", text)) - SELECTION_EVIDENCE
        old = [t for t in tables if "report" not in json.loads((REPO / "docs" / "tables" / f"{t}.json").read_text() if (REPO / "docs" / "tables" / f"{t}.json").is_file() else "{}")]
        if old or not tables:
            loose.append(f"{page.name}: {', '.join(sorted(old)) or 'no generated table'}")
    assert not loose, "pages with tables from before the protocol:\n" + "\n".join(loose)


def test_an_interval_record_holds_each_seeds_mean() -> None:
    rng = np.random.default_rng(3)
    rows = _rows(0.5, [0.0, 0.2, -0.2], rng)
    rec = tableutil.interval_json(rows, "SR", scale=100.0)
    assert rec["per_seed"] == pytest.approx({str(s): 100 * rows[s].column("SR").mean() for s in range(3)})
    assert rec["mean"] == pytest.approx(np.mean(list(rec["per_seed"].values())))
