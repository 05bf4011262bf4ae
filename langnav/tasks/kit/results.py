"""R2R results files: ``[{"instr_id": ..., "trajectory": [[viewpoint, heading, elevation], ...]}]``.

Reading validates the format (headings and elevations must be finite numbers: JSON has no NaN, and
Python's reader would otherwise let ``NaN`` / ``Infinity`` through); :func:`check_trajectories`
checks the trajectories against the episodes and graphs (start at the episode start, every move
along a navigable edge). Writing produces strict JSON, atomically, and refuses non-finite angles.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from langnav.errors import DataError
from langnav.io import read_json, write_json
from langnav.tasks.kit.episodes import R2REpisode
from langnav.world import World

Trajectory = list[list]
"""A trajectory in the results format: ``[[viewpoint_id, heading, elevation], ...]``."""


def load_results(path: str | Path) -> dict[str, Trajectory]:
    """Read a results file into {instr_id: trajectory}, validating its structure."""
    file = str(path)
    items = read_json(path, 'results file: a list of {"instr_id", "trajectory"} objects')
    out: dict[str, Trajectory] = {}
    for i, item in enumerate(items):
        rec = f"item {i}"
        if not isinstance(item, dict) or "instr_id" not in item or "trajectory" not in item:
            raise DataError("expected an object with 'instr_id' and 'trajectory'", file=file, record=rec)
        iid = item["instr_id"]
        if not isinstance(iid, str):
            raise DataError("'instr_id' must be a string like \"123_0\"", file=file, record=rec)
        rec = f"item {i} (instr_id {iid})"
        if iid in out:
            raise DataError("duplicate instr_id", file=file, record=rec)
        traj = item["trajectory"]
        if not isinstance(traj, list) or not traj:
            raise DataError("'trajectory' must be a non-empty list", file=file, record=rec)
        for t, step in enumerate(traj):
            fault = _step_fault(step)
            if fault:
                raise DataError(f"trajectory step {t} {fault}", file=file, record=rec)
        out[iid] = traj
    return out


def _step_fault(step: object) -> str | None:
    """What is wrong with one ``[viewpoint_id, heading, elevation]`` step, or None."""
    if not (
        isinstance(step, list)
        and len(step) == 3
        and isinstance(step[0], str)
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in step[1:])
    ):
        return "must be [viewpoint_id, heading, elevation]"
    for name, x in zip(("heading", "elevation"), step[1:]):
        if isinstance(x, int) and abs(x) > 1e300 or not math.isfinite(x):  # (a huge int would overflow isfinite)
            return f"has a non-finite {name} ({x!r:.40}); angles are finite numbers of radians"
    return None


def _finite_angles(step: object) -> bool:
    try:
        return len(step) == 3 and all(math.isfinite(float(x)) for x in step[1:])  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return False


def write_results(path: str | Path, results: dict[str, Trajectory]) -> None:
    """Write {instr_id: trajectory} as an R2R results file (strict JSON, atomically)."""
    for iid, traj in results.items():
        for t, step in enumerate(traj):
            if not _finite_angles(step):
                raise DataError(
                    f"trajectory step {t} ({step!r:.80}) needs a finite heading and elevation; nothing written",
                    file=str(path), record=f"instr_id {iid}",
                )
    items = [{"instr_id": k, "trajectory": v} for k, v in results.items()]
    write_json(path, items)


def match_results(results: dict[str, Trajectory], episodes: list[R2REpisode], *, file: str, allow_partial: bool = False) -> tuple[list[R2REpisode], list[str], list[str]]:
    """Pair results with episodes; returns (episodes scored, missing ids, unknown ids).

    Without ``allow_partial`` any missing or unknown instr_id is a :class:`DataError` listing them.
    """
    known = {e.instr_id for e in episodes}
    missing = [e.instr_id for e in episodes if e.instr_id not in results]
    unknown = [k for k in results if k not in known]
    if (missing or unknown) and not allow_partial:
        parts = []
        if missing:
            parts.append(f"{len(missing)} instr_ids of the data have no trajectory (first: {', '.join(missing[:5])})")
        if unknown:
            parts.append(f"{len(unknown)} instr_ids are not in the data (first: {', '.join(unknown[:5])})")
        raise DataError("; ".join(parts) + " (pass --allow-partial to score the rest)", file=file)
    return [e for e in episodes if e.instr_id in results], missing, unknown


def check_trajectories(world: World, episodes: list[R2REpisode], results: dict[str, Trajectory], *, file: str) -> list[np.ndarray]:
    """Global viewpoint arrays of each episode's trajectory, after checking every move.

    Raises a :class:`DataError` naming the instr_id and the two viewpoints when a trajectory does
    not start at the episode start or jumps between non-adjacent viewpoints.
    """
    out: list[np.ndarray] = []
    for e in episodes:
        traj = results[e.instr_id]
        rec = f"instr_id {e.instr_id}"
        if traj[0][0] != e.path[0]:
            raise DataError(f"trajectory starts at {traj[0][0]} but the episode starts at {e.path[0]}", file=file, record=rec)
        g = np.array([world.global_index(e.scan, step[0], file=file, record=rec) for step in traj], dtype=np.int64)
        k = world.first_jump(g, allow_repeats=True)
        if k is not None:
            raise DataError(f"step {k + 1} moves between non-adjacent viewpoints {traj[k][0]} -> {traj[k + 1][0]}", file=file, record=rec)
        out.append(g)
    return out
