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

Every step runs once per seed of ``--seeds`` (a folder per seed). Tables: ``table_3_4_<world>.md``
(training data, with ``.json``) and ``speaker_follower_<world>.md`` (augmentation × pragmatic inference), NE, SR, SPL,
nDTW, TL on val_seen and on the ``test`` split (unseen houses, or real R2R's report buildings: never
chosen on; each follower's checkpoint is chosen on val_unseen, the augmented variant of the ablation
on val_seen), each cell the mean [95 % interval over seeds and episodes]
(:func:`langnav.stats.row_interval`); pragmatic rows report the honest trajectories that include the
exploration, with the chosen routes alone beside them. ``speaker_follower_<world>.json`` holds the
claims — augmentation > none, pragmatic re-ranking > none (test SR) — judged on paired intervals.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

SPLITS = ("val_seen", "test")
"""Shown: val_seen (training houses) and test (reported; val_unseen chooses each checkpoint)."""
REPORT = "test"
KEYS = ("NE", "SR", "SPL", "nDTW", "TL")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tableutil import check_selection, claim, claim_line, icell, interval_json, run_episodes, selection_of  # noqa: E402

from langnav.digests import file_sha256  # noqa: E402
from langnav.errors import LangnavError  # noqa: E402
from langnav.provenance import check_record  # noqa: E402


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


def trained_on(run_dir: Path) -> str | None:
    """The SHA-256 of the augmented data a follower run read (its ``meta.json``), or None."""
    try:
        return json.loads((run_dir / "meta.json").read_text())["input_files"]["data.augmented"]["sha256"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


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
    parser.add_argument("--seeds", default="0,1,2", help="seeds (each: every training, the training subset and the augmentation; seed 0's folders keep their old names)")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--runs", type=Path, default=Path("runs/augmentation"))
    parser.add_argument("--out-dir", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.world == "real" and not (args.connectivity and args.r2r_dir):
        parser.error("--world real needs --connectivity and --r2r-dir")

    t0 = time.time()
    seeds = [int(x) for x in args.seeds.split(",")]
    world = ["--connectivity", args.connectivity, "--r2r-dir", args.r2r_dir] if args.world == "real" else []
    iterations, teacher_share = args.iterations, 0.5
    if args.preset:
        from langnav.config import read_yaml

        preset = read_yaml(Path(__file__).resolve().parents[1] / "configs" / "r2r" / f"{args.preset}.yaml")
        lengths = [s["iterations"] for s in preset["train"]["stages"]]
        iterations, teacher_share = sum(lengths), lengths[0] / sum(lengths)
    variants = args.variants.split(",")

    def root_of(seed: int) -> Path:
        return args.runs / f"{args.world}_f{args.train_fraction:g}{f'_seed{seed}' if seed else ''}"

    def prepare(seed: int) -> None:
        """The speaker and the augmented data of a seed."""
        root = root_of(seed)
        common = ["--set", f"data.train_fraction={args.train_fraction}", "--set", "train.threads=1"] + (["--set", f"train.seed={seed}"] if seed else [])
        speaker = root / "speaker"
        run(langnav("train", "speaker", "--out", str(speaker), *world, *common, *(["--force"] if speaker.exists() else []),  # over its own unfinished run
                    "--set", f"train.stages=[{{name: speaker, iterations: {args.speaker_iterations}}}]"),
            speaker / "metrics" / f"{REPORT}.json", root / "speaker.log")  # fmt: skip
        augmented = root / "augmented.json"
        if augmented.exists():
            try:
                check_record(augmented, "the augmented data")
            except LangnavError as err:  # built by other code or from another file: built again (a follower trained on other data is retrained)
                print(f"[aug] {err}; building it again", flush=True)
                augmented.unlink()
        run(langnav("data", "augment", "--speaker", str(speaker / "checkpoints" / "best.pt"), "--routes", str(args.routes), "--out", str(root / "augmented.json"),
                    "--decode", args.decode, "--instructions", str(args.aug_instructions), "--seed", str(seed)),
            root / "augmented.json", root / "augment.log")  # fmt: skip

    def follower(seed: int, kind: str) -> None:
        root = root_of(seed)
        out = root / f"follower_{kind}"
        common = ["--set", f"data.train_fraction={args.train_fraction}", "--set", "train.threads=1"] + (["--set", f"train.seed={seed}"] if seed else [])
        preset = ["--preset", args.preset] if args.preset else []
        extra = [] if kind == "gt" else ["--set", f"data.augmented={root / 'augmented.json'}"]
        done = out / "metrics" / f"{REPORT}.episodes.json"
        if done.exists() and kind != "gt" and trained_on(out) != file_sha256(root / "augmented.json"):
            print(f"[aug] {out} was trained on other augmented data than {root / 'augmented.json'}; training it again", flush=True)
            done.unlink()
        cmd = langnav("train", "r2r", *preset, "--out", str(out), *world, *common, *extra, *(["--force"] if out.exists() else []),
                      "--set", f"train.stages={json.dumps(follower_stages(kind, iterations, teacher_share))}",
                      "--set", f"train.eval_every={max(1, iterations // 4)}")  # fmt: skip
        run(cmd, done, root / f"follower_{kind}.log")  # the log beside the run folder: langnav refuses a folder that holds other files

    def pragmatic(seed: int, kind: str, split: str) -> None:
        root = root_of(seed)
        out = root / f"follower_{kind}"
        run(langnav("eval", "r2r", "--checkpoint", str(out / "checkpoints" / "best.pt"), "--split", split,
                    "--pragmatic", str(args.pragmatic), "--speaker", str(root / "speaker" / "checkpoints" / "best.pt"), "--lambda", str(args.lam),
                    "--metrics", str(out / "pragmatic" / f"{split}.json"), "--results", str(out / "pragmatic" / f"{split}_results.json"),
                    "--episodes", str(out / "pragmatic" / f"{split}.episodes.json")),
            out / "pragmatic" / f"{split}.episodes.json", out / "pragmatic" / f"{split}.log")  # fmt: skip

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        list(pool.map(prepare, seeds))
        list(pool.map(lambda j: follower(*j), [(s, k) for s in seeds for k in variants]))
    for s in seeds:
        for k in variants:
            out = root_of(s) / f"follower_{k}"
            check_selection(str(out), selection_of(out), REPORT)

    def rows(kind: str, split: str) -> dict:
        return {s: run_episodes(root_of(s) / f"follower_{kind}", split) for s in seeds}

    def mean_sr(kind: str, split: str) -> float:
        return sum(float(r.column("SR").mean()) for r in rows(kind, split).values()) / len(seeds)

    # The augmented follower of the ablation: the best augmented variant on val_seen (never on test).
    augmented = [k for k in variants if k != "gt"]
    best_aug = max(augmented, key=lambda k: mean_sr(k, "val_seen")) if augmented else None
    prag = [k for k in ("gt", best_aug) if k in variants]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        list(pool.map(lambda j: pragmatic(*j), [(s, k, sp) for s in seeds for k in prag for sp in SPLITS]))

    def prag_rows(kind: str, split: str, prefix: str = "") -> dict:
        from langnav.tasks.kit.episode_results import EpisodeResults, read_episodes

        out = {}
        for s in seeds:
            r = read_episodes(root_of(s) / f"follower_{kind}" / "pragmatic" / f"{split}.episodes.json").split(split)
            out[s] = EpisodeResults.of(r.ids, {k: r.column(prefix + k) for k in KEYS}) if prefix else r
        return out

    def row(label: str, per_split: dict[str, dict]) -> str:
        cells = []
        for sp in SPLITS:
            r = per_split[sp]
            cells += [icell(r, "NE", 2), icell(r, "SR", 1, 100.0), icell(r, "SPL", 1, 100.0), icell(r, "nDTW", 1, 100.0), icell(r, "TL", 2)]
        return f"| {label} | " + " | ".join(cells) + " |"

    header = "| variant | " + " | ".join(f"{sp} {k}" for sp in SPLITS for k in KEYS) + " |\n|---|" + "---|" * (len(SPLITS) * len(KEYS))
    bleu = {sp: [json.loads((root_of(s) / "speaker" / "metrics" / f"{sp}.json").read_text())["BLEU"] for s in seeds] for sp in ("val_seen", "test")}
    what = (f"{args.world} world, {100 * args.train_fraction:g}% of the training instructions, {args.routes} augmented routes "
            f"× {args.aug_instructions} {args.decode} instruction{'s' if args.aug_instructions > 1 else ''}; {len(seeds)} seeds {args.seeds}; "
            "mean [95 % interval over seeds and episodes]; checkpoints chosen on val_unseen, test reported only")  # fmt: skip
    labels = {"gt": "ground truth only", "aug": "augmented only", "pretrain": "augmented → ground truth", "mixed": "ground truth + augmented"}
    for k in variants:
        if k.startswith("pretrain") and k != "pretrain":
            share = float(k[len("pretrain"):])
            labels[k] = f"augmented → ground truth ({100 * share:g}% / {100 - 100 * share:g}% of the iterations)"
    t34 = [f"Table 3.4, training data of the follower ({what}; NE, TL in m, SR / SPL / nDTW in %).", "", header]
    t34 += [row(labels[k], {sp: rows(k, sp) for sp in SPLITS}) for k in variants]
    t34 += ["", "Speaker BLEU-4 (greedy, all references), mean over seeds: " + ", ".join(f"{sp} {sum(v) / len(v):.1f}" for sp, v in bleu.items()) + "."]
    sf = [f"Speaker-follower ablation ({what}; pragmatic K = {args.pragmatic}, λ = {args.lam}; pragmatic trajectories include the exploration).", "", header]
    ablation = {"follower": ("follower", {sp: rows("gt", sp) for sp in SPLITS})}  # key: (label, {split: {seed: results}})
    if best_aug:
        ablation["augmentation"] = (f"+ augmentation ({labels[best_aug]}, chosen on val_seen)", {sp: rows(best_aug, sp) for sp in SPLITS})
    for k, key, label in (("gt", "pragmatic", "+ pragmatic inference"), (best_aug, "both", "+ both")):
        if k in prag:
            ablation[key] = (label, {sp: prag_rows(k, sp) for sp in SPLITS})
            ablation[f"{key}_chosen"] = (f"{label}, chosen routes alone", {sp: prag_rows(k, sp, "chosen_only/") for sp in SPLITS})
    sf += [row(label, per_split) for label, per_split in ablation.values()]
    claims = []
    if best_aug:
        claims.append(claim(f"Speaker: augmentation ({labels[best_aug]}, chosen on val_seen) > ground truth only ({args.world}, test SR)", rows(best_aug, REPORT), rows("gt", REPORT), "SR",
                            seed_direction="A > B", reference="Fried et al. 2018: speaker augmentation lifts unseen SR"))  # fmt: skip
    if "gt" in prag:
        claims.append(claim(f"Speaker: pragmatic re-ranking (K = {args.pragmatic}, chosen routes) > none ({args.world}, test SR)", prag_rows("gt", REPORT, "chosen_only/"), rows("gt", REPORT), "SR",
                            seed_direction="A > B", reference="Fried et al. 2018: pragmatic inference lifts unseen SR"))  # fmt: skip
    sf += ["", "Claims (paired over seeds and episodes):", ""] + [f"- {claim_line(c)}" for c in claims]
    args.out_dir.mkdir(parents=True, exist_ok=True)
    footer = f"\nCommand: `python {' '.join(sys.argv)}` ({(time.time() - t0) / 60:.0f} min wall for the steps run by this command); runs in `{args.runs}`.\n"
    (args.out_dir / f"table_3_4_{args.world}.md").write_text("\n".join(t34) + "\n" + footer)
    (args.out_dir / f"speaker_follower_{args.world}.md").write_text("\n".join(sf) + "\n" + footer)
    body = {"seeds": seeds, "selection": ["val_unseen/SR", "val_seen/SR"], "report": REPORT, "interval": "seeds × episodes (langnav.stats.row_interval)", "best_augmented": best_aug,
            "rows": {key: {sp: {m: interval_json(r[sp], m, scale=100.0 if m in ("SR", "SPL", "nDTW") else 1.0) for m in KEYS} for sp in SPLITS} for key, (_, r) in ablation.items()},
            "claims": claims}  # fmt: skip
    (args.out_dir / f"speaker_follower_{args.world}.json").write_text(json.dumps(body, indent=2) + "\n")
    t34_body = {"seeds": seeds, "selection": "val_unseen/SR", "report": REPORT, "interval": "seeds × episodes (langnav.stats.row_interval)",
                "rows": {k: {sp: {m: interval_json(rows(k, sp), m, scale=100.0 if m in ("SR", "SPL", "nDTW") else 1.0) for m in KEYS} for sp in SPLITS} for k in variants},
                "speaker_BLEU": {sp: sum(v) / len(v) for sp, v in bleu.items()}}  # fmt: skip
    (args.out_dir / f"table_3_4_{args.world}.json").write_text(json.dumps(t34_body, indent=2) + "\n")
    print("\n".join(t34) + "\n\n" + "\n".join(sf))
    return 0


if __name__ == "__main__":
    sys.exit(main())
