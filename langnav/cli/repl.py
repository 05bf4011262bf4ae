"""``langnav repl``: type instructions, watch a trained follower move through a house.

The house is procedural (``--house-seed``) or a real scan (``--connectivity DIR --scan NAME``).
With ``--task roomnav`` the checkpoint is a RoomNav navigator and a line names a room to go to
("go to the kitchen"; :mod:`langnav.cli.repl_roomnav`); with ``--task objectnav`` an object-search
agent and a line names an object to find ("find a toilet", in the checkpoint's own houses,
``--house NAME``; :mod:`langnav.cli.repl_objectnav`); the pose commands are the same. With
``--task refexp`` a listener ranks the objects of a scene (:mod:`langnav.cli.repl_refexp`).
Commands: ``:help``, ``:where``, ``:go K``, ``:goto VIEWPOINT``, ``:turn DEGREES``, ``:reset``,
``:map [FILE]``, ``:quit``; anything else is an instruction. No input crashes it: a command whose
argument cannot be honoured (a missing or extra argument, a bad number, an index out of range, an
unknown viewpoint, an unwritable map file), undecodable bytes, Ctrl-C, and even a bug each print
one line and the prompt returns; only ``:quit`` and the end of input (Ctrl-D) leave.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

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
"""The pose, map and leaving commands every navigating REPL session shares (the end of its help)."""

HELP = """commands:
  <instruction>   run the agent on it from where it stands (e.g. "walk into the hallway and stop")
  :where          where the agent is: room, heading, navigable neighbours
""" + POSE_HELP

MAX_LINE_CHARS = 10_000
"""Longest input line read (an instruction of R2R length has about 30 words, 200 characters)."""
ECHO_CHARS = 40
"""How much of a bad argument an error message repeats."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``repl``."""
    p = sub.add_parser("repl", help="type instructions and watch a trained follower (or RoomNav navigator, object-search agent) move")
    p.add_argument("--task", choices=("r2r", "roomnav", "refexp", "objectnav"), default="r2r", help="what the checkpoint is: an R2R follower (default), a RoomNav navigator (type \"go to the kitchen\"), a referring-expression listener (type \"the red mug on the left\") or an object-search agent (type \"find a toilet\")")
    p.add_argument("--checkpoint", type=Path, required=True, help="follower checkpoint (RUN/checkpoints/best.pt), or a RoomNav one with --task roomnav, a listener (langnav train refexp) one with --task refexp, an object-search (langnav train objectnav) one with --task objectnav")
    p.add_argument("--house-seed", type=flag_type(Seed), default=0, help="seed of the procedural house (not with --task objectnav, which searches the checkpoint's own houses: see --house)")
    p.add_argument("--house", help="--task objectnav: the house of the checkpoint's benchmark to search in, by name or a unique start or end of it (default: its first unseen house; :house lists them)")
    p.add_argument("--connectivity", type=Path, help="real scans: connectivity folder")
    p.add_argument("--scan", help="real scans: scan id")
    p.add_argument("--start", help="start viewpoint id (default: the first viewpoint)")
    p.add_argument("--features", type=Path, help="TSV / HDF5 features for real scans (default: geometry-only)")
    p.set_defaults(func=run_repl)


class Session:
    """The REPL's state: a one-house world, a follower, the agent's pose and last trajectory.

    Subclasses (the RoomNav session) replace :meth:`load`, :meth:`follow`, :attr:`help_text` and
    may extend :meth:`status` and :meth:`default_start`; the pose commands are shared."""

    help_text = HELP
    """What ``:help`` prints."""

    def __init__(self, args: argparse.Namespace, out: TextIO = sys.stdout) -> None:
        self.out = out
        self.house = None
        self.load(args)
        scan = self.world.scans[0]
        self.start = scan.local_index(args.start) if args.start else self.default_start()
        self.reset()

    def load(self, args: argparse.Namespace) -> None:
        """Read the follower checkpoint and build its world, features and model."""
        import torch

        from langnav.tasks.r2r.follower_task import R2RFollowerTask, load_follower
        from langnav.world import World

        cfg, tokenizer, ckpt = load_follower(args.checkpoint)
        self.task = R2RFollowerTask(cfg)
        if args.connectivity:
            from langnav.features import GeometryFeatures
            from langnav.world import load_world

            if not args.scan:
                raise LangnavError("--connectivity needs --scan NAME")
            world = load_world(args.connectivity, [args.scan])
            if args.features:
                from langnav.tasks.r2r.follower_task import file_features

                features, name = file_features(str(args.features), world)
            else:
                features, name = GeometryFeatures().table(world), "geometry-only (no images)"
        else:
            from langnav.features.procedural import ProceduralFeatures
            from langnav.world.houses import generate_house

            for flag, value in (("--scan", args.scan), ("--features", args.features)):
                if value:  # read only with a real scan: not ignored in silence
                    raise LangnavError(f"{flag} is read with a real scan: give --connectivity DIR too (without it the house is procedural, --house-seed)")
            self.house = generate_house(f"repl{args.house_seed}", args.house_seed)
            world = World([self.house.scan])
            features, name = ProceduralFeatures([self.house]).table(world), "procedural perception"
        self.world = world
        self.task.world, self.task.features, self.task.feature_name, self.task.tokenizer = world, features, name, tokenizer
        self.task.check_checkpoint(ckpt["extra"], str(args.checkpoint))
        self.task.env = self.task.make_env()  # a graph-map env for a graph-map follower
        self.model = self.task.build_model()
        self.model.load_state_dict(ckpt["model"])
        self.model.eval()
        self.torch = torch

    def default_start(self) -> int:
        """Where the agent starts without ``--start``: the first viewpoint with a neighbour."""
        return int(np.argmax(self.world.scans[0].degree > 0))

    def reset(self) -> None:
        """Put the agent back at the start, facing its first neighbour."""
        self.stand(self.start)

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
        k = _integer(arg, ":go K", f"1..{degree}")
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
                raise LangnavError(f":goto: {what} with {_echo(arg)} in scan {scan.name}")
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
            raise LangnavError(f":turn DEGREES: {_echo(arg)} is not a finite number of degrees")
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

    def follow(self, text: str) -> str:
        """Run the follower on an instruction from the current pose; returns the step log."""
        from langnav.tasks.runner import argmax, run_episodes
        from langnav.text.tokenizer import tokenize

        scan = self.world.scans[0]
        limit = self.task.config.text.max_length
        words = len(tokenize(text))
        if limit is not None and words + 1 > limit:  # (+1: the end token)
            raise LangnavError(f"instruction of {words} tokens: the follower reads at most {limit - 1}; shorten it")
        tokens, lengths = self.task.encode_texts([text])
        with self.torch.no_grad():  # an episode with no goal: the agent walks until it stops
            agent = self.task.agent(self.model, tokens, lengths)
            env = run_episodes(self.task.env, agent, argmax, np.array([self.viewpoint]), np.array([self.heading]))
        traj = env.trajectories()[0]
        lines = []
        path = [self.viewpoint]
        for step, (vp, heading, _) in enumerate(traj[1:], 1):
            v = scan.index[vp]
            path.append(v)
            where = f" ({self.room(v)})" if self.house else ""
            lines.append(f"  step {step}: -> {vp}{where}, heading {math.degrees(heading) % 360:.0f}°")
        self.viewpoint = path[-1]
        self.heading = float(traj[-1][1])
        self.trajectory = path
        stop = f"stopped at {scan.viewpoints[self.viewpoint]}" + (f" in the {self.room(self.viewpoint)}" if self.house else "")
        return "\n".join(lines + [f"{stop} after {len(path) - 1} moves"])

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

    def handle(self, line: str) -> str | None:
        """Answer one input line; None means quit. A command that cannot be honoured raises a
        :class:`LangnavError` (or an ``OSError`` from the map file) with one line to print."""
        line = line.strip()
        if not line:
            return ""
        if len(line) > MAX_LINE_CHARS:
            raise LangnavError(f"input of {len(line)} characters: at most {MAX_LINE_CHARS} are read")
        if line.startswith(":"):
            cmd, _, rest = line.partition(" ")
            rest = rest.strip()
            if cmd in (":quit", ":q", ":exit"):
                _no_argument(cmd, rest)
                return None
            plain: dict[str, Callable[[], str]] = {":help": lambda: self.help_text, ":where": self.status, ":reset": self._reset_reply}
            if cmd in plain:
                _no_argument(cmd, rest)
                return plain[cmd]()
            if cmd == ":go":
                return self.go(rest)
            if cmd == ":goto":
                return self.goto(rest)
            if cmd == ":turn":
                return self.turn(rest)
            if cmd == ":map":
                return self.save_map(Path(rest or "repl_map.png"))
            return f"unknown command {_cut(cmd)}; type :help"
        return self.follow(line)

    def _reset_reply(self) -> str:
        self.reset()
        return "back at the start\n" + self.where()


def image_path(path: Path, command: str) -> str:
    """The lower-cased suffix of an image file a command is to write; a one-line error for a NUL
    in the name or a suffix that is not an image format's."""
    from langnav.world.houses.render import IMAGE_SUFFIXES

    if "\x00" in str(path):
        raise LangnavError(f"{command} FILE: a file name cannot contain a NUL character")
    suffix = path.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise LangnavError(f"{command} FILE: {_echo(str(path))} must end in {', '.join(IMAGE_SUFFIXES)}")
    return suffix


def _no_argument(cmd: str, rest: str) -> None:
    if rest:
        raise LangnavError(f"{cmd} takes no argument (got {_echo(rest)})")


def _integer(arg: str, usage: str, valid: str) -> int:
    """``arg`` as an int; a one-line LangnavError saying what ``usage`` expects otherwise."""
    if not arg:
        raise LangnavError(f"{usage}: give a number in {valid}")
    try:
        return int(arg)
    except ValueError:
        raise LangnavError(f"{usage}: {_echo(arg)} is not a whole number (valid: {valid})") from None


def _cut(text: str) -> str:
    """``text`` cut to :data:`ECHO_CHARS` characters."""
    return text if len(text) <= ECHO_CHARS else text[: ECHO_CHARS - 3] + "..."


def _echo(text: str) -> str:
    """``text`` quoted for an error message, cut to :data:`ECHO_CHARS` characters."""
    return repr(_cut(text))


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 500 else text[:497] + "..."


def _print(text: str, out: TextIO, **kw) -> None:
    """print, falling back to escapes when ``out`` cannot encode some character (e.g. an ASCII terminal)."""
    try:
        print(text, file=out, **kw)
    except UnicodeEncodeError:
        print(text.encode("ascii", "backslashreplace").decode("ascii"), file=out, **kw)


def make_session(args: argparse.Namespace, out: TextIO = sys.stdout) -> Session:
    """The session of ``args.task`` (``r2r`` when absent): the follower's, RoomNav's, the
    listener's or the object-search agent's."""
    task = getattr(args, "task", "r2r")
    if task == "objectnav":
        from langnav.cli.repl_objectnav import ObjectNavSession

        return ObjectNavSession(args, out)
    if getattr(args, "house", None):
        raise LangnavError("--house picks a house of an object-search checkpoint (--task objectnav); the other tasks take --house-seed")
    try:
        if task == "roomnav":
            from langnav.cli.repl_roomnav import RoomNavSession

            return RoomNavSession(args, out)
        if task == "refexp":
            from langnav.cli.repl_refexp import RefexpSession

            return RefexpSession(args, out)
        return Session(args, out)
    except LangnavError as err:
        for other, what in (("roomnav", "a RoomNav"), ("refexp", "a listener"), ("objectnav", "an object-search")):
            if str(err).endswith(f"checkpoint (task {other})"):  # load_checkpoint's words for another task's file
                raise LangnavError(f"{err}; run {what} checkpoint with --task {other}") from None
        if str(err).endswith("it holds a 'objectnav' model"):  # the RoomNav and listener sessions' words
            raise LangnavError(f"{err}; run it with --task objectnav") from None
        raise


def run_repl(args: argparse.Namespace, stdin: TextIO = sys.stdin, out: TextIO = sys.stdout) -> int:
    """Body of ``langnav repl``."""
    session = make_session(args, out)
    reconfigure = getattr(stdin, "reconfigure", None)
    if reconfigure is not None:
        try:  # bytes that are not UTF-8 become U+FFFD instead of stopping the loop
            reconfigure(errors="replace")
        except (ValueError, OSError):
            pass
    _print("langnav repl — type an instruction, or :help", out)
    _print(session.status(), out)
    while True:
        _print("> ", out, end="", flush=True)
        try:
            line = stdin.readline(MAX_LINE_CHARS + 2)
            if len(line) > MAX_LINE_CHARS and not line.endswith("\n"):
                while line and not line.endswith("\n"):  # drop the rest of an over-long line
                    line = stdin.readline(1 << 16)
                reply = f"error: input line longer than {MAX_LINE_CHARS} characters: at most {MAX_LINE_CHARS} are read; not run"
                _print(reply, out, flush=True)
                continue
        except KeyboardInterrupt:
            _print("\n(interrupted; :quit or Ctrl-D leaves)", out, flush=True)
            continue
        except UnicodeDecodeError:
            _print("error: the input is not UTF-8 text", out, flush=True)
            continue
        except (OSError, ValueError):  # a closed or broken input stream: as at its end
            line = ""
        if not line:
            _print("", out)
            return 0
        try:
            reply = session.handle(line)
        except KeyboardInterrupt:
            reply = "(interrupted)"
        except (LangnavError, OSError, ValueError) as err:
            reply = f"error: {_one_line(err)}"
        except Exception as err:  # noqa: BLE001  (the promise: no input stops the REPL; a bug says so in one line)
            reply = f"error: internal error ({type(err).__name__}: {_one_line(err)}); please report it"
        if reply is None:
            return 0
        if reply:
            _print(reply, out, flush=True)
