"""Shared output of the benchmark scripts: round, print and optionally write a JSON report."""

from __future__ import annotations

import json
from pathlib import Path


def report(figures: dict[str, object], path: Path | None, *, indent: int | None = 2) -> None:
    """Print ``figures`` as JSON (floats rounded to 4 places) and write them to ``path`` if given."""
    rounded = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in figures.items()}
    text = json.dumps(rounded, indent=indent)
    print(text)
    if path:
        Path(path).write_text(text + "\n")
