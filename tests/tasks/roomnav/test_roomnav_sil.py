"""Self-supervised imitation (SIL) of RoomNav: ``adapt`` updates a copy's navigator parameters only,
a SIL evaluation is repeatable, models without the room recognizer or a grounding head are refused,
and ``langnav eval roomnav --sil-steps`` works on a tiny run with every head."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.errors import LangnavError
from langnav.models.roomnav import RoomNavigatorConfig
from langnav.tasks.roomnav import SUMMARY_KEYS
from langnav.tasks.roomnav.sil import SILConfig, adapt, check_model
from langnav.tasks.roomnav.task import RoomNavTask
from tests.helpers.tiny import ROOMNAV_MODEL, roomnav_config

HEADS = ("cp_next", "cp_rs", "re", "sg_crd", "sg_pn")
METRIC_KEYS = ["n", "SR", "SR_stop", "SPL", "nonstop_SPL", "steps", "SR_easy", "SR_medium", "SR_hard", "sil_steps"]

RUN_CONFIG = """
world: {houses: 6, seed: 2}
data: {train_episodes: 40, val_episodes: 12}
train:
  batch_size: 16
  threads: 1
  eval_every: 20
  checkpoint_every: 20
  log_every: 5
  optim: {lr: 0.003}
  stages:
    - {name: teacher, iterations: 20, feedback: teacher}
    - {name: mix, iterations: 5, feedback: mix}
model: {word_dim: 8, instruction_dim: 8, visual_dim: 8, prev_action_dim: 4, cand_dim: 8, hidden: 16, re_hidden: 16,
        room_dim: 4, rs_hidden: 8, question_hidden: 8, max_rooms: 4,
        cp_next: true, cp_rs: true, re: true, sg_crd: true}
"""


def tiny_task(**heads: bool) -> RoomNavTask:
    cfg = roomnav_config()
    cfg.model = RoomNavigatorConfig(**ROOMNAV_MODEL, **heads)
    task = RoomNavTask(cfg)
    task.setup(None)
    return task


@pytest.fixture(scope="module")
def task() -> RoomNavTask:
    return tiny_task(**dict.fromkeys(HEADS, True))


def house_batch(task: RoomNavTask, split: str = "val_unseen") -> tuple[np.ndarray, str]:
    data = task.splits[split]
    scans = np.array([e.scan for e in data.episodes])
    scan = scans[0]
    return np.flatnonzero(scans == scan), str(scan)


def snapshot(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {n: p.detach().clone() for n, p in model.named_parameters()}


# ----- adapt ----------------------------------------------------------------------------------------
def test_adapt_updates_only_the_navigator_parameters_of_a_copy(task: RoomNavTask):
    torch.manual_seed(0)
    model = task.build_model()
    model.train()
    before = snapshot(model)
    index, scan = house_batch(task)
    adapted = adapt(task, model, task.splits["val_unseen"], index, SILConfig(steps=5, updates=3, lr=1e-2), scan)
    assert adapted is not model and not adapted.training
    assert model.training, "adapt must restore the original's mode"
    # the original is untouched
    for n, p in model.named_parameters():
        assert torch.equal(p, before[n]), f"adapt changed the original's {n}"
    after = dict(adapted.named_parameters())
    assert set(after) == set(before)
    changed = {n for n in after if not torch.equal(after[n], before[n])}
    nav = {id(p) for p in adapted.navigator_parameters()}
    nav_names = {n for n, p in adapted.named_parameters() if id(p) in nav}
    # what SIL trains moved ...
    for prefix in ("cell.", "visual.", "encoder.embedding.", "encoder.lstm.", "crd_head.", "question."):
        assert any(n.startswith(prefix) for n in changed), f"no {prefix}* parameter was updated"
    # ... and nothing else did: never the recognizer nor the action scoring
    assert changed <= nav_names, sorted(changed - nav_names)
    for prefix in ("recognizer.", "cand_proj.", "cand_score.", "stop_embedding"):
        names = [n for n in after if n.startswith(prefix)]
        assert names and not set(names) & changed, prefix


def test_adapt_with_current_room_detection_only(task: RoomNavTask):
    t = tiny_task(re=True, sg_crd=True)
    torch.manual_seed(0)
    model = t.build_model()
    before = snapshot(model)
    index, scan = house_batch(t)
    adapted = adapt(t, model, t.splits["val_unseen"], index, SILConfig(steps=4, updates=2, lr=1e-2), scan)
    assert not torch.equal(adapted.crd_head.weight, before["crd_head.weight"])
    assert torch.equal(adapted.recognizer.heads.weight, before["recognizer.heads.weight"])


def test_adapt_does_not_depend_on_the_global_random_state(task: RoomNavTask):
    torch.manual_seed(0)
    model = task.build_model()
    index, scan = house_batch(task)
    adapted = []
    for seed in (1, 2):
        torch.manual_seed(seed)
        adapted.append(adapt(task, model, task.splits["val_unseen"], index, SILConfig(steps=5), scan))
    for (n, p), q in zip(adapted[0].named_parameters(), adapted[1].parameters()):
        assert torch.equal(p, q), f"{n} differs between two identical adaptations"


def test_adapt_is_repeatable_from_the_same_random_state(task: RoomNavTask):
    torch.manual_seed(0)
    model = task.build_model()
    index, scan = house_batch(task)
    adapted = []
    for _ in range(2):
        torch.manual_seed(7)
        adapted.append(adapt(task, model, task.splits["val_unseen"], index, SILConfig(steps=5), scan))
    assert all(torch.equal(p, q) for p, q in zip(adapted[0].parameters(), adapted[1].parameters()))
    # another SIL seed explores (and so adapts) differently
    torch.manual_seed(7)
    other = adapt(task, model, task.splits["val_unseen"], index, SILConfig(steps=5, seed=1), scan)
    assert not all(torch.equal(p, q) for p, q in zip(adapted[0].parameters(), other.parameters()))


def test_sil_explores_a_share_of_the_step_budget():
    assert SILConfig().explore_steps(20) == 0  # off by default
    assert SILConfig(share=0.1).explore_steps(200) == 20  # the reference: 20 of 200 steps
    assert SILConfig(share=0.1).explore_steps(20) == 2 and SILConfig(share=0.01).explore_steps(20) == 1  # at least one step
    assert SILConfig(steps=7).explore_steps(20) == 7
    from langnav.config import ConfigError, validate

    with pytest.raises(ConfigError, match="sil.share"):
        validate(SILConfig(share=0.1, steps=3))


def test_sil_asks_its_questions_without_the_houses_room_labels(task: RoomNavTask, monkeypatch):
    """The passed-room questions of an unseen house come from what the recognizer named: the
    house's true room inventory (a label the agent does not have there) is never read."""
    torch.manual_seed(0)
    model = task.build_model()
    index, scan = house_batch(task)
    torch.manual_seed(3)
    expected = adapt(task, model, task.splits["val_unseen"], index, SILConfig(share=0.25), scan)
    monkeypatch.setattr(task, "house_types", None)  # reading it would fail
    torch.manual_seed(3)
    got = adapt(task, model, task.splits["val_unseen"], index, SILConfig(share=0.25), scan)
    assert all(torch.equal(p, q) for p, q in zip(expected.parameters(), got.parameters()))


# ----- check_model ----------------------------------------------------------------------------------
def test_check_model_needs_the_room_recognizer():
    t = tiny_task(sg_crd=True, sg_pn=True, cp_next=True)
    with pytest.raises(LangnavError) as err:
        check_model(t.build_model(), "runs/x/checkpoints/best.pt")
    msg = str(err.value)
    assert "runs/x/checkpoints/best.pt" in msg and "room recognizer" in msg and "\n" not in msg


def test_check_model_needs_a_grounding_head():
    t = tiny_task(re=True, cp_next=True, cp_rs=True)
    with pytest.raises(LangnavError) as err:
        check_model(t.build_model(), "some.pt")
    msg = str(err.value)
    assert "some.pt" in msg and "sg_crd" in msg and "sg_pn" in msg
    check_model(tiny_task(re=True, sg_pn=True).build_model())  # one grounding head is enough


def test_evaluate_refuses_sil_without_the_recognizer_and_names_the_checkpoint():
    t = tiny_task(sg_crd=True, sg_pn=True)
    t.checkpoint_file = "base.pt"
    model = t.build_model()
    t.evaluate(model, "val_unseen")  # without SIL it evaluates
    t.config.sil.steps = 3
    with pytest.raises(LangnavError, match=r"base\.pt: .*room recognizer"):
        t.evaluate(model, "val_unseen")


# ----- through the CLI --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def heads_run(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("roomnav_sil")
    config = root / "tiny.yaml"
    config.write_text(RUN_CONFIG)
    run = root / "run"
    assert main(["train", "roomnav", "--out", str(run), "--config", str(config), "--set", "model.sg_pn=true", "--set", "task.max_steps=12"]) == 0
    return run


def test_tiny_run_with_every_head_logs_every_term(heads_run: Path):
    import csv

    with open(heads_run / "log.csv") as f:
        header = next(csv.reader(f))
    for term in ("action", "next_room", "room_sequence", "recognizer", "current_room", "passed_room"):
        assert f"{term}_loss" in header, header
    assert (heads_run / "checkpoints" / "best.pt").is_file()


def test_sil_evaluation_is_repeatable(heads_run: Path, tmp_path: Path):
    task, model = RoomNavTask.from_checkpoint(heads_run / "checkpoints" / "best.pt")
    assert model.config.heads == list(HEADS)

    def evaluate(tag: str) -> tuple[dict, dict]:
        out = tmp_path / f"{tag}.json"
        with torch.no_grad():  # as `langnav eval` runs it
            metrics = task.evaluate(model, "val_unseen", results_path=out)
        return metrics, json.loads(out.read_text())

    plain, plain_paths = evaluate("plain")
    assert "sil_steps" not in plain
    before = snapshot(model)
    task.config.sil.steps, task.config.sil.lr, task.config.sil.updates = 5, 0.05, 10  # strong enough to change the walks
    (m1, r1), (m2, r2) = evaluate("sil1"), evaluate("sil2")
    assert r1 != plain_paths, "SIL did not change a single trajectory: the test would not see a difference"
    assert m1 == m2 and r1 == r2
    assert m1["sil_steps"] == 5 and list(m1) == METRIC_KEYS and m1["n"] == 12
    # SIL adapts copies: the evaluated model itself is unchanged, so evaluation without SIL is too
    assert all(torch.equal(p, before[n]) for n, p in model.named_parameters())
    task.config.sil.steps = 0
    assert task.evaluate(model, "val_unseen") == plain


def test_eval_with_sil_through_the_cli(heads_run: Path, tmp_path: Path, capsys):
    out = tmp_path / "m.json"
    ckpt = heads_run / "checkpoints" / "best.pt"
    code = main(["eval", "roomnav", "--checkpoint", str(ckpt), "--split", "val_unseen", "--sil-steps", "3", "--sil-updates", "2", "--sil-noise", "0.05", "--metrics", str(out)])
    assert code == 0
    got = json.loads(out.read_text())
    assert list(got) == ["val_unseen"]
    m = got["val_unseen"]
    assert sorted(m) == sorted(METRIC_KEYS) and list(m) == [*SUMMARY_KEYS, "sil_steps"]
    assert m["sil_steps"] == 3 and m["n"] == 12
    assert 0 <= m["SR_stop"] <= m["SR"] <= 1 and 0 <= m["SPL"] <= m["SR_stop"] + 1e-9
    assert "val_unseen" in capsys.readouterr().out
    # without --sil-steps: the training run's own metrics, no sil_steps
    plain = tmp_path / "plain.json"
    assert main(["eval", "roomnav", "--checkpoint", str(ckpt), "--split", "val_unseen", "--metrics", str(plain)]) == 0
    assert json.loads(plain.read_text()) == {"val_unseen": json.loads((heads_run / "metrics" / "val_unseen.json").read_text())}
