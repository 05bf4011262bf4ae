"""Settings of the R2R task shared by evaluation, baselines and (later) training."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class R2RTaskConfig:
    """R2R task settings."""

    success_radius: float = 3.0
    """An episode succeeds when the agent stops within this shortest-path distance (m) of the goal."""
    max_steps: int = 30
    """Panoramic actions an agent may take before its episode is truncated."""
    random_min_steps: int = 4
    """Fewest moves the random baseline makes (R2R routes have 4–6 edges)."""
    random_max_steps: int = 6
    """Most moves the random baseline makes."""
