"""ObjectNav success verifier: the reference's verifier table (SGE variants vs concat vs dot heads ×
the three input conversions, balanced accuracy on unseen houses) and the verifier-gated STOP.

For every seed k it takes the object-search agents ``ets_goalseg_s<k>`` (noisy detector) and
``ets_goalseg_gt_s<k>`` (ground truth) of ``--agent-runs`` (``scripts/reproduce_objectnav.py``
trains them; an agent seed that does not exist yet falls back to seed 0's agent, and the table
says so), trains every verifier row with ``langnav train verifier --agent … --set train.seed=k
--set data.seed=k`` (normal run folders under ``--runs``, one torch thread, ``--jobs`` at a time;
finished runs are reused; runs of the same agent and data settings share their examples through
``--cache``) and reads ``metrics/unseen.json`` — the object-search test houses, never used to
choose anything. ``val_seen``, held-out examples of the training houses, picks each run's
checkpoint; ``val_unseen``, examples of the object-search val_unseen houses, picks the best rows. The concat and dot rows use the default inputs (the goal channel, an MLP encoder);
three more rows measure the whole view — with the goal channel, and alone through the linear
heads of the first port (``model.inputs=view``, ``model.encoder=[]``).

Gate (not with ``--no-gate``): a gate verifier per seed — the dot head on the weighted input,
trained on the agent's own STOPs (``data.negatives=stopped``, ``data.positives=stops``) — then
``langnav eval objectnav --checkpoint <noisy agent> --verifier <it> --split val_seen --split val_unseen --split test``
with ``--gate-action next_best`` and ``explore`` at ``--gate-threshold`` 0.5, 0.3 and 0.15: SR /
SPL with and without the gate, and the false-detection failures of both runs (test: the held-out
houses of the object-search tables). The variant with the largest SR gain on val_unseen (unseen
houses, not reported) is the one checked on test.

Each cell: mean [95 % interval], Student's t over the seeds (the examples come from each seed's own
agent, so they are nested in the seeds: ``tableutil.seed_cell`` / ``tableutil.interval``). The best
SGE, learned, dot and concat rows are chosen on val_unseen, and the claims (learned > SGE, dot >
concat, gated > ungated) are judged on paired intervals (each seed's rows on the same examples). Prints and writes
``verifier_table.md`` / ``.json`` and checks the issue's targets (the best learned verifier ≥ SGE
+ 10 points balanced accuracy; the gate raises the noisy-detector agent's SR).

    python scripts/reproduce_verifier.py --seeds 0,1,2,3,4 --agent-runs runs/objectnav_table --runs runs/verifier_table --out-dir docs/tables
    python scripts/reproduce_verifier.py --seeds 0,1,2,3,4 --runs runs/verifier_table_stopped --name verifier_table_failed_stops \
        --set data.negatives=stopped --set data.unseen_episodes=4000 --no-gate
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call, check_selection, claim, claim_line, interval_json, run_episodes, seed_cell, selection_of, with_balanced  # noqa: E402

from langnav.tasks.kit.episode_results import EpisodeResults  # noqa: E402

ROWS = (
    ("SGE, per category (ground-truth semantics)", "gt", "sge", "weighted", 50.2, ""),
    ("SGE, single regression (ground-truth semantics)", "gt", "sge_single", "weighted", 48.0, ""),
    ("SGE, per category (predicted probabilities)", "noisy", "sge", "weighted", 54.2, ""),
    ("SGE, per category (argmax)", "noisy", "sge", "argmax", 53.3, ""),
    ("SGE, per category (5 sampled masks)", "noisy", "sge", "sampled", None, ""),
    ("SGE, single regression (predicted probabilities)", "noisy", "sge_single", "weighted", None, ""),
    ("SGE, single regression (argmax)", "noisy", "sge_single", "argmax", None, ""),
    ("SGE + depth reading, per category (predicted probabilities)", "noisy", "sge_depth", "weighted", None, ""),
    ("SGE + depth reading, per category (argmax)", "noisy", "sge_depth", "argmax", None, ""),
    ("concat head, argmax", "noisy", "concat", "argmax", None, ""),
    ("concat head, 5 sampled masks", "noisy", "concat", "sampled", None, ""),
    ("concat head, probability-weighted", "noisy", "concat", "weighted", None, ""),
    ("dot head, argmax", "noisy", "dot", "argmax", None, ""),
    ("dot head, 5 sampled masks", "noisy", "dot", "sampled", None, ""),
    ("dot head, probability-weighted", "noisy", "dot", "weighted", None, ""),
    ("concat head, goal channel + whole view, probability-weighted", "noisy", "concat", "weighted", None, "goal_view"),
    ("dot head, goal channel + whole view, probability-weighted", "noisy", "dot", "weighted", None, "goal_view"),
    ("concat head, whole view, linear (the first port), probability-weighted", "noisy", "concat", "weighted", None, "view_linear"),
    ("dot head, whole view, linear (the first port), probability-weighted", "noisy", "dot", "weighted", None, "view_linear"),
)
"""Rows: label, agent (detector), head, input conversion, the reference's balanced accuracy (%), and
the variant of the learned heads' inputs ("": the default goal channel and MLP encoder; :data:`VARIANTS`)."""
VARIANTS = {
    "": [], "goal_view": ["model.inputs=goal_view"], "view_linear": ["model.inputs=view", "model.encoder=[]"],
    "gate": ["data.negatives=stopped", "data.positives=stops", "data.unseen_episodes=4000"],
}  # fmt: skip
"""Config overrides of each variant; ``gate``: the gate's verifier, trained on the agent's own STOPs."""
AGENTS = {"noisy": "ets_goalseg", "gt": "ets_goalseg_gt"}
GATE_VERIFIER = ("dot", "weighted", "gate")
"""Head, input conversion and variant of the gate's verifier."""
GATE_VARIANTS = tuple((action, 0, threshold) for action in ("next_best", "explore") for threshold in (0.5, 0.3, 0.15))
"""(gate action, patience, threshold) of the gated evaluations; the one best on val_unseen is checked on test."""
GATE_SPLITS = ("val_seen", "val_unseen", "test")
GATE_CHOOSE = "val_unseen"
"""The object-search split the gate variant is chosen on: unseen houses that are not reported."""
CHOOSE = "val_unseen"
"""The verifier split the best rows are chosen on: unseen houses (the task's val_unseen) that are
not reported. Held-out views of the training houses (val_seen) cannot show a verifier that has
learnt those houses."""


def agent_checkpoint(agent_runs: Path, detector: str, seed: int) -> tuple[Path, int]:
    """The agent of a seed (seed 0's when that seed's run has no best checkpoint yet) and the seed used."""
    for s in (seed, 0):
        ckpt = agent_runs / f"{AGENTS[detector]}_s{s}" / "checkpoints" / "best.pt"
        if ckpt.exists():
            return ckpt, s
    raise SystemExit(f"no agent checkpoint {agent_runs / f'{AGENTS[detector]}_s{seed}'}/checkpoints/best.pt: train it with scripts/reproduce_objectnav.py")


def train(detector: str, head: str, kind: str, variant: str, seed: int, agent_runs: Path, runs: Path, sets: list[str] = (), cache: Path | None = None) -> dict:
    """One verifier row and seed (skipped when its metrics exist): its unseen, val_unseen and val_seen metrics and data stats."""
    agent, used = agent_checkpoint(agent_runs, detector, seed)
    out = runs / f"{detector}_{head}_{kind}{'_' + variant if variant else ''}_s{seed}"
    sets = [*VARIANTS[variant], *sets, *([f"data.cache={cache}"] if cache else [])]
    if not all((out / "metrics" / f"{split}.episodes.json").exists() for split in (CHOOSE, "unseen")):  # a run from before val_unseen is trained again
        call([bin_path("langnav"), "train", "verifier", "--agent", str(agent), "--out", str(out), "--head", head, "--input", kind,
              "--set", f"train.seed={seed}", "--set", f"data.seed={seed}", *[x for kv in sets for x in ("--set", kv)], "--force"])  # fmt: skip
    check_selection(str(out), selection_of(out), "unseen")
    read = lambda name: json.loads((out / name).read_text())  # noqa: E731
    episodes = {split: with_balanced(run_episodes(out, split), "label") for split in ("val_seen", CHOOSE, "unseen")}
    return {**{split: read(f"metrics/{split}.json") for split in ("val_seen", CHOOSE, "unseen")}, "episodes": episodes, "data": read("verifier_data.json"), "agent_seed": used, "run": str(out)}


def gate(seed: int, action: str, patience: int, threshold: float, agent_runs: Path, runs: Path) -> dict:
    """The gated evaluation of the noisy agent of a seed with its gate verifier (cached)."""
    agent, _ = agent_checkpoint(agent_runs, "noisy", seed)
    head, kind, variant = GATE_VERIFIER
    verifier = runs / f"noisy_{head}_{kind}_{variant}_s{seed}" / "checkpoints" / "best.pt"
    path = runs / "gate" / f"{action}_p{patience}_t{threshold:g}_s{seed}.json"
    episodes = path.with_suffix(".episodes.json")
    if not episodes.exists() or episodes.stat().st_mtime < verifier.stat().st_mtime or set(json.loads(path.read_text())) < set(GATE_SPLITS):  # a newer gate verifier, or fewer splits
        path.parent.mkdir(parents=True, exist_ok=True)
        call([bin_path("langnav"), "eval", "objectnav", "--checkpoint", str(agent), "--verifier", str(verifier), "--gate-action", action, "--gate-patience", str(patience),
              "--gate-threshold", str(threshold), *[x for s in GATE_SPLITS for x in ("--split", s)], "--metrics", str(path), "--episodes", str(episodes)])  # fmt: skip
    return {**json.loads(path.read_text()), "episodes": {split: run_episodes(path.parent, split, episodes) for split in GATE_SPLITS}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--agent-runs", type=Path, default=Path("runs/objectnav_table"))
    p.add_argument("--runs", type=Path, default=Path("runs/verifier_table"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--jobs", type=int, default=1, help="runs at a time (each one torch thread)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="a verifier config override for every run, e.g. data.negatives=stopped (give each table its own --runs)")
    p.add_argument("--name", default="verifier_table", help="file name of the table in --out-dir (default verifier_table)")
    p.add_argument("--cache", type=Path, default=Path("runs/verifier_cache"), help="where the runs keep the examples they share (data.cache)")
    p.add_argument("--no-gate", action="store_true", help="the verifier table only (the gate's verifier and evaluations do not depend on --set)")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    args.out_dir.mkdir(parents=True, exist_ok=True)

    jobs = sorted({(det, head, kind, var, s) for _, det, head, kind, _, var in ROWS for s in seeds})
    with ThreadPoolExecutor(args.jobs) as pool:
        results = dict(zip(jobs, pool.map(lambda j: train(*j, args.agent_runs, args.runs, args.sets, args.cache), jobs)))
    gates, gate_verifiers = {}, {}
    if not args.no_gate:
        with ThreadPoolExecutor(args.jobs) as pool:
            gate_verifiers = dict(zip(seeds, pool.map(lambda s: train("noisy", *GATE_VERIFIER, s, args.agent_runs, args.runs, cache=args.cache), seeds)))
        gate_jobs = [(s, *v) for s in seeds for v in GATE_VARIANTS]
        with ThreadPoolExecutor(args.jobs) as pool:
            gates = dict(zip(gate_jobs, pool.map(lambda g: gate(*g, args.agent_runs, args.runs), gate_jobs)))

    def vals(det: str, head: str, kind: str, var: str, split: str, key: str) -> list[float]:
        """One value per seed (NaN where the metric has none, e.g. no false detections to reject)."""
        return [float("nan") if results[(det, head, kind, var, s)][split].get(key) is None else float(results[(det, head, kind, var, s)][split][key]) for s in seeds]

    def show(values: list[float], digits: int = 1, scale: float = 100.0) -> str:
        finite = [v for v in values if v == v]
        return seed_cell(finite, digits, scale) if finite else "—"

    fallbacks = sorted({f"{AGENTS[det]} seed {s} → seed {r['agent_seed']}" for (det, _, _, _, s), r in results.items() if r["agent_seed"] != s})
    first = results[("noisy", "dot", "weighted", "", seeds[0])]["data"]["splits"]
    lines = [
        f"Success verifier, balanced accuracy (%) on the unseen houses: mean [95 % bootstrap CI] over seeds {args.seeds}" + (f"; settings: {', '.join(args.sets)}." if args.sets else "."),
        f"Negatives: the final observations of the agent's failed episodes ({'those that ended with STOP' if first['unseen'].get('negatives_truncated', 0) == 0 else 'failed STOPs and episodes cut by the step limit'}); positives: views showing the target within the success distance, matched by house and category.",
        f"Examples per split (seed {seeds[0]}, noisy agent): " + ", ".join(f"{s} {first[s]['n']} ({100 * first[s]['positive_share']:.0f} % positive)" for s in ("train", "val_seen", CHOOSE, "unseen")) + " (reference: 4,433 train / 1,109 val).",
        "unseen: the object-search test houses (reported); val_unseen: its val_unseen houses, where the best rows are chosen; val_seen: held-out examples of the training houses (picks each run's checkpoint).",
        *([f"Agents missing for some seeds (seed 0's agent used): {'; '.join(fallbacks)}."] if fallbacks else []),
        "",
        "| verifier | unseen balanced acc. | unseen positives | unseen negatives | false detections rejected | val_unseen balanced acc. | val_seen balanced acc. | reference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    table = {}
    for label, det, head, kind, ref, var in ROWS:
        row = {k: vals(det, head, kind, var, "unseen", k) for k in ("balanced_accuracy", "positive_accuracy", "negative_accuracy", "false_detection_rejected")}
        row["val_unseen_balanced_accuracy"] = vals(det, head, kind, var, CHOOSE, "balanced_accuracy")
        row["val_seen_balanced_accuracy"] = vals(det, head, kind, var, "val_seen", "balanced_accuracy")
        table[label] = {**row, "reference": ref, "runs": [results[(det, head, kind, var, s)]["run"] for s in seeds]}
        lines.append(f"| {label} | " + " | ".join(show(row[k]) for k in ("balanced_accuracy", "positive_accuracy", "negative_accuracy", "false_detection_rejected", "val_unseen_balanced_accuracy", "val_seen_balanced_accuracy")) + f" | {'' if ref is None else f'{ref:.1f}'} |")

    gate_table: dict[str, dict[str, list[float]]] = {}
    gv: dict[str, list[float]] = {}
    if gates:
        gv = {k: [float(gate_verifiers[s]["unseen"][k]) for s in seeds] for k in ("balanced_accuracy", "positive_accuracy", "negative_accuracy")}
        lines += ["", f"Verifier-gated STOP: the noisy-detector agent with its gate verifier — the {GATE_VERIFIER[0]} head, {GATE_VERIFIER[1]} input, trained on the agent's own STOPs "
                  f"({', '.join(VARIANTS['gate'])}): balanced accuracy on the unseen houses' STOPs {seed_cell(gv['balanced_accuracy'], 1, 100)} "
                  f"(successful STOPs accepted {seed_cell(gv['positive_accuracy'], 1, 100)}, failed STOPs rejected {seed_cell(gv['negative_accuracy'], 1, 100)}). "
                  "val_seen: the training houses' episodes; val_unseen: unseen houses the variant is chosen on; test: the unseen houses of the object-search tables (reported).", "",
                  "| gate action (patience, threshold) | split | SR without | SR with gate | SR change (paired) | SPL without | SPL with gate | false detections without | with gate | STOPs vetoed |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for action, patience, threshold in GATE_VARIANTS if gates else ():
        for split in GATE_SPLITS:
            g = {k: [float(gates[(s, action, patience, threshold)][split][k]) for s in seeds] for k in ("SR_without_gate", "SR", "SPL_without_gate", "SPL", "false_detections_without_gate", "false_detections", "vetoes")}
            g["SR_change"] = [b - a for a, b in zip(g["SR_without_gate"], g["SR"])]
            gate_table[f"{action}_p{patience}_t{threshold:g}/{split}"] = g
            lines.append(f"| {action} ({patience or 'none'}, {threshold:g}) | {split} | " + " | ".join(seed_cell(g[k], 1, 100) for k in ("SR_without_gate", "SR", "SR_change", "SPL_without_gate", "SPL")) + " | " + " | ".join(seed_cell(g[k], 1) for k in ("false_detections_without_gate", "false_detections", "vetoes")) + " |")

    def mean(xs: list[float]) -> float:
        xs = [x for x in xs if x == x]
        return sum(xs) / len(xs) if xs else float("nan")

    def pick(heads) -> tuple:
        """The noisy-agent row of these heads best on val_unseen (never on the unseen houses it is reported on)."""
        cands = [r for r in ROWS if r[1] == "noisy" and r[2] in heads]
        return max(cands, key=lambda r: mean(table[r[0]]["val_unseen_balanced_accuracy"]))

    def per_example(r: tuple, split: str = "unseen") -> dict:
        _, det, head, kind, _, var = r
        return {s: results[(det, head, kind, var, s)]["episodes"][split] for s in seeds}

    best = {name: pick(heads) for name, heads in (("sge", ("sge", "sge_single")), ("sge_depth", ("sge_depth",)), ("learned", ("dot", "concat")), ("dot", ("dot",)), ("concat", ("concat",)))}
    sge, learned, dot, concat = (mean(table[best[k][0]]["balanced_accuracy"]) for k in ("sge", "learned", "dot", "concat"))
    scope = f" ({', '.join(args.sets)})" if args.sets else ""  # a variant's claims are named apart from the main table's
    claims = [
        claim(f"Verifier{scope}: learned ({best['learned'][0]}) > SGE ({best['sge'][0]}), each best on val_unseen (unseen balanced accuracy)", per_example(best["learned"]), per_example(best["sge"]), "balanced",
              seed_direction="A > B", reference="dot head 69.1 vs SGE 54.2 % balanced accuracy"),
        claim(f"Verifier{scope}: learned ({best['learned'][0]}) > SGE + depth reading ({best['sge_depth'][0]}), each best on val_unseen (unseen balanced accuracy)",
              per_example(best["learned"]), per_example(best["sge_depth"]), "balanced", seed_direction="A > B",
              reference="the control for the learned heads' gain over SGE: not the depth reading alone (no reference row)"),
        claim(f"Verifier{scope}: dot ({best['dot'][0]}) > concat ({best['concat'][0]}), each best on val_unseen (unseen balanced accuracy)", per_example(best["dot"]), per_example(best["concat"]), "balanced",
              seed_direction="A > B", reference="dot > concat"),
    ]  # fmt: skip
    for r in ROWS:
        table[r[0]]["interval"] = interval_json(per_example(r), "balanced")
    lines += ["", "Claims (paired on each seed's examples; the examples come from each seed's own agent, so they are nested in the seeds):", ""]
    lines += [f"- {claim_line(c)}" for c in claims]
    linear = {h: mean(table[label]["balanced_accuracy"]) for label, _, h, _, _, var in ROWS if var == "view_linear"}
    raised = {f"{a}_p{k}_t{t:g}": mean(gate_table[f"{a}_p{k}_t{t:g}/test"]["SR_change"]) for a, k, t in GATE_VARIANTS if gates}
    checks = {
        "best learned verifier >= best SGE (predicted semantics) + 10 points": learned >= sge + 0.10,
        "dot head beats concat": dot > concat,
    }
    summary = (f"Best learned {100 * learned:.1f} vs best SGE (predicted) {100 * sge:.1f}; best dot {100 * dot:.1f} vs best concat {100 * concat:.1f}; "
               f"over the whole view with linear heads (the first port) dot {100 * linear['dot']:.1f} vs concat {100 * linear['concat']:.1f}")
    if raised:
        chosen = max(raised, key=lambda v: mean(gate_table[f"{v}/{GATE_CHOOSE}"]["SR_change"]))  # the variant best on unseen houses that are not reported
        checks[f"the gate (the variant best on {GATE_CHOOSE}: {chosen}) raises the noisy agent's unseen (test) SR"] = raised[chosen] > 0
        summary += "; " + "; ".join(f"gate {a}: test SR {100 * v:+.1f} points" for a, v in raised.items())
        action, patience, threshold = next(v for v in GATE_VARIANTS if f"{v[0]}_p{v[1]}_t{v[2]:g}" == chosen)
        gated = {s: gates[(s, action, patience, threshold)]["episodes"]["test"] for s in seeds}
        ungated = {s: EpisodeResults.of(r.ids, {"SR": r.column("SR_without_gate")}, definition=r.definition) for s, r in gated.items()}
        per_seed = gate_table[f"{chosen}/test"]
        seed_lines = ["", f"The chosen gate ({chosen}) per agent seed, test:", "",
                      "| agent seed | SR without gate | SR with gate | change | false detections without → with gate | STOPs vetoed |", "|---|---|---|---|---|---|"]
        for i, s in enumerate(seeds):
            seed_lines.append(f"| {s} | {100 * per_seed['SR_without_gate'][i]:.1f} | {100 * per_seed['SR'][i]:.1f} | {100 * per_seed['SR_change'][i]:+.1f} | "
                              f"{per_seed['false_detections_without_gate'][i]:.0f} → {per_seed['false_detections'][i]:.0f} | {per_seed['vetoes'][i]:.0f} |")
        c = claim(f"Verifier: gated STOP ({chosen}, chosen on {GATE_CHOOSE}) > ungated (test SR of the noisy agent)", gated, ungated, "SR", seed_direction="A > B", reference="the gate raises SR")
        claims.append(c)
        lines.append(f"- {claim_line(c)}")
    lines += ["", summary + ".", ""]
    if raised:
        lines += seed_lines + [""]
    lines += [f"- [{'x' if ok else ' '}] {name}" for name, ok in checks.items()]
    text = "\n".join(lines) + "\n"
    print(text)
    (args.out_dir / f"{args.name}.md").write_text(text)
    body = {"seeds": seeds, "selection": [f"{CHOOSE}/balanced_accuracy", f"{GATE_CHOOSE}/SR (gate)", "val_seen/balanced_accuracy (checkpoints)"], "report": "unseen", "interval": "episodes nested in seeds (tableutil.interval)", "table": table, "gate": gate_table, "checks": checks, "claims": claims, "data": first,
            "gate_verifier": {k: {"per_seed": v, "mean": mean(v)} for k, v in gv.items()} if gates else None}
    clean = json.loads(json.dumps(body).replace("NaN", "null"))
    (args.out_dir / f"{args.name}.json").write_text(json.dumps(clean, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
