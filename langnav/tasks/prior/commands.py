"""``langnav prior OBJECT ...``: the rooms where an object is likely, ranked by a trained prior
(``--checkpoint``) or by the zero-shot GloVe prior (a top-level command the prior task declares)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.commands import Command, register_command
from langnav.tasks.prior.data import PRIOR_ROOMS, nearest_names
from langnav.tasks.prior.task import PriorTask


def add_prior_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``langnav prior``."""
    p.add_argument("objects", nargs="+", help="object category names, e.g. toothbrush (several: seen together); quote names of two words")
    p.add_argument("--checkpoint", type=Path, help="a trained prior (RUN/checkpoints/best.pt); default: the zero-shot GloVe prior")


def run_prior(args: argparse.Namespace) -> int:
    """Print the rooms ranked by the trained or the GloVe prior."""
    if args.checkpoint:
        task, model = PriorTask.for_ranking(args.checkpoint)
        probs = task.rank(model, list(args.objects))
        rooms = task.rooms
        how = f"trained prior {args.checkpoint}"
    else:
        from langnav.tasks.prior.glove import glove_prior
        from langnav.world.houses.priors import load_priors
        from langnav.world.houses.synth import HouseConfig

        categories = tuple(load_priors(HouseConfig().priors).categories)  # the default houses' objects
        for o in args.objects:
            if o.strip().lower() not in categories:
                raise LangnavError(f"unknown object {o!r}; known objects (nearest first): {', '.join(nearest_names(o, categories, len(categories)))}")
        rooms = PRIOR_ROOMS
        probs = glove_prior([o.strip().lower() for o in args.objects], rooms).mean(0)
        how = "zero-shot GloVe prior"
    print(f"{' + '.join(args.objects)} ({how}):")
    for k in np.argsort(-probs):
        print(f"  {rooms[k]:<12} {probs[k]:.3f}")
    return 0


PRIOR_COMMAND = register_command(Command("prior", 'rank the rooms where an object is likely ("where is a toothbrush?")', add_prior_arguments, run_prior))
"""``langnav prior OBJECT ...`` (a top-level command)."""
