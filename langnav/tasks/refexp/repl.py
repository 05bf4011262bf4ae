"""``langnav repl`` with a referring-expression listener: type an expression, see which object it picks.

The house is procedural (``--house-seed``; the priors of the checkpoint's run). Its scenes are built
as the listener's were (:func:`~langnav.tasks.refexp.data.house_scenes` with the checkpoint's
scene config, both kinds: sparse single views and dense strips of neighbouring views), one scene
shown at a time: where the camera stands and a numbered list of its candidates (category, colour,
size class, where in the image, distance). A line that is not a ``:command`` is a referring
expression ("the small red mug left of the sink"): the listener scores every candidate of the scene
and the ranking is printed with the cosines, its choice marked. Words the listener's vocabulary
lacks read as ``<UNK>``, and the reply says which. Every scene came with the annotator's own
expression and target; ``:answer`` shows them (and what the listener picks on that expression).

Commands: ``:scene [K]``, ``:next``, ``:prev``, ``:answer``, ``:show [FILE]``, ``:help``,
``:quit``. The session has no pose (:class:`langnav.tasks.repl.Session` with ``navigates = False``):
the pose commands say so. A command that cannot be honoured prints one line and the prompt returns.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.commands import register_session
from langnav.tasks.repl import HOUSE_SEED, REAL_SCAN_FLAGS, START, Session, cut, image_path, integer

HELP = """commands (referring expressions):
  <expression>    a referring expression for the current scene (e.g. "the small red mug on the
                  left"); the listener ranks the scene's candidates by cosine and marks its choice
  :scene [K]      show scene K (1..N; also "sparse" or "dense": the first of that kind), or the
                  current one again; :where does the same
  :next, :prev    the next / previous scene (wrapping around)
  :answer         the annotator's own expression and target for this scene
  :show [FILE]    save the view(s) with the numbered boxes (.png, .jpg or .bmp; default refexp_scene.png)
  :help           this text
  :quit           leave (also Ctrl-D)"""

DEFAULT_IMAGE = "refexp_scene.png"
__all__ = ["DEFAULT_IMAGE", "HELP", "RefexpSession", "image_side", "unknown_note"]
SHOWN_UNKNOWN = 8
"""Most unknown words an expression's note lists."""
MASK_SCALE = 4
""":show renders the semantic mask at 1/MASK_SCALE of the image size, then scales it up."""

_BGR_NOTHING, _BGR_FLOOR, _BGR_WALL, _BGR_DOOR = (235, 235, 235), (165, 165, 165), (200, 200, 200), (90, 120, 150)
_BOX, _CHOICE = (0, 215, 255), (0, 0, 230)


def image_side(centre_x: float, width: float) -> str:
    """``left``, ``centre`` or ``right``: the third of an image ``width`` wide holding ``centre_x``."""
    if centre_x < width / 3:
        return "left"
    if centre_x > 2 * width / 3:
        return "right"
    return "centre"


def unknown_note(tokens: list[str], unknown: list[str]) -> str:
    """The note on words the vocabulary lacks, e.g. ``2 of 5 words are not in the listener's
    vocabulary (xyzzy, plugh); they read as <UNK>`` (each unknown word listed once)."""
    n, total = len(unknown), len(tokens)
    distinct = list(dict.fromkeys(unknown))
    shown = ", ".join(cut(w) for w in distinct[:SHOWN_UNKNOWN]) + (f", … {len(distinct) - SHOWN_UNKNOWN} more" if len(distinct) > SHOWN_UNKNOWN else "")
    verb, pronoun = ("is", "it reads") if n == 1 else ("are", "they read")
    return f"{n} of {total} word{'' if total == 1 else 's'} {verb} not in the listener's vocabulary ({shown}); {pronoun} as <UNK>"


@register_session
class RefexpSession(Session):
    """The REPL's state for a referring-expression listener: one house, its scenes, the listener,
    the scene shown and the listener's last choice in it (see the module docstring)."""

    task_name = "refexp"
    what = "a referring-expression listener"
    example = '"the red mug on the left"'
    flags = (HOUSE_SEED,)
    help_text = HELP
    navigates = False
    no_pose = "this REPL shows scenes, not a pose"
    refusals = {
        **dict.fromkeys(REAL_SCAN_FLAGS, "--task refexp builds its scenes in a procedural house (--house-seed): {option} is for real scans"),
        START: "--task refexp shows scenes, not a pose: --start has no use here (move between scenes with :scene K)",
    }

    def begin(self, args: argparse.Namespace) -> None:
        """The first scene, no choice made yet."""
        self.current = 0
        self.last_choice: dict[int, int] = {}
        """Scene index → the candidate the listener last chose there (drawn by :show)."""

    def plain_commands(self) -> dict[str, Callable[[], str]]:
        """``:help``, ``:where`` (the current scene), ``:next``, ``:prev`` and ``:answer``."""
        return {**super().plain_commands(), ":next": lambda: self.step(1), ":prev": lambda: self.step(-1), ":answer": self.answer}

    def commands(self) -> dict[str, Callable[[str], str]]:
        """``:scene [K]`` and ``:show [FILE]``."""
        return {**super().commands(), ":scene": self.go_scene, ":show": lambda rest: self.show(Path(rest or DEFAULT_IMAGE))}

    # ----- loading ----------------------------------------------------------------------------
    def load(self, args: argparse.Namespace) -> None:
        """Read the listener checkpoint; build the house, its scenes and the model."""
        import torch

        from langnav.tasks.base import load_run
        from langnav.tasks.refexp.data import KINDS, house_scenes, to_arrays, visual_dim
        from langnav.tasks.refexp.task import RefexpTask
        from langnav.world.houses import generate_house
        from langnav.world.houses.priors import load_priors

        seed = int(getattr(args, "house_seed", 0) or 0)
        if seed < 0:
            raise LangnavError(f"--house-seed {seed}: a house seed is a whole number >= 0")
        run = load_run(args.checkpoint, RefexpTask, self.what)
        self.task = task = run.task
        self.config = cfg = task.config
        priors = load_priors(cfg.world.priors)
        self.priors = priors
        task.tokenizer = run.tokenizer()
        task.visual_dim = visual_dim(priors)
        task.check_checkpoint(run.extra, str(run.path))
        self.model = run.load_model(task.build_model())
        self.torch = torch

        self.house = generate_house(f"repl{seed}", seed, priors=priors)
        self.world = None
        scene_cfg = dataclasses.replace(cfg.scenes, kinds=list(KINDS))
        rng = np.random.default_rng([cfg.scenes.seed, seed])
        self.scenes = house_scenes(self.house, scene_cfg, rng, priors)
        if not self.scenes:
            raise LangnavError(f"house repl{seed} has no view that sees enough objects for a scene; try another --house-seed")
        self.arrays = to_arrays(self.scenes, {self.house.name: self.house}, scene_cfg, rng, priors)
        self.dense_views = scene_cfg.dense_views

    # ----- scenes -----------------------------------------------------------------------------
    def pose(self, i: int) -> tuple[int, int]:
        """(local viewpoint, heading index 0..11 of the centre view) of scene ``i``."""
        _, v, h = self.scenes[i]["id"].rsplit("_", 2)
        return int(v), int(h)

    def views(self, i: int) -> list[int]:
        """Heading indices (0..11) of the views of scene ``i``, left to right."""
        from langnav.world.geometry import NUM_HEADINGS

        _, h = self.pose(i)
        if self.scenes[i]["kind"] == "sparse":
            return [h]
        half = self.dense_views // 2
        return [(h + dh) % NUM_HEADINGS for dh in range(-half, self.dense_views - half)]

    def candidate(self, i: int, j: int) -> str:
        """Candidate ``j`` of scene ``i``: category (colour, size class), where in the image, distance."""
        s = self.scenes[i]
        o = self.house.objects[int(s["objects"][j])]
        box = s["boxes"][j]
        side = image_side((float(box[0]) + float(box[2])) / 2, float(s["width"]))
        return f"{o.category} ({o.colour}, {o.size}), {side}, {float(s['distance'][j]):.1f} m"

    def status(self) -> str:
        """The current scene: where the camera stands and its numbered candidates."""
        from langnav.world.geometry import NUM_HEADINGS

        i = self.current
        s = self.scenes[i]
        v, h = self.pose(i)
        vp = self.house.scan.viewpoints[v]
        count = len(s["objects"])
        heading = h * 360 // NUM_HEADINGS
        span = f" (the centre of {len(self.views(i))} views side by side)" if s["kind"] == "dense" else ""
        lines = [f"scene {i + 1}/{len(self.scenes)} ({s['kind']}, {count} candidates) at viewpoint {vp} in the {self.house.room_type(v)}, heading {heading}°{span}"]
        width = len(str(count))
        lines += [f"  {j + 1:>{width}}. {self.candidate(i, j)}" for j in range(count)]
        lines.append('type a referring expression (e.g. "the red chair on the left"), or :next, :scene K, :show, :answer, :help')
        return "\n".join(lines)

    def go_scene(self, arg: str) -> str:
        """``:scene [K]``: show scene K (or the first of a kind), or the current one again."""
        from langnav.tasks.refexp.data import KINDS

        n = len(self.scenes)
        if arg in KINDS:
            hits = [i for i, s in enumerate(self.scenes) if s["kind"] == arg]
            if not hits:
                raise LangnavError(f":scene {arg}: this house has no {arg} scene")
            self.current = hits[0]
        elif arg:
            k = integer(arg, ":scene K", f"1..{n}, sparse or dense")
            if not 1 <= k <= n:
                raise LangnavError(f":scene K: scene {k} is not in 1..{n}")
            self.current = k - 1
        return self.status()

    def step(self, delta: int) -> str:
        """``:next`` / ``:prev``: the neighbouring scene, wrapping around."""
        self.current = (self.current + delta) % len(self.scenes)
        return self.status()

    # ----- the listener -----------------------------------------------------------------------
    def scores(self, text: str) -> tuple[np.ndarray, list[str], list[str]]:
        """Cosine of each candidate of the current scene with ``text``; its tokens and the unknown ones."""
        from langnav.text.tokenizer import tokenize
        from langnav.text.vocab import UNK

        tokenizer = self.task.tokenizer
        tokens = tokenize(text)
        limit = self.config.text.max_length
        if len(tokens) + 1 > limit:  # (+1: the end token)
            raise LangnavError(f"expression of {len(tokens)} tokens: the listener reads at most {limit - 1}; shorten it")
        unknown = [t for t in tokens if t not in tokenizer.index or t == UNK]
        ids, lengths = self.task.encode([text])
        i = self.current
        k = int(self.arrays.count[i])
        t = self.torch
        with t.no_grad():
            cos = self.model.scores(
                t.from_numpy(ids),
                t.from_numpy(lengths),
                t.from_numpy(self.arrays.visual[i : i + 1, :k]),
                t.from_numpy(self.arrays.location[i : i + 1, :k]),
                t.from_numpy(self.arrays.mask[i : i + 1, :k]),
            )[0].numpy()
        return cos.astype(np.float64), tokens, unknown

    def refer(self, text: str) -> str:
        """Rank the current scene's candidates for a referring expression."""
        cos, tokens, unknown = self.scores(text)
        i = self.current
        order = np.argsort(-cos, kind="stable")
        choice = int(order[0])
        self.last_choice[i] = choice
        width = len(str(len(cos)))
        lines = [f"ranking of the {len(cos)} candidates of scene {i + 1} (cosine with the expression):"]
        for rank, j in enumerate(order, 1):
            mark = "  <- the listener's choice" if rank == 1 else ""
            lines.append(f"  {rank:>{width}}. candidate {j + 1:>{width}}  {cos[j]:+.3f}  {self.candidate(i, int(j))}{mark}")
        lines.append(f"the listener's choice: candidate {choice + 1}, the {self.candidate(i, choice)}")
        if unknown:
            lines.append(unknown_note(tokens, unknown))
        return "\n".join(lines)

    def answer(self) -> str:
        """``:answer``: the annotator's expression and target for the current scene."""
        i = self.current
        s = self.scenes[i]
        t = int(s["target"])
        cos, _, _ = self.scores(s["expression"])
        pick = int(np.argmax(cos))
        verdict = "right" if pick == t else f"wrong; the target scores {cos[t]:+.3f}"
        return "\n".join(
            [
                f"the annotator's expression for scene {i + 1}: \"{s['expression']}\"",
                f"its target: candidate {t + 1}, the {self.candidate(i, t)}",
                f"on that expression the listener picks candidate {pick + 1} ({cos[pick]:+.3f}): {verdict}",
            ]
        )

    # ----- the picture ------------------------------------------------------------------------
    def image(self, i: int) -> np.ndarray:
        """BGR image of scene ``i``: each view's semantic mask side by side, numbered boxes drawn."""
        import cv2

        from langnav.tasks.refexp.data import HORIZON
        from langnav.world.houses.perception import IMAGE_H, IMAGE_W, MASK_DOOR, MASK_FLOOR, MASK_NOTHING, MASK_OBJECT_BASE, MASK_WALL, semantic_mask

        palette = np.zeros((256, 3), np.uint8)
        palette[MASK_NOTHING], palette[MASK_FLOOR], palette[MASK_WALL], palette[MASK_DOOR] = _BGR_NOTHING, _BGR_FLOOR, _BGR_WALL, _BGR_DOOR
        for c in range(len(self.priors.categories)):  # a fixed pale hue per category
            hsv = np.array([[[(c * 47) % 180, 90, 220]]], np.uint8)
            palette[MASK_OBJECT_BASE + c] = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0]
        v, _ = self.pose(i)
        panels = []
        for h in self.views(i):
            mask = semantic_mask(self.house, v, HORIZON + h, size=(IMAGE_W // MASK_SCALE, IMAGE_H // MASK_SCALE), priors=self.priors)
            panels.append(cv2.resize(palette[mask], (IMAGE_W, IMAGE_H), interpolation=cv2.INTER_NEAREST))
        img = np.ascontiguousarray(np.concatenate(panels, axis=1))
        for k in range(1, len(panels)):
            cv2.line(img, (k * IMAGE_W, 0), (k * IMAGE_W, IMAGE_H - 1), (60, 60, 60), 1)
        s = self.scenes[i]
        chosen = self.last_choice.get(i)
        for j, box in enumerate(np.asarray(s["boxes"], np.float64)):
            x0, y0, x1, y1 = (int(round(float(b))) for b in box)
            colour, thick = (_CHOICE, 3) if j == chosen else (_BOX, 2)
            cv2.rectangle(img, (x0, y0), (max(x1, x0 + 1), max(y1, y0 + 1)), colour, thick)
            label = str(j + 1)
            (tw, th), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 2)
            lx, ly = min(max(x0, 0), img.shape[1] - tw - 4), max(y0, th + base + 2)
            cv2.rectangle(img, (lx, ly - th - base - 2), (lx + tw + 4, ly), colour, -1)
            cv2.putText(img, label, (lx + 2, ly - base), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2, cv2.LINE_AA)
        return img

    def show(self, path: Path) -> str:
        """``:show [FILE]``: write the current scene's image."""
        import cv2

        from langnav.io import write_bytes

        suffix = image_path(path, ":show")
        img = self.image(self.current)
        ok, buf = cv2.imencode(suffix, img)
        if not ok:
            raise LangnavError(f":show FILE: could not encode the scene as {suffix}")
        write_bytes(path, buf.tobytes())
        n = len(self.scenes[self.current]["objects"])
        chosen = "; the listener's last choice in red" if self.current in self.last_choice else ""
        return f"saved scene {self.current + 1} ({img.shape[1]}×{img.shape[0]}, {n} numbered boxes{chosen}) to {path}"

    def follow(self, text: str) -> str:
        """A line that is not a ``:command`` is a referring expression: :meth:`refer`."""
        return self.refer(text)
