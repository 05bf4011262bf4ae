"""The two small protocols of a task beside its data, model and losses (:class:`~langnav.tasks.base.Task`
inherits both and a task overrides what it needs):

* :class:`RunHooks` — what a run's files hold and check: the extras a checkpoint stores and checks
  (a vocabulary and its hash), the input files the config names (their SHA-256, checked on eval
  and ``--resume``), the task's own state for exact resume, and the upgrade of a saved config;
* :class:`CommandHooks` — the task's ``langnav train`` and ``langnav eval`` flags, the end-of-run
  report and the eval command (a task's :attr:`eval_commands` module replaces the defaults).

Both are plain mixins of defaults: they hold no state and need only ``name``, ``config`` /
``config_class`` and ``eval_splits`` / ``evaluate`` / ``from_checkpoint`` of the task.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import nn

from langnav.errors import LangnavError

INPUT_FILES = "input_files"
"""Key of the run's input digests in a checkpoint's ``extra`` and in ``meta.json``."""


class RunHooks:
    """What a task's run folder and checkpoints carry beyond the weights (see the module docstring)."""

    config_class: ClassVar[type]

    def checkpoint_extra(self) -> dict[str, Any]:
        """Extra values stored in checkpoints (e.g. vocabulary hash and tokens); the trainer adds
        ``input_files`` (:meth:`input_digests`) beside them."""
        return {}

    def check_checkpoint(self, extra: dict[str, Any], file: str) -> None:
        """Raise when a checkpoint does not fit this task (e.g. another vocabulary)."""

    def input_files(self) -> dict[str, Path]:
        """The files this task reads that its config names, by config key (default: none). Their
        SHA-256 goes into every checkpoint and ``meta.json``, and eval and ``--resume`` refuse a
        file that changed since (:mod:`langnav.digests`)."""
        return {}

    def input_digests(self) -> dict[str, dict[str, str]]:
        """``{key: {"path", "sha256"}}`` of :meth:`input_files`, taken once (the files as this
        run read them)."""
        if self.__dict__.get("_input_digests") is None:
            from langnav.digests import record

            self._input_digests = record(self.input_files())
        return self._input_digests

    def check_inputs(self, extra: Any, file: str, *, replaced: Iterable[str] = (), keep: Iterable[str] | None = None) -> None:
        """Raise when an input recorded in a checkpoint's ``extra`` is missing or has another
        SHA-256 now (checkpoints written before digests pass). An evaluation that reads some of
        them from flags instead checks the rest: every input but those ``replaced`` (or only those
        in ``keep``)."""
        from langnav.digests import check

        skip, only = set(replaced), None if keep is None else set(keep)
        files = {k: p for k, p in self.input_files().items() if k not in skip and (only is None or k in only)}
        recorded = extra.get(INPUT_FILES) if isinstance(extra, Mapping) else None
        if isinstance(recorded, Mapping):  # recorded under the keys of the config shape it was trained with
            from langnav.config_moves import upgrade_keys

            recorded = upgrade_keys(recorded, getattr(self.config_class, "moved_keys", ()))
        check(recorded, files, where=file)

    def check_outputs(self, outputs: Mapping[str, Any], inputs: Mapping[str, Any] | None = None) -> None:
        """Refuse outputs that name one of :meth:`input_files` (a folder: the files directly in
        it) or one of ``inputs`` (:func:`langnav.io.check_distinct`): the run's own files are not
        flags, so an eval's ``--metrics`` could otherwise overwrite the CSV or graph it reads."""
        from langnav.io import check_distinct

        files: dict[str, Any] = dict(inputs or {})
        for key, path in self.input_files().items():
            path = Path(path)
            files[f"{key} (a file the run reads)"] = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else path
        check_distinct(files, outputs)

    def state_dict(self) -> dict[str, Any]:
        """What the task carries between iterations beyond the model and the samplers (e.g. the
        episodes an on-policy task continues across collects), for exact ``--resume``. Plain values
        and numpy arrays only; the default is nothing."""
        return {}

    def load_state_dict(self, state: dict[str, Any], model: nn.Module) -> None:
        """Restore :meth:`state_dict` after ``model`` has been rebuilt and loaded."""

    @classmethod
    def saved_config(cls, ckpt: dict[str, Any]) -> dict[str, Any]:
        """The config a checkpoint was trained with, as overrides of today's defaults (a task
        whose defaults changed fills in what older checkpoints did not write). Keys that moved
        since are moved afterwards (:meth:`upgraded_config`), so an override sees the shape the
        checkpoint was written in."""
        return ckpt["config"]

    @classmethod
    def upgraded_config(cls, saved: Mapping[str, Any], where: str) -> dict[str, Any]:
        """A saved config (a checkpoint's, after :meth:`saved_config`, or a run folder's
        ``config.yaml``) in today's shape: the keys its config class lists in ``moved_keys``
        moved (:func:`langnav.config_moves.upgrade_config`)."""
        from langnav.config_moves import upgrade_config

        return upgrade_config(saved, getattr(cls.config_class, "moved_keys", ()), where=where)


class CommandHooks:
    """A task's command-line flags, report and eval command (see the module docstring)."""

    name: ClassVar[str]
    eval_commands: ClassVar[str] = ""

    @classmethod
    def add_train_options(cls, parser: Any) -> None:
        """Add this task's own ``langnav train TASK`` flags to an argparse parser."""

    @classmethod
    def apply_train_options(cls, config: Any, args: Any) -> None:
        """Apply this task's own flags (from :meth:`add_train_options`) to its config."""

    def report(self, results: dict[str, dict[str, Any]], run_dir: Path) -> str:
        """What ``langnav train`` prints at the end: the final metrics of every split."""
        return "\n".join(f"{split} (best checkpoint): {json.dumps(m)} -> {run_dir / 'metrics' / (split + '.json')}" for split, m in results.items())

    @classmethod
    def eval_command(cls, name: str) -> Callable[..., Any] | None:
        """The function ``name`` of the task's :attr:`eval_commands` module (None without one)."""
        if not cls.eval_commands:
            return None
        return getattr(importlib.import_module(cls.eval_commands), name, None)

    @classmethod
    def add_eval_options(cls, parser: Any) -> None:
        """Flags of ``langnav eval TASK`` (default: a checkpoint, splits and a metrics file)."""
        custom = cls.eval_command("add_eval_options")
        if custom is not None:
            return custom(parser)
        parser.add_argument("--checkpoint", type=Path, required=True, help="checkpoint of a run of this task (RUN/checkpoints/best.pt)")
        parser.add_argument("--split", action="append", help="split to evaluate (repeatable; default: the task's validation and report splits)")
        parser.add_argument("--metrics", type=Path, help="write the metrics JSON here")
        add_episodes_option(parser)

    def apply_eval_options(self, args: Any) -> None:
        """Apply this task's own ``langnav eval`` flags (from :meth:`add_eval_options`) once the
        task is set up from the checkpoint."""

    @classmethod
    def eval_setup(cls, args: Any) -> tuple[Any, Callable[[str], dict[str, float]]]:
        """What ``langnav eval TASK`` evaluates: the task, and the metrics of a split (default:
        the checkpoint's model, with the task's own eval flags applied)."""
        custom = cls.eval_command("eval_setup")
        if custom is not None:
            return custom(cls, args)
        task, model = cls.from_checkpoint(args.checkpoint)
        task.apply_eval_options(args)
        return task, lambda split: task.evaluate(model, split)

    @classmethod
    def run_eval(cls, args: Any) -> int:
        """Body of ``langnav eval TASK``: :meth:`eval_setup`, then every split asked for (default:
        the task's validation and report splits), printed and written to ``--metrics``, their per-episode
        results to ``--episodes`` (:mod:`langnav.tasks.kit.episode_results`). The outputs
        (``--metrics``, ``--episodes``, ``--results``, the files of a ``--failures`` report folder)
        may be neither one of the inputs (every other path flag) nor each other."""
        from langnav.io import check_distinct, check_writable, make_parents, write_json
        from langnav.outdir import report_paths
        from langnav.tasks.kit.episode_results import write_episodes

        custom = cls.eval_command("run_eval")
        if custom is not None:
            return int(custom(args) or 0)
        episodes = getattr(args, "episodes", None)
        for path in (args.metrics, episodes):
            if path:
                check_writable(path)  # before the evaluation, not after
        outputs = {"--metrics": args.metrics, "--episodes": episodes, "--results": getattr(args, "results", None)}
        if getattr(args, "failures", None):
            outputs["--failures"] = report_paths(args.failures)
        inputs = {f"--{dest.replace('_', '-')}": v for dest, v in vars(args).items() if isinstance(v, Path) and f"--{dest}" not in outputs}
        check_distinct(inputs, outputs)
        task, evaluate = cls.eval_setup(args)
        task.check_outputs(outputs, inputs)  # the files its config names, known once it is set up
        known = [*task.eval_splits(), *task.report_splits()]
        splits = args.split or known
        out, kept = {}, {}
        with torch.no_grad():
            for split in splits:
                if split not in known and split not in getattr(task, "splits", {}):
                    raise LangnavError(f"task {cls.name!r} has no split {split!r}; splits: {', '.join(known)}")
                out[split], kept[split] = task.evaluate_with_episodes(split, evaluate)
                print(f"{split}: {json.dumps(out[split])}")
                if episodes and kept[split] is None:
                    raise LangnavError(f"--episodes: the evaluation of {split!r} kept no per-episode results (task {cls.name!r}); nothing written: drop --episodes")
        if args.metrics:
            write_json(make_parents(args.metrics), out, indent=2)
            print(f"wrote metrics to {args.metrics}")
        if episodes:
            write_episodes(make_parents(episodes), task.name, kept)
            print(f"wrote the per-episode results to {episodes}")
        return 0


def add_episodes_option(parser: Any) -> None:
    """``--episodes FILE`` of ``langnav eval``: the per-episode results of every evaluated split
    (for an eval command whose splits are evaluated by the task's ``evaluate``)."""
    parser.add_argument("--episodes", type=Path, metavar="FILE", help="write the per-episode results (stable episode ids, one value per episode of each per-episode metric) of every evaluated split here")
