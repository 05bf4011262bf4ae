"""``langnav repl``: type instructions, watch a trained follower move through a house.

The house is procedural (``--house-seed``) or a real scan (``--connectivity DIR --scan NAME``).
Commands: ``:help``, ``:where``, ``:reset``, ``:map [FILE]``, ``:quit``; anything else is an
instruction. No input crashes it: errors are printed and the prompt returns.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TextIO

import numpy as np

from langnav.errors import LangnavError

HELP = """commands:
  <instruction>   run the agent on it from where it stands (e.g. "walk into the hallway and stop")
  :where          where the agent is: room, heading, navigable neighbours
  :reset          back to the start viewpoint
  :map [FILE]     save a top-down map of the last trajectory (default repl_map.png)
  :help           this text
  :quit           leave (also Ctrl-D)"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``repl``."""
    p = sub.add_parser("repl", help="type instructions and watch a trained follower move")
    p.add_argument("--checkpoint", type=Path, required=True, help="follower checkpoint (RUN/checkpoints/best.pt)")
    p.add_argument("--house-seed", type=int, default=0, help="seed of the procedural house")
    p.add_argument("--connectivity", type=Path, help="real scans: connectivity folder")
    p.add_argument("--scan", help="real scans: scan id")
    p.add_argument("--start", help="start viewpoint id (default: the first viewpoint)")
    p.add_argument("--features", type=Path, help="TSV / HDF5 features for real scans (default: geometry-only)")
    p.set_defaults(func=run_repl)


class Session:
    """The REPL's state: a one-house world, a follower, the agent's pose and last trajectory."""

    def __init__(self, args: argparse.Namespace, out: TextIO = sys.stdout) -> None:
        import torch

        from langnav.env import BatchNavEnv, EnvConfig
        from langnav.tasks.r2r.follower_task import R2RFollowerTask, load_follower
        from langnav.world import World

        self.out = out
        cfg, tokenizer, ckpt = load_follower(args.checkpoint)
        self.task = R2RFollowerTask(cfg)
        self.house = None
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

            self.house = generate_house(f"repl{args.house_seed}", args.house_seed)
            world = World([self.house.scan])
            features, name = ProceduralFeatures([self.house]).table(world), "procedural perception"
        self.world = world
        self.task.world, self.task.features, self.task.feature_name, self.task.tokenizer = world, features, name, tokenizer
        self.task.check_checkpoint(ckpt["extra"], str(args.checkpoint))
        self.task.env = BatchNavEnv(world, features, EnvConfig(action_space=cfg.model.action_space, max_steps=cfg.task.max_steps))
        self.model = self.task.build_model()
        self.model.load_state_dict(ckpt["model"])
        self.model.eval()
        self.torch = torch
        scan = world.scans[0]
        self.start = scan.local_index(args.start) if args.start else int(np.argmax(scan.degree > 0))
        self.reset()

    def reset(self) -> None:
        """Put the agent back at the start, facing its first neighbour."""
        self.viewpoint = self.start
        nb = self.world.nbr_heading[self.start]
        self.heading = float(nb[0]) if self.world.degree[self.start] else 0.0
        self.trajectory = [self.start]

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

    def follow(self, text: str) -> str:
        """Run the follower on an instruction from the current pose; returns the step log."""
        from langnav.tasks.runner import argmax, run_episodes

        scan = self.world.scans[0]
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
            fig.savefig(path, dpi=100)
            plt.close(fig)
        return f"saved map to {path}"

    def handle(self, line: str) -> str | None:
        """Answer one input line; None means quit."""
        line = line.strip()
        if not line:
            return ""
        if line.startswith(":"):
            cmd, _, rest = line.partition(" ")
            if cmd in (":quit", ":q", ":exit"):
                return None
            if cmd == ":help":
                return HELP
            if cmd == ":where":
                return self.where()
            if cmd == ":reset":
                self.reset()
                return "back at the start\n" + self.where()
            if cmd == ":map":
                return self.save_map(Path(rest.strip() or "repl_map.png"))
            return f"unknown command {cmd}; type :help"
        return self.follow(line)


def run_repl(args: argparse.Namespace, stdin: TextIO = sys.stdin, out: TextIO = sys.stdout) -> int:
    """Body of ``langnav repl``."""
    session = Session(args, out)
    print("langnav repl — type an instruction, or :help", file=out)
    print(session.where(), file=out)
    while True:
        print("> ", end="", file=out, flush=True)
        line = stdin.readline()
        if not line:
            print("", file=out)
            return 0
        try:
            reply = session.handle(line)
        except (LangnavError, OSError, ValueError) as err:
            reply = f"error: {err}"
        if reply is None:
            return 0
        if reply:
            print(reply, file=out, flush=True)
