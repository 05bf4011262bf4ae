"""Speaker-follower experiments: augmentation (thesis Table 3.4) and the no-aug / aug / pragmatic / both ablation.

    python scripts/reproduce_augmentation.py --train-fraction 0.1 --routes 4000 --jobs 2 --out-dir docs/tables
    python scripts/reproduce_augmentation.py --world real --connectivity ../shared/data/connectivity \\
        --r2r-dir ../shared/data/r2r --preset fast --routes 8000 --out-dir docs/tables

Pipeline (every step a ``langnav`` command; finished steps are reused):

1. ``langnav train speaker`` on the same share of the training instructions the follower sees;
2. ``langnav data augment``: the speaker describes ``--routes`` new routes in the training buildings;
3. ``langnav train r2r`` with ground truth only, augmented only, augmented → ground truth
   (pre-train, fine-tune) and ground truth + augmented mixed;
4. ``langnav eval r2r --pragmatic K`` of the ground-truth and the mixed followers.

Tables: ``table_3_4_<world>.md`` (training data) and ``speaker_follower_<world>.md`` (augmentation ×
pragmatic inference), val_seen / val_unseen NE, SR, SPL, nDTW, TL; pragmatic rows report the honest
trajectories that include the exploration, with the chosen routes alone beside them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SPLITS = ("val_seen", "val_unseen")
KEYS = ("NE", "SR", "SPL", "nDTW", "TL")


def langnav(*args: str) -> list[str]:
    return [sys.executable, "-m", "langnav.cli.main", *args]


def run(cmd: list[str], done: Path, log: Path) -> None:
    """Run ``cmd`` unless ``done`` exists; output to ``log``."""
    if done.exists():
        return
    log.parent.mkdir(parents=True, exist_ok=True)
    print(f"[aug] {' '.join(cmd[2:])}", flush=True)
    t0 = time.time()
    with open(log, "w") as f:
        rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT)
    if rc != 0:
        raise SystemExit(f"failed (exit {rc}): {' '.join(cmd)}; see {log}")
    print(f"[aug] done in {(time.time() - t0) / 60:.1f} min -> {done}", flush=True)


def follower_stages(kind: str, iterations: int, teacher_share: float) -> list[dict]:
    """Stages of each training-data variant (teacher forcing then mixed feedback on each data)."""

    def tm(data: str, n: int) -> list[dict]:
        t = int(n * teacher_share)
        return [{"name": f"teacher_{data}", "iterations": t, "feedback": "teacher", "data": data},
                {"name": f"mix_{data}", "iterations": n - t, "feedback": "mix", "teacher_prob": 0.5, "data": data}]

    if kind == "gt":
        return tm("train", iterations)
    if kind == "aug":
        return tm("augmented", iterations)
    if kind.startswith("pretrain"):  # "pretrain" (half on augmented data) or e.g. "pretrain0.25"
        n = int(iterations * float(kind[len("pretrain"):] or 0.5))
        return tm("augmented", n) + tm("train", iterations - n)
    if kind == "mixed":
        return tm("train+augmented", iterations)
    raise ValueError(kind)


def main(argv: list[str] | None = None) -> int:
    from langnav.versions import warn_if_unpinned

    warn_if_unpinned(Path(__file__).resolve().parents[1] / "constraints.txt")  # figures made with other libraries may differ
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="procedural", choices=("procedural", "real"))
    parser.add_argument("--connectivity")
    parser.add_argument("--r2r-dir")
    parser.add_argument("--preset", help="follower preset (e.g. fast on real R2R); its stage lengths are kept")
    parser.add_argument("--train-fraction", type=float, default=1.0, help="share of training instructions (speaker and follower)")
    parser.add_argument("--routes", type=int, default=4000, help="augmented routes")
    parser.add_argument("--iterations", type=int, default=2400, help="follower iterations (without --preset)")
    parser.add_argument("--speaker-iterations", type=int, default=3000)
    parser.add_argument("--decode", default="sample", choices=("greedy", "sample", "beam"), help="how the speaker writes the augmented data")
    parser.add_argument("--aug-instructions", type=int, default=1, help="instructions per augmented route")
    parser.add_argument("--pragmatic", type=int, default=8, help="candidate routes K")
    parser.add_argument("--lam", type=float, default=0.95)
    parser.add_argument("--variants", default="gt,aug,pretrain,mixed")
    parser.add_argument("--seed", type=int, default=0, help="seed of every training (and of the training subset) and of the augmentation")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--runs", type=Path, default=Path("runs/augmentation"))
    parser.add_argument("--out-dir", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.world == "real" and not (args.connectivity and args.r2r_dir):
        parser.error("--world real needs --connectivity and --r2r-dir")

    t0 = time.time()
    root = args.runs / f"{args.world}_f{args.train_fraction:g}{f'_seed{args.seed}' if args.seed else ''}"
    world = ["--connectivity", args.connectivity, "--r2r-dir", args.r2r_dir] if args.world == "real" else []
    common = ["--set", f"data.train_fraction={args.train_fraction}", "--set", "train.threads=1"] + (["--set", f"train.seed={args.seed}"] if args.seed else [])
    speaker = root / "speaker"
    run(langnav("train", "speaker", "--out", str(speaker), *world, *common,
                "--set", f"train.stages=[{{name: speaker, iterations: {args.speaker_iterations}}}]"),
        speaker / "metrics" / "val_unseen.json", root / "speaker.log")
    aug = root / "augmented.json"
    run(langnav("data", "augment", "--speaker", str(speaker / "checkpoints" / "best.pt"), "--routes", str(args.routes), "--out", str(aug),
                "--decode", args.decode, "--instructions", str(args.aug_instructions), "--seed", str(args.seed)),
        aug, root / "augment.log")

    iterations, teacher_share = args.iterations, 0.5
    if args.preset:
        from langnav.config import read_yaml

        preset = read_yaml(Path(__file__).resolve().parents[1] / "configs" / "r2r" / f"{args.preset}.yaml")
        lengths = [s["iterations"] for s in preset["train"]["stages"]]
        iterations, teacher_share = sum(lengths), lengths[0] / sum(lengths)
    variants = args.variants.split(",")

    def follower(kind: str) -> None:
        out = root / f"follower_{kind}"
        preset = ["--preset", args.preset] if args.preset else []
        extra = [] if kind == "gt" else ["--set", f"data.augmented={aug}"]
        cmd = langnav("train", "r2r", *preset, "--out", str(out), *world, *common, *extra,
                      "--set", f"train.stages={json.dumps(follower_stages(kind, iterations, teacher_share))}",
                      "--set", f"train.eval_every={max(1, iterations // 4)}")
        run(cmd, out / "metrics" / "val_unseen.json", out / "stdout.log")

    def pragmatic(kind: str, split: str) -> None:
        out = root / f"follower_{kind}"
        run(langnav("eval", "r2r", "--checkpoint", str(out / "checkpoints" / "best.pt"), "--split", split,
                    "--pragmatic", str(args.pragmatic), "--speaker", str(speaker / "checkpoints" / "best.pt"), "--lambda", str(args.lam),
                    "--metrics", str(out / "pragmatic" / f"{split}.json"), "--results", str(out / "pragmatic" / f"{split}_results.json")),
            out / "pragmatic" / f"{split}.json", out / "pragmatic" / f"{split}.log")

    def metrics(kind: str, split: str, pragmatic_run: bool = False) -> dict:
        base = root / f"follower_{kind}"
        return json.loads(((base / "pragmatic" if pragmatic_run else base / "metrics") / f"{split}.json").read_text())

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        list(pool.map(follower, variants))
        # The augmented follower of the ablation: the best augmented variant on val_seen.
        augmented = [k for k in variants if k != "gt"]
        best_aug = max(augmented, key=lambda k: metrics(k, "val_seen")["SR"]) if augmented else None
        prag = [k for k in ("gt", best_aug) if k in variants]
        list(pool.map(lambda ks: pragmatic(*ks), [(k, s) for k in prag for s in SPLITS]))

    def row(label: str, per_split: dict[str, dict]) -> str:
        cells = []
        for s in SPLITS:
            m = per_split[s]
            cells += [f"{m['NE']:.2f}", f"{100 * m['SR']:.1f}", f"{100 * m['SPL']:.1f}", f"{100 * m['nDTW']:.1f}", f"{m['TL']:.2f}"]
        return f"| {label} | " + " | ".join(cells) + " |"

    header = "| variant | " + " | ".join(f"{s} {k}" for s in SPLITS for k in KEYS) + " |\n|---|" + "---|" * (len(SPLITS) * len(KEYS))
    s_metrics = {s: json.loads((speaker / "metrics" / f"{s}.json").read_text()) for s in SPLITS}
    what = (f"{args.world} world, {100 * args.train_fraction:g}% of the training instructions, {args.routes} augmented routes "
            f"× {args.aug_instructions} {args.decode} instruction{'s' if args.aug_instructions > 1 else ''}")
    labels = {"gt": "ground truth only", "aug": "augmented only", "pretrain": "augmented → ground truth", "mixed": "ground truth + augmented"}
    for k in variants:
        if k.startswith("pretrain") and k != "pretrain":
            share = float(k[len("pretrain"):])
            labels[k] = f"augmented → ground truth ({100 * share:g}% / {100 - 100 * share:g}% of the iterations)"
    t34 = [f"Table 3.4, training data of the follower ({what}; NE, TL in m, SR / SPL / nDTW in %).", "", header]
    t34 += [row(labels[k], {s: metrics(k, s) for s in SPLITS}) for k in variants]
    t34 += ["", f"Speaker BLEU-4: val_seen {s_metrics['val_seen']['BLEU']:.1f}, val_unseen {s_metrics['val_unseen']['BLEU']:.1f} (greedy, all references)."]
    sf = [f"Speaker-follower ablation ({what}; pragmatic K = {args.pragmatic}, λ = {args.lam}; pragmatic trajectories include the exploration).", "", header]
    sf.append(row("follower", {s: metrics("gt", s) for s in SPLITS}))
    if best_aug:
        sf.append(row(f"+ augmentation ({labels[best_aug]})", {s: metrics(best_aug, s) for s in SPLITS}))
    for k, label in (("gt", "+ pragmatic inference"), (best_aug, "+ both")):
        if k in prag:
            sf.append(row(label, {s: metrics(k, s, True) for s in SPLITS}))
            sf.append(row(f"{label}, chosen routes alone", {s: metrics(k, s, True)["chosen_only"] for s in SPLITS}))
    args.out_dir.mkdir(parents=True, exist_ok=True)
    footer = f"\nCommand: `python {' '.join(sys.argv)}` ({(time.time() - t0) / 60:.0f} min wall for the steps run by this command); runs in `{root}`.\n"
    (args.out_dir / f"table_3_4_{args.world}.md").write_text("\n".join(t34) + "\n" + footer)
    (args.out_dir / f"speaker_follower_{args.world}.md").write_text("\n".join(sf) + "\n" + footer)
    print("\n".join(t34) + "\n\n" + "\n".join(sf))
    return 0


if __name__ == "__main__":
    sys.exit(main())
