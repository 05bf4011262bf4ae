"""Settings of the R2R task shared by evaluation, baselines and (later) training."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from langnav.config import NonNegInt, PosFloat, PosInt


@dataclass
class R2RTaskConfig:
    """R2R task settings."""

    success_radius: PosFloat = 3.0
    """An episode succeeds when the agent stops within this shortest-path distance (m) of the goal."""
    max_steps: PosInt = 30
    """Panoramic actions an agent may take before its episode is truncated."""
    random_min_steps: NonNegInt = 4
    """Fewest moves the random baseline makes (R2R routes have 4–6 edges)."""
    random_max_steps: NonNegInt = 6
    """Most moves the random baseline makes."""

    def invalid_fields(self) -> Iterator[tuple[str, str]]:
        """The random baseline's range of moves must not be empty."""
        if self.random_max_steps < self.random_min_steps:
            yield "random_max_steps", f"must be >= random_min_steps ({self.random_min_steps})"
