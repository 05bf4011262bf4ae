"""The live view: ``RUN/report.html``, the report page of a run that is still training, written
atomically by the trainer at the evaluations (at most every 2 min) and at the end (``train.report``). It has the run's
command, config, curves and its latest evaluation's metrics (the final metrics once written), no
maps (``langnav report RUN`` draws them), and it reloads itself every minute, so a browser left
open on it follows the run."""

from __future__ import annotations

from pathlib import Path

LIVE_PAGE = "report.html"
REFRESH_S = 60


def write_live(run_dir: str | Path) -> Path:
    """Write ``RUN/report.html`` from what the run folder holds now; returns its path."""
    from langnav.io import write_text
    from langnav.report.page import render
    from langnav.report.runs import read_run

    run_dir = Path(run_dir)
    run = read_run(run_dir, live=True)
    done = run.final
    iteration = int(run.evals[-1]["iteration"]) if run.evals and isinstance(run.evals[-1].get("iteration"), float) else 0
    title = f"{run.name}: {'finished' if done else f'training, iteration {iteration}'}"
    text = render([run], title=title, maps=False, refresh_s=None if done else REFRESH_S)
    return write_text(run_dir / LIVE_PAGE, text)
