"""The pictures of a report, as PNG bytes: learning curves (one panel per group of logged
columns, several runs overlaid) and top-down maps of episodes.

Curves come from ``log.csv`` (losses, training rates, reward terms) and ``eval.csv`` (each
evaluated split's metrics), against ``env_steps`` where a run logs it, else the iteration. A map
is the house the episode ran in: for the procedural houses the generator's own drawing (rooms,
walls, furniture and objects; :func:`langnav.world.houses.render.render_house`), for a real
world its navigation graph from the connectivity file; the trajectory is drawn from a green start
to a red end.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from langnav.report.runs import Run

X_KEYS = ("env_steps", "iteration")
SKIP = {"iteration", "env_steps", "stage", "lr"}
GROUPS = (
    ("losses", lambda c: "loss" in c),
    ("reward terms", lambda c: c.startswith("reward/")),
    ("throughput", lambda c: c.endswith("_per_s")),
    ("training success", lambda c: c.endswith(("SR", "SPL", "accuracy"))),
    ("counts", lambda c: c.endswith(("episodes", "_n", "steps"))),
)
"""Panels of the training log: a column joins the first group whose test it passes."""
EVAL_METRICS = ("SR", "SPL", "nDTW", "accuracy", "balanced_accuracy", "NE", "DTS", "BLEU")
"""Evaluation metrics drawn, where a run has them (one panel each, every split a line)."""


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _x(rows: list[dict]) -> tuple[str, np.ndarray]:
    key = next((k for k in X_KEYS if rows and all(isinstance(r.get(k), float) for r in rows)), None)
    if key is None:
        return "row", np.arange(len(rows), dtype=float)
    return key, np.array([r[key] for r in rows])


def _numeric_columns(rows: list[dict]) -> list[str]:
    cols = [c for c in (rows[0] if rows else {}) if c not in SKIP and "/n" != c[-2:]]
    return [c for c in cols if all(isinstance(r.get(c), float) for r in rows)]


def training_curves(runs: Sequence[Run]) -> bytes | None:
    """One panel per group of :data:`GROUPS` with the runs' logged columns overlaid (None: no log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels: dict[str, list[tuple[str, str, np.ndarray, np.ndarray]]] = {}
    for run in runs:
        if not run.log:
            continue
        xname, x = _x(run.log)
        for col in _numeric_columns(run.log):
            group = next((g for g, test in GROUPS if test(col)), "other")
            y = np.array([r[col] for r in run.log])
            panels.setdefault(group, []).append((f"{run.name}: {col}" if len(runs) > 1 else col, xname, x, y))
    if not panels:
        return None
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.2), squeeze=False)
    for ax, (group, lines) in zip(axes[0], panels.items()):
        for label, xname, x, y in lines[:12]:
            ax.plot(x, y, label=label, lw=1.2)
        ax.set_title(group)
        ax.set_xlabel(lines[0][1])
        ax.legend(fontsize=6)
        ax.grid(alpha=0.3)
    return _png(fig)


def eval_curves(runs: Sequence[Run]) -> bytes | None:
    """One panel per metric of :data:`EVAL_METRICS`, a line per run and split (None: no evaluations)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels: dict[str, list[tuple[str, np.ndarray, np.ndarray]]] = {}
    xname = "iteration"
    for run in runs:
        if not run.evals:
            continue
        xname, x = _x(run.evals)
        for col in _numeric_columns(run.evals):
            split, _, metric = col.rpartition("/")
            if metric in EVAL_METRICS and split:
                y = np.array([r[col] for r in run.evals])
                panels.setdefault(metric, []).append((f"{run.name} {split}" if len(runs) > 1 else split, x, y))
    if not panels:
        return None
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.2), squeeze=False)
    for ax, (metric, lines) in zip(axes[0], panels.items()):
        for label, x, y in lines:
            ax.plot(x, y, marker="o", ms=3, label=label, lw=1.2)
        ax.set_title(metric)
        ax.set_xlabel(xname)
        ax.legend(fontsize=6)
        ax.grid(alpha=0.3)
    return _png(fig)


def graph_map(positions: np.ndarray, edges: np.ndarray, trajectory: Sequence[int], reference: Sequence[int] = (), goals: Sequence[int] = (), *,
              size: int = 520) -> bytes:  # fmt: skip
    """A top-down drawing of a navigation graph (viewpoints grey, edges light) with a trajectory of
    local viewpoint indices over its reference path (light blue) and goals (blue rings), for worlds
    without a floor plan; PNG bytes."""
    import cv2

    xy = positions[:, :2]
    lo, hi = xy.min(0) - 1.0, xy.max(0) + 1.0
    scale = (size - 20) / float(max(hi - lo))
    h = int((hi[1] - lo[1]) * scale) + 20
    w = int((hi[0] - lo[0]) * scale) + 20

    def px(p) -> tuple[int, int]:
        return int((p[0] - lo[0]) * scale) + 10, int((hi[1] - p[1]) * scale) + 10

    img = np.full((h, w, 3), 255, np.uint8)
    for u, v in edges:
        cv2.line(img, px(xy[u]), px(xy[v]), (215, 215, 215), 1)
    for p in xy:
        cv2.circle(img, px(p), 2, (120, 120, 120), -1)
    from langnav.world.houses.render import GOAL_COLOUR, REFERENCE_COLOUR

    r = [int(v) for v in reference]
    for a, b in zip(r[:-1], r[1:]):
        cv2.line(img, px(xy[a]), px(xy[b]), REFERENCE_COLOUR, 5)
    for g in goals:
        cv2.circle(img, px(xy[int(g)]), 8, GOAL_COLOUR, 2)
    t = [int(v) for v in trajectory]
    for a, b in zip(t[:-1], t[1:]):
        cv2.line(img, px(xy[a]), px(xy[b]), (40, 40, 220), 2)
    if t:
        cv2.circle(img, px(xy[t[0]]), 6, (40, 170, 40), -1)
        cv2.circle(img, px(xy[t[-1]]), 6, (40, 40, 220), -1)
    return _encode(img)


def _encode(img: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def house_map(house, trajectory: Sequence[int], reference: Sequence[int] = (), goals: Sequence[int] = ()) -> bytes:
    """A procedural house's plan with a trajectory of local viewpoint indices, its reference path
    and goals; PNG bytes."""
    from langnav.world.houses.render import render_house

    img = render_house(house, trajectory=list(trajectory), reference=list(reference), goals=list(goals))
    used = [int(house.vp_floor[int(v)]) for v in (*trajectory, *reference)]
    if used and house.plan.floors > 1:  # only the floors the episode walks (the map stays legible)
        width = img.shape[1] // house.plan.floors
        img = img[:, min(used) * width : (max(used) + 1) * width]
    return _encode(img)
