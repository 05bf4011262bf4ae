"""The report page: one self-contained HTML file (images inline as data URIs, no script, no
network) that opens from disk.

For one run: its task, command and config; each split's metrics (with a 95 % interval over
seeds and episodes when several seeds of one config are given, :func:`langnav.stats.row_interval`);
its learning curves; sample episodes (best, median, worst, a few at random), each with its map and
a step-by-step view that opens on a click (an HTML ``<details>``); and the failure analysis with
one map per mode where the run folder holds one (:data:`FAILURES`). For several runs: a comparison
table of their test (or last) split and overlaid curves, then each run's section.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from langnav.report.runs import Run

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; margin-top: 1.6em; }
h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #f2f2f2; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.8em; max-height: 24em; }
img { max-width: 100%; border: 1px solid #ddd; }
.samples { display: flex; flex-wrap: wrap; gap: 1em; }
.sample { border: 1px solid #ddd; padding: 0.5em; width: 440px; }
.note { color: #8a5a00; }
summary { cursor: pointer; color: #0645ad; }
"""


def _img(png: bytes | None, alt: str) -> str:
    if not png:
        return ""
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _fmt(v: float) -> str:
    return f"{v:.3f}" if abs(v) < 100 else f"{v:,.0f}"


def metrics_table(runs: Sequence[Run]) -> str:
    """Each split's metrics: one run's values, or the mean [95 % interval] over the runs (seeds)."""
    from langnav.stats import row_interval

    first = runs[0]
    names = list(dict.fromkeys(m for split in first.splits for m in first.metrics[split]))
    rows = []
    for split in first.splits:
        row = [split]
        for m in names:
            grids = [r.episodes[split].column(m) for r in runs if split in r.episodes and m in r.episodes[split].metrics]
            if len(runs) > 1 and len(grids) == len(runs) and len({len(g) for g in grids}) == 1:
                iv = row_interval(np.stack(grids), what=f"{split} {m}")
                row.append(f"{_fmt(iv.mean)} [{_fmt(iv.low)}, {_fmt(iv.high)}]")
            elif len(runs) == 1 and m in first.metrics.get(split, {}):
                value = first.metrics[split][m]
                if split in first.episodes and m in first.episodes[split].metrics:
                    iv = row_interval(first.episodes[split].column(m), what=f"{split} {m}")
                    row.append(f"{_fmt(value)} [{_fmt(iv.low)}, {_fmt(iv.high)}]")
                else:
                    row.append(_fmt(value))
            else:
                vals = [r.metrics.get(split, {}).get(m) for r in runs]
                vals = [v for v in vals if v is not None]
                row.append(_fmt(float(np.mean(vals))) if vals else "")
        rows.append(row)
    caption = (
        f"mean [95 % interval over {len(runs)} seeds and the episodes] (langnav.stats.row_interval)"
        if len(runs) > 1 else "value [95 % interval over the episodes], where the run kept per-episode results"
    )
    return f"<p>{html.escape(caption)}</p>" + _table(["split", *names], rows, "metrics")


def comparison_table(runs: Sequence[Run]) -> str:
    """The runs side by side on the split each reports (test where it has one, else its last)."""
    names: list[str] = []
    for r in runs:
        split = "test" if "test" in r.metrics else r.splits[-1]
        names += [m for m in r.metrics[split] if m not in names]
    rows = []
    for r in runs:
        split = "test" if "test" in r.metrics else r.splits[-1]
        rows.append([r.name, r.task, split, *(_fmt(r.metrics[split][m]) if m in r.metrics[split] else "" for m in names)])
    return _table(["run", "task", "split", *names], rows, "comparison")


def _sample_html(s) -> str:
    metrics = ", ".join(f"{k} {_fmt(v)}" for k, v in list(s.metrics.items())[:6])
    steps = _table(
        ["step", "viewpoint", "room", "could go", "sees"],
        [[str(k), st.viewpoint[:12], st.room, str(st.choices), ", ".join(st.sees[:8])] for k, st in enumerate(s.steps)],
        "steps",
    ) if s.steps else "<p class='note'>no trajectory for this episode</p>"
    return (
        f'<div class="sample"><h3>{html.escape(s.why)}: {html.escape(s.id)}</h3>'
        f'{f"<p><i>{html.escape(s.text)}</i></p>" if s.text else ""}<p>{html.escape(metrics)}</p>'
        f'{_img(s.png, f"map of episode {s.id}")}'
        f"<details><summary>step by step ({len(s.steps)} viewpoints)</summary>{steps}</details></div>"
    )


def run_section(run: Run, group: Sequence[Run], *, maps: bool = True) -> str:
    """One run's section (its seeds ``group`` give the intervals)."""
    from langnav.report.episodes import Worlds, episode_views, samples
    from langnav.report.figures import eval_curves, training_curves

    parts = [f'<h2 id="{html.escape(run.name)}">{html.escape(run.name)} <small>({html.escape(run.task)}, seed {run.seed})</small></h2>']
    parts.append(f"<p><b>Command</b></p><pre>{html.escape(run.command or '(no command.txt)')}</pre>")
    parts.append(f"<details><summary>config ({run.config_text.count(chr(10))} lines)</summary><pre>{html.escape(run.config_text)}</pre></details>")
    parts.append("<h3>Metrics</h3>" + metrics_table(group))
    curves = [c for c in (training_curves([run]), eval_curves([run])) if c]
    parts.append("<h3>Learning curves</h3>" + ("".join(_img(c, "learning curves") for c in curves) or "<p class='note'>no log.csv / eval.csv</p>"))
    split = next((s for s in ("test", "val_unseen", "val") if s in run.episodes), next(iter(run.episodes), None))
    if maps and split and run.trajectories.get(split):
        worlds = Worlds(run)
        views, views_note = episode_views(run, split)
        picked = samples(run, split, worlds, views=views)
        note = "".join(f"<p class='note'>{html.escape(n)}</p>" for n in (worlds.note, views_note) if n)
        parts.append(f"<h3>Episodes of {html.escape(split)}</h3>{note}<div class='samples'>{''.join(_sample_html(s) for s in picked)}</div>")
    parts.append(failures_section(run.path / FAILURES))
    return "\n".join(parts)


FAILURES = "failures"
"""A run's failure analysis, where one was written into the run folder (object search:
``langnav eval objectnav --checkpoint RUN/checkpoints/best.pt --split test --failures RUN/failures``)."""


def failures_section(folder: Path) -> str:
    """The failure analysis of a run (its tables and one map per mode), or "" when it has none."""
    from langnav.report.markdown import markdown_html

    page = folder / "failures.md"
    if not page.is_file():
        return ""
    maps = "".join(f"<figure>{_img(p.read_bytes(), p.stem)}<figcaption>{html.escape(p.stem)}</figcaption></figure>" for p in sorted(folder.glob("*.png")))
    return f"<h3>Failure modes</h3>{markdown_html(page.read_text(encoding='utf-8'))}<div class='samples'>{maps}</div>"


def seed_groups(runs: Sequence[Run]) -> list[list[Run]]:
    """Runs that differ only in their seed (same task and config but ``train.seed``), grouped."""
    groups: dict[str, list[Run]] = {}
    for r in runs:
        cfg = {k: v for k, v in r.config.items() if k != "train"}
        train = {k: v for k, v in (r.config.get("train") or {}).items() if k != "seed"}
        groups.setdefault(repr((r.task, sorted(cfg.items(), key=str), sorted(train.items(), key=str))), []).append(r)
    return list(groups.values())


def render(runs: Sequence[Run], *, title: str = "langnav report", maps: bool = True, refresh_s: int | None = None) -> str:
    """The whole page (``refresh_s``: the browser reloads it that often, for a live view)."""
    from langnav.report.figures import eval_curves, training_curves

    body = [f"<h1>{html.escape(title)}</h1>"]
    groups = seed_groups(runs)
    if len(runs) > 1:
        body.append("<h2>Comparison</h2>" + comparison_table(runs))
        curves = [c for c in (training_curves(runs), eval_curves(runs)) if c]
        body.append("".join(_img(c, "overlaid learning curves") for c in curves))
    for group in groups:
        body.append(run_section(group[0], group, maps=maps))
        for other in group[1:]:
            body.append(f"<p>Seed {other.seed}: <code>{html.escape(str(other.path))}</code> (its figures are in the interval above)</p>")
    refresh = f"<meta http-equiv='refresh' content='{int(refresh_s)}'>" if refresh_s else ""
    return f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'>{refresh}<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"


def tables_page(folder: str | Path) -> str:
    """``docs/tables`` (or any folder of the reproduce scripts' markdown tables) as one page."""
    from langnav.report.markdown import markdown_html

    folder = Path(folder)
    files = sorted(folder.glob("*.md"))
    if not files:
        from langnav.errors import DataError

        raise DataError("holds no tables (*.md)", file=folder)
    toc = "".join(f'<li><a href="#{html.escape(p.stem)}">{html.escape(p.stem)}</a></li>' for p in files)
    sections = "".join(f'<h2 id="{html.escape(p.stem)}">{html.escape(p.stem)}</h2>{markdown_html(p.read_text(encoding="utf-8"))}' for p in files)
    title = f"Tables of {folder}"
    return (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{STYLE}</style></head><body>"
            f"<h1>{html.escape(title)}</h1><ul>{toc}</ul>{sections}</body></html>\n")  # fmt: skip
