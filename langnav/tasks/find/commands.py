"""``langnav eval find``: the modular "find my red mug" agent composed of trained runs, its
ablations and oracles (:mod:`~langnav.tasks.find.table`), the dialogue claim and lifelong sessions
with and without memory, on the unseen test houses.

The components are runs of their own tasks, named by folder: ``--prior RUN --roomnav RUN --search
RUN --listener RUN --verifier RUN``, and the end-to-end baseline ``--e2e RUN`` (``langnav train
find_policy``, one run per seed, as many as the components' or fewer: its claim pairs the seeds
both hold); each repeatable: seed ``s`` uses the ``s``-th run of each, a
component given once serves every seed). The find houses are the search policy's (its ``world``
settings, or ``--world-from RUN``'s); every component must have been trained on the same houses
(the same ``world`` house settings), so that the test houses are unseen by all of them. The
listener's margin is chosen on val_unseen (``--margin`` fixes it), then every figure is measured
once on test. ``--jobs N`` runs the (row, seed) evaluations in N processes of one torch thread
each (:mod:`~langnav.tasks.find.workers`); the figures are the same for any N.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from langnav.config import Range, Seed, flag_type
from langnav.errors import LangnavError
from langnav.tasks.commands import Command, register_command

COMPONENT_FLAGS = ("prior", "roomnav", "search", "listener", "verifier", "e2e")
"""The component flags, each a run folder of that task (repeatable: one per seed); ``e2e`` is not
a part of the modular agent but the end-to-end baseline it is compared with."""
COMPONENT_TASKS = {"prior": "prior", "roomnav": "roomnav", "search": "objectnav", "listener": "refexp", "verifier": "verifier", "e2e": "find_policy"}


def add_find_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``langnav eval find``."""
    for name in COMPONENT_FLAGS:
        p.add_argument(f"--{name}", type=Path, action="append", default=[], metavar="RUN", help=f"a langnav train {COMPONENT_TASKS[name]} run folder (repeat: one per seed)")
    p.add_argument("--world-from", type=Path, metavar="RUN", help="the run whose world settings give the find houses (default: the first --search run)")
    p.add_argument("--episodes", type=flag_type(Annotated[int, Range(ge=1, le=100_000)]), default=200, help="episodes in val_unseen and in test (default 200)")
    p.add_argument("--sessions", type=flag_type(Annotated[int, Range(ge=0, le=10_000)]), default=20, help="lifelong sessions of 5-10 requests in the test houses (default 20; 0: none)")
    p.add_argument("--margin", type=flag_type(Annotated[float, Range(ge=0)]), default=None, help="the listener's margin (default: chosen on val_unseen)")
    p.add_argument("--seed", type=flag_type(Seed), default=0, help="seed of the episodes (default 0)")
    p.add_argument("--requests", type=Path, help="evaluate on these requests instead of the generated test episodes: a JSON list of "
                   "{episode_id, scan, start, request, target} records (langnav.tasks.find.data.read_requests)")
    p.add_argument("--jobs", type=flag_type(Annotated[int, Range(ge=1, le=64)]), default=1, help="processes of one torch thread each that share the evaluations (default 1; the figures do not depend on it)")
    p.add_argument("--out", type=Path, help="write find_table.md and find_table.json here")


def _world_of(run: Path, task: str):
    from langnav.tasks.base import load_run
    from langnav.tasks.find.components import run_checkpoint

    checkpoint = run_checkpoint(run, f"a {task} run")
    loaded = load_run(checkpoint, task)
    world = getattr(loaded.task.config, "world", None)
    if world is None:
        raise LangnavError(f"{checkpoint}: a {task} run without world settings")
    return world


def check_worlds(find_world, runs: dict[str, list[Path]]) -> None:
    """Every component run was trained on the find houses (the same house settings)."""
    from langnav.world.config import HOUSE_FIELDS

    want = {k: getattr(find_world, k) for k in HOUSE_FIELDS}
    for name, paths in runs.items():
        if name == "verifier":
            continue  # its houses are those of the agent it was trained with: a --search run, checked there
        for run in paths:
            world = _world_of(run, COMPONENT_TASKS[name])
            have = {k: getattr(world, k) for k in HOUSE_FIELDS}
            diff = [k for k in HOUSE_FIELDS if have[k] != want[k]]
            if diff:
                k = diff[0]
                raise LangnavError(f"--{name} {run}: trained on other houses than the find houses (world.{k} {have[k]!r}, the find houses' {want[k]!r}); "
                                   "train every component with the same world settings, so that the test houses are unseen by all")  # fmt: skip


def load_seeds(runs: dict[str, list[Path]]):
    """One :class:`~langnav.tasks.find.table.SeedParts` per seed (module docstring)."""
    from langnav.tasks.find.agent import Components
    from langnav.tasks.find.components import LearnedListener, LearnedRoomNav, LearnedSearch, LearnedVerifier, load_prior
    from langnav.tasks.find.table import SeedParts

    counts = {n: len(p) for n, p in runs.items() if p and n != "e2e"}  # the baseline's runs are its own seeds
    seeds = max(counts.values(), default=1)
    odd = {n: c for n, c in counts.items() if c not in (1, seeds)}
    if odd:
        raise LangnavError(f"each component is given once or once per seed ({seeds}): {', '.join(f'--{n} {c} times' for n, c in odd.items())}")

    def pick(name: str, s: int) -> Path | None:
        paths = runs[name]
        return None if not paths else paths[s if len(paths) > 1 else 0]

    cache: dict[tuple[str, Path], object] = {}

    def load(name: str, s: int, make):
        path = pick(name, s)
        if path is None:
            return None
        key = (name, path)
        if key not in cache:
            cache[key] = make(path)
        return cache[key]

    out = []
    for s in range(seeds):
        searcher = load("search", s, LearnedSearch)
        verifier = None
        if pick("verifier", s) is not None:
            if searcher is None:
                raise LangnavError("--verifier needs --search: it checks the search policy's categories in its houses")
            verifier = load("verifier", s, lambda p, sr=searcher: LearnedVerifier(p, sr))
        parts = Components(listener=load("listener", s, LearnedListener), navigator=load("roomnav", s, LearnedRoomNav), searcher=searcher, verifier=verifier)
        out.append(SeedParts(load("prior", s, load_prior), parts))
    return out


def several_instances(houses, episodes) -> np.ndarray:
    """(E,) whether each episode's category has several instances in its house."""
    by_name = {h.name: h for h in houses}
    out = []
    for e in episodes:
        h = by_name[e.scan]
        out.append(sum(o.category == e.request.category for o in h.objects) > 1)
    return np.array(out, bool)


@dataclass
class FindEvaluation:
    """What :func:`evaluate_find` measured, to render (:func:`write_find`) and to extend with the
    end-to-end baseline's row (:func:`add_end_to_end`)."""

    world: Any
    """The find houses' world settings."""
    synth: Any
    """The houses."""
    test: list
    """The requests every row is measured on."""
    seeds: int
    """Seeds of the trained components."""
    margin: float
    """The listener's margin (chosen on val_unseen unless given)."""
    results: list
    """One :class:`~langnav.tasks.find.table.RowResult` per row."""
    header: list[str]
    """The title and the notes on the requests."""
    footer: list[str] = field(default_factory=list)
    """The lines after the table: margins tried, dialogue, sessions."""
    extra: dict = field(default_factory=dict)
    """The JSON record's keys besides the rows and claims."""
    success_distance_m: float = 1.5


def evaluate_find(args: argparse.Namespace) -> FindEvaluation:
    """Every row of the modular agent (its ablations and oracles), the dialogue claim and the
    lifelong sessions: ``langnav eval find`` without the end-to-end baseline (module docstring)."""
    from langnav.stats import judge, row_interval
    from langnav.tasks.find.data import FindDataConfig, build_find_episodes
    from langnav.tasks.find.sessions import build_find_sessions, evaluate_sessions
    from langnav.tasks.find.table import MODULAR, choose_margin, room_order, run_rows
    from langnav.tasks.find.workers import fork_map
    from langnav.world.config import synth_config
    from langnav.world.houses.synth import build_houses

    runs = {n: list(getattr(args, n)) for n in COMPONENT_FLAGS}
    source = args.world_from or (runs["search"][0] if runs["search"] else None)
    if source is None:
        raise LangnavError("langnav eval find needs the find houses: give --search RUN (its houses are searched) or --world-from RUN")
    world = _world_of(source, "objectnav" if source in runs["search"] else _task_of(source))
    check_worlds(world, runs)
    seeds = load_seeds(runs)
    synth = build_houses(synth_config(world))
    data = FindDataConfig(val_episodes=args.episodes, train_episodes=1, seed=args.seed)
    episodes = build_find_episodes(synth, data)
    test, val = episodes["test"], episodes["val_unseen"]
    notes: list[str] = []
    if args.requests:
        from langnav.tasks.find.data import read_requests

        test, notes = read_requests(args.requests, synth.houses, data.success_distance_m)
        unseen = set(synth.split_houses.get("test", [])) | set(synth.split_houses.get("val_unseen", []))
        notes += [f"{e.episode_id}: house {e.scan} is one the components trained in (not unseen)" for e in test if e.scan not in unseen]
    if not test:
        raise LangnavError(f"{source}: its world has no test house with an object to ask for (world.houses {world.houses}, world.test_fraction {world.test_fraction})")
    if args.margin is not None:
        margin, scores = float(args.margin), {}
    elif all(s.parts.listener is not None for s in seeds) and all(s.has(n) for s in seeds for n in ("prior", "roomnav", "search", "verifier")) and val:
        margin, scores = choose_margin(synth.houses, val, seeds, success_distance_m=data.success_distance_m, jobs=args.jobs)
    else:
        margin, scores = MODULAR.margin, {}
    results = run_rows(synth.houses, test, seeds, success_distance_m=data.success_distance_m, margin=margin, jobs=args.jobs)
    where = f"the requests of {args.requests}" if args.requests else f"{len(test)} test requests in {len(synth.split_houses['test'])} unseen houses"
    ev = FindEvaluation(world, synth, list(test), len(seeds), margin, results, [f"# langnav eval find: the modular agent on {where}", "", *notes, *([""] if notes else [])],
                        success_distance_m=data.success_distance_m)  # fmt: skip
    if scores:
        ev.footer += ["Margins tried on val_unseen (SR, questions per episode): " + ", ".join(f"{m:g}: {sr:.1%}, {q:.2f}" for m, (sr, q) in scores.items()), ""]
    ev.extra = {"margin": margin, "margins_on_val": {str(m): v for m, v in scores.items()},
                "selection": ["val_unseen/SR"], "report": "requests" if args.requests else "test"}  # the margin is chosen on val_unseen; test is reported once
    by = {r.row.name: r for r in results}
    modular, silent = by["modular"].metrics, by["no dialogue"].metrics
    if modular is not None and silent is not None:
        several = several_instances(synth.houses, test)
        if several.any():
            diff, verdict = judge(modular["SR"][:, several], silent["SR"][:, several], what="dialogue")
            asked = row_interval(modular["questions"], what="questions")
            ev.footer += [f"Dialogue, on the {int(several.sum())} requests whose category has several instances in the house: SR with − without = "
                          f"{diff.format(1, 100.0)} points ({verdict}); {asked.mean:.2f} questions per request [{asked.low:.2f}, {asked.high:.2f}] over all.", ""]  # fmt: skip
            ev.extra["dialogue"] = {"difference": asdict(diff), "verdict": verdict, "questions": asdict(asked), "requests": int(several.sum())}
    if args.sessions and modular is not None and not args.requests:
        sessions = build_find_sessions(synth, data, sessions=args.sessions)["test"]

        def later_spl(unit: tuple[bool, int]) -> np.ndarray:
            """SPL of the requests after each session's first, with or without memory, for one seed."""
            memory, k = unit
            _, pos, m = evaluate_sessions(synth.houses, sessions, replace(MODULAR, margin=margin), room_order(MODULAR, seeds[k].prior),
                                          success_distance_m=data.success_distance_m, memory=memory, parts=seeds[k].parts)  # fmt: skip
            return m["SPL"][pos > 0]

        units = [(memory, k) for memory in (True, False) for k in range(len(seeds))]
        done = dict(zip(units, fork_map(later_spl, units, args.jobs)))
        spl = {memory: np.stack([done[memory, k] for k in range(len(seeds))]) for memory in (True, False)}
        diff, verdict = judge(spl[True], spl[False], what="memory")
        ev.footer += [f"Lifelong sessions ({len(sessions)} in the test houses, {spl[True].shape[1]} requests after the first): SPL with − without memory = "
                      f"{diff.format(1, 100.0)} points ({verdict}).", ""]  # fmt: skip
        ev.extra["memory"] = {"difference": asdict(diff), "verdict": verdict, "requests": int(spl[True].shape[1]), "sessions": len(sessions)}
    return ev


def add_end_to_end(ev: FindEvaluation, runs: list[Path], *, check: bool = True) -> None:
    """The end-to-end baseline's row (``langnav train find_policy`` runs, at most one per seed of
    the components), on the same requests, appended to ``ev``'s rows; ``check``: that the runs
    were trained on the find houses (:func:`evaluate_find` checked every run it was given)."""
    from langnav.tasks.find.components import run_checkpoint
    from langnav.tasks.find.policy import FindPolicyTask
    from langnav.tasks.find.table import run_end_to_end

    if check:
        check_worlds(ev.world, {"e2e": runs})
    e2e = runs[: ev.seeds]
    loaders = [lambda p=p: FindPolicyTask.from_checkpoint(run_checkpoint(p, "an end-to-end find policy (langnav train find_policy)"), "an end-to-end find policy") for p in e2e]
    ev.results.append(run_end_to_end(ev.synth.houses, ev.test, loaders, success_distance_m=ev.success_distance_m))


def write_find(ev: FindEvaluation, out: Path | None) -> str:
    """The table as Markdown (printed, and with the JSON record written to ``out`` when given)."""
    from langnav.tasks.find.table import markdown, to_json

    text = "\n".join([*ev.header, markdown(ev.results, seeds=ev.seeds, episodes=len(ev.test), margin=ev.margin), *ev.footer])
    print(text)
    if out:
        from langnav.io import make_parents, write_json, write_text

        make_parents(out / "find_table.md")
        write_text(out / "find_table.md", text)
        write_json(out / "find_table.json", {**to_json(ev.results), **json.loads(json.dumps(ev.extra, default=float))})
    return text


def run_find_eval(args: argparse.Namespace) -> int:
    """Body of ``langnav eval find`` (module docstring)."""
    ev = evaluate_find(args)
    if args.e2e:
        add_end_to_end(ev, list(args.e2e), check=False)
    write_find(ev, args.out)
    return 0


def _task_of(run: Path) -> str:
    """The task of a run (its checkpoint's), for ``--world-from``."""
    from langnav.checkpoints import read_checkpoint
    from langnav.tasks.find.components import run_checkpoint

    checkpoint = run_checkpoint(run, "a run")
    held = read_checkpoint(checkpoint).get("task")
    if not isinstance(held, str):
        raise LangnavError(f"{checkpoint}: a checkpoint that names no task")
    return held


FIND = register_command(Command("find", 'the "find my red mug" agent composed of trained runs: its table, ablations and oracles, dialogue and memory',
                                add_find_arguments, run_find_eval, group="eval", description=__doc__.split("\n\n")[0]))  # fmt: skip
