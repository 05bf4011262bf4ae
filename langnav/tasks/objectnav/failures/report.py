"""The report folder of ``langnav eval objectnav --failures DIR`` and the one-line summary of a split.

``langnav eval objectnav --failures DIR`` writes ``DIR/failures.md`` (the tables), ``failures.json``
(the tables, the settings and every failed episode's mode, reason and evidence) and one top-down
map per mode of a sample episode (:mod:`~langnav.tasks.objectnav.search.maps`): ``DIR/<mode>.png``, or
``DIR/<split>_<mode>.png`` for several splits. ``--failures-from RESULTS`` classifies the
trajectories of a results file written by ``--results`` instead of running an agent.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
from langnav.tasks.objectnav.failures.rules import MODE_SUMMARIES, MODE_TITLES, MODES, SUCCESS, EpisodeTrace
from langnav.tasks.objectnav.failures.statistics import SplitFailures


def _pct(x: float | None) -> str:
    """A share as a percentage with one decimal, ``—`` when there is none."""
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


class FailureReport:
    """The report folder of ``--failures DIR``: rewritten after each split is analysed.

    Args:
        analysis: the rules bound to the task.
        folder: where ``failures.md``, ``failures.json`` and the maps go.
        splits: every split the report will hold (maps are ``<mode>.png`` for one split,
            ``<split>_<mode>.png`` for several).
        source: what was analysed (the agent or the results file), for the report's heading.
    """

    def __init__(self, analysis: FailureAnalysis, folder: Path, splits: Sequence[str], source: str) -> None:
        from langnav.outdir import claim_folder

        self.analysis, self.folder, self.splits, self.source = analysis, Path(folder), list(splits), source
        self.results: dict[str, SplitFailures] = {}
        self.maps: dict[str, dict[str, tuple[str, str]]] = {}
        # An earlier langnav report here is cleared at the first write, a folder of other files refused now.
        claim_folder(self.folder, "report", "--failures")
        self._manifest: Any = None

    def files(self) -> list[str]:
        """Every file name the report may write (for the check that no other output or input is one)."""
        return ["failures.md", "failures.json", *(self.map_name(split, mode) for split in self.splits for mode in MODES)]

    def _record(self, *names: str) -> None:
        """List ``names`` in the folder's marker before they are written (the first call clears
        the earlier report: :mod:`langnav.outdir`)."""
        from langnav.outdir import start_folder

        if self._manifest is None:
            self._manifest = start_folder(self.folder, "report", self.analysis.task.name, "--failures")
        if not set(names) <= self._manifest.files:
            self._manifest.add(*names)
            self._manifest.save()

    def map_name(self, split: str, mode: str) -> str:
        """The file name of a mode's sample map."""
        return f"{mode}.png" if len(self.splits) <= 1 else f"{split}_{mode}.png"

    def add(self, split: str, trajectories: Sequence[np.ndarray], stopped: np.ndarray, traces: Sequence[EpisodeTrace] | None = None) -> SplitFailures:
        """Analyse a split (from its trajectories, or from ready ``traces``), draw its maps and rewrite the report."""
        from langnav.world.houses.render import write_image

        a = self.analysis
        episodes = a.task.splits[split]
        if traces is None:
            if len(trajectories) != len(episodes):
                raise LangnavError(f"split {split} has {len(episodes)} episodes, got {len(trajectories)} trajectories")
            traces = a.traces(episodes, trajectories, stopped)
        result = a.analyse(split, traces)
        self.results[split] = result
        self._record()
        rng = np.random.default_rng([a.config.seed, self.splits.index(split) if split in self.splits else len(self.splits)])
        self.maps[split] = {}
        for mode in MODES:
            of_mode = [v for v in result.failures if v.mode == mode]
            if not of_mode:
                continue
            v = of_mode[int(rng.integers(len(of_mode)))]
            name = self.map_name(split, mode)
            self._record(name)
            write_image(self.folder / name, a.sample_map(split, v))
            self.maps[split][mode] = (name, v.episode_id)
        self.write()
        return result

    def to_json(self) -> dict[str, Any]:
        """``failures.json``: what was analysed, the settings, and per split the table and the failures."""
        task = self.analysis.task
        out: dict[str, Any] = {
            "source": self.source, "detector": task.config.task.detector, "modes": list(MODES),
            "config": dataclasses.asdict(self.analysis.config), "splits": {},
        }  # fmt: skip
        for split, r in self.results.items():
            j = r.to_json()
            for mode, row in j["modes"].items():
                name, sample = self.maps[split].get(mode, (None, None))
                row.update(map=name, sample=sample)
            out["splits"][split] = j
        return out

    def markdown(self) -> str:
        """``failures.md``: one table per split, the rules and the unclassified episodes."""
        task = self.analysis.task
        cfg = self.analysis.config
        conf = f"{100 * cfg.confidence:g} %"
        lines = [
            "# Failure modes of object search", "",
            f"{self.source}; detector: {task.config.task.detector}. Share of the classified failures per mode with a "
            f"{conf} percentile bootstrap interval over episodes ({cfg.resamples:,} resamples, seed {cfg.seed}); "
            "rules: `langnav/tasks/objectnav/failures/rules.py`, tried in the order of the table.", "",
        ]  # fmt: skip
        for split, r in self.results.items():
            failed = r.n - sum(v.mode == SUCCESS for v in r.verdicts)
            lines += [f"## {split}", "", f"{r.n} episodes, SR {_pct(r.sr)} % ({conf} CI {_pct(r.sr_ci[0])}–{_pct(r.sr_ci[1])}); {failed} failures, {len(r.failures)} classified.", ""]
            lines += [f"| mode | what | failures | share % | {conf} CI | sample map |", "|---|---|---:|---:|---|---|"]
            for mode, row in r.table.items():
                name, sample = self.maps.get(split, {}).get(mode, (None, None))
                half = f" ± {_pct((row.ci_high - row.ci_low) / 2)}" if row.ci_low is not None else ""
                ci = f"{_pct(row.ci_low)}–{_pct(row.ci_high)}" if row.ci_low is not None else "—"
                link = f"[{sample}]({name})" if name else "—"
                lines.append(f"| {MODE_TITLES[mode]} | {MODE_SUMMARIES[mode]} | {row.count} | {_pct(row.share)}{half} | {ci} | {link} |")
            if r.unclassified:
                lines += ["", f"**{len(r.unclassified)} failed episode{'' if len(r.unclassified) == 1 else 's'} without usable detector outputs, not classified:**", ""]
                lines += [f"- {v.episode_id}: {v.reason}" for v in r.unclassified]
            lines.append("")
        lines += [
            "Settings: " + ", ".join(f"`{k}` {v}" for k, v in dataclasses.asdict(cfg).items() if k not in ("resamples", "confidence", "seed")) + ".", "",
        ]  # fmt: skip
        return "\n".join(lines)

    def write(self) -> list[Path]:
        """Write ``failures.md`` and ``failures.json``; returns their paths."""
        from langnav.io import write_json, write_text

        self._record("failures.md", "failures.json")
        return [write_text(self.folder / "failures.md", self.markdown()), write_json(self.folder / "failures.json", self.to_json(), indent=2)]


def summary_line(r: SplitFailures) -> str:
    """One line for the terminal: the split, SR and the modes by share."""
    parts = [f"{MODE_TITLES[m]} {_pct(row.share)} %" for m, row in sorted(r.table.items(), key=lambda x: -(x[1].share or 0)) if row.count]
    extra = f", {len(r.unclassified)} unclassified (no detector outputs)" if r.unclassified else ""
    return f"{r.split} failures: {len(r.failures)} classified of {r.n} episodes (SR {_pct(r.sr)} %){extra}: " + (", ".join(parts) or "none")
