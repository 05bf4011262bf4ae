"""The REPL session every task's ``langnav repl`` builds on: the agent's pose in a one-house world,
the shared pose, map and leaving commands, and the hooks a task's session fills in.

``langnav repl`` (:mod:`langnav.cli.repl`) reads lines and prints replies; what a line means is the
session's. A task's session (``langnav/tasks/<task>/repl.py``) subclasses :class:`Session`, is
declared with :func:`~langnav.tasks.commands.register_session` and sets

* ``task_name``, ``what``, ``example``: the task whose checkpoints it runs, what such a checkpoint is
  ("an R2R follower") and what to type; the CLI's ``--task`` help and its errors are built from them;
* ``flags``: the ``langnav repl`` flags it reads (:class:`Flag`; flags several sessions read are the
  shared constants below). A flag of another session given to this one is an error
  (:meth:`Session.refuse`; ``refusals`` say why for the flags a user may well try);
* :meth:`Session.load` (read the checkpoint, build the world and the model) and
  :meth:`Session.follow` (answer a line that is not a ``:command``), and ``help_text``.

A session may extend the command table (:meth:`Session.plain_commands`, :meth:`Session.commands`),
replace :meth:`Session.status` (``:where`` and the banner), :meth:`Session.begin` (the state once
loaded) and :meth:`Session.default_start`; one without a pose (``navigates = False``) answers the pose
commands with ``no_pose``. Commands: ``:help``, ``:where``, ``:go K``, ``:goto VIEWPOINT``,
``:turn DEGREES``, ``:reset``, ``:map [FILE]``, ``:quit``. A command whose argument cannot be
honoured raises a :class:`LangnavError` with one line to print.
"""

from __future__ import annotations

import argparse
import io
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TextIO

import numpy as np

from langnav.config import Seed, flag_type
from langnav.errors import LangnavError

POSE_HELP = """  :go K           step to neighbour K of the :where list
  :goto VIEWPOINT stand at a viewpoint (its id or a unique start of it)
  :turn DEGREES   turn in place (positive turns right)
  :reset          back to the start viewpoint
  :map [FILE]     save a top-down map of the last trajectory (.png, .jpg or .bmp; default repl_map.png)
  :help           this text
  :quit           leave (also Ctrl-D)"""
"""The pose, map and leaving commands every navigating session shares (the end of its help)."""

POSE_COMMANDS = (":go", ":goto", ":turn", ":reset", ":map")
"""The pose commands, which a session without a pose (``navigates = False``) does not have."""
QUIT_COMMANDS = (":quit", ":q", ":exit")
DEFAULT_MAP = "repl_map.png"
MAX_LINE_CHARS = 10_000
"""Longest input line read (an instruction of R2R length has about 30 words, 200 characters)."""
ECHO_CHARS = 40
"""How much of a bad argument an error message repeats."""
ACTION_NAMES = ("STOP", "turn left", "turn right", "look up", "look down", "forward")
"""Low-level actions by id (:class:`~langnav.env.batch.LowLevelAction`), as step logs print them."""


@dataclass(frozen=True, eq=False)
class Flag:
    """A ``langnav repl`` flag a session reads (a flag several sessions read is one shared object)."""

    option: str
    """``--house-seed``."""
    help: str
    """Its help; the CLI adds which tasks' sessions read it."""
    type: Callable[[str], Any] | None = None
    default: Any = None

    @property
    def dest(self) -> str:
        """The attribute of the parsed flags."""
        return self.option.lstrip("-").replace("-", "_")

    def given(self, args: argparse.Namespace) -> bool:
        """Whether ``args`` sets this flag (to other than its default)."""
        return getattr(args, self.dest, self.default) != self.default


def missing_policy(text: str) -> str:
    """An argparse ``type=`` for ``--features-missing`` (:data:`~langnav.features.base.MissingPolicy`)."""
    if text not in ("error", "zeros"):
        raise argparse.ArgumentTypeError(f"expects error or zeros, got {text[:ECHO_CHARS]!r}")
    return text


START = Flag("--start", "start viewpoint id (default: the first viewpoint)")
HOUSE_SEED = Flag("--house-seed", "seed of the procedural house", type=flag_type(Seed), default=0)
CONNECTIVITY = Flag("--connectivity", "real scans: connectivity folder", type=Path)
SCAN = Flag("--scan", "real scans: scan id")
FEATURES = Flag("--features", "TSV / HDF5 features for real scans (default: geometry-only)", type=Path)
FEATURES_MISSING = Flag("--features-missing", "with --features: a viewpoint the file lacks is an error (error) or zero features (zeros)",
                        type=missing_policy, default="error")  # fmt: skip
REAL_SCAN_FLAGS = (CONNECTIVITY, SCAN, FEATURES, FEATURES_MISSING)
"""The flags of a session on a real scan (:meth:`Session.save_map` draws one too)."""


class Session:
    """A REPL's state: a one-house world (``world``, and ``house`` when procedural), the agent's
    pose and last trajectory; the task's model and what it needs (see the module docstring)."""

    task_name: ClassVar[str] = ""
    """The task whose checkpoints this session runs (its ``--task`` name; ``self.task`` is the
    session's :class:`~langnav.tasks.base.Task` once loaded)."""
    checkpoint_task: ClassVar[str] = ""
    """The task of the ``--checkpoint`` it runs when not its own (``find`` runs an object-search
    policy's, whose houses it searches, with the other components as flags); "" for its own."""
    what: ClassVar[str] = ""
    """What such a checkpoint is, with its article: "an R2R follower"."""
    example: ClassVar[str] = ""
    """What a user types, quoted: '"go to the kitchen"'."""
    flags: ClassVar[tuple[Flag, ...]] = (START,)
    """The ``langnav repl`` flags this session reads."""
    refusals: ClassVar[dict[Flag, str]] = {}
    """Why this session does not read a flag another session reads (``{option}``: its name), for
    the flags a user may well try here; the others get :meth:`refuse`'s general line."""
    help_text: ClassVar[str] = "commands:\n" + POSE_HELP
    """What ``:help`` prints."""
    navigates: ClassVar[bool] = True
    """Whether the session has a pose (``:go``, ``:goto``, ``:turn``, ``:reset``, ``:map``)."""
    no_pose: ClassVar[str] = "this REPL has no pose"
    """Why the pose commands are not available (when ``navigates`` is False)."""

    def __init__(self, args: argparse.Namespace, out: TextIO = sys.stdout) -> None:
        self.out = out
        self.house = None
        self.check_flags(args)
        self.load(args)
        self.begin(args)

    # ----- hooks --------------------------------------------------------------------------------
    def load(self, args: argparse.Namespace) -> None:
        """Read the checkpoint; build the world (``self.world``), what the model needs and the model."""
        raise NotImplementedError

    def follow(self, text: str) -> str:
        """The reply to a line that is not a ``:command`` (run the agent on it)."""
        raise NotImplementedError

    def begin(self, args: argparse.Namespace) -> None:
        """The state once loaded: the agent at ``--start`` (or :meth:`default_start`)."""
        start = getattr(args, "start", None)
        self.start = self.world.scans[0].local_index(start) if start else self.default_start()
        self.reset()

    def refuse(self, flag: Flag) -> str:
        """The error for ``flag``, which this session does not read: its :attr:`refusals` line, or
        which sessions read it."""
        from langnav.tasks.commands import sessions

        if flag in self.refusals:
            return self.refusals[flag].format(option=flag.option)
        readers = [cls for cls in sessions().values() if flag in cls.flags]
        what = " or ".join(f"{cls.what} checkpoint (--task {cls.task_name})" for cls in readers) or "no session"
        return f"{flag.option} is read with {what}; this is {self.what} checkpoint (--task {self.task_name}), which does not read it"

    @classmethod
    def wrong_checkpoint(cls, path: str | Path, held: Any) -> str:
        """The error for a checkpoint of task ``held`` given to this session: which ``--task`` runs it."""
        from langnav.tasks.commands import sessions

        known = sessions()
        hint = f"; run it with --task {held}" if held in known else f"; langnav repl has no session for it (sessions: {', '.join(known)})"
        return f"{path}: not {cls.what} checkpoint: it holds a {held!r} model{hint}"

    def check_flags(self, args: argparse.Namespace) -> None:
        """Refuse the flags of other sessions that ``args`` sets (:meth:`refuse`)."""
        from langnav.tasks.commands import repl_flags

        for flag, _ in repl_flags():
            if flag not in self.flags and flag.given(args):
                raise LangnavError(self.refuse(flag))

    def plain_commands(self) -> dict[str, Callable[[], str]]:
        """The ``:commands`` that take no argument."""
        plain: dict[str, Callable[[], str]] = {":help": lambda: self.help_text, ":where": self.status}
        if self.navigates:
            plain[":reset"] = self.reset_reply
        return plain

    def commands(self) -> dict[str, Callable[[str], str]]:
        """The ``:commands`` that read the rest of the line."""
        if not self.navigates:
            return {}
        return {":go": self.go, ":goto": self.goto, ":turn": self.turn, ":map": lambda rest: self.save_map(Path(rest or DEFAULT_MAP))}

    # ----- the pose -----------------------------------------------------------------------------
    def default_start(self) -> int:
        """Where the agent starts without ``--start``: the first viewpoint with a neighbour."""
        return int(np.argmax(self.world.scans[0].degree > 0))

    def reset(self) -> None:
        """Put the agent back at the start, facing its first neighbour."""
        self.stand(self.start)

    def reset_reply(self) -> str:
        """``:reset``."""
        self.reset()
        return "back at the start\n" + self.where()

    def stand(self, v: int) -> None:
        """Put the agent at local viewpoint ``v``, facing its first neighbour; a new trajectory."""
        self.viewpoint = v
        nb = self.world.nbr_heading[v]
        self.heading = float(nb[0]) if self.world.degree[v] else 0.0
        self.trajectory = [v]

    def go(self, arg: str) -> str:
        """``:go K``: step to the K-th neighbour of :meth:`where`, facing the way it went."""
        v = self.viewpoint
        degree = int(self.world.degree[v])
        if degree == 0:
            raise LangnavError(":go: this viewpoint has no navigable neighbour; use :goto or :reset")
        k = integer(arg, ":go K", f"1..{degree}")
        if not 1 <= k <= degree:
            raise LangnavError(f":go K: neighbour {k} is not in 1..{degree} (see :where)")
        self.viewpoint = int(self.world.neighbours[v, k - 1])
        self.heading = float(self.world.nbr_heading[v, k - 1])
        self.trajectory.append(self.viewpoint)
        return self.where()

    def goto(self, arg: str) -> str:
        """``:goto VIEWPOINT``: stand at a viewpoint given by its id or a unique start of it."""
        if not arg:
            raise LangnavError(":goto needs a VIEWPOINT id (see :where for the current one)")
        scan = self.world.scans[0]
        if arg in scan.index:
            v = scan.index[arg]
        else:
            hits = [i for i, vp in enumerate(scan.viewpoints) if str(vp).startswith(arg)]
            if len(hits) != 1:
                what = "no viewpoint id starts" if not hits else f"{len(hits)} viewpoint ids start"
                raise LangnavError(f":goto: {what} with {echo(arg)} in scan {scan.name}")
            v = hits[0]
        self.stand(v)
        return self.where()

    def turn(self, arg: str) -> str:
        """``:turn DEGREES``: turn in place, positive to the right."""
        if not arg:
            raise LangnavError(":turn needs DEGREES (positive turns right, e.g. :turn 90)")
        try:
            degrees = float(arg)
        except ValueError:
            degrees = math.nan
        if not math.isfinite(degrees):
            raise LangnavError(f":turn DEGREES: {echo(arg)} is not a finite number of degrees")
        self.heading = (self.heading + math.radians(degrees)) % (2 * math.pi)
        return self.where()

    def room(self, v: int) -> str:
        """Room type of viewpoint ``v`` (procedural) or '' for real scans."""
        return self.house.room_type(v) if self.house is not None else ""

    def where(self) -> str:
        """A description of the agent's pose and its navigable neighbours."""
        v = self.viewpoint
        scan = self.world.scans[0]
        lines = [f"at viewpoint {scan.viewpoints[v]}" + (f" in the {self.room(v)}" if self.house else "") + f", heading {math.degrees(self.heading) % 360:.0f}°"]
        for k in range(int(self.world.degree[v])):
            n = int(self.world.neighbours[v, k])
            rel = (math.degrees(self.world.nbr_heading[v, k] - self.heading) + 180) % 360 - 180
            side = "ahead" if abs(rel) < 30 else ("right" if rel > 0 else "left") if abs(rel) < 150 else "behind"
            extra = f", {self.room(n)}" if self.house else ""
            lines.append(f"  {k + 1}. {self.world.nbr_distance[v, k]:.1f} m {side} ({rel:+.0f}°{extra})")
        return "\n".join(lines)

    def status(self) -> str:
        """What ``:where`` (and the banner) prints: :meth:`where`."""
        return self.where()

    def save_map(self, path: Path) -> str:
        """Write a top-down PNG of the house (or scan graph) with the last trajectory."""
        from langnav.io import write_bytes

        image_path(path, ":map")
        if self.house is not None:
            from langnav.world.houses.render import render_house

            render_house(self.house, path, trajectory=self.trajectory)
        else:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            scan = self.world.scans[0]
            pos = scan.positions
            fig, ax = plt.subplots(figsize=(8, 8))
            for u, v in scan.edges:
                ax.plot(pos[[u, v], 0], pos[[u, v], 1], color="0.7", lw=0.6)
            ax.scatter(pos[:, 0], pos[:, 1], s=6, color="0.4")
            t = np.array(self.trajectory)
            ax.plot(pos[t, 0], pos[t, 1], color="red", lw=2)
            ax.scatter(pos[t[:1], 0], pos[t[:1], 1], s=60, color="green", zorder=3)
            ax.set_aspect("equal")
            ax.set_title(f"{scan.name} (geometry-only)")
            buffer = io.BytesIO()
            try:
                fig.savefig(buffer, dpi=100, format=path.suffix.lower().lstrip(".").replace("jpg", "jpeg"))
            finally:
                plt.close(fig)
            write_bytes(path, buffer.getvalue())
        return f"saved map to {path}"

    # ----- one line -----------------------------------------------------------------------------
    def handle(self, line: str) -> str | None:
        """Answer one input line; None means quit. A command that cannot be honoured raises a
        :class:`LangnavError` (or an ``OSError`` from an image file) with one line to print."""
        line = line.strip()
        if not line:
            return ""
        if len(line) > MAX_LINE_CHARS:
            raise LangnavError(f"input of {len(line)} characters: at most {MAX_LINE_CHARS} are read")
        if not line.startswith(":"):
            return self.follow(line)
        cmd, _, rest = line.partition(" ")
        rest = rest.strip()
        if cmd in QUIT_COMMANDS:
            no_argument(cmd, rest)
            return None
        plain = self.plain_commands()
        if cmd in plain:
            no_argument(cmd, rest)
            return plain[cmd]()
        table = self.commands()
        if cmd in table:
            return table[cmd](rest)
        if not self.navigates and cmd in POSE_COMMANDS:
            return f"{cmd} is not available here: {self.no_pose} (see :help)"
        return f"unknown command {cut(cmd)}; type :help"


# ----- helpers the sessions share ----------------------------------------------------------------
def image_path(path: Path, command: str) -> str:
    """The lower-cased suffix of an image file a command is to write; a one-line error for a NUL
    in the name or a suffix that is not an image format's."""
    from langnav.world.houses.render import IMAGE_SUFFIXES

    if "\x00" in str(path):
        raise LangnavError(f"{command} FILE: a file name cannot contain a NUL character")
    suffix = path.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise LangnavError(f"{command} FILE: {echo(str(path))} must end in {', '.join(IMAGE_SUFFIXES)}")
    return suffix


def no_argument(cmd: str, rest: str) -> None:
    """A one-line error when a command that takes no argument got one."""
    if rest:
        raise LangnavError(f"{cmd} takes no argument (got {echo(rest)})")


def integer(arg: str, usage: str, valid: str) -> int:
    """``arg`` as an int; a one-line LangnavError saying what ``usage`` expects otherwise."""
    if not arg:
        raise LangnavError(f"{usage}: give a number in {valid}")
    try:
        return int(arg)
    except ValueError:
        raise LangnavError(f"{usage}: {echo(arg)} is not a whole number (valid: {valid})") from None


def cut(text: str) -> str:
    """``text`` cut to :data:`ECHO_CHARS` characters."""
    return text if len(text) <= ECHO_CHARS else text[: ECHO_CHARS - 3] + "..."


def echo(text: str) -> str:
    """``text`` quoted for an error message, cut to :data:`ECHO_CHARS` characters."""
    return repr(cut(text))


def article(word: str) -> str:
    """``a kitchen``, ``an oven``."""
    return f"an {word}" if word[:1] in "aeiou" else f"a {word}"


_WORD = re.compile(r"[a-z0-9]+")


def words(text: str) -> list[str]:
    """The lower-cased words of ``text`` (the tokenizer's tokens without punctuation)."""
    from langnav.text.tokenizer import tokenize

    return [t for t in tokenize(text) if _WORD.fullmatch(t)]


def named_phrases(text: str, phrases: Sequence[str]) -> list[str]:
    """Phrases of ``phrases`` that ``text`` names, in order of first mention, without repeats.

    Words are matched lower-cased, ignoring punctuation ("Living-room" names "living room"); at
    each word the longest phrase starting there wins, so "living room" is one phrase, not a
    "room" of another."""
    said = words(text)
    names = sorted(((tuple(words(t)), t) for t in phrases), key=lambda p: -len(p[0]))
    found: list[str] = []
    i = 0
    while i < len(said):
        for name, t in names:
            if name and tuple(said[i : i + len(name)]) == name:
                if t not in found:
                    found.append(t)
                i += len(name)
                break
        else:
            i += 1
    return found
