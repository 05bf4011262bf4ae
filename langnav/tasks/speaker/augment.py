"""Speaker-driven data augmentation: sample new routes in the training buildings, describe them.

The output is an ordinary R2R file (``scan``, ``path_id``, ``path``, ``heading``, ``distance``,
``instructions``) that the follower reads with ``data.augmented`` and trains on in a stage whose
``data`` is ``augmented`` (pre-training) or ``train+augmented`` (mixed). With ``env_dropout`` the
speaker describes each route seeing features whose channels are dropped consistently over the whole
building (Tan et al. 2019's environmental dropout for back-translation), which varies the
instructions as if the route were in a new building.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import torch

from langnav.config import MAX_TOKENS, DropoutRate, NonNegFloat, PosFloat, Range, Seed, validate
from langnav.config_rules import Needs, changed_without
from langnav.errors import LangnavError
from langnav.io import make_parents, write_text
from langnav.tasks.speaker.routes import panorama_views, route_features
from langnav.tasks.base import load_run
from langnav.tasks.speaker.task import SpeakerTask
from langnav.world.houses.synth import MAX_HOPS, MAX_INSTRUCTIONS, MAX_ROUTES
from langnav.world.routes import sample_routes

MAX_BEAM = 100
"""Widest beam ``langnav data augment --beam`` and ``eval speaker --beam`` run (memory grows with it)."""


@dataclass
class AugmentConfig:
    """What ``langnav data augment`` samples and how the speaker describes it."""

    routes: Annotated[int, Range(ge=1, le=MAX_ROUTES)] = 2000
    """Routes to sample."""
    min_hops: Annotated[int, Range(ge=1, le=MAX_HOPS)] = 3
    """Fewest edges of a route (R2R routes have 4–7 viewpoints, 3–6 edges)."""
    max_hops: Annotated[int, Range(ge=1, le=MAX_HOPS)] = 6
    """Most edges of a route."""
    min_distance_m: NonNegFloat = 5.0
    """Shortest route length kept (R2R routes are at least about 5 m)."""
    instructions: Annotated[int, Range(ge=1, le=MAX_INSTRUCTIONS)] = 1
    """Instructions written per route."""
    decode: Literal["greedy", "sample", "beam"] = "sample"
    """``"greedy"``, ``"sample"`` or ``"beam"``."""
    temperature: PosFloat = 1.0
    """Sampling temperature."""
    beam: Annotated[int, Range(ge=1, le=MAX_BEAM)] = 4
    """Beam size for ``decode="beam"``."""
    min_words: Annotated[int, Range(ge=0, le=MAX_TOKENS)] = 3
    """Shortest instruction written (words)."""
    grounding: NonNegFloat | None = None
    """Landmark bias weight (speakers with a landmark head; None: the speaker's config)."""
    env_dropout: DropoutRate = 0.0
    """Probability of dropping a feature channel for a whole building (0: off)."""
    seed: Seed = 0
    """Seed of routes, headings, sampling and dropout masks."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """The route length range must not be empty; ``beam`` and ``temperature`` are read only
        by their decoding."""
        if self.max_hops < self.min_hops:
            yield "max_hops", f"must be >= min_hops ({self.min_hops})"
        yield from changed_without(self, DECODE_RULES)


DECODE_RULES = (Needs("beam", "decode", ("beam",)), Needs("temperature", "decode", ("sample",)))
"""Settings of one decoding only (:mod:`langnav.config_rules`)."""


def augment(checkpoint: str | Path, config: AugmentConfig, *, connectivity: str | None = None, r2r_dir: str | None = None, progress: bool = False) -> list[dict]:
    """R2R items for ``config.routes`` new routes in the speaker's training buildings.

    The speaker run's own world is used unless ``connectivity`` / ``r2r_dir`` point elsewhere;
    ``progress`` shows a progress bar of the decoding on stderr.
    """
    from tqdm import tqdm

    validate(config)
    run = load_run(checkpoint, SpeakerTask, "a speaker")
    cfg = run.task.config
    if connectivity:
        cfg.world.source, cfg.world.connectivity = "real", str(connectivity)
    if r2r_dir:
        cfg.data.r2r_dir = str(r2r_dir)
    task = SpeakerTask(cfg)
    # The run's own inputs that are read here: all but those the arguments replace (and the
    # vocabulary file: the checkpoint carries it).
    replaced = {k for k in task.input_files() if (connectivity and k == "world.connectivity") or (r2r_dir and k.startswith("data.r2r_dir/"))}
    task.check_inputs(run.extra, str(checkpoint), replaced={"text.vocab", *replaced})
    tokenizer = run.tokenizer()
    task.setup(None, splits=["train"], tokenizer=tokenizer)
    task.check_checkpoint(run.extra, str(checkpoint))
    model = run.load_model(task.build_model())
    if config.grounding is not None and model.landmark_head is None:
        raise LangnavError(f"grounding needs a speaker with a landmark head, and {checkpoint} has none")
    world, features = task.data.world, task.data.features

    rng = np.random.default_rng(config.seed)
    train_scans = sorted({e.scan for e in task.data.splits["train"].episodes})
    scan_idx = np.array([world.scan_index(s) for s in train_scans])
    paths: list[np.ndarray] = []
    while len(paths) < config.routes:
        before = len(paths)
        for p in sample_routes(world, config.routes, rng, min_hops=config.min_hops, max_hops=config.max_hops, scans=scan_idx):
            if float(world.distance(p[:-1], p[1:]).sum()) >= config.min_distance_m and len(paths) < config.routes:
                paths.append(p)
        if len(paths) == before:  # a whole round found nothing: asking again would never end
            raise LangnavError(f"no route of {config.min_hops}-{config.max_hops} edges and at least {config.min_distance_m:g} m in the training buildings; relax min_hops / max_hops")
    headings = rng.uniform(0, 2 * np.pi, len(paths))
    if config.env_dropout > 0:
        keep = rng.random((len(world.scans), features.shape[2])) >= config.env_dropout
        scan_of = np.repeat(np.arange(len(world.scans)), world.sizes)
        features = features * keep[scan_of][:, None, :] / (1.0 - config.env_dropout)
    features = features.astype(np.float32)
    route, route_len, step_vp, step_heading = route_features(world, features, paths, headings)
    gen = torch.Generator().manual_seed(config.seed)
    texts: list[list[str]] = [[] for _ in paths]
    with torch.no_grad():
        for lo in tqdm(range(0, len(paths), 256), desc="describing routes", unit="batch", disable=not progress, dynamic_ncols=True):
            idx = np.arange(lo, min(lo + 256, len(paths)))
            steps = int(route_len[idx].max())
            r, rl = torch.from_numpy(route[idx, :steps]), torch.from_numpy(route_len[idx])
            views = torch.from_numpy(panorama_views(features, step_vp[idx, :steps], step_heading[idx, :steps]))
            for _ in range(config.instructions):
                if config.decode == "beam":
                    seqs = [h[0][0] for h in model.beam_search(r, rl, views, beam=config.beam, min_words=config.min_words, grounding=config.grounding)]
                elif config.decode in ("greedy", "sample"):
                    seqs = model.generate(r, rl, views, sample=config.decode == "sample", temperature=config.temperature, min_words=config.min_words, generator=gen, grounding=config.grounding)
                else:
                    raise ValueError(f"decode must be greedy, sample or beam, not {config.decode!r}")
                for i, s in zip(idx, seqs):
                    texts[i].append(tokenizer.decode(s))
    items = []
    for k, (p, h, t) in enumerate(zip(paths, headings, texts)):
        scan = world.scan_name_of(int(p[0]))
        items.append({
            "scan": scan,
            "path_id": f"aug{k}",
            "path": world.viewpoint_ids(p),
            "heading": float(h),
            "distance": float(world.distance(p[:-1], p[1:]).sum()),
            "instructions": t,
        })
    return items


AUGMENT_CODE = ("langnav.tasks.speaker", "langnav.models", "langnav.text", "langnav.world", "langnav.env", "langnav.features", "langnav.tasks.kit")
"""The code augmented data depends on (its record's code digest, :func:`langnav.provenance.write_record`):
the speaker, its model, the tokenizer, the world the routes are sampled in and its features."""


def write_augmented(path: str | Path, items: list[dict]) -> None:
    """Write augmented items as an R2R JSON file (atomically, creating missing folders)."""
    write_text(make_parents(path), json.dumps(items) + "\n")
