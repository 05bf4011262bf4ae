"""RoomNav: the Semantically Grounded Navigator's Table 1 on unseen houses, the SIL sweep, the PCA plot.

Trains the presets ``baseline``, ``cp`` (CP_Nxt + CP_RS), ``sg`` (RE + SG_CRD + SG_PN) and ``full``
(all heads; the default of ``langnav train roomnav``) once per seed — normal run folders, one torch
thread each, ``--jobs`` at a time; finished runs are reused — and evaluates each best checkpoint
(chosen on val_unseen, as every λ was) on the held-out ``test`` houses, without and with
self-supervised imitation (``langnav eval roomnav --sil-share S``: explore a share S of the
episode's step budget; the reference explores 20 of its 200 steps, S = 0.1). Rows:

* Baseline; + CP; + SG; + SG + SIL (S = 0.1); + CP + SG; + CP + SG + SIL (S = 0.1);
* the SIL exploration sweep S ∈ {0, 0.1, 0.2, 0.3} (the reference's t = 20, 40, 60 of 200) on the
  full model (and on + SG).

Each cell is the mean over seeds and test episodes with its 95 % interval over both
(:func:`langnav.stats.row_interval`, from each evaluation's per-episode results). A run that chose
its checkpoint on the reported split is refused. The script prints and writes ``roomnav_table1.md``
/ ``.json``: the seed's directional claims (+ CP > baseline, + SG > baseline, SIL > no SIL) judged
on paired intervals, SIL's after its precondition (the room recognizer's accuracy drop from
training to unseen houses, at least 10 points), and the targets: full + SIL ≥ 1.3 × baseline SR;
CP's gain larger on medium / hard than on easy.
It also writes ``roomnav_sil_pca.png``: a 2-d PCA of the room-word embeddings (the navigator's word
embeddings averaged over each room name) of the first seed's full model before and after SIL in
the first test house, and ``roomnav_curves.png``: val_unseen SR against training iterations per preset.

    python scripts/reproduce_roomnav.py --seeds 0,1,2,3,4 --runs runs/roomnav_table --out-dir docs/tables
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import bin_path, call, check_selection, claim, claim_line, eval_rows, houses_of, icell, interval, interval_json, run_episodes, selection_of  # noqa: E402

from langnav.stats import Precondition  # noqa: E402
from langnav.tasks.roomnav.difficulty import LEVELS  # noqa: E402

PRESETS = ("baseline", "cp", "sg", "full")
ROWS = (
    ("Baseline", "baseline", 0),
    ("+ CP (CP_Nxt + CP_RS)", "cp", 0),
    ("+ SG (RE + SG_CRD + SG_PN)", "sg", 0),
    ("+ SG + SIL", "sg", 0.1),
    ("+ CP + SG", "full", 0),
    ("+ CP + SG + SIL", "full", 0.1),
)
REFERENCE = {"Baseline": 0.25, "+ CP (CP_Nxt + CP_RS)": 0.30, "+ SG (RE + SG_CRD + SG_PN)": 0.28, "+ SG + SIL": 0.36, "+ CP + SG + SIL": 0.39}
"""Unseen-test SR of the reference study (House3D; '+ CP' is its '+ CS')."""
COLUMNS = ("SR", "SPL", "nonstop_SPL", "steps", "SR_easy", "SR_medium", "SR_hard")
SPLIT = "test"


def train(preset: str, seed: int, runs: Path) -> tuple[Path, float]:
    """Train one preset and seed (skipped when its metrics exist); the run folder and minutes."""
    out = runs / f"{preset}_s{seed}"
    done = out / "metrics" / "val_unseen.json"
    if not done.exists():
        call([bin_path("langnav"), "train", "roomnav", "--preset", preset, "--out", str(out), "--set", f"train.seed={seed}", "--set", "train.threads=1", "--force"])
    # wall-clock minutes from the run's first file to its final metrics (also for a reused run)
    return out, (done.stat().st_mtime - (out / "command.txt").stat().st_mtime) / 60


SELECTION = "val_unseen"
"""Where every choice was made: the checkpoint (``train.select_metric``), the heads' λ and SIL's settings."""
RE_DROP = 0.10
RE_DROP_WHY = (
    "self-supervised imitation adapts the navigator to an unseen house from its own room recognizer's pseudo-labels; "
    "it needs unseen houses that the recognizer finds harder than training houses, by at least 10 points of accuracy "
    "(the reference's RGB perception meets new textures, lighting and furniture), else there is nothing to adapt to "
    "and the pseudo-labels are no better in the unseen house than the model already is"
)


def evaluate(run: Path, sil: float):
    """Per-episode test results of a run's best checkpoint with SIL exploring a share ``sil`` of the step budget (cached in the run folder)."""
    path = run / "metrics" / f"{SPLIT}_silshare{sil:g}.json"
    episodes = path.with_suffix(".episodes.json")
    if not episodes.exists():
        call([bin_path("langnav"), "eval", "roomnav", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--split", SPLIT, "--sil-share", f"{sil:g}", "--metrics", str(path), "--episodes", str(episodes)])
    return run_episodes(run, SPLIT, episodes)


def pca_plot(run: Path, path: Path, sil: float) -> str:
    """Room-word embeddings of ``run``'s best model before and after SIL in the first test house."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    from langnav.tasks.roomnav.sil import adapt
    from langnav.tasks.roomnav.task import RoomNavTask

    torch.set_num_threads(1)
    task, model = RoomNavTask.from_checkpoint(run / "checkpoints" / "best.pt")
    task.config.sil.share = sil
    data = task.splits[SPLIT]
    scans = np.array([e.scan for e in data.episodes])
    scan = scans[0]
    index = np.flatnonzero(scans == scan)
    with torch.no_grad():
        before = model.room_embeddings().numpy()
    adapted = adapt(task, model, data, index, task.config.sil, str(scan))
    with torch.no_grad():
        after = adapted.room_embeddings().numpy()
    both = np.concatenate([before, after])
    centre = both.mean(0)
    _, _, vt = np.linalg.svd(both - centre, full_matrices=False)
    b2, a2 = (before - centre) @ vt[:2].T, (after - centre) @ vt[:2].T
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.scatter(b2[:, 0], b2[:, 1], color="tab:blue", label="trained")
    ax.scatter(a2[:, 0], a2[:, 1], color="tab:orange", label=f"after SIL (share {sil:g}, house {scan})")
    for k, name in enumerate(task.rooms.types):
        ax.annotate("", xy=a2[k], xytext=b2[k], arrowprops={"arrowstyle": "->", "color": "0.5"})
        ax.annotate(name, b2[k], fontsize=8)
    ax.set_title("Room-word embeddings (PCA), before and after self-supervised imitation")
    ax.set_xlabel("PC 1")
    ax.set_ylabel("PC 2")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    shift = float(np.linalg.norm(after - before, axis=1).mean() / np.linalg.norm(before, axis=1).mean())
    return f"{path} (mean relative shift of a room embedding: {shift:.4f})"


def recognizer_accuracy(run: Path, noise: float) -> dict[str, tuple[float, float]]:
    """RE's current-room accuracy at every inside viewpoint of each split's houses, clean and with
    SIL's noise ({split: (clean, noisy)}; val_seen's houses are the training houses)."""
    import torch

    from langnav.tasks.roomnav.task import RoomNavTask
    from langnav.world.geometry import VIEW_HEADINGS, wrap_angle

    torch.set_num_threads(1)
    task, model = RoomNavTask.from_checkpoint(run / "checkpoints" / "best.pt")
    world = task.rooms.world
    names = np.array(world.scan_names)[world.scan_of]
    out = {}
    for split in ("val_seen", "val_unseen", SPLIT):
        scans = sorted({e.scan for e in task.splits[split].episodes})
        idx = np.flatnonzero(np.isin(names, scans) & (task.rooms.vp_type >= 0))
        pano = torch.from_numpy(task.features[idx])
        rel = torch.from_numpy(wrap_angle(VIEW_HEADINGS[None, :] - np.zeros((len(idx), 1))).astype(np.float32))
        gen = torch.Generator().manual_seed(0)
        with torch.no_grad():
            acc = [float((model.recognize(pano + s * torch.randn(pano.shape, generator=gen), rel)[:, 0].argmax(1).numpy() == task.rooms.vp_type[idx]).mean()) for s in (0.0, noise)]
        out[split] = (acc[0], acc[1])
    return out


def curves_plot(trained: dict, seeds: list[int], path: Path) -> str:
    """val_unseen SR against training iterations, mean over seeds, one line per preset (from eval.csv)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    finals = []
    for preset in PRESETS:
        runs = []
        for s in seeds:
            rows = eval_rows(trained[(preset, s)][0])
            runs.append([(int(r["iteration"]), float(r["val_unseen/SR"])) for r in rows])
        its = np.array([i for i, _ in runs[0]])
        sr = np.array([[v for _, v in r] for r in runs]).mean(0)
        ax.plot(its, sr, marker="o", label=preset)
        finals.append(f"{preset} {sr[-2]:.3f} -> {sr[-1]:.3f}" if len(sr) > 1 else f"{preset} {sr[-1]:.3f}")
    ax.set_xlabel("training iteration")
    ax.set_ylabel("val_unseen SR (mean over seeds)")
    ax.set_title("RoomNav learning curves")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return f"{path} (val_unseen SR at the last two evaluations: {', '.join(finals)})"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0,1,2,3,4")
    p.add_argument("--runs", type=Path, default=Path("runs/roomnav_table"))
    p.add_argument("--out-dir", type=Path, default=Path("docs/tables"))
    p.add_argument("--sil", default="0,0.1,0.2,0.3", help="SIL exploration shares of the step budget, the sweep")
    p.add_argument("--jobs", type=int, default=2, help="runs at a time (each one torch thread)")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    sweep = [float(t) for t in args.sil.split(",")]
    args.out_dir.mkdir(parents=True, exist_ok=True)

    jobs = [(preset, seed) for seed in seeds for preset in PRESETS]
    with ThreadPoolExecutor(args.jobs) as pool:
        trained = dict(zip(jobs, pool.map(lambda j: train(j[0], j[1], args.runs), jobs)))
    minutes = {preset: [trained[(preset, s)][1] for s in seeds] for preset in PRESETS}
    for (preset, s), (run, _) in trained.items():
        check_selection(f"{preset} seed {s} ({run})", selection_of(run), SPLIT)
    evals = [(preset, seed, t) for seed in seeds for preset, t in {(r[1], r[2]) for r in ROWS} | {(pr, t) for pr in ("sg", "full") for t in sweep}]
    with ThreadPoolExecutor(args.jobs) as pool:
        done = dict(zip(evals, pool.map(lambda e: evaluate(trained[(e[0], e[1])][0], e[2]), evals)))
    rows = {(preset, t): {s: done[(preset, s, t)] for s in seeds} for preset, t in {(e[0], e[2]) for e in evals}}
    first = rows[("baseline", 0)][seeds[0]]
    level = {name: {i for i, d in zip(first.ids, first.column("difficulty")) if d == k} for k, name in enumerate(LEVELS)}
    subsets = {"SR": ("SR", None), "SPL": ("SPL", None), "nonstop_SPL": ("nonstop_SPL", None), "steps": ("steps", None), **{f"SR_{name}": ("SR", ids) for name, ids in level.items()}}

    lines = [
        f"RoomNav on the unseen `{SPLIT}` houses ({len(first)} episodes, {len(seeds)} seeds {args.seeds}): mean [95 % interval over seeds and episodes] "
        f"(langnav.stats.row_interval); best checkpoint by {SELECTION} SR (as every λ and SIL setting was chosen); SIL = exploration of a share of the step budget per episode.",
        "",
        "| model | SIL share | " + " | ".join(COLUMNS) + " | reference SR |",
        "|---|---|" + "---|" * len(COLUMNS) + "---|",
    ]
    table: dict[str, dict] = {}
    for name, preset, t in ROWS:
        r = rows[(preset, t)]
        table[name] = {"preset": preset, "sil_share": t, **{k: interval_json(r, *subsets[k]) for k in COLUMNS}}
        cells = [icell(r, subsets[k][0], 2 if k == "steps" else 3, subset=subsets[k][1]) for k in COLUMNS]
        lines.append(f"| {name} | {t:g} | " + " | ".join(cells) + f" | {REFERENCE.get(name, '—')} |")
    lines += ["", "SIL exploration sweep (test SR; mean [95 % interval over seeds and episodes]):", "", "| model | " + " | ".join(f"share {t:g}" for t in sweep) + " |", "|---|" + "---|" * len(sweep)]
    sweep_out: dict[str, dict] = {}
    for preset in ("sg", "full"):
        lines.append(f"| {preset} | " + " | ".join(icell(rows[(preset, t)], "SR") for t in sweep) + " |")
        sweep_out[preset] = {f"{t:g}": interval_json(rows[(preset, t)], "SR") for t in sweep}

    acc = [recognizer_accuracy(trained[("full", s)][0], 0.1) for s in seeds]
    drop = float(np.mean([a["val_seen"][0] - a[SPLIT][0] for a in acc]))
    sil_pre = Precondition("room recognizer's accuracy drop from training to unseen test houses (full model, mean over seeds)", drop, RE_DROP, why=RE_DROP_WHY)
    lines += ["", "RE current-room accuracy (full model; clean / with SIL's noise 0.1): " + "; ".join(
        f"seed {s}: " + ", ".join(f"{sp} {c:.3f} / {n:.3f}" for sp, (c, n) in a.items()) for s, a in zip(seeds, acc))]
    ref = lambda name: REFERENCE.get(name, "—")  # noqa: E731
    specs = [
        ("RoomNav: + CP > baseline (SR)", ("cp", 0), ("baseline", 0), f"+ CS {ref('+ CP (CP_Nxt + CP_RS)')} > baseline {ref('Baseline')}", None),
        ("RoomNav: + SG > baseline (SR)", ("sg", 0), ("baseline", 0), f"+ SG {ref('+ SG (RE + SG_CRD + SG_PN)')} > baseline {ref('Baseline')}", None),
        ("RoomNav: + SG + SIL (share 0.1) > + SG (SR)", ("sg", 0.1), ("sg", 0), f"+ SG + SIL {ref('+ SG + SIL')} > + SG {ref('+ SG (RE + SG_CRD + SG_PN)')}", sil_pre),
        ("RoomNav: + CP + SG + SIL (share 0.1) > + CP + SG (SR)", ("full", 0.1), ("full", 0), f"full + SIL {ref('+ CP + SG + SIL')} (full without SIL not reported)", sil_pre),
    ]
    claims = []
    lines += ["", "Claims (paired over seeds and episodes):", "", sil_pre.line()]
    for name, a, b, reference, pre in specs:
        c = claim(name, rows[a], rows[b], "SR", seed_direction="A > B", reference=reference, precondition=pre)
        claims.append(c)
        lines.append(f"- {claim_line(c)}")
    base = interval(rows[("baseline", 0)], "SR").mean
    full_sil = interval(rows[("full", 0.1)], "SR").mean
    gain = {d: interval(rows[("cp", 0)], "SR", level[d]).mean - interval(rows[("baseline", 0)], "SR", level[d]).mean for d in LEVELS}
    checks = {
        "full + SIL >= 1.3 x baseline SR": (full_sil / base if base else float("inf"), bool(full_sil >= 1.3 * base)),
        "CP gain on medium and hard > on easy": (gain, bool(gain["medium"] > gain["easy"] and gain["hard"] > gain["easy"])),
    }
    lines += ["", "Targets:", ""]
    for what, (value, ok) in checks.items():
        shown = {k: round(float(v), 3) for k, v in value.items()} if isinstance(value, dict) else round(float(value), 3)
        lines.append(f"- {what}: {shown} — {'holds' if ok else 'does NOT hold'}")
    lines += ["", f"Training minutes per run (one torch thread, {args.jobs} runs at a time; mean, max over seeds): " + ", ".join(f"{pr} {np.mean(v):.1f} ({max(v):.1f})" for pr, v in minutes.items())]
    lines += ["", f"Learning curves: {curves_plot(trained, seeds, args.out_dir / 'roomnav_curves.png')}"]
    pca = pca_plot(trained[("full", seeds[0])][0], args.out_dir / "roomnav_sil_pca.png", 0.1)
    lines += ["", f"PCA of the room-word embeddings before / after SIL: {pca}"]
    text = "\n".join(lines)
    print(text)
    (args.out_dir / "roomnav_table1.md").write_text(text + "\n")
    body = {
        "seeds": seeds, "houses": houses_of(run for run, _ in trained.values()), "episodes": len(first), "selection": f"{SELECTION}/SR", "report": SPLIT, "split": SPLIT, "interval": "seeds × episodes (langnav.stats.row_interval)",
        "rows": table, "sil_sweep": sweep_out, "checks": {k: v[1] for k, v in checks.items()}, "claims": claims,
        "recognizer_accuracy": {str(s): a for s, a in zip(seeds, acc)},
    }
    (args.out_dir / "roomnav_table1.json").write_text(json.dumps(body, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
