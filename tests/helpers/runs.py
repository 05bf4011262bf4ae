"""Reading what a training run wrote."""

from __future__ import annotations

import csv
from pathlib import Path


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of a run's ``log.csv`` or ``eval.csv``, as strings by column."""
    with open(path) as f:
        return list(csv.DictReader(f))
