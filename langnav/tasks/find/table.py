"""The ``find`` agent's evaluation table (issue 36, item 6): the modular agent, its ablations and an
oracle for each component in turn, on the same episodes, with intervals over seeds and episodes
and a verdict per claim (:mod:`langnav.stats`).

**Rows** (:data:`ROWS`): ``modular`` — every stage trained: the prior's room order, the RoomNav
navigator, the object-search policy, the listener (ties within its margin asked about) and the
verifier; the **ablations** change one stage: ``room given`` (the target's room first),
``nearest rooms`` (nearest first instead of the prior), ``first instance`` (the first instance
seen instead of the listener), ``no verifier``, ``no dialogue``; the **oracles** replace one stage
by its oracle: the navigator by the house's graph (``oracle navigation``), the search policy by a
visit of every viewpoint of the room (``oracle search``), the listener (``oracle listener``), the
verifier (``oracle verifier``); ``all oracles`` replaces all of them. A row whose stage needs a
component that was not given is not run (the table says which).

**Claims** (a verdict each, on the paired difference with the modular agent over the same seeds
and episodes): every ablation does worse than the modular agent (``modular > <row>`` on SR), every
oracle better (``<row> > modular``). Seeds: each component may be given several runs (seed ``s``
of the agent uses run ``s`` of each, a component with one run serves every seed).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from langnav.stats import Interval, paired_interval, row_interval, verdict
from langnav.tasks.find.agent import AgentConfig, Components, NearestRooms, OracleRoom, RoomOrder
from langnav.tasks.find.data import FindEpisode
from langnav.tasks.find.evaluate import evaluate_agent
from langnav.world.houses.house import House

MODULAR = AgentConfig(rooms="prior", navigator="learned", search="learned", chooser="listener", verify="learned", dialogue=True)
"""Every stage trained."""


@dataclass(frozen=True)
class Row:
    """One row of the table: its name, what it changes, the agent's config, and the claim's side
    (``ablation``: the modular agent should beat it; ``oracle``: it should beat the modular agent;
    ``reference``: the modular agent itself)."""

    name: str
    what: str
    config: AgentConfig
    side: str


ROWS: tuple[Row, ...] = (
    Row("modular", "every stage trained", MODULAR, "reference"),
    Row("room given", "the target's room first (the room order's oracle)", dataclasses.replace(MODULAR, rooms="oracle"), "oracle"),
    Row("nearest rooms", "rooms nearest first instead of the prior", dataclasses.replace(MODULAR, rooms="nearest"), "ablation"),
    Row("first instance", "the first instance seen instead of the listener", dataclasses.replace(MODULAR, chooser="first"), "ablation"),
    Row("no verifier", "any choice accepted", dataclasses.replace(MODULAR, verify="none"), "ablation"),
    Row("no dialogue", "no question when the best candidates tie", dataclasses.replace(MODULAR, dialogue=False), "ablation"),
    Row("oracle navigation", "shortest paths of the graph to each room", dataclasses.replace(MODULAR, navigator="graph"), "oracle"),
    Row("oracle search", "every viewpoint of the room visited", dataclasses.replace(MODULAR, search="room"), "oracle"),
    Row("oracle listener", "the target chosen when it is among the candidates", dataclasses.replace(MODULAR, chooser="oracle"), "oracle"),
    Row("oracle verifier", "the target accepted, nothing else", dataclasses.replace(MODULAR, verify="oracle"), "oracle"),
    Row("all oracles", "every stage's oracle", AgentConfig(rooms="oracle", navigator="graph", search="room", chooser="oracle", verify="oracle"), "oracle"),
)


def needs(config: AgentConfig) -> list[str]:
    """The trained components a config's stages use."""
    return [name for name, used in (("prior", config.rooms == "prior"), ("roomnav", config.navigator == "learned"), ("search", config.search == "learned"),
                                    ("listener", config.chooser == "listener"), ("verifier", config.verify == "learned")) if used]  # fmt: skip


def room_order(config: AgentConfig, prior: RoomOrder | None) -> RoomOrder:
    """The room order a config names (``prior``: the trained prior's)."""
    return {"prior": prior, "nearest": NearestRooms(), "oracle": OracleRoom()}[config.rooms]


@dataclass
class SeedParts:
    """One seed's trained components (None: not given)."""

    prior: RoomOrder | None = None
    parts: Components = dataclasses.field(default_factory=Components)

    def has(self, name: str) -> bool:
        if name == "prior":
            return self.prior is not None
        return getattr(self.parts, {"roomnav": "navigator", "search": "searcher", "listener": "listener", "verifier": "verifier"}[name]) is not None


@dataclass
class RowResult:
    """A row's per-episode results: ``metrics[name]`` is (seeds, episodes); None when not run."""

    row: Row
    metrics: dict[str, np.ndarray] | None
    missing: list[str]


def run_rows(houses: Sequence[House], episodes: Sequence[FindEpisode], seeds: Sequence[SeedParts], *, success_distance_m: float, margin: float,
             rows: Sequence[Row] = ROWS) -> list[RowResult]:  # fmt: skip
    """Every row on ``episodes`` for every seed (module docstring); ``margin``: the listener's."""
    out = []
    for row in rows:
        config = dataclasses.replace(row.config, margin=margin)
        missing = [n for n in needs(config) if not all(s.has(n) for s in seeds)]
        if missing:
            out.append(RowResult(row, None, missing))
            continue
        per_seed = [evaluate_agent(houses, episodes, config, room_order(config, s.prior), success_distance_m=success_distance_m, parts=s.parts)[1] for s in seeds]
        out.append(RowResult(row, {k: np.stack([m[k] for m in per_seed]) for k in per_seed[0]}, []))
    return out


def choose_margin(houses: Sequence[House], episodes: Sequence[FindEpisode], seeds: Sequence[SeedParts], *, success_distance_m: float,
                  margins: Sequence[float] = (0.0, 0.02, 0.05, 0.1, 0.2), max_questions: float = 1.0) -> tuple[float, dict[float, tuple[float, float]]]:  # fmt: skip
    """The listener's margin chosen on ``episodes`` (val): the highest SR of the modular agent
    among the margins asking fewer than ``max_questions`` per episode (ties: the smaller margin);
    and every margin's (SR, questions)."""
    row = (ROWS[0],)
    scores: dict[float, tuple[float, float]] = {}
    for m in margins:
        (result,) = run_rows(houses, episodes, seeds, success_distance_m=success_distance_m, margin=m, rows=row)
        if result.metrics is None:
            raise ValueError(f"the modular agent needs {', '.join(result.missing)} to choose the listener's margin")
        scores[m] = (float(result.metrics["SR"].mean()), float(result.metrics["questions"].mean()))
    fine = [m for m in margins if scores[m][1] < max_questions] or [min(margins)]
    return max(fine, key=lambda m: (scores[m][0], -m)), scores


COLUMNS = ("SR", "SPL", "rooms", "questions", "stage_room", "stage_category", "stage_instance", "stage_verified")


def claims(results: Sequence[RowResult], metric: str = "SR") -> list[dict]:
    """The verdict on each row's claim against the modular agent (module docstring)."""
    ref = next((r for r in results if r.row.side == "reference" and r.metrics is not None), None)
    out = []
    for r in results:
        if r.row.side == "reference" or r.metrics is None or ref is None:
            continue
        a, b = (ref.metrics[metric], r.metrics[metric]) if r.row.side == "ablation" else (r.metrics[metric], ref.metrics[metric])
        diff = paired_interval(a, b, what=f"find {r.row.name}")
        claim = f"modular > {r.row.name}" if r.row.side == "ablation" else f"{r.row.name} > modular"
        out.append({"row": r.row.name, "claim": f"{claim} ({metric})", "difference": diff, "verdict": verdict(diff)})
    return out


def markdown(results: Sequence[RowResult], *, seeds: int, episodes: int, margin: float) -> str:
    """The table and the claims as Markdown."""
    lines = [f"{seeds} seed{'s' if seeds != 1 else ''} × {episodes} test episodes; listener margin {margin:g} (chosen on val_unseen). "
             "SR, SPL and the stages in %, with 95 % intervals over seeds and episodes (langnav.stats); rooms and questions per episode.", "",
             "| row | what it changes | " + " | ".join(COLUMNS) + " |", "|" + "---|" * (len(COLUMNS) + 2)]  # fmt: skip
    for r in results:
        if r.metrics is None:
            lines.append(f"| {r.row.name} | {r.row.what} | " + " | ".join(["not run"] + [""] * (len(COLUMNS) - 1)) + f" |  <!-- needs {', '.join(r.missing)} -->")
            continue
        cells = []
        for c in COLUMNS:
            iv: Interval = row_interval(r.metrics[c], what=f"{r.row.name} {c}")
            cells.append(f"{iv.mean:.2f}" if c in ("rooms", "questions") else iv.format(1, 100.0))
        lines.append(f"| {r.row.name} | {r.row.what} | " + " | ".join(cells) + " |")
    lines += ["", "| claim | difference (SR points) | verdict |", "|---|---|---|"]
    for c in claims(results):
        lines.append(f"| {c['claim']} | {c['difference'].format(1, 100.0)} | {c['verdict']} |")
    missing = sorted({m for r in results for m in r.missing})
    if missing:
        lines += ["", f"Rows not run: they need {', '.join(missing)} (give the runs: --{' --'.join(missing)})."]
    return "\n".join(lines) + "\n"


def to_json(results: Sequence[RowResult]) -> dict:
    """Each row's means and intervals, and the claims."""
    rows: dict[str, Mapping] = {}
    for r in results:
        if r.metrics is None:
            rows[r.row.name] = {"not_run": r.missing}
            continue
        rows[r.row.name] = {c: dataclasses.asdict(row_interval(r.metrics[c], what=c)) for c in COLUMNS}
    return {"rows": rows, "claims": [{**c, "difference": dataclasses.asdict(c["difference"])} for c in claims(results)]}
