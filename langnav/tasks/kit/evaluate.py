"""Score R2R results against episodes: the library call behind ``langnav eval r2r``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.metrics import episode_metrics, summarize
from langnav.tasks.kit.episode_results import EpisodeResults
from langnav.tasks.kit.episodes import R2REpisode, episode_indices
from langnav.tasks.kit.results import Trajectory, check_trajectories, match_results
from langnav.world import World


@dataclass
class Evaluation:
    """Summary metrics, per-episode metrics and the ids that could not be paired."""

    summary: dict[str, float]
    per_episode: dict[str, np.ndarray]
    instr_ids: list[str]
    missing: list[str] = field(default_factory=list)
    unknown: list[str] = field(default_factory=list)

    def episode_results(self, *, prefix: str = "", record: str = "") -> EpisodeResults:
        """The per-episode results of the scored episodes (:mod:`langnav.tasks.kit.episode_results`):
        ids the instr_ids, one column per R2R metric, NE … CLS, named ``prefix`` + its key, whose
        mean is that figure of :attr:`summary`."""
        return EpisodeResults.of(self.instr_ids, {prefix + key: values for key, values in self.per_episode.items()}, record=record)


def evaluate_results(
    world: World,
    episodes: list[R2REpisode],
    results: dict[str, Trajectory],
    *,
    success_radius: float,
    file: str = "<results>",
    allow_partial: bool = False,
) -> Evaluation:
    """Validate results against episodes and graphs, then compute every R2R metric."""
    scored, missing, unknown = match_results(results, episodes, file=file, allow_partial=allow_partial)
    if not scored:
        raise LangnavError(f"{file}: no trajectory matches an episode of the data; nothing to score")
    no_ref = [e.instr_id for e in scored if not e.has_reference]
    if no_ref:
        raise LangnavError(
            f"episode {no_ref[0]} (and {len(no_ref) - 1} more) has only a start viewpoint: "
            "this split has no reference paths to score against"
        )
    trajectories = check_trajectories(world, scored, results, file=file)
    _, _, refs = episode_indices(world, scored)
    per = episode_metrics(world, refs, trajectories, success_radius=success_radius)
    return Evaluation(summarize(per), per, [e.instr_id for e in scored], missing, unknown)


def format_table(summary: dict[str, float], title: str = "") -> str:
    """A two-row text table of summary metrics (fractions as %, lengths in m)."""
    cells = []
    for key, value in summary.items():
        if key == "n":
            cells.append((key, f"{int(value)}"))
        elif key in ("NE", "TL"):
            cells.append((key, f"{value:.2f}"))
        else:
            cells.append((key, f"{100 * value:.1f}"))
    widths = [max(len(k), len(v)) for k, v in cells]
    head = "  ".join(k.rjust(w) for (k, _), w in zip(cells, widths))
    row = "  ".join(v.rjust(w) for (_, v), w in zip(cells, widths))
    lines = [title] if title else []
    return "\n".join(lines + [head, row])
