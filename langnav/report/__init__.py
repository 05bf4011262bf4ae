"""``langnav report``: one self-contained HTML page per run or study.

* :mod:`~langnav.report.runs` reads a run folder of any task (config, command, metrics, per-episode
  results, trajectories, logs), each fault a clear error naming the file;
* :mod:`~langnav.report.figures` draws the learning curves and the episodes' maps;
* :mod:`~langnav.report.episodes` picks the sample episodes and rebuilds the houses they ran in;
* :mod:`~langnav.report.page` assembles the page (and the page of a folder of study tables,
  whose markdown :mod:`~langnav.report.markdown` converts).
"""

from langnav.report.page import render, tables_page
from langnav.report.runs import Run, read_run

__all__ = ["Run", "read_run", "render", "tables_page"]
