"""Fill the tables of the results pages from the files the reproduce scripts write.

``docs/results.md`` (the index) and ``docs/results/*.md`` (one page per task) show tables that the
reproduce scripts write to ``docs/tables/<name>.md``. A page never holds a copy of such a table: it
holds an include region, and this script puts the file's text between its two markers::

    <!-- table: docs/tables/<name>.md -->
    ...the whole file...
    <!-- /table -->

    <!-- table: docs/tables/<name>.md#<n> -->
    ...the n-th markdown table of the file, counting from 1...
    <!-- /table -->

A markdown table is a run of consecutive lines that start with ``|``, the second of them a
delimiter row (``|---|---|``). A region's path is relative to the repository root and names a
file of ``docs/tables/``; each marker stands alone on its line. The script writes a blank line
after the opening marker and before the closing one (so every renderer sees the table as its own
block) and never touches the text outside the regions.

**Numbers in the prose** come from the tables' JSON the same way, inline::

    <!-- value: docs/tables/<name>.json "rows|Baseline|SR" i3 -->0.275 [0.223, 0.327]<!-- /value -->

The quoted path walks the JSON (keys separated by ``|``); the format is ``i<d>`` (an interval
record ``{mean, low, high}`` as ``mean [low, high]`` with d digits), ``m<d>`` (its mean, a
number, or the mean of a list of numbers: one per seed), each optionally ``x100`` (in percent: ``i1x100``), or ``n`` (an integer with thousands
separators). The README's headlines are filled too (values only).

``--check`` changes nothing: it exits 1, naming each stale page and region, when a page differs
from what the files give (a table re-written without re-running this script, or a page's table
edited by hand), and 0 otherwise (the test suite runs it). A region naming a missing file or a
table part the file does not have, or markers that do not pair up, are errors (exit 2) naming the
page, the line and the file.

    python scripts/results_pages.py            # fills every region of the results pages
    python scripts/results_pages.py --check    # exit 1 when a page is stale
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]

OPEN = re.compile(r"<!-- table: (?P<path>[^#\s]+)(?:#(?P<part>\S+))? -->")
CLOSE = "<!-- /table -->"
MARKER = re.compile(r"<!--\s*/?\s*table\b")
"""Any line that looks like a marker; one that is not exactly OPEN or CLOSE is an error (a typo
would otherwise leave a hand copy unchecked)."""
DELIMITER = re.compile(r"^\|(\s*:?-+:?\s*\|)+\s*$")
VALUE = re.compile(r'<!-- value: (?P<file>\S+) "(?P<path>[^"]+)" (?P<fmt>\S+) -->(?P<text>.*?)<!-- /value -->')
VALUE_FORMAT = re.compile(r"(?P<kind>[im])(?P<digits>\d)(?P<pct>x100)?|n")


class PageError(Exception):
    """A region that cannot be filled: the message names the page, the line and the file."""


class Region(NamedTuple):
    """One include region of a page: its lines ``start`` to ``end - 1`` lie between its markers."""

    page: str
    line: int
    """1-based line of the opening marker."""
    source: str
    """The region's file and part as the marker writes them (``docs/tables/x.md#2``)."""
    path: str
    part: int | None
    start: int
    """Index (0-based) of the first line after the opening marker."""
    end: int
    """Index of the closing marker."""


def pages(root: Path = ROOT) -> list[Path]:
    """The results pages: the index, then every page of docs/results/ (and the README, whose
    headlines hold values)."""
    found = [root / "docs" / "results.md"] if (root / "docs" / "results.md").is_file() else []
    readme = [root / "README.md"] if (root / "README.md").is_file() else []
    return found + sorted((root / "docs" / "results").glob("*.md")) + readme


def value_text(match: re.Match[str], page: str, line: int, root: Path = ROOT) -> str:
    """The text a value region shows: the formatted number at its JSON path."""
    import json

    path = root / match["file"]
    where = f"{page}:{line}: {match['file']} \"{match['path']}\""
    if not path.resolve().is_relative_to((root / "docs" / "tables").resolve()) or path.suffix != ".json":
        raise PageError(f"{where}: a value comes from a JSON file of docs/tables/")
    if not path.is_file():
        raise PageError(f"{where}: the file does not exist")
    node = json.loads(path.read_text())
    for key in match["path"].split("|"):
        if isinstance(node, dict) and key in node:
            node = node[key]
        elif isinstance(node, list) and key.isdigit() and int(key) < len(node):
            node = node[int(key)]
        else:
            raise PageError(f"{where}: no key {key!r} there")
    fmt = VALUE_FORMAT.fullmatch(match["fmt"])
    if fmt is None:
        raise PageError(f"{where}: format {match['fmt']!r} is not i<d>, m<d> (optionally x100) or n")
    if match["fmt"] == "n":
        return f"{int(node):,}"
    scale, d = (100.0 if fmt["pct"] else 1.0), int(fmt["digits"])
    if fmt["kind"] == "i":
        if not (isinstance(node, dict) and {"mean", "low", "high"} <= set(node)):
            raise PageError(f"{where}: format {match['fmt']} needs an interval record (mean, low, high)")
        return f"{scale * node['mean']:.{d}f} [{scale * node['low']:.{d}f}, {scale * node['high']:.{d}f}]"
    mean = node["mean"] if isinstance(node, dict) and "mean" in node else node
    if isinstance(mean, list):  # one value per seed: their mean (missing ones, null, left out)
        finite = [float(x) for x in mean if isinstance(x, (int, float)) and x == x]
        if not finite:
            raise PageError(f"{where}: a list without a number")
        mean = sum(finite) / len(finite)
    return f"{scale * float(mean):.{d}f}"


def fill_values(text: str, page: str, root: Path = ROOT) -> tuple[str, list[int]]:
    """The text with every value region filled, and the lines of those that were stale."""
    out, stale = [], []
    for i, line in enumerate(_lines(text)):
        def repl(m: re.Match[str]) -> str:
            new = value_text(m, page, i + 1, root)
            if new != m["text"]:
                stale.append(i + 1)
            return m.group(0).replace(f"-->{m['text']}<!-- /value -->", f"-->{new}<!-- /value -->")
        out.append(VALUE.sub(repl, line))
    return "".join(out), stale


def markdown_tables(text: str) -> list[str]:
    """The markdown tables of ``text`` in order, each as its lines joined by newlines."""
    lines, tables, i = text.split("\n"), [], 0
    while i < len(lines):
        if not lines[i].startswith("|"):
            i += 1
            continue
        j = i
        while j < len(lines) and lines[j].startswith("|"):
            j += 1
        if j - i >= 2 and DELIMITER.match(lines[i + 1].rstrip()):
            tables.append("\n".join(lines[i:j]))
        i = j
    return tables


def _lines(text: str) -> list[str]:
    """The lines of ``text`` with their endings, split at newlines only (as the regions count them)."""
    return re.findall(r"[^\n]*\n|[^\n]+\Z", text)


def regions(text: str, page: str) -> list[Region]:
    """The include regions of a page's text; markers that do not pair up are a :class:`PageError`."""
    found: list[Region] = []
    opened: tuple[int, re.Match[str]] | None = None
    for i, raw in enumerate(_lines(text)):
        line = raw.strip()
        if not MARKER.match(line):
            continue
        m = OPEN.fullmatch(line)
        if m:
            if opened is not None:
                raise PageError(f"{page}:{i + 1}: a table region opens inside the region opened at line {opened[0] + 1}; close that one first with {CLOSE}")
            opened = (i, m)
        elif line == CLOSE:
            if opened is None:
                raise PageError(f"{page}:{i + 1}: {CLOSE} closes no region")
            at, m = opened
            part = m["part"]
            if part is not None and not (part.isdigit() and int(part) >= 1):
                raise PageError(f"{page}:{at + 1}: table part '#{part}' of {m['path']} is not a table number (1, 2, …)")
            source = m["path"] + (f"#{part}" if part is not None else "")
            found.append(Region(page, at + 1, source, m["path"], int(part) if part else None, at + 1, i))
            opened = None
        else:
            raise PageError(f"{page}:{i + 1}: '{line}' is not a table marker: write '<!-- table: docs/tables/NAME.md -->' (or '...NAME.md#N -->') and '{CLOSE}'")
    if opened is not None:
        raise PageError(f"{page}:{opened[0] + 1}: the region of {opened[1]['path']} is never closed: add {CLOSE}")
    return found


def content(region: Region, root: Path = ROOT) -> str:
    """What the region shows: the whole file, or its n-th table, without surrounding blank lines."""
    path = root / region.path
    if not path.resolve().is_relative_to((root / "docs" / "tables").resolve()):
        raise PageError(f"{region.page}:{region.line}: {region.path} is not a file of docs/tables/: a region includes what a reproduce script wrote there")
    if not path.is_file():
        raise PageError(f"{region.page}:{region.line}: {region.path} does not exist (no script has written it, or the name is wrong)")
    text = path.read_bytes().decode("utf-8").replace("\r\n", "\n")
    if region.part is not None:
        tables = markdown_tables(text)
        if region.part > len(tables):
            raise PageError(f"{region.page}:{region.line}: {region.path} holds {len(tables)} markdown table(s), not a table #{region.part}")
        text = tables[region.part - 1]
    text = text.strip("\n")
    if any(MARKER.match(line.strip()) for line in text.split("\n")):
        raise PageError(f"{region.page}:{region.line}: {region.source} holds a table marker itself, so it cannot be included")
    return text


def fill(text: str, page: str, root: Path = ROOT) -> tuple[str, list[Region]]:
    """The page's text with every region filled from its file, and the regions that were stale
    (the README: its values only)."""
    if page == "README.md":
        return text, []
    lines = _lines(text)
    newline = "\r\n" if lines and lines[0].endswith("\r\n") else "\n"
    out, stale, done = [], [], 0
    for region in regions(text, page):
        body = [newline] + [line + newline for line in content(region, root).split("\n")] + [newline]
        out += lines[done:region.start] + body
        if lines[region.start:region.end] != body:
            stale.append(region)
        done = region.end
    out += lines[done:]
    return "".join(out), stale


def _write(path: Path, text: str) -> None:
    """Write through a temporary file renamed into place: a crash leaves the old page or the new one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(text.encode("utf-8"))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 naming each stale page and table")
    p.add_argument("--root", type=Path, default=ROOT, help="the repository whose docs/ to fill (default: this checkout)")
    args = p.parse_args(argv)
    root = args.root.resolve()
    if not pages(root):
        print(f"error: no results pages under {root / 'docs'} (docs/results.md, docs/results/*.md)", file=sys.stderr)
        return 2
    changed, count = [], 0  # every page is filled and checked before any is written
    for path in pages(root):
        name = path.relative_to(root).as_posix()
        old = path.read_bytes().decode("utf-8")
        try:
            new, stale = fill(old, name, root)
            new, stale_values = fill_values(new, name, root)
        except PageError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        count += len(regions(old, name)) if name != "README.md" else 0
        if new != old:
            changed.append((path, name, new, stale + [f"value at line {n}" for n in stale_values]))
    if args.check:
        for _, name, _, stale in changed:
            for r in stale:
                print(f"{name}:{r.line}: the table of {r.source} differs from the file" if isinstance(r, Region) else f"{name}: the {r} differs from its file", file=sys.stderr)
        if changed:
            print(f"{len(changed)} page(s) stale: run python scripts/results_pages.py", file=sys.stderr)
            return 1
        return 0
    for path, name, new, stale in changed:
        _write(path, new)
        print(f"{name}: filled {', '.join(r.source if isinstance(r, Region) else r for r in stale)}")
    print(f"{len(pages(root))} pages, {count} table regions, {len(changed)} page(s) rewritten")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
