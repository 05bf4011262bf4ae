"""``langnav repl`` with an R2R follower: type instructions, watch it move through a house.

The house is procedural (``--house-seed``) or a real scan (``--connectivity DIR --scan NAME``,
geometry-only or ``--features FILE``, with ``--features-missing zeros`` when the file has some of its viewpoints only). A line that is not a ``:command`` is an instruction: the
follower runs greedily on it from where the agent stands, and each step prints the viewpoint reached
(with its room in a procedural house). The pose commands are :class:`langnav.tasks.repl.Session`'s.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from langnav.errors import LangnavError
from langnav.tasks.commands import register_session
from langnav.tasks.repl import CONNECTIVITY, FEATURES, FEATURES_MISSING, HOUSE_SEED, POSE_HELP, SCAN, START, Session

HELP = """commands:
  <instruction>   run the agent on it from where it stands (e.g. "walk into the hallway and stop")
  :where          where the agent is: room, heading, navigable neighbours
""" + POSE_HELP


@register_session
class FollowerSession(Session):
    """The REPL's state for an R2R follower: a one-house world, the follower, the agent's pose and
    last trajectory."""

    task_name = "r2r"
    what = "an R2R follower"
    example = '"walk into the hallway and stop"'
    flags = (HOUSE_SEED, CONNECTIVITY, SCAN, START, FEATURES, FEATURES_MISSING)
    help_text = HELP

    def load(self, args: argparse.Namespace) -> None:
        """Read the follower checkpoint and build its world, features and model."""
        import torch

        from langnav.tasks.base import load_run
        from langnav.tasks.r2r.task import R2RFollowerTask
        from langnav.world import World

        run = load_run(args.checkpoint, R2RFollowerTask, "an R2R follower")
        self.task, tokenizer = run.task, run.tokenizer()
        if args.connectivity:
            from langnav.features import GeometryFeatures
            from langnav.world import load_world

            if not args.scan:
                raise LangnavError("--connectivity needs --scan NAME")
            world = load_world(args.connectivity, [args.scan])
            if args.features:
                from langnav.tasks.kit.route_data import file_features

                features, name = file_features(str(args.features), world, args.features_missing)
            elif args.features_missing != "error":
                raise LangnavError("--features-missing is read with --features FILE (without one the views are geometry-only: nothing is missing)")
            else:
                features, name = GeometryFeatures().table(world), "geometry-only (no images)"
        else:
            from langnav.features.procedural import ProceduralFeatures
            from langnav.world.houses import generate_house
            from langnav.world.houses.priors import load_priors

            for flag, value in (("--scan", args.scan), ("--features", args.features), ("--features-missing", args.features_missing != "error" and args.features_missing)):
                if value:  # read only with a real scan: not ignored in silence
                    raise LangnavError(f"{flag} is read with a real scan: give --connectivity DIR too (without it the house is procedural, --house-seed)")
            self.house = generate_house(f"repl{args.house_seed}", args.house_seed, priors=load_priors(self.task.config.world.priors))  # the table the follower trained on
            world = World([self.house.scan])
            features, name = ProceduralFeatures([self.house]).table(world), "procedural perception"
        self.world = world
        self.task.world, self.task.features, self.task.feature_name, self.task.tokenizer = world, features, name, tokenizer
        self.task.check_checkpoint(run.extra, str(args.checkpoint))
        self.task.env = self.task.make_env()  # a graph-map env for a graph-map follower
        self.model = run.load_model(self.task.build_model())
        self.torch = torch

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
