"""``langnav train find --out DIR``: train every component of the find agent that is not given, on
one set of houses, then evaluate the agent (``langnav eval find``'s table) — one command from a
fresh clone.

**The plan** (``--plan FILE``, or ``--preset NAME`` for ``configs/find/NAME.yaml``; default
``default``) is YAML::

    world: {houses: 60, seed: 0}          # the find houses: every component trains on them
    seeds: 1                              # runs of each trained component (seed s: train.seed=s)
    jobs: 1                               # component runs trained at once (give each train.threads=1)
    components:                           # per component: a preset of its task and --set items
      prior: {preset: null, set: [train.threads=1]}
      roomnav: {...}
      search: {preset: default, set: [...]}     # langnav train objectnav
      listener: {...}                           # langnav train refexp
      verifier: {...}                           # langnav train verifier --agent <the search run>
      e2e: {...}                                # langnav train find_policy: the end-to-end baseline
    evaluate: {episodes: 200, sessions: 20}

Each component ``c`` of seed ``s`` trains into ``DIR/<c>_seed<s>`` with ``langnav train`` run as its
own process (the same command a user types, its output in ``DIR/<c>_seed<s>.log``; the world keys of the plan are ``--set`` for all but the verifier, whose houses
are its agent's); a finished run (its ``metrics/`` written) is reused, an interrupted one resumed.
``jobs`` runs train at once. **The agent comes first**: its components in two waves — every one but
the verifier, longest first, then the verifiers (each trains on the episodes of its seed's search
policy) — then its evaluation (``jobs`` processes, :mod:`~langnav.tasks.find.workers`) writes
``DIR/find_table.md`` and ``DIR/find_table.json``; **then the end-to-end baseline** trains and its
row joins the table, which is written again. A component given as a flag (``--search RUN`` …) is
not trained. ``DIR/find_train.json`` records each component's command and wall time, the agent's
time (trained and evaluated) and the baseline's.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from langnav.errors import LangnavError
from langnav.tasks.commands import Command, register_command
from langnav.tasks.find.commands import COMPONENT_FLAGS, COMPONENT_TASKS

PLAN_KEYS = ("world", "seeds", "jobs", "components", "evaluate")
COMPONENT_KEYS = ("preset", "set")


def add_train_find_arguments(p: argparse.ArgumentParser) -> None:
    """The flags of ``langnav train find``."""
    p.add_argument("--out", type=Path, required=True, help="folder of the component runs and the evaluation")
    p.add_argument("--plan", type=Path, help="the plan YAML (module docstring of langnav.tasks.find.train)")
    p.add_argument("--preset", help="a plan from configs/find/<preset>.yaml (default: default)")
    for name in COMPONENT_FLAGS:
        p.add_argument(f"--{name}", type=Path, action="append", default=[], metavar="RUN", help=f"use this langnav train {COMPONENT_TASKS[name]} run instead of training one (repeat: one per seed)")


def read_plan(args: argparse.Namespace) -> tuple[dict[str, Any], str]:
    """The plan and where it came from; a key it does not know is an error naming the file."""
    from langnav.config import load_yaml_overrides
    from langnav.resources import preset_path

    if args.plan and args.preset:
        raise LangnavError("give --plan FILE or --preset NAME, not both")
    path = args.plan or preset_path("find", args.preset or "default")
    plan = load_yaml_overrides(path)
    where = str(path)
    for key in plan:
        if key not in PLAN_KEYS:
            raise LangnavError(f"{where}: unknown plan key {key!r} (keys: {', '.join(PLAN_KEYS)})")
    comps = plan.get("components") or {}
    if not isinstance(comps, dict):
        raise LangnavError(f"{where}: 'components' must map each component ({', '.join(COMPONENT_FLAGS)}) to its settings")
    for name, spec in comps.items():
        if name not in COMPONENT_FLAGS:
            raise LangnavError(f"{where}: unknown component {name!r} (components: {', '.join(COMPONENT_FLAGS)})")
        for key in spec or {}:
            if key not in COMPONENT_KEYS:
                raise LangnavError(f"{where}: components.{name}: unknown key {key!r} (keys: {', '.join(COMPONENT_KEYS)})")
    seeds = plan.get("seeds", 1)
    if not isinstance(seeds, int) or isinstance(seeds, bool) or not 1 <= seeds <= 100:
        raise LangnavError(f"{where}: seeds must be a whole number from 1 to 100, got {seeds!r}")
    jobs = plan.get("jobs", 1)
    if not isinstance(jobs, int) or isinstance(jobs, bool) or not 1 <= jobs <= 64:
        raise LangnavError(f"{where}: jobs must be a whole number from 1 to 64 (component runs trained at once, one torch thread each), got {jobs!r}")
    if not isinstance(plan.get("world", {}), dict):
        raise LangnavError(f"{where}: 'world' must map world keys (houses, seed, priors, ...) to values")
    return plan, where


def finished(run: Path) -> bool:
    """Whether a component run trained to its end (its final metrics written)."""
    return (run / "checkpoints" / "best.pt").is_file() and any((run / "metrics").glob("*.json"))


def component_command(name: str, run: Path, seed: int, plan: dict[str, Any], agent: Path | None) -> list[str]:
    """The ``langnav train`` arguments of one component run (module docstring)."""
    spec = (plan.get("components") or {}).get(name) or {}
    cmd = ["train", COMPONENT_TASKS[name], "--out", str(run)]
    if spec.get("preset"):
        cmd += ["--preset", str(spec["preset"])]
    if name == "verifier":
        cmd += ["--agent", str(agent / "checkpoints" / "best.pt")]
    else:
        for key, value in (plan.get("world") or {}).items():
            cmd += ["--set", f"world.{key}={value}"]
    for item in spec.get("set") or []:
        cmd += ["--set", str(item)]
    cmd += ["--set", f"train.seed={seed}"]
    if (run / "checkpoints" / "last.pt").is_file():
        cmd.append("--resume")
    elif run.exists():
        cmd.append("--force")
    return cmd


def _train_component(out: Path, name: str, s: int, run: Path, cmd: list[str]) -> tuple[float, bool]:
    """Train one component run as its own ``langnav train`` process (unless it is finished): its
    seconds and whether it was reused; a failure is an error naming its log and command."""
    t0, reused = time.time(), finished(run)
    if not reused:
        log = out / f"{name}_seed{s}.log"
        print(f"[find] langnav {' '.join(cmd)}  (log: {log})", flush=True)
        with open(log, "a" if "--resume" in cmd else "w") as stream:
            code = subprocess.call([sys.executable, "-m", "langnav", *cmd], stdout=stream, stderr=subprocess.STDOUT)
        if code != 0:
            tail = log.read_text(errors="replace").strip().splitlines()[-1:] or ["(no output)"]
            raise LangnavError(f"training the {name} (seed {s}) failed (exit {code}; {log}: {tail[0][:300]}): langnav {' '.join(cmd)}")
    return round(time.time() - t0, 1), reused


def _train_wave(out: Path, wave: tuple[str, ...], plan: dict[str, Any], given: dict[str, list[Path]], runs: dict[str, list[Path]], record: dict[str, Any]) -> None:
    """Train the wave's components not given, ``jobs`` runs at a time, in the order named (longest
    first); ``runs`` gets their folders and ``record["components"]`` their commands and seconds."""
    seeds, jobs = int(plan.get("seeds", 1)), int(plan.get("jobs", 1))
    todo = []
    for name in wave:
        if given[name]:
            continue
        for s in range(seeds):
            run = out / f"{name}_seed{s}"
            agent = runs["search"][s if len(runs["search"]) > 1 else 0] if name == "verifier" and runs["search"] else None
            if name == "verifier" and agent is None:
                raise LangnavError("the verifier is trained on the search policy's episodes: give --search RUN or let the plan train one")
            todo.append((name, s, run, component_command(name, run, s, plan, agent)))
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        done = list(pool.map(lambda job: _train_component(out, *job), todo))
    for (name, s, run, cmd), (seconds, reused) in zip(todo, done):
        record["components"][f"{name}_seed{s}"] = {"command": ["langnav", *cmd], "seconds": seconds, "reused": reused}
    for name in wave:
        if not given[name]:
            runs[name] = [out / f"{name}_seed{s}" for s in range(seeds)]


def run_train_find(args: argparse.Namespace) -> int:
    """Body of ``langnav train find`` (module docstring)."""
    import gc

    from langnav.io import write_json
    from langnav.tasks.find.commands import add_end_to_end, evaluate_find, write_find

    plan, where = read_plan(args)
    jobs = int(plan.get("jobs", 1))
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    given = {n: list(getattr(args, n)) for n in COMPONENT_FLAGS}
    runs: dict[str, list[Path]] = {n: list(p) for n, p in given.items()}
    record: dict[str, Any] = {"plan": where, "jobs": jobs, "components": {}}
    t_all = time.time()
    # The agent first: its components in two waves (the verifier trains on the episodes of its
    # seed's search policy, so it waits for the first), then its evaluation.
    for wave in (("search", "roomnav", "listener", "prior"), ("verifier",)):
        _train_wave(out, wave, plan, given, runs, record)
    t_eval = time.time()
    ev_plan = plan.get("evaluate") or {}
    eval_args = argparse.Namespace(**{**runs, "e2e": []}, world_from=None, episodes=int(ev_plan.get("episodes", 200)), sessions=int(ev_plan.get("sessions", 20)),
                                   margin=ev_plan.get("margin"), seed=int(ev_plan.get("seed", 0)), out=out, requests=None, jobs=jobs)  # fmt: skip
    ev = evaluate_find(eval_args)
    write_find(ev, out)
    record["agent"] = {"train_seconds": round(t_eval - t_all, 1), "eval_seconds": round(time.time() - t_eval, 1), "seconds": round(time.time() - t_all, 1)}
    print(f"[find] the agent: trained in {record['agent']['train_seconds'] / 60:.1f} min, evaluated in {record['agent']['eval_seconds'] / 60:.1f} min; {out / 'find_table.md'}")
    # Then the end-to-end baseline, and its row beside the agent's (the loaded components freed).
    t0 = time.time()
    _train_wave(out, ("e2e",), plan, given, runs, record)
    t1 = time.time()
    gc.collect()
    add_end_to_end(ev, runs["e2e"])
    write_find(ev, out)
    record["baseline"] = {"train_seconds": round(t1 - t0, 1), "eval_seconds": round(time.time() - t1, 1)}
    record["total_seconds"] = round(time.time() - t_all, 1)
    write_json(out / "find_train.json", record)
    print(f"[find] in all {record['total_seconds'] / 60:.1f} min (the agent {record['agent']['seconds'] / 60:.1f}); {out / 'find_table.md'}")
    return 0


TRAIN_FIND = register_command(Command("find", 'train every component of the "find my red mug" agent not given, on one set of houses, then evaluate it',
                                      add_train_find_arguments, run_train_find, group="train", description=__doc__.split("\n\n")[0]))  # fmt: skip
