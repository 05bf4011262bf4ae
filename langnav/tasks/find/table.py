"""The ``find`` agent's evaluation table (issue 36, item 6): the modular agent, its ablations and an
oracle for each component in turn, on the same episodes, with intervals over seeds and episodes
and a verdict per claim (:mod:`langnav.stats`).

**Rows** (:data:`ROWS`): ``modular`` — every stage trained: the prior's room order, the RoomNav
navigator, the object-search policy, the listener (ties within its margin asked about) and the
verifier; the **ablations** change one stage: ``room given`` (the target's room first),
``nearest rooms`` (nearest first instead of the prior), ``first instance`` (the first instance
seen instead of the listener), ``no verifier``, ``no dialogue``; the **oracles** replace one stage
by its oracle: the navigator by the house's graph (``oracle navigation``: shortest paths to the room), the search
policy by its oracle (``oracle search``: from the room's entry straight to the nearest instance of
the category not seen yet, anywhere in the house, as the learned search may go), the listener (``oracle listener``), the
verifier (``oracle verifier``); ``all oracles`` replaces all of them. A row whose stage needs a
component that was not given is not run (the table says which).

**Claims** (a verdict each, on the paired difference with the modular agent over the same seeds
and episodes): every ablation does worse than the modular agent (``modular > <row>`` on SR), every
oracle better (``<row> > modular``). Seeds: each component may be given several runs (seed ``s``
of the agent uses run ``s`` of each, a component with one run serves every seed).

**The end-to-end baseline** (:data:`END_TO_END`, :func:`run_end_to_end`): one recurrent policy that
reads the request and acts (``langnav train find_policy``, :mod:`~langnav.tasks.find.policy`), on
the same episodes; the modular agent should beat it (over the seeds both hold, paired by number:
its runs may be fewer than the components'). It asks nothing, chooses no instance and has
no verifier, so those stages are not measured for it (``—``); its rooms are the rooms it entered.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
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
    config: AgentConfig | None
    """None: not the modular agent (:data:`END_TO_END`)."""
    side: str


ROWS: tuple[Row, ...] = (
    Row("modular", "every stage trained", MODULAR, "reference"),
    Row("room given", "the target's room first (the room order's oracle)", dataclasses.replace(MODULAR, rooms="oracle"), "oracle"),
    Row("nearest rooms", "rooms nearest first instead of the prior", dataclasses.replace(MODULAR, rooms="nearest"), "ablation"),
    Row("first instance", "the first instance seen instead of the listener", dataclasses.replace(MODULAR, chooser="first"), "ablation"),
    Row("no verifier", "any choice accepted", dataclasses.replace(MODULAR, verify="none"), "ablation"),
    Row("no dialogue", "no question when the best candidates tie", dataclasses.replace(MODULAR, dialogue=False), "ablation"),
    Row("oracle navigation", "shortest paths of the graph to each room", dataclasses.replace(MODULAR, navigator="graph"), "oracle"),
    Row("oracle search", "straight to the nearest instance of the category not seen yet", dataclasses.replace(MODULAR, search="oracle"), "oracle"),
    Row("oracle listener", "the target chosen when it is among the candidates", dataclasses.replace(MODULAR, chooser="oracle"), "oracle"),
    Row("oracle verifier", "the target accepted, nothing else", dataclasses.replace(MODULAR, verify="oracle"), "oracle"),
    Row("all oracles", "every stage's oracle", AgentConfig(rooms="oracle", navigator="graph", search="oracle", chooser="oracle", verify="oracle"), "oracle"),
)


END_TO_END = Row("end-to-end", "one recurrent policy reading the request and acting (langnav train find_policy)", None, "ablation")
"""The end-to-end baseline's row (:func:`run_end_to_end`)."""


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


def run_configs(houses: Sequence[House], episodes: Sequence[FindEpisode], seeds: Sequence[SeedParts], configs: Sequence[AgentConfig], *,
                success_distance_m: float, jobs: int = 1) -> list[dict[str, np.ndarray]]:  # fmt: skip
    """Each config on ``episodes`` for every seed: per config ``{metric: (seeds, episodes)}``;
    ``jobs`` > 1 spreads the (config, seed) runs over that many processes (:mod:`~langnav.tasks.find.workers`)."""
    from langnav.tasks.find.workers import fork_map

    def one(unit: tuple[int, int]) -> dict[str, np.ndarray]:
        c, s = unit
        config, parts = configs[c], seeds[s]
        return evaluate_agent(houses, episodes, config, room_order(config, parts.prior), success_distance_m=success_distance_m, parts=parts.parts)[1]

    units = [(c, s) for c in range(len(configs)) for s in range(len(seeds))]
    done = dict(zip(units, fork_map(one, units, jobs)))
    return [{k: np.stack([done[c, s][k] for s in range(len(seeds))]) for k in done[c, 0]} for c in range(len(configs))]


def run_rows(houses: Sequence[House], episodes: Sequence[FindEpisode], seeds: Sequence[SeedParts], *, success_distance_m: float, margin: float,
             rows: Sequence[Row] = ROWS, jobs: int = 1) -> list[RowResult]:  # fmt: skip
    """Every row on ``episodes`` for every seed (module docstring); ``margin``: the listener's;
    ``jobs``: processes (:func:`run_configs`)."""
    missing = {row.name: [n for n in needs(row.config) if not all(s.has(n) for s in seeds)] for row in rows}
    run = [row for row in rows if not missing[row.name]]
    metrics = dict(zip([r.name for r in run], run_configs(houses, episodes, seeds, [dataclasses.replace(r.config, margin=margin) for r in run],
                                                          success_distance_m=success_distance_m, jobs=jobs)))  # fmt: skip
    return [RowResult(row, metrics.get(row.name), missing[row.name]) for row in rows]


def run_end_to_end(houses: Sequence[House], episodes: Sequence[FindEpisode], runs: Sequence[Callable[[], tuple]], *, success_distance_m: float) -> RowResult:
    """:data:`END_TO_END` on ``episodes``: ``runs`` loads each seed's (task, model) of
    ``langnav train find_policy`` (one at a time: each holds its world's tables)."""
    from langnav.tasks.find.agent import HouseView

    by_name = {h.name: h for h in houses}
    views: dict[str, HouseView] = {}
    per_seed = []
    for load in runs:
        task, model = load()
        per, paths = task.run_find_episodes(model, episodes)
        del task, model
        rooms, room_stage, category_stage = [], [], []
        for e, path in zip(episodes, paths):
            h = by_name[e.scan]
            view = views.get(e.scan) or views.setdefault(e.scan, HouseView.of(h, success_distance_m))
            entered = {int(h.vp_room[v]) for v in path if h.vp_kind[v] == "room"}
            rooms.append(len(entered))
            room_stage.append(h.objects[e.request.target].room in entered)
            category_stage.append(any(h.objects[o].category == e.request.category for v in path for o in view.seen[v]))
        nan = np.full(len(episodes), np.nan)
        per_seed.append({"SR": per["SR"], "SPL": per["SPL"], "rooms": np.array(rooms, float), "questions": np.zeros(len(episodes)),
                         "stage_room": np.array(room_stage, float), "stage_category": np.array(category_stage, float), "stage_instance": nan, "stage_verified": nan})  # fmt: skip
    row = dataclasses.replace(END_TO_END, what=f"{END_TO_END.what}; {len(per_seed)} seed{'s' if len(per_seed) != 1 else ''}")
    return RowResult(row, {k: np.stack([m[k] for m in per_seed]) for k in per_seed[0]}, [])


def _measured(values: np.ndarray) -> bool:
    """Whether a row measured a column (the end-to-end policy has no instance or verifier stage)."""
    return not np.isnan(values).all()


def choose_margin(houses: Sequence[House], episodes: Sequence[FindEpisode], seeds: Sequence[SeedParts], *, success_distance_m: float,
                  margins: Sequence[float] = (0.0, 0.02, 0.05, 0.1, 0.2), max_questions: float = 1.0, jobs: int = 1) -> tuple[float, dict[float, tuple[float, float]]]:  # fmt: skip
    """The listener's margin chosen on ``episodes`` (val): the highest SR of the modular agent
    among the margins asking fewer than ``max_questions`` per episode (ties: the smaller margin);
    and every margin's (SR, questions). ``jobs``: processes (:func:`run_configs`)."""
    missing = [n for n in needs(MODULAR) if not all(s.has(n) for s in seeds)]
    if missing:
        raise ValueError(f"the modular agent needs {', '.join(missing)} to choose the listener's margin")
    results = run_configs(houses, episodes, seeds, [dataclasses.replace(MODULAR, margin=m) for m in margins], success_distance_m=success_distance_m, jobs=jobs)
    scores = {m: (float(r["SR"].mean()), float(r["questions"].mean())) for m, r in zip(margins, results)}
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
        k = min(len(a), len(b))  # the seeds both rows hold, paired by number (the end-to-end policy may have fewer)
        a, b = a[:k], b[:k]
        diff = paired_interval(a, b, what=f"find {r.row.name}")
        claim = f"modular > {r.row.name}" if r.row.side == "ablation" else f"{r.row.name} > modular"
        out.append({"row": r.row.name, "claim": f"{claim} ({metric})", "difference": diff, "verdict": verdict(diff), "a": float(a.mean()), "b": float(b.mean()), "metric": metric})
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
            if not _measured(r.metrics[c]):
                cells.append("—")
                continue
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
    """Each row's means and intervals, and the claims in the records of the claims table
    (``scripts/claims_table.py``: A and B, the paired difference, seeds × episodes, the method and
    the verdict; these directions are the issue's design claims, the thesis gives no figures)."""
    rows: dict[str, Mapping] = {}
    for r in results:
        if r.metrics is None:
            rows[r.row.name] = {"not_run": r.missing}
            continue
        rows[r.row.name] = {c: dataclasses.asdict(row_interval(r.metrics[c], what=c)) if _measured(r.metrics[c]) else None for c in COLUMNS}
    out = []
    for c in claims(results):
        d: Interval = c["difference"]
        out.append({"claim": c["claim"], "row": c["row"], "metric": c["metric"], "seed_direction": c["claim"].split(" (")[0], "reference": "",
                    "a": c["a"], "b": c["b"], "difference": {"mean": d.mean, "low": d.low, "high": d.high}, "seeds": list(range(d.seeds)),
                    "episodes": d.episodes, "method": f"paired, {d.method}", "verdict": c["verdict"], "precondition": None})  # fmt: skip
    return {"rows": rows, "claims": out}
