"""Augmented data records what built it: ``langnav data augment`` writes ``<out>.built.json``
beside the R2R file (its SHA-256, command, settings, the speaker's SHA-256, the code digest); a
follower given a file whose record describes another file or other code stops, naming both; a
file without a record (the field's own augmented data) is read as it is; and augmented routes in a
building the follower holds out are refused."""

from __future__ import annotations

import json

import pytest

import langnav.provenance
from langnav.errors import LangnavError
from langnav.provenance import check_record, record_path
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.tasks.speaker.task import SpeakerTask
from langnav.training import Trainer
from tests.helpers.tiny import r2r_config, speaker_config

from .conftest import run_cli

FAULT = "augmented data"


@pytest.fixture(scope="module")
def speaker_ckpt(tmp_path_factory):
    run = tmp_path_factory.mktemp("speaker-run")
    Trainer(SpeakerTask(speaker_config()), run).fit()
    return run / "checkpoints" / "best.pt"


@pytest.fixture
def augmented(speaker_ckpt, tmp_path, capsys):
    out = tmp_path / "aug.json"
    code, _, err = run_cli(["data", "augment", "--speaker", speaker_ckpt, "--routes", "10", "--out", out], capsys)
    assert code == 0, err
    return out


def _follower(path) -> R2RFollowerTask:
    cfg = r2r_config()
    cfg.data.augmented = str(path)
    task = R2RFollowerTask(cfg)
    task.setup(None)
    return task


@pytest.mark.fault(FAULT, expect="result")
def test_augment_writes_its_record_and_a_follower_reads_the_file(augmented, speaker_ckpt):
    rec = json.loads(record_path(augmented).read_text())
    assert rec["format"] == "langnav-built" and rec["file"] == "aug.json" and rec["settings"]["routes"] == 10
    assert rec["inputs"]["speaker"]["path"] == str(speaker_ckpt) and rec["code"] == langnav.provenance.code_digest(*rec["code_modules"])
    assert "langnav data augment" in rec["command"]
    assert len(_follower(augmented).splits["augmented"]) == 10


@pytest.mark.fault(FAULT, expect="error")
def test_augmented_data_built_by_other_code_is_refused(augmented, monkeypatch):
    monkeypatch.setattr(langnav.provenance, "code_digest", lambda *modules: "0123456789abcdef0123")
    with pytest.raises(LangnavError, match=r"aug.json: the augmented data was built by other code \(code digest [0-9a-f]{20}; today's code is 0123456789abcdef0123\); rebuild it with `langnav data augment"):
        _follower(augmented)


@pytest.mark.fault(FAULT, expect="error")
def test_augmented_data_changed_after_its_record_is_refused(augmented):
    items = json.loads(augmented.read_text())
    items[0]["instructions"] = ["walk somewhere else"]
    augmented.write_text(json.dumps(items))
    with pytest.raises(LangnavError, match=r"aug.json: the record beside it \(aug.json.built.json\) describes another file"):
        _follower(augmented)


@pytest.mark.fault(FAULT, expect="result")
def test_augmented_data_without_a_record_is_read_as_it_is(augmented):
    record_path(augmented).unlink()
    assert check_record(augmented, "the augmented data") is None
    assert len(_follower(augmented).splits["augmented"]) == 10


@pytest.mark.fault(FAULT, expect="error")
def test_augmented_routes_in_a_held_out_building_are_refused(augmented, tmp_path):
    task = R2RFollowerTask(r2r_config())
    task.setup(None)
    held = task.splits["val_unseen"].episodes[0]
    items = json.loads(augmented.read_text())
    items.append({"scan": held.scan, "path_id": "leak", "path": list(held.path), "heading": 0.0, "distance": 1.0, "instructions": ["go"]})
    leak = tmp_path / "leak.json"
    leak.write_text(json.dumps(items))
    with pytest.raises(LangnavError, match=rf"leak.json: augmented routes in 1 building\(s\) that are not training buildings of this config: {held.scan} \(val_unseen\)"):
        _follower(leak)
