"""scripts/reproduce_scene_graph.py: every row's training command is one `langnav train objectnav`
accepts (its settings resolve and pass the task's option rules), so no row of the ablation fails at
launch after hours of the others' training; a row without a graph is given no HZG file."""

from __future__ import annotations

import importlib.util

import pytest

from langnav.cli.main import build_parser
from langnav.cli.train_cmd import resolve_config
from langnav.errors import LangnavError
from tests.helpers.paths import REPO

_SPEC = importlib.util.spec_from_file_location("reproduce_scene_graph", REPO / "scripts" / "reproduce_scene_graph.py")
sg = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(sg)


def _task(argv: list[str]):
    """The task `langnav ARGV` would train (config resolved and checked, nothing trained)."""
    args = build_parser().parse_args(argv)
    cls = args.task_class
    cfg = resolve_config(cls.name, cls.config_class(), args)
    cls.apply_train_options(cfg, args)
    return cls(cfg)


@pytest.mark.parametrize("row", sg.ROWS, ids=[r[1] for r in sg.ROWS])
def test_every_row_trains_a_config_the_task_accepts(row, tmp_path) -> None:
    _, key, flags = row
    argv = sg.train_command(key, flags, 3, tmp_path, tmp_path / "hzg.json")
    task = _task(argv)
    cfg = task.config
    assert cfg.train.seed == 3 and cfg.train.threads == 1
    if "model.graph=none" in flags:
        assert cfg.model.graph == "none" and not any(a.startswith("model.hzg=") for a in argv)
    else:
        assert cfg.model.graph in ("gcn", "rtnet") and str(cfg.model.hzg) == str(tmp_path / "hzg.json")


def test_a_graph_file_for_a_row_without_a_graph_is_refused(tmp_path) -> None:
    """What the script must avoid: the task names the setting that would do nothing."""
    argv = ["train", "objectnav", "--preset", "rtnet", "--set", "model.graph=none", "--set", f"model.hzg={tmp_path / 'hzg.json'}", "--out", str(tmp_path / "run")]
    with pytest.raises(LangnavError, match="model.hzg"):
        _task(argv)
