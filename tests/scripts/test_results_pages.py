"""scripts/results_pages.py: the results pages show the tables of docs/tables/ as the scripts wrote
them, and only the include regions ever change."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("results_pages", REPO / "scripts" / "results_pages.py")
results_pages = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(results_pages)


def test_the_committed_pages_are_current(capsys) -> None:
    """Editing a table in docs/tables/ without re-running the script, or a page's table by hand, fails here."""
    assert results_pages.main(["--check"]) == 0, capsys.readouterr().err
    index = (REPO / "docs" / "results.md").read_text()
    for page in sorted((REPO / "docs" / "results").glob("*.md")):
        assert f"(results/{page.name})" in index, f"docs/results.md does not link {page.name}"
    assert "(claims.md)" in index and "(protocol.md)" in index


def test_every_region_names_a_table_file_that_exists() -> None:
    regions = [r for page in results_pages.pages() for r in results_pages.regions(page.read_text(), page.name)]
    assert len(regions) >= 20
    for r in regions:
        assert r.path.startswith("docs/tables/") and (REPO / r.path).is_file(), r


def test_markdown_tables_are_counted_from_one() -> None:
    text = "caption\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\nnot | a table\n|x|\n\n| c |\n|:-:|\n| 3 |\n"
    assert results_pages.markdown_tables(text) == ["| a | b |\n|---|---|\n| 1 | 2 |", "| c |\n|:-:|\n| 3 |"]


def _copy(tmp_path: Path) -> Path:
    """A checkout of docs/ alone: the pages and the table files."""
    shutil.copytree(REPO / "docs", tmp_path / "docs")
    return tmp_path


def _outside_regions(text: str) -> list[str]:
    lines = results_pages._lines(text)
    keep, done = [], 0
    for r in results_pages.regions(text, "page"):
        keep += lines[done:r.start]
        done = r.end
    return keep + lines[done:]


def test_a_changed_table_file_makes_the_check_fail_and_the_fill_fixes_it(tmp_path: Path, capsys) -> None:
    root = _copy(tmp_path)
    page = root / "docs" / "results" / "roomnav.md"
    table = root / "docs" / "tables" / "roomnav_table1.md"
    text = table.read_text()
    row = next(x for x in text.splitlines() if x.startswith("| Baseline | 0 | "))
    table.write_text(text.replace(row, "| Baseline | 0 | 0.999" + row[len("| Baseline | 0 | 0.xxx"):]))
    before = page.read_bytes()

    assert results_pages.main(["--check", "--root", str(root)]) == 1
    err = capsys.readouterr().err
    assert "docs/results/roomnav.md" in err and "docs/tables/roomnav_table1.md#1" in err
    assert "#2" not in err  # the sweep table of the same file did not change
    assert page.read_bytes() == before  # --check changes nothing

    assert results_pages.main(["--root", str(root)]) == 0
    after = page.read_bytes()
    assert "| Baseline | 0 | 0.999" in after.decode()
    assert results_pages.main(["--check", "--root", str(root)]) == 0
    assert _outside_regions(after.decode()) == _outside_regions(before.decode())  # byte for byte


def test_a_table_edited_by_hand_in_a_page_is_stale(tmp_path: Path, capsys) -> None:
    root = _copy(tmp_path)
    page = root / "docs" / "results" / "prior.md"
    text = page.read_text()
    line = next(x for x in text.splitlines() if x.startswith("| test | "))  # the included table's row
    page.write_text(text.replace(line, "| test | 1 | 99.9 [99.8, 99.9] |"))
    assert results_pages.main(["--check", "--root", str(root)]) == 1
    assert "docs/results/prior.md" in capsys.readouterr().err
    assert results_pages.main(["--root", str(root)]) == 0
    assert page.read_text() == text


def test_the_fill_never_touches_text_outside_the_regions(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    page = root / "docs" / "results" / "verifier.md"
    text = page.read_text()
    lines, out, done = results_pages._lines(text), [], 0
    for r in results_pages.regions(text, "page"):
        out += lines[done:r.start]
        done = r.end
    out += lines[done:]
    # every region emptied; CRLF line endings, a tab, trailing spaces and no newline at the end
    emptied = ("".join(out).rstrip("\n") + "\n\ttrailing  text ").replace("\n", "\r\n")
    page.write_bytes(emptied.encode())
    assert results_pages.main(["--root", str(root)]) == 0
    filled = page.read_bytes().decode()
    assert _outside_regions(filled) == _outside_regions(emptied)
    assert filled.endswith("\r\n\ttrailing  text ")
    row = next(x for x in (root / "docs" / "tables" / "verifier_table.md").read_text().splitlines() if x.startswith("| dot head, probability-weighted | "))
    assert row in filled  # the table's own row, filled back
    assert "\n" not in filled.replace("\r\n", "")  # the filled lines take the page's line endings


@pytest.mark.parametrize(
    ("region", "message"),
    [
        ("<!-- table: docs/tables/no_such_table.md -->\n<!-- /table -->\n", "docs/tables/no_such_table.md does not exist"),
        ("<!-- table: docs/tables/prior.md#3 -->\n<!-- /table -->\n", "docs/tables/prior.md holds 2 markdown table(s), not a table #3"),
        ("<!-- table: docs/tables/prior.md#0 -->\n<!-- /table -->\n", "table part '#0' of docs/tables/prior.md is not a table number"),
        ("<!-- table: README.md -->\n<!-- /table -->\n", "README.md is not a file of docs/tables/"),
        ("<!-- table: docs/tables/prior.md -->\nno end\n", "the region of docs/tables/prior.md is never closed"),
        ("<!-- /table -->\n", "closes no region"),
        ("<!-- table: docs/tables/prior.md -->\n<!-- table: docs/tables/prior.md -->\n<!-- /table -->\n", "opens inside the region opened at line 3"),
        ("<!--table: docs/tables/prior.md-->\n<!-- /table -->\n", "is not a table marker"),
    ],
)
def test_a_bad_region_is_an_error_naming_the_page_the_line_and_the_file(tmp_path: Path, capsys, region: str, message: str) -> None:
    root = _copy(tmp_path)
    page = root / "docs" / "results" / "prior.md"
    before = {p: p.read_bytes() for p in (root / "docs").rglob("*.md")}
    rest = "" if "never closed" in message else page.read_text()  # a region left open before others is a nested one
    page.write_text("# A page\n\n" + region + rest)
    before[page] = page.read_bytes()
    for args in (["--check"], []):
        assert results_pages.main([*args, "--root", str(root)]) == 2
        err = capsys.readouterr().err
        assert "docs/results/prior.md:3: " in err or "docs/results/prior.md:4: " in err, err
        assert message in err, err
    assert {p: p.read_bytes() for p in (root / "docs").rglob("*.md")} == before  # nothing was written


def test_a_value_in_the_prose_follows_its_json(tmp_path: Path, capsys) -> None:
    """Inline value regions (the index's and the README's headline figures) are filled from the
    tables' JSON: a changed JSON makes --check fail, the fill fixes it, and a bad path is an error
    naming the page, the line and the key."""
    import json

    root = _copy(tmp_path)
    (root / "README.md").write_text('x <!-- value: docs/tables/listener.json "rows|ce|accuracy" i1x100 -->old<!-- /value --> y\n')
    assert results_pages.main(["--check", "--root", str(root)]) == 1
    assert "README.md: the value at line 1 differs" in capsys.readouterr().err
    assert results_pages.main(["--root", str(root)]) == 0
    ce = json.loads((root / "docs" / "tables" / "listener.json").read_text())["rows"]["ce"]["accuracy"]
    assert (root / "README.md").read_text() == f'x <!-- value: docs/tables/listener.json "rows|ce|accuracy" i1x100 -->{100 * ce["mean"]:.1f} [{100 * ce["low"]:.1f}, {100 * ce["high"]:.1f}]<!-- /value --> y\n'
    (root / "README.md").write_text('<!-- value: docs/tables/listener.json "rows|nope|accuracy" i3 -->x<!-- /value -->\n')
    assert results_pages.main(["--check", "--root", str(root)]) == 2
    assert "README.md:1: docs/tables/listener.json \"rows|nope|accuracy\": no key 'nope' there" in capsys.readouterr().err


def test_a_value_of_a_per_seed_list_is_its_mean(tmp_path: Path) -> None:
    import json

    root = _copy(tmp_path)
    (root / "docs" / "tables" / "seeds.json").write_text(json.dumps({"row": {"acc": [0.9, 0.8, None, 1.0]}, "empty": []}))
    (root / "README.md").write_text('<!-- value: docs/tables/seeds.json "row|acc" m1x100 -->x<!-- /value -->\n')
    assert results_pages.main(["--root", str(root)]) == 0
    assert (root / "README.md").read_text() == '<!-- value: docs/tables/seeds.json "row|acc" m1x100 -->90.0<!-- /value -->\n'
    (root / "README.md").write_text('<!-- value: docs/tables/seeds.json "empty" m1 -->x<!-- /value -->\n')
    assert results_pages.main(["--root", str(root)]) == 2
