"""Every option is read or refused (:mod:`langnav.config_rules`), and a run's input files are checked.

* A setting another one overwrites, or that no part of the task reads, is an error naming both.
* A setting read only when another is on is an error naming both when that one is off.
* Defaults, presets and a run's saved config (checkpoint, ``config.yaml``) never trigger a rule.
* The files a run reads are recorded by SHA-256 (checkpoint and ``meta.json``); eval and
  ``--resume`` refuse a changed or missing one, naming the key and the file.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import pytest

from langnav.config import ConfigError, apply_overrides, load_yaml_overrides, to_dict
from langnav.config_rules import check_rule_fields, saved_source
from langnav.digests import file_sha256
from langnav.errors import LangnavError
from langnav.world.houses.priors import resolve_priors

from .conftest import assert_clear_error, assert_nothing_written, run_cli

UNREAD = "options overwritten or unread"
NEEDS = "options needing another"
CHANGED = "changed inputs"

# (task, --set items, the key set, the key or words it depends on)
UNREAD_CASES = [
    ("pointnav", ["model.action_space=low_level"], "'model.action_space'", "'task.action_space'"),
    ("objectnav", ["model.action_space=low_level"], "'model.action_space'", "'task.action_space'"),
    ("objectnav", ["world.source=real"], "'world.source'", "not read by task 'objectnav'"),
    ("objectnav", ["text.max_length=20"], "'text.max_length'", "not read by task 'objectnav'"),
    ("verifier", ["world.houses=6"], "'world.houses'", "not read by task 'verifier'"),
    ("verifier", ["text.min_count=1"], "'text.min_count'", "not read by task 'verifier'"),
    ("roomnav", ["world.source=real"], "'world.source'", "not read by task 'roomnav'"),
    ("roomnav", ["text.embeddings=glove"], "'text.embeddings'", "not read by task 'roomnav'"),
    ("refexp", ["world.features=f.tsv"], "'world.features'", "not read by task 'refexp'"),
    ("refexp", ["text.vocab=v.txt"], "'text.vocab'", "not read by task 'refexp'"),
    ("refexp", ["text.freeze_embeddings=true"], "'text.freeze_embeddings'", "not read by task 'refexp'"),
    ("prior", ["world.connectivity=c"], "'world.connectivity'", "not read by task 'prior'"),
    ("prior", ["text.min_count=2"], "'text.min_count'", "not read by task 'prior'"),
    ("pointnav", ["world.source=real"], "'world.source'", "not read by task 'pointnav'"),
    ("pointnav", ["text.max_length=10"], "'text.max_length'", "not read by task 'pointnav'"),
    ("speaker", ["task.success_reward=1.0"], "'task.success_reward'", "no RL stage"),
]
NEED_CASES = [
    ("objectnav", ["task.detector=gt", "task.detector_settings.miss_rate=0.5"], "'task.detector_settings.miss_rate'", "'task.detector'"),
    ("objectnav", ["thda.episodes=100"], "'thda.episodes'", "'train.stages'"),
    ("objectnav", ["model.layers=2-2-4"], "'model.layers'", "'model.graph'"),
    ("objectnav", ["model.graph=gcn", "model.pair_nodes=2"], "'model.pair_nodes'", "'model.graph'"),
    ("objectnav", ["task.rewards={success: 1.0}", "task.reward=dense"], "'task.reward'", "'task.rewards'"),
    ("r2r", ["data.augmented_share=0.5"], "'data.augmented_share'", "'data.augmented'"),
    ("r2r", ["task.walk_penalty=0.2"], "'task.walk_penalty'", "il_rl"),
    ("r2r", ["model.map_size=16"], "'model.map_size'", "'model.graph_map'"),
    ("r2r", ["world.connectivity=somewhere"], "'world.connectivity'", "'world.source'"),
    ("r2r", ["world.houses=9", "world.source=real"], "'world.houses'", "'world.source'"),
    ("r2r", ["data.train_routes=9", "world.source=real"], "'data.train_routes'", "'world.source'"),
    ("speaker", ["data.r2r_dir=somewhere"], "'data.r2r_dir'", "'world.source'"),
    ("speaker", ["world.priors=p.yaml", "world.source=real"], "'world.priors'", "'world.source'"),
    ("r2r", ["text.embeddings=glove", "model.word_dim=64"], "'model.word_dim'", "'text.embeddings'"),
    ("r2r", ["text.vocab=v.txt", "text.min_count=2"], "'text.min_count'", "'text.vocab'"),
    ("speaker", ["model.landmark_head=false", "model.grounding=1.0"], "'model.grounding'", "'model.landmark_head'"),
    ("roomnav", ["sil.lr=0.01"], "'sil.lr'", "'sil.share'"),
    ("roomnav", ["model.cp_rs=false", "model.rs_hidden=32"], "'model.rs_hidden'", "'model.cp_rs'"),
    ("roomnav", ["task.action_space=low_level", "model.cand_dim=32"], "'model.cand_dim'", "'task.action_space'"),
    ("refexp", ["loss.margin=0.2"], "'loss.margin'", "'loss.kind'"),
    ("refexp", ["loss.kind=hinge", "loss.scale=5"], "'loss.scale'", "'loss.kind'"),
    ("prior", ["data.seed=3"], "'data.seed'", "'data.csv'"),
    ("verifier", ["model.head=concat", "model.compression=8"], "'model.compression'", "'model.head'"),
    ("verifier", ["model.head=sge", "model.encoder=[8]"], "'model.encoder'", "'model.head'"),
    ("verifier", ["data.positives=stops", "data.positives_per_negative=2"], "'data.positives_per_negative'", "'data.positives'"),
    ("roomnav", ["model.re=false", "model.re_hidden=16"], "'model.re_hidden'", "'model.re'"),
    ("prior", ["data.csv=rows.csv", "world.houses=3"], "'world.houses'", "'data.csv'"),
    ("prior", ["data.csv=rows.csv", "world.seed=1"], "'world.seed'", "'data.csv'"),
    ("r2r", ["train.stages=[{name: t, iterations: 5, ppo: {gamma: 0.9}}]"], "'train.stages[0].ppo.gamma'", "'loop'"),
    ("r2r", ["train.stages=[{name: rl, iterations: 5, feedback: il_rl, ppo: {clip: 0.1}}]"], "'train.stages[0].ppo.clip'", "feedback 'il_rl'"),
    ("objectnav", ["train.stages=[{name: rl, loop: on_policy, iterations: 5, ppo: {num_envs: 4}}, {name: w, iterations: 5, ppo: {num_envs: 4}}]"],
     "'train.stages[1].ppo.num_envs'", "stage 'w' is 'supervised'"),
    ("pointnav", ["train.stages=[{name: a, loop: on_policy, iterations: 5, ppo: {algo: a2c, epochs: 8}}]"], "'train.stages[0].ppo.epochs'", "'algo'"),
]


def _ids(cases):
    return [f"{t}:{'+'.join(items)}" for t, items, _, _ in cases]


def _train(task: str, tmp_path: Path, items: list[str]) -> list:
    return ["train", task, "--out", tmp_path / "run", *(a for item in items for a in ("--set", item))]


@pytest.mark.fault(UNREAD, expect="error")
@pytest.mark.parametrize("task, items, key, other", UNREAD_CASES, ids=_ids(UNREAD_CASES))
def test_a_setting_no_one_reads_is_an_error_naming_both(task, items, key, other, tmp_path, capsys):
    code, _, err = run_cli(_train(task, tmp_path, items), capsys)
    line = assert_clear_error(code, err, "--set", key, other)
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(NEEDS, expect="error")
@pytest.mark.parametrize("task, items, key, other", NEED_CASES, ids=_ids(NEED_CASES))
def test_a_setting_without_the_one_it_needs_is_an_error_naming_both(task, items, key, other, tmp_path, capsys):
    code, _, err = run_cli(_train(task, tmp_path, items), capsys)
    line = assert_clear_error(code, err, "--set", key, other, "only read when")
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(NEEDS, expect="error")
def test_teacher_prob_without_mix_feedback_is_an_error(tmp_path, capsys):
    code, _, err = run_cli(_train("r2r", tmp_path, ["train.stages=[{name: t, iterations: 5, teacher_prob: 0.3}]"]), capsys)
    assert_clear_error(code, err, "--set", "'train.stages[0].teacher_prob'", "only read with feedback 'mix'", "'teacher'")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(NEEDS, expect="result")
def test_teacher_prob_in_a_saved_config_or_at_its_default_passes(tmp_path):
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask

    stages = [{"name": "t", "iterations": 5, "feedback": "teacher", "teacher_prob": 0.3}]
    R2RFollowerTask(apply_overrides(R2RFollowerConfig(), {"train.stages": stages}, source=saved_source(tmp_path / "old.pt")))
    R2RFollowerTask(apply_overrides(R2RFollowerConfig(), {"train.stages": [{**stages[0], "teacher_prob": 0.5}]}, source="--set"))


@pytest.mark.fault(NEEDS, expect="error")
def test_the_error_names_the_yaml_file_that_set_it(tmp_path, capsys):
    path = tmp_path / "mine.yaml"
    path.write_text("task:\n  detector: gt\n  detector_settings: {false_positive_rate: 0.3}\n")
    code, _, err = run_cli(["train", "objectnav", "--out", tmp_path / "run", "--config", path], capsys)
    assert_clear_error(code, err, str(path), "'task.detector_settings.false_positive_rate'", "'task.detector'", "'noisy'")


@pytest.mark.fault(NEEDS, expect="error")
def test_python_api_overrides_are_checked_too():
    from langnav.tasks.pointnav.config import PointNavConfig
    from langnav.tasks.pointnav.task import PointNavTask

    with pytest.raises(ConfigError, match=r"'model.action_space' is not read by task 'pointnav': 'task.action_space' sets it"):
        PointNavTask(apply_overrides(PointNavConfig(), {"model.action_space": "low_level"}))


@pytest.mark.fault(NEEDS, expect="error")
def test_roomnav_sil_eval_flags_without_sil_steps_are_an_error():
    from langnav.tasks.roomnav.task import RoomNavTask

    args = argparse.Namespace(sil_share=None, sil_steps=None, sil_noise=0.3, sil_updates=None, sil_lr=None, sil_confidence=None)
    with pytest.raises(LangnavError, match=r"--sil-noise is only read with self-supervised imitation on.*--sil-share"):
        RoomNavTask().apply_eval_options(args)
    RoomNavTask().apply_eval_options(argparse.Namespace(sil_share=None, sil_steps=2, sil_noise=0.3, sil_updates=None, sil_lr=None, sil_confidence=None))
    RoomNavTask().apply_eval_options(argparse.Namespace(sil_share=0.1, sil_steps=None, sil_noise=0.3, sil_updates=None, sil_lr=None, sil_confidence=None))


@pytest.mark.fault(NEEDS, expect="error")
@pytest.mark.parametrize("fields, key, other", [({"beam": 8}, "'beam'", "'decode'"), ({"decode": "beam", "temperature": 0.5}, "'temperature'", "'decode'")], ids=["beam", "temperature"])
def test_python_api_decoding_settings_of_another_decoding_are_an_error(fields, key, other):
    from langnav.config import validate
    from langnav.tasks.speaker.augment import AugmentConfig

    with pytest.raises(ConfigError, match=rf"{key} is only read when {other}"):
        validate(AugmentConfig(**fields))
    validate(AugmentConfig(decode="beam", beam=8))
    validate(AugmentConfig(decode="sample", temperature=0.5))


# ----- what stays valid ------------------------------------------------------------------------------
SATISFIED = [
    ("pointnav", {"task.action_space": "low_level"}),
    ("objectnav", {"task.detector": "noisy", "task.detector_settings.miss_rate": 0.5}),
    ("objectnav", {"task.detector": "gt", "task.detector_settings.seed": 3}),  # the seed also draws the graph nodes
    ("objectnav", {"model.graph": "rtnet", "model.layers": "2-2-4", "model.hzg": "hzg.json"}),
    ("objectnav", {"thda.episodes": 100, "train.stages": [{"name": "t", "loop": "on_policy", "data": "thda", "iterations": 0, "env_steps": 64}]}),
    ("r2r", {"data.augmented_share": 0.5, "data.augmented": "aug.json"}),  # in either order
    ("r2r", {"task.walk_penalty": 0.2, "train.stages": [{"name": "rl", "iterations": 5, "feedback": "il_rl"}]}),
    ("r2r", {"world.source": "real", "world.connectivity": "c", "data.r2r_dir": "r", "world.heldout_count": 3}),
    ("roomnav", {"sil.steps": 3, "sil.lr": 0.01}),
    ("refexp", {"loss.kind": "both", "loss.margin": 0.2, "loss.scale": 5.0}),
    ("prior", {"data.csv": "rows.csv", "data.seed": 2}),
    ("verifier", {"model.head": "dot", "model.compression": 8}),
    ("roomnav", {"model.re": True, "model.re_hidden": 16}),
    ("prior", {"data.csv": "rows.csv", "world.priors": "p.yaml"}),  # the prior table names the categories either way
    ("prior", {"world.houses": 3, "world.seed": 1}),
    ("r2r", {"train.stages": [{"name": "rl", "iterations": 5, "feedback": "il_rl", "ppo": {"gamma": 0.9, "entropy_coef": 0.02, "value_coef": 1.0, "normalize_advantage": False}}]}),
    ("objectnav", {"train.stages": [{"name": "rl", "loop": "mixed", "iterations": 5, "ppo": {"clip": 0.1, "num_envs": 4}}]}),
    ("pointnav", {"train.stages": [{"name": "a", "loop": "on_policy", "iterations": 5, "ppo": {"algo": "ppo", "epochs": 8, "value_clip": True}}]}),
]


@pytest.mark.fault(NEEDS, expect="result")
@pytest.mark.parametrize("task, items", SATISFIED, ids=[f"{t}:{'+'.join(i)}" for t, i in SATISFIED])
def test_a_setting_with_the_one_it_needs_is_accepted(task, items):
    from langnav.tasks.base import get_task

    cls = get_task(task)
    cls(apply_overrides(cls.config_class(), items, source="--set"))


def _task_configs():
    """(task, name, config) for every task's default and every preset."""
    from langnav.resources import preset_names, preset_path
    from langnav.tasks.base import get_task, task_names

    out = []
    for task in task_names():
        cls = get_task(task)
        out.append((task, "default", cls.config_class()))
        for name in preset_names(task):
            path = preset_path(task, name)
            out.append((task, name, apply_overrides(cls.config_class(), load_yaml_overrides(path), source=str(path))))
    return out


@pytest.mark.fault(UNREAD, expect="result")
def test_every_rule_names_fields_of_its_task():
    from langnav.tasks.base import get_task, task_names

    for task in task_names():
        cls = get_task(task)
        check_rule_fields(cls.config_class(), cls.option_rules)


@pytest.mark.fault(UNREAD, expect="result")
def test_every_default_preset_and_saved_config_passes_the_rules(tmp_path):
    """A saved config sets every field: applied as a checkpoint's (tagged, as eval and ``--resume``
    do), or given back as a user's ``--config`` (untagged: it writes the defaults out), it passes."""
    import yaml

    from langnav.tasks.base import get_task

    for task, name, cfg in _task_configs():
        cls = get_task(task)
        cls(cfg)
        saved = to_dict(cfg)
        cls(apply_overrides(cls.config_class(), saved, source=saved_source(tmp_path / "last.pt")))
        path = tmp_path / f"{task}_{name}.yaml"
        path.write_text(yaml.safe_dump(saved, sort_keys=False))
        again = apply_overrides(cls.config_class(), load_yaml_overrides(path), source=str(path))
        cls(again)


@pytest.mark.fault(UNREAD, expect="result")
def test_a_saved_config_with_an_unread_value_still_loads(tmp_path):
    """A checkpoint written before the rules, trained with a setting that did nothing, loads."""
    from langnav.tasks.pointnav.config import PointNavConfig
    from langnav.tasks.pointnav.task import PointNavTask

    old = to_dict(PointNavConfig())
    old["model"]["action_space"] = "low_level"
    PointNavTask(apply_overrides(PointNavConfig(), old, source=saved_source(tmp_path / "old.pt")))
    PointNavTask(apply_overrides(PointNavConfig(), old, source=saved_source(tmp_path / "config.yaml")))  # --resume


@pytest.mark.fault(UNREAD, expect="error")
def test_resume_checks_what_the_user_sets_over_the_saved_config(tmp_path):
    import yaml

    from langnav.cli.train_cmd import _resumed, resolve_config
    from langnav.tasks.objectnav.search.config import ObjectNavConfig
    from langnav.tasks.objectnav.search.task import ObjectNavTask

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(to_dict(ObjectNavConfig()), sort_keys=False))

    def args(*items: str) -> argparse.Namespace:
        return argparse.Namespace(resume=True, out=run, preset=None, config=[], overrides=list(items))

    ok = args("task.max_steps=50")
    ObjectNavTask(resolve_config("objectnav", _resumed(ObjectNavTask, ok), ok))
    bad = args("task.detector=gt", "task.detector_settings.miss_rate=0.4")
    with pytest.raises(ConfigError, match=r"--set: 'task.detector_settings.miss_rate' is only read when 'task.detector' is 'noisy'"):
        ObjectNavTask(resolve_config("objectnav", _resumed(ObjectNavTask, bad), bad))


@pytest.mark.fault(UNREAD, expect="result")
def test_the_speakers_follower_built_from_a_saved_config_passes():
    """The speaker sets up its data through a follower built of its own saved sections (no model)."""
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask
    from langnav.tasks.speaker.config import SpeakerTaskConfig

    saved = to_dict(SpeakerTaskConfig())
    saved["world"].update(source="real", connectivity="c")
    saved["data"].update(r2r_dir="r")
    c = apply_overrides(SpeakerTaskConfig(), saved, source="run/config.yaml")
    R2RFollowerTask(R2RFollowerConfig(train=c.train, task=c.task, world=c.world, data=c.data, text=c.text))


# ----- the run's input files ---------------------------------------------------------------------------
ROWS = "objects,room\n" + "toothbrush;sink,bathroom\nbed,bedroom\noven,kitchen\n" * 8
PRIOR = ["--set", "train.stages=[{name: prior, iterations: 4}]", "--set", "train.eval_every=4",
         "--set", "train.checkpoint_every=4", "--set", "train.log_every=2"]  # fmt: skip


@pytest.fixture()
def prior_run(tmp_path, capsys):
    csv = tmp_path / "rows.csv"
    csv.write_text(ROWS)
    run = tmp_path / "run"
    code, _, err = run_cli(["train", "prior", "--out", run, "--set", f"data.csv={csv}", *PRIOR], capsys)
    assert code == 0, err
    return run, csv


def _eval(run: Path, tmp_path: Path) -> list:
    return ["eval", "prior", "--checkpoint", run / "checkpoints" / "best.pt", "--metrics", tmp_path / "m.json"]


def _resume(run: Path, csv: Path) -> list:
    return ["train", "prior", "--out", run, "--resume", "--set", f"data.csv={csv}", *PRIOR]


@pytest.mark.fault(CHANGED, expect="result")
def test_a_run_records_its_inputs_and_unchanged_inputs_pass(prior_run, tmp_path, capsys):
    from langnav.checkpoints import read_checkpoint

    run, csv = prior_run
    digest = hashlib.sha256(csv.read_bytes()).hexdigest()
    meta = json.loads((run / "meta.json").read_text())
    homes = resolve_priors("homes")  # the default houses' table gives the categories
    assert meta["input_files"] == {"data.csv": {"path": str(csv), "sha256": digest}, "world.priors": {"path": str(homes), "sha256": file_sha256(homes)}}
    assert read_checkpoint(run / "checkpoints" / "best.pt")["extra"]["input_files"] == meta["input_files"]
    code, _, err = run_cli(_eval(run, tmp_path), capsys)
    assert code == 0, err


@pytest.mark.fault(CHANGED, expect="error")
@pytest.mark.parametrize("command", ["eval", "resume"])
def test_an_input_changed_by_one_byte_is_refused(command, prior_run, tmp_path, capsys):
    run, csv = prior_run
    csv.write_bytes(csv.read_bytes() + b"\n")
    code, _, err = run_cli(_eval(run, tmp_path) if command == "eval" else _resume(run, csv), capsys)
    assert_clear_error(code, err, "'data.csv'", str(csv), "SHA-256", "has changed since the run recorded it")


@pytest.mark.fault(CHANGED, expect="error")
def test_a_missing_input_is_refused(prior_run, tmp_path, capsys):
    run, csv = prior_run
    csv.unlink()
    code, _, err = run_cli(_eval(run, tmp_path), capsys)
    assert_clear_error(code, err, "'data.csv'", str(csv), "missing")


@pytest.mark.fault(CHANGED, expect="result")
def test_a_checkpoint_without_digests_still_loads(prior_run, tmp_path, capsys):
    from langnav.checkpoints import read_checkpoint, save_checkpoint

    run, _ = prior_run
    best = run / "checkpoints" / "best.pt"
    ckpt = read_checkpoint(best)
    del ckpt["extra"]["input_files"]
    save_checkpoint(best, ckpt)
    code, _, err = run_cli(_eval(run, tmp_path), capsys)
    assert code == 0, err


@pytest.mark.fault(CHANGED, expect="error")
def test_a_folder_digest_covers_its_files(tmp_path):
    from langnav.digests import check, path_sha256, record

    folder = tmp_path / "connectivity"
    folder.mkdir()
    (folder / "a_connectivity.json").write_text("[]")
    (folder / "b_connectivity.json").write_text("[1]")
    recorded = record({"data.connectivity": folder})
    check(recorded, {"data.connectivity": folder}, where="last.pt")
    (folder / "b_connectivity.json").write_text("[2, 3]")
    assert path_sha256(folder) != recorded["data.connectivity"]["sha256"]
    with pytest.raises(LangnavError, match=r"last.pt: the run's input 'data.connectivity' .*connectivity\) has changed"):
        check(recorded, {"data.connectivity": folder}, where="last.pt")


@pytest.mark.fault(CHANGED, expect="result")
def test_a_scene_graph_checkpoint_carrying_its_hzg_does_not_need_the_file(tmp_path):
    """The HZG is recorded, but a checkpoint that carries its own copy is evaluated with that copy."""
    from langnav.tasks.objectnav.search.config import ObjectNavConfig
    from langnav.tasks.objectnav.search.task import ObjectNavTask

    hzg = tmp_path / "hzg.json"
    hzg.write_text("{}")
    task = ObjectNavTask(apply_overrides(ObjectNavConfig(), {"model.graph": "gcn", "model.hzg": str(hzg)}))
    recorded = task.input_digests()
    assert set(recorded) == {"model.hzg", "world.priors"}  # the default houses' table too
    hzg.write_text('{"changed": 1}')
    task.check_inputs({"input_files": recorded, "hzg": {}}, "best.pt")
    with pytest.raises(LangnavError, match="'model.hzg'"):
        task.check_inputs({"input_files": recorded}, "best.pt")


@pytest.mark.fault(CHANGED, expect="result")
def test_every_task_names_its_input_files():
    from langnav.tasks.base import get_task

    cases = {
        "r2r": ({"world.features": "f.tsv", "data.augmented": "aug.json", "text.vocab": "v.txt"}, {"world.features", "data.augmented", "text.vocab", "world.priors"}),
        "r2r_real": ({"world.source": "real", "world.connectivity": "c", "data.r2r_dir": "r"}, {"world.connectivity", "data.r2r_dir/R2R_train.json"}),  # no house table
        "speaker": ({"data.augmented": "aug.json", "text.embeddings": "vectors.txt"}, {"data.augmented", "text.embeddings", "world.priors"}),
        "prior": ({"data.csv": "rows.csv", "world.priors": "p.yaml"}, {"data.csv", "world.priors"}),
        "verifier": ({"data.agent": "agent.pt"}, {"data.agent"}),
        "objectnav": ({"world.priors": "p.yaml"}, {"world.priors"}),
        "roomnav": ({"world.priors": "p.yaml"}, {"world.priors"}),
        "refexp": ({"world.priors": "p.yaml"}, {"world.priors"}),
        "pointnav": ({"world.priors": "p.yaml"}, {"world.priors"}),
    }
    for task, (items, keys) in cases.items():
        cls = get_task(task.removesuffix("_real"))
        assert set(cls(apply_overrides(cls.config_class(), items)).input_files()) == keys, task


# ----- a task's own flags (--reward, --head, --connectivity...) --------------------------------------
FLAG_CONFLICTS = [  # (task, the flag and its value, --set items, the key both set)
    ("objectnav", ["--reward", "dense"], ["task.reward=sparse"], "'task.reward'"),
    ("objectnav", ["--detector", "gt"], ["task.detector=noisy"], "'task.detector'"),
    ("objectnav", ["--inputs", "full"], ["task.inputs=goalseg"], "'task.inputs'"),
    ("refexp", ["--loss", "hinge"], ["loss.kind=ce"], "'loss.kind'"),
    ("refexp", ["--scenes", "dense"], ["scenes.kinds=[sparse]"], "'scenes.kinds'"),
    ("r2r", ["--connectivity", "c", "--r2r-dir", "r"], ["world.source=procedural"], "'world.source'"),
    ("r2r", ["--features", "f.tsv"], ["world.features=g.tsv"], "'world.features'"),
    ("speaker", ["--r2r-dir", "r", "--connectivity", "c"], ["world.source=real", "data.r2r_dir=elsewhere"], "'data.r2r_dir'"),
    ("verifier", ["--agent", "a.pt"], ["data.agent=b.pt"], "'data.agent'"),
    ("verifier", ["--head", "concat"], ["model.head=dot"], "'model.head'"),
    ("verifier", ["--input", "argmax"], ["data.input=weighted"], "'data.input'"),
    ("verifier", ["--view", "faced"], ["data.view=detected"], "'data.view'"),
    ("verifier", ["--head", "sge"], ["train.stages=[{name: v, iterations: 3}]"], "'train.stages'"),  # SGE is fitted in one iteration
]


@pytest.mark.fault(UNREAD, expect="error")
@pytest.mark.parametrize("task, flag, items, key", FLAG_CONFLICTS, ids=[f"{t}:{' '.join(f)}+{'+'.join(i)}" for t, f, i, _ in FLAG_CONFLICTS])
def test_a_task_flag_contradicting_a_set_of_its_key_is_an_error_naming_both(task, flag, items, key, tmp_path, capsys):
    code, _, err = run_cli([*_train(task, tmp_path, items), *flag], capsys)
    line = assert_clear_error(code, err, flag[0], "--set", key, "give one of them")
    assert line.startswith("langnav: error: ")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(UNREAD, expect="error")
def test_a_task_flag_contradicting_a_config_file_names_the_file(tmp_path, capsys):
    path = tmp_path / "mine.yaml"
    path.write_text("task:\n  reward: sparse\n")
    code, _, err = run_cli(["train", "objectnav", "--out", tmp_path / "run", "--config", path, "--reward", "dense"], capsys)
    assert_clear_error(code, err, "--reward", str(path), "'task.reward'", "'sparse'", "'dense'")
    assert not (tmp_path / "run").exists()


def _flagged(cls, tmp_path: Path, *, preset: str | None = None, items: tuple[str, ...] = (), resume: bool = False, **flags):
    """The task built as ``langnav train`` builds it: (saved config,) preset, --set, then the task's flags."""
    from langnav.cli.train_cmd import _resumed, resolve_config

    args = argparse.Namespace(resume=resume, out=tmp_path, preset=preset, config=[], overrides=list(items), **flags)
    cfg = resolve_config(cls.name, _resumed(cls, args), args)
    cls.apply_train_options(cfg, args)
    return cls(cfg)


@pytest.mark.fault(UNREAD, expect="result")
def test_a_task_flag_overrides_a_preset_and_a_saved_config_and_may_repeat_a_set(tmp_path):
    import yaml

    from langnav.config_rules import user_source
    from langnav.tasks.objectnav.search.config import ObjectNavConfig
    from langnav.tasks.objectnav.search.task import ObjectNavTask
    from langnav.tasks.objectnav.verifier.task import VerifierTask

    none = {"reward": None, "inputs": None, "detector": None, "thda": False}
    task = _flagged(ObjectNavTask, tmp_path, preset="rtnet", **{**none, "reward": "dense"})  # the preset's reward is rtnet
    assert task.config.task.reward == "dense" and user_source(task.config, "task.reward") == "--reward"
    task = _flagged(ObjectNavTask, tmp_path, items=("task.reward=dense", "task.detector=gt"), **{**none, "reward": "dense", "detector": "gt"})
    assert (task.config.task.reward, task.config.task.detector) == ("dense", "gt")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(to_dict(apply_overrides(ObjectNavConfig(), {"task.reward": "sparse"})), sort_keys=False))
    assert _flagged(ObjectNavTask, tmp_path, resume=True, **{**none, "reward": "dense"}).config.task.reward == "dense"  # --resume with a flag
    # --thda splits the stages given (it never contradicts them) and makes the THDA settings read
    task = _flagged(ObjectNavTask, tmp_path / "t", items=("thda.episodes=100",), **{**none, "thda": True})
    assert [s.data for s in task.config.train.stages] == ["thda", "train"] and user_source(task.config, "train.stages") == "--thda"
    # SGE with no stages given: its one fitting iteration, whichever way the head was chosen
    for items, head in (((), "sge"), (("model.head=sge_single",), None)):
        task = _flagged(VerifierTask, tmp_path / "v", items=items, agent=None, head=head, input=None, view=None)
        assert [(s.name, s.iterations) for s in task.config.train.stages] == [("sge_fit", 1)]


@pytest.mark.fault(NEEDS, expect="result")
def test_turning_a_presets_feature_off_leaves_its_settings_of_it_unread(tmp_path, capsys):
    """``--preset rtnet --set model.graph=none`` (the scene-graph ablation's no-graph row): the
    preset's graph settings go unread by intent; the same setting given by the user still fails."""
    from langnav.tasks.objectnav.search.task import ObjectNavTask

    none = {"reward": None, "inputs": None, "detector": None, "thda": False}
    task = _flagged(ObjectNavTask, tmp_path, preset="rtnet", items=("model.graph=none",), **none)
    assert task.config.model.graph == "none" and task.config.task.reward == "rtnet"
    code, _, err = run_cli(["train", "objectnav", "--preset", "rtnet", "--out", tmp_path / "run", "--set", "model.graph=none", "--set", "model.graph_dim=16"], capsys)
    assert_clear_error(code, err, "--set: 'model.graph_dim'", "'model.graph'")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(NEEDS, expect="error")
def test_the_rules_name_the_task_flag_that_set_a_key(tmp_path, capsys):
    code, _, err = run_cli([*_train("objectnav", tmp_path, ["task.rewards={success: 1.0}"]), "--reward", "dense"], capsys)
    assert_clear_error(code, err, "--reward: 'task.reward' is only read when 'task.rewards'", "(set by --set)", "drop --reward")
    code, _, err = run_cli([*_train("objectnav", tmp_path, ["task.detector_settings.miss_rate=0.5"]), "--detector", "gt"], capsys)
    assert_clear_error(code, err, "--set: 'task.detector_settings.miss_rate'", "'task.detector'", "(set by --detector)")
    code, _, err = run_cli([*_train("refexp", tmp_path, ["loss.margin=0.3"]), "--loss", "ce"], capsys)
    assert_clear_error(code, err, "--set: 'loss.margin'", "'loss.kind'", "(set by --loss)")
    assert_nothing_written(tmp_path, set())


@pytest.mark.fault(NEEDS, expect="result")
def test_ppo_settings_of_a_saved_supervised_stage_still_load(tmp_path):
    """A checkpoint or ``config.yaml`` written before the rule, with PPO settings in every stage."""
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask

    stages = [{"name": "t", "iterations": 5, "ppo": {"gamma": 0.5, "clip": 0.1}}]
    R2RFollowerTask(apply_overrides(R2RFollowerConfig(), {"train.stages": stages}, source=saved_source(tmp_path / "old.pt")))


# ----- the inputs an evaluation reads from the run's config ------------------------------------------
FOLLOWER_TINY = {"world.houses": 6, "data.train_routes": 60, "data.val_routes": 20, "train.batch_size": 8, "train.threads": 1,
                 "train.eval_every": 4, "train.checkpoint_every": 4, "model.hidden": 16, "model.view_dim": 8, "model.word_dim": 8}  # fmt: skip


@pytest.fixture(scope="module")
def follower_run(tmp_path_factory):
    """(best.pt, features file, augmented file) of a 4-iteration follower trained on both files,
    and a speaker checkpoint of the same houses and features (for the round trip and augmentation)."""
    from langnav.features.tsv import write_tsv
    from langnav.tasks.r2r.config import R2RFollowerConfig
    from langnav.tasks.r2r.task import R2RFollowerTask
    from langnav.tasks.speaker.config import SpeakerTaskConfig
    from langnav.tasks.speaker.task import SpeakerTask
    from langnav.tasks.stages import StageConfig
    from langnav.training import Trainer
    from langnav.world.config import synth_config
    from langnav.world.houses.synth import build

    root = tmp_path_factory.mktemp("follower-inputs")
    probe = R2RFollowerTask(apply_overrides(R2RFollowerConfig(), FOLLOWER_TINY, source="test"))
    probe.setup(None)
    w = probe.world
    features = root / "features.tsv"
    write_tsv(features, [(w.scan_name_of(g), w.viewpoint_id(g), probe.features[g]) for g in range(len(probe.features))])
    augmented = root / "augmented.json"
    augmented.write_text(json.dumps(build(synth_config(probe.config.world, probe.config.data)).items["train"][:12]))
    cfg = apply_overrides(R2RFollowerConfig(), {**FOLLOWER_TINY, "world.features": str(features), "data.augmented": str(augmented)}, source="test")
    cfg.train.stages = [StageConfig(name="teacher", iterations=4, feedback="teacher")]
    Trainer(R2RFollowerTask(cfg), root / "follower").fit()
    speaker = apply_overrides(SpeakerTaskConfig(), {k: v for k, v in FOLLOWER_TINY.items() if k != "model.view_dim"} | {"model.step_dim": 8, "world.features": str(features)}, source="test")
    speaker.train.stages = [StageConfig(name="speaker", iterations=4)]
    Trainer(SpeakerTask(speaker), root / "speaker").fit()
    return root / "follower" / "checkpoints" / "best.pt", features, augmented, root / "speaker" / "checkpoints" / "best.pt"


def _eval_r2r(ckpt: Path, *more) -> list:
    return ["eval", "r2r", "--checkpoint", ckpt, "--split", "val_seen", *more]


class _Changed:
    """One byte appended to a file for the duration of a ``with`` block (the fixture's files are shared)."""

    def __init__(self, path: Path) -> None:
        self.path, self.data = path, path.read_bytes()

    def __enter__(self) -> Path:
        self.path.write_bytes(self.data + b"\n")
        return self.path

    def __exit__(self, *exc) -> None:
        self.path.write_bytes(self.data)


@pytest.mark.fault(CHANGED, expect="result")
def test_eval_r2r_of_a_run_with_unchanged_inputs_passes(follower_run, capsys):
    ckpt, features, augmented, _ = follower_run
    code, _, err = run_cli(_eval_r2r(ckpt), capsys)
    assert code == 0, err


@pytest.mark.fault(CHANGED, expect="error")
@pytest.mark.parametrize("which, key", [(2, "'data.augmented'"), (1, "'world.features'")], ids=["augmented", "features"])
def test_eval_r2r_refuses_a_changed_input_the_checkpoint_relies_on(follower_run, which, key, tmp_path, capsys):
    ckpt = follower_run[0]
    with _Changed(follower_run[which]) as path:
        code, _, err = run_cli(_eval_r2r(ckpt, "--metrics", tmp_path / "m.json"), capsys)
    assert_clear_error(code, err, str(ckpt), key, str(path), "has changed since the run recorded it")
    assert not (tmp_path / "m.json").exists()


@pytest.mark.fault("output paths", expect="error")
@pytest.mark.parametrize("flag, which", [("--metrics", 1), ("--results", 2)], ids=["metrics-over-features", "results-over-augmented"])
def test_eval_r2r_never_writes_over_a_file_the_run_reads(follower_run, flag, which, capsys):
    """The run's features and augmented data are not flags of the eval, but its outputs may not replace them."""
    ckpt, target = follower_run[0], follower_run[which]
    before = target.read_bytes()
    code, _, err = run_cli(_eval_r2r(ckpt, flag, target), capsys)
    assert_clear_error(code, err, str(target), flag, "a file the run reads")
    assert target.read_bytes() == before


@pytest.mark.fault(CHANGED, expect="result")
def test_eval_r2r_does_not_check_an_input_a_flag_replaces(follower_run, tmp_path, capsys):
    """``--features`` replaces the run's features file: that one may have changed, the flag's is read."""
    ckpt, features, _, _ = follower_run
    mine = tmp_path / "mine.tsv"
    mine.write_bytes(features.read_bytes())
    with _Changed(features):
        code, _, err = run_cli(_eval_r2r(ckpt, "--features", mine), capsys)
    assert code == 0, err


@pytest.mark.fault(CHANGED, expect="error")
def test_eval_speaker_refuses_a_changed_input_of_its_round_trip_follower(follower_run, capsys):
    follower, _, augmented, speaker = follower_run
    with _Changed(augmented):
        code, _, err = run_cli(["eval", "speaker", "--checkpoint", speaker, "--follower", follower, "--split", "val_seen"], capsys)
    assert_clear_error(code, err, str(follower), "'data.augmented'", "has changed")


@pytest.mark.fault(CHANGED, expect="error")
def test_augmenting_with_a_speaker_refuses_its_changed_features(follower_run, tmp_path, capsys):
    from langnav.tasks.speaker.augment import AugmentConfig, augment

    _, features, _, speaker = follower_run
    assert len(augment(speaker, AugmentConfig(routes=2))) == 2
    with _Changed(features):
        with pytest.raises(LangnavError, match=r"best.pt: the run's input 'world.features' .*has changed since the run recorded it"):
            augment(speaker, AugmentConfig(routes=2))
        code, _, err = run_cli(["data", "augment", "--speaker", speaker, "--routes", "2", "--out", tmp_path / "aug.json"], capsys)
    assert_clear_error(code, err, str(speaker), "'world.features'", "has changed")
    assert not (tmp_path / "aug.json").exists()
