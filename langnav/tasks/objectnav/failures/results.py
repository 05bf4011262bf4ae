"""The trajectories of a results file (``--failures-from RESULTS``), checked against the task's episodes."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from langnav.errors import DataError

if TYPE_CHECKING:
    from langnav.tasks.objectnav.search.task import ObjectNavTask


def read_results(task: ObjectNavTask, split: str, path: str | Path) -> tuple[list[np.ndarray], np.ndarray]:
    """Trajectories (global viewpoints) and STOP flags of a split's episodes from a results file
    written by ``langnav eval objectnav --results`` (R2R format). An episode STOPped when it has
    fewer moves than the step limit (the env records every action but STOP). Errors name the file
    and the record: instr_ids that are no episode of the split (and which split or task they may
    belong to), episodes without a trajectory, unknown viewpoints, a wrong start, a jump between
    non-adjacent viewpoints, more moves than the step limit."""
    from langnav.tasks.kit.results import load_results

    file = str(path)
    results = load_results(path)
    world = task.world
    episodes = task.splits[split]
    by_id = {e.episode_id: (s, e) for s, eps in task.splits.items() for e in eps}

    def starts_right(k: str) -> bool:  # the trajectory starts at the start of the episode of that id
        return k in by_id and results[k][0][0] == world.viewpoint_id(by_id[k][1].start)

    ids = {e.episode_id for e in episodes}
    unknown = [k for k in results if k not in ids]
    if unknown:
        head = f"{len(unknown)} of its {len(results)} instr_ids are no episode of objectnav split {split} (first: {', '.join(unknown[:3])})"
        if all(starts_right(k) for k in unknown):
            others = Counter(by_id[k][0] for k in unknown)
            listed = ", ".join(f"{s} ({n})" for s, n in others.most_common())
            raise DataError(f"{head}; they are episodes of {listed}: pass --split {others.most_common(1)[0][0]}", file=file)
        strangers = sum(k not in by_id for k in unknown)
        why = f"{strangers} are no objectnav episode of this config at all" if strangers else "their trajectories do not start where the objectnav episodes of those ids start"
        raise DataError(f"{head}; {why}: is it a results file of another task, or of another config (checkpoint)?", file=file)
    wrong = [k for k in results if not starts_right(k)]
    if wrong:
        e = by_id[wrong[0]][1]
        raise DataError(
            f"{len(wrong)} of its {len(results)} trajectories do not start at their objectnav episode's start (instr_id {wrong[0]} starts at {results[wrong[0]][0][0]}, "
            f"the episode at {world.viewpoint_id(e.start)} in {e.scan}): a results file of another task, or of another config (checkpoint)?", file=file,
        )  # fmt: skip
    missing = [e.episode_id for e in episodes if e.episode_id not in results]
    if missing:
        raise DataError(f"{len(missing)} of the {len(episodes)} episodes of split {split} have no trajectory (first: {', '.join(missing[:3])}); write the results of the whole split (--split {split} --results FILE)", file=file)
    max_steps = task.config.task.max_steps
    trajectories, stopped = [], []
    for e in episodes:
        traj = results[e.episode_id]
        rec = f"instr_id {e.episode_id}"
        try:
            g = np.array([world.global_index(e.scan, step[0], file=file, record=rec) for step in traj], np.int64)
        except DataError as err:
            raise DataError(f"{err.fault}: not a trajectory of this objectnav config's houses (a results file of another task or config?)", file=file, record=rec) from None
        k = world.first_jump(g, allow_repeats=True)
        if k is not None:
            raise DataError(f"step {k + 1} moves between non-adjacent viewpoints {traj[k][0]} -> {traj[k + 1][0]}", file=file, record=rec)
        if len(g) - 1 > max_steps:
            raise DataError(f"{len(g) - 1} actions, more than this config's step limit (task.max_steps {max_steps}): results of another config?", file=file, record=rec)
        trajectories.append(g)
        stopped.append(len(g) - 1 < max_steps)
    return trajectories, np.array(stopped, bool)
