"""The speaker: training, save/load, decoding, BLEU, augmentation and pragmatic re-ranking."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.checkpoints import read_checkpoint, save_checkpoint
from langnav.tasks.kit.episodes import load_r2r
from langnav.tasks.r2r.task import R2RFollowerTask
from langnav.tasks.speaker.augment import AugmentConfig, augment, write_augmented
from langnav.tasks.speaker.landmarks import grounded, landmark_words
from langnav.tasks.speaker.metrics import bleu4
from langnav.tasks.speaker.roundtrip import round_trip
from langnav.tasks.speaker.pragmatic import choose, exploration_path, pragmatic_predict, propose, speaker_scores
from langnav.tasks.speaker.routes import panorama_views, route_features, step_dim
from langnav.tasks.speaker.task import SpeakerTask, load_speaker
from langnav.training import StageConfig, Trainer
from langnav.world.houses.synth import SynthConfig
from tests.helpers.tiny import R2R_SYNTH, r2r_config, speaker_config


@pytest.fixture(scope="module")
def speaker_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("speaker-run")
    final = Trainer(SpeakerTask(speaker_config()), run).fit()
    return run, final


@pytest.fixture(scope="module")
def speaker_model(speaker_run):
    run, _ = speaker_run
    cfg, tok, ckpt = load_speaker(run / "checkpoints" / "best.pt")
    task = SpeakerTask(cfg)
    task.setup(None, tokenizer=tok)
    model = task.build_model()
    model.load_state_dict(ckpt["model"])
    model.eval()
    return task, model


@pytest.fixture(scope="module")
def follower_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("follower-run")
    Trainer(R2RFollowerTask(r2r_config()), run).fit()
    return run


@pytest.fixture(scope="module")
def follower(follower_run):
    run = follower_run
    task = R2RFollowerTask(r2r_config())
    task.setup(None, splits=["val_unseen"])
    model = task.build_model()
    model.load_state_dict(read_checkpoint(run / "checkpoints" / "best.pt")["model"])
    model.eval()
    return task, model


# ----- training and the run folder ---------------------------------------------------------------
def test_tiny_speaker_training_lowers_its_loss(speaker_run):
    run, final = speaker_run
    with open(run / "log.csv") as f:
        losses = [float(r["loss"]) for r in csv.DictReader(f)]
    assert losses[-1] < 0.8 * losses[0]
    for split in ("val_seen", "val_unseen"):
        m = json.loads((run / "metrics" / f"{split}.json").read_text())
        assert m == pytest.approx(final[split])
        assert set(m) == {"n", "BLEU", "word_loss", "length", "landmarks"} and 0 <= m["BLEU"] <= 100 and m["n"] == 40
        assert 0 <= m["landmarks"] <= 1
        rows = json.loads((run / "metrics" / f"{split}_results.json").read_text())
        assert len(rows) == 40 and all(r["instruction"] and r["references"] for r in rows)


def test_speaker_save_load_round_trip(speaker_run, speaker_model):
    run, _ = speaker_run
    task, model = speaker_model
    again = task.build_model()
    again.load_state_dict(read_checkpoint(run / "checkpoints" / "best.pt")["model"])
    again.eval()
    data = task.splits["val_unseen"]
    assert task.describe(model, data) == task.describe(again, data)
    r, rl, tok, ln, views = task.batch(data, np.arange(8))
    assert torch.equal(model.sequence_log_prob(r, rl, tok, ln, views), again.sequence_log_prob(r, rl, tok, ln, views))


def test_load_speaker_rejects_a_follower_checkpoint(tmp_path):
    save_checkpoint(tmp_path / "f.pt", {"task": "r2r", "config": {}, "extra": {}})
    with pytest.raises(Exception, match="not a speaker checkpoint"):
        load_speaker(tmp_path / "f.pt")


# ----- decoding ------------------------------------------------------------------------------------
def test_beam_search_is_ordered_by_score_and_scores_are_log_probs(speaker_model):
    task, model = speaker_model
    data = task.splits["val_unseen"]
    route, route_len, views = task.routes(data, np.arange(4))
    beams = model.beam_search(route, route_len, views, beam=3, max_words=40, grounding=0.0)  # unbiased: scores are log P
    for i, hyps in enumerate(beams):
        assert 1 <= len(hyps) <= 3
        scores = [s for _, s in hyps]
        assert scores == sorted(scores, reverse=True)
        toks, score = hyps[0]
        if len(toks) < 40:  # a finished hypothesis: its score is log P(tokens + EOS)
            t = torch.tensor([toks + [task.tokenizer.eos_id]])
            lp = model.sequence_log_prob(route[i : i + 1], route_len[i : i + 1], t, torch.tensor([t.shape[1]]), views[i : i + 1])
            assert float(lp.detach()) == pytest.approx(score, abs=1e-3)
    # Beam 1 keeps the greedy path live and every hypothesis that could end on the way, so its best
    # finished instruction is at least as probable as the greedy one.
    greedy = model.generate(route, route_len, views, max_words=40, grounding=0.0)
    one = model.beam_search(route, route_len, views, beam=1, max_words=40, grounding=0.0)
    for i, g in enumerate(greedy):
        if len(g) < 40:
            t = torch.tensor([g + [task.tokenizer.eos_id]])
            lp = float(model.sequence_log_prob(route[i : i + 1], route_len[i : i + 1], t, torch.tensor([t.shape[1]]), views[i : i + 1]).detach())
            assert one[i][0][1] >= lp - 1e-4


def test_sampling_is_seeded(speaker_model):
    task, model = speaker_model
    data = task.splits["val_unseen"]
    route, route_len, views = task.routes(data, np.arange(6))
    a = model.generate(route, route_len, views, sample=True, generator=torch.Generator().manual_seed(3))
    b = model.generate(route, route_len, views, sample=True, generator=torch.Generator().manual_seed(3))
    assert a == b


def test_route_features_mark_stop_and_follow_the_route(speaker_model):
    task, _ = speaker_model
    data = task.splits["val_unseen"]
    d = task.data.features.shape[2]
    assert data.route.shape[2] == step_dim(d)
    for k in range(5):
        n = int(data.route_len[k])
        assert n == len(data.paths[k])  # moves plus the STOP step
        assert data.route[k, n - 1, -1] == 1 and not data.route[k, : n - 1, -1].any()
        assert not data.route[k, n:].any()
        # the mean panorama of the step is that of the viewpoint the agent stands at
        np.testing.assert_allclose(data.route[k, 0, d + 6 : 2 * d + 6], task.data.features[data.paths[k][0]].mean(0), rtol=1e-5)
    views = panorama_views(task.data.features, data.step_vp[:2], data.step_heading[:2])
    n0 = int(data.route_len[0])
    assert views.shape == (2, data.step_vp.shape[1], 36, d + 4)
    np.testing.assert_allclose(views[0, 0, :, :d], task.data.features[data.paths[0][0]])
    assert not views[0, n0:].any()
    with pytest.raises(ValueError, match="non-adjacent"):
        route_features(task.data.world, task.data.features, [np.array([data.paths[0][0], data.paths[0][-1]])], np.zeros(1))


def test_bleu4():
    refs = [["walk past the sofa .", "go by the couch"], ["Turn left, stop."]]
    assert bleu4(["walk past the sofa .", "turn left , stop ."], refs) == pytest.approx(100.0)
    assert bleu4(["walk past the sofa", "turn left and stop"], refs) < 100
    assert bleu4(["a b c d", "x"], refs) < 5
    with pytest.raises(ValueError, match="2 hypotheses but 1"):
        bleu4(["a", "b"], [["a"]])


# ----- augmentation --------------------------------------------------------------------------------
def test_augmented_routes_are_valid_r2r_paths_in_training_buildings(speaker_run, speaker_model, tmp_path):
    run, _ = speaker_run
    task, _ = speaker_model
    items = augment(run / "checkpoints" / "best.pt", AugmentConfig(routes=30, instructions=2, seed=1))
    write_augmented(tmp_path / "aug.json", items)
    world = task.data.world
    ds = load_r2r(tmp_path / "aug.json", world)
    assert len(ds) == 60
    train_scans = {e.scan for e in task.data.splits["train"].episodes}
    for it in items:
        g = np.array([world.global_index(it["scan"], v) for v in it["path"]])
        assert world.first_jump(g) is None and 4 <= len(g) <= 7
        assert it["scan"] in train_scans and all(isinstance(t, str) and t for t in it["instructions"])
    again = augment(run / "checkpoints" / "best.pt", AugmentConfig(routes=30, instructions=2, seed=1))
    assert again == items  # seeded
    dropped = augment(run / "checkpoints" / "best.pt", AugmentConfig(routes=30, seed=1, env_dropout=0.5))
    assert [it["path"] for it in dropped] == [it["path"] for it in items]


def test_follower_reads_augmented_splits(tmp_path, speaker_run):
    run, _ = speaker_run
    write_augmented(tmp_path / "aug.json", augment(run / "checkpoints" / "best.pt", AugmentConfig(routes=20)))
    cfg = r2r_config()
    cfg.data.augmented = str(tmp_path / "aug.json")
    cfg.data.env_dropout = 0.3
    cfg.train.stages = [StageConfig(name="pre", iterations=4, data="augmented"), StageConfig(name="both", iterations=4, data="train+augmented")]
    task = R2RFollowerTask(cfg)
    task.setup(None)
    assert len(task.splits["augmented"]) == 20
    assert len(task.splits["train+augmented"]) == len(task.splits["train"]) + 20
    model = task.build_model()
    loss, _ = task.loss(model, cfg.train.stages[0], np.random.default_rng(0))
    loss.backward()
    assert torch.isfinite(loss)


def test_data_augment_cli(speaker_run, tmp_path):
    run, _ = speaker_run
    out = tmp_path / "aug.json"
    proc = subprocess.run([sys.executable, "-m", "langnav.cli.main", "data", "augment", "--speaker", str(run / "checkpoints" / "best.pt"),
                           "--routes", "12", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(out.read_text())) == 12 and "wrote 12 routes" in proc.stdout
    bad = subprocess.run([sys.executable, "-m", "langnav.cli.main", "data", "augment", "--speaker", str(tmp_path / "none.pt"), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "none.pt" in bad.stderr and "Traceback" not in bad.stderr


# ----- pragmatic inference ---------------------------------------------------------------------------
def test_pragmatic_lambda_zero_is_the_followers_choice(follower, speaker_model):
    f_task, f_model = follower
    s_task, s_model = speaker_model
    data = f_task.splits["val_unseen"]
    index = np.arange(12)
    cands = propose(f_task, f_model, data, index, 4, seed=0)
    assert cands.follower_logp.shape == (12, 4)
    greedy = f_task.predict(f_model, data)
    for j, i in enumerate(index):  # candidate 0 is the greedy route
        ids = f_task.world.viewpoint_ids(cands.paths[j][0])
        assert ids == [step[0] for step in greedy[data.episodes[i].instr_id]]
    s_logp = np.zeros_like(cands.follower_logp)
    assert (choose(cands.follower_logp, s_logp, 0.0) == cands.follower_logp.argmax(1)).all()
    tok = s_task.tokenizer
    ids = [tok.encode(data.episodes[i].instruction, 80) for i in index]
    lens = np.array([len(s) for s in ids])
    toks = np.zeros((len(ids), lens.max()), dtype=np.int64)
    for k, s in enumerate(ids):
        toks[k, : len(s)] = s
    s_logp = speaker_scores(s_model, f_task.world, f_task.features, cands, data, index, toks, lens)
    assert s_logp.shape == (12, 4) and (s_logp < 0).all()
    # K = 1: re-ranking cannot change anything; the result is the greedy trajectory
    honest, chosen = pragmatic_predict(f_task, f_model, s_model, tok, data, k=1, lam=0.95)
    for e in data.episodes:
        assert [s[0] for s in chosen[e.instr_id]] == [s[0] for s in greedy[e.instr_id]] == [s[0] for s in honest[e.instr_id]]


def test_exploration_path_walks_every_candidate_and_ends_on_the_chosen(follower):
    f_task, f_model = follower
    data = f_task.splits["val_unseen"]
    world = f_task.world
    cands = propose(f_task, f_model, data, np.arange(10), 4, seed=5, temperature=2.0)
    for per in cands.paths:
        for chosen in range(4):
            walk = exploration_path(world, per, chosen)
            assert walk[0] == per[0][0] and walk[-1] == per[chosen][-1]
            assert world.first_jump(walk, allow_repeats=False) is None
            for p in per:  # every candidate's end was visited
                assert p[-1] in walk
            if all(len(p) == len(per[chosen]) and (p == per[chosen]).all() for p in per):
                assert (walk == per[chosen]).all()


# ----- landmark grounding ------------------------------------------------------------------------------
def _rooms_masked(text: str, rooms: list[str]) -> str:
    """``text`` with "the <room>" read as a room where a room shares its name with an object."""
    for r in rooms:
        text = re.sub(rf"\bthe {re.escape(r)}\b", "the room", text, flags=re.IGNORECASE)
    return text


def test_landmark_check_accepts_the_annotators_landmarks_and_rejects_absent_objects():
    from langnav.tasks.speaker.landmarks import check_landmarks, mentions
    from langnav.world.houses.priors import load_priors
    from langnav.world.houses.synth import build

    priors = load_priors(SynthConfig().priors)  # the default houses' table
    cats, cols = list(priors.categories), list(priors.colours)
    # "toilet" is a room as well as an object: the annotator says "enter the toilet" of the room, which
    # the check, reading object names, cannot tell from the object ("the orange toilet" stays)
    rooms_named = [r for r in priors.room_types if r in priors.categories]
    assert mentions("Walk past the red potted plants and the sofa.", ["potted plant", "plant", "sofa"], ["red"]) == [("potted plant", "red"), ("sofa", None)]
    synth = build(SynthConfig(**R2R_SYNTH))
    houses = {h.name: h for h in synth.houses}
    world = synth.world
    items, absent = [], []
    for it in synth.items["val_unseen"]:
        h = houses[it["scan"]]
        route = [int(np.flatnonzero(h.scan.viewpoints == v)[0]) for v in it["path"]]
        items += [(it["scan"], np.array(route), _rooms_masked(t, rooms_named)) for t in it["instructions"]]
        present = {o.category for o in h.objects}
        missing = next((c for c in cats if c not in present), None)
        if missing:
            absent.append((it["scan"], np.array(route), f"walk past the {missing} and stop"))
    ref = check_landmarks(houses, items, cats, cols)
    assert ref.mentioned > 50 and ref.share == 1.0  # the annotator only names objects on or beside the route
    bad = check_landmarks(houses, absent, cats, cols)
    assert bad.mentioned == len(absent) > 0 and bad.grounded == 0
    assert world.num_viewpoints == sum(h.scan.num_viewpoints for h in synth.houses)


# ----- landmark head, grounded decoding, round trip ----------------------------------------------
def test_landmark_labels_agree_with_the_landmark_check(speaker_model):
    task, _ = speaker_model
    w = task.data.world
    data = task.splits["val_unseen"]
    checked = 0
    for path in data.paths[:20]:
        scan = w.scan_name_of(int(path[0]))
        local = path - int(w.offsets[w.scan_index(scan)])
        house = task.data.houses[scan]
        from_labels = task.near[path].any(0) | task.stop[path[-1]]
        for k, c in enumerate(task.categories):
            assert bool(from_labels[k]) == grounded(house, local, c, None), (scan, c)
        checked += int(from_labels.sum())
    assert checked > 0


def test_landmark_words_skip_colour_room_and_shared_words():
    vocab = ["<PAD>", "teddy", "bear", "dining", "table", "orange", "toilet", "bed", "potted", "plant"]
    cats = ["teddy bear", "dining table", "orange", "toilet", "bed", "potted plant", "bear"]
    pairs = dict((cats[k], vocab[t]) for t, k in landmark_words(vocab, cats, ["orange", "dining room", "toilet"]))
    assert pairs == {"teddy bear": "teddy", "dining table": "table", "bed": "bed", "potted plant": "potted"}


def test_landmark_head_trains_and_the_grounding_bias_lands_on_category_words(speaker_run, speaker_model):
    task, model = speaker_model
    run, _ = speaker_run
    with open(run / "log.csv") as f:
        rows = list(csv.DictReader(f))
    assert "landmark_loss" in rows[0] and float(rows[-1]["landmark_loss"]) < float(rows[0]["landmark_loss"])
    route, route_len, views = task.routes(task.splits["val_unseen"], np.arange(4))
    mask = torch.arange(views.shape[1])[None, :] < route_len[:, None]
    assert model.grounding_bias(views, mask, 0.0) is None
    bias = model.grounding_bias(views, mask, 2.0)
    words = model.landmark_words
    assert len(words) > 20
    others = torch.ones(model.vocab_size, dtype=torch.bool)
    others[words[:, 0]] = False
    assert (bias[:, others] == 0).all() and (bias[:, words[:, 0]] <= 0).all() and (bias[:, words[:, 0]] < 0).any()
    logp = torch.nn.functional.logsigmoid(model.landmark_logits(views).masked_fill(~mask[:, :, None], float("-inf")).amax(1))
    assert torch.allclose(bias[:, words[:, 0]], 2.0 * logp[:, words[:, 1]])
    # A bias of 0 decodes the plain model; a strong one names only what the head detects.
    assert model.encode(route, route_len, views, 0.0)[0][4] is None
    assert torch.allclose(model.encode(route, route_len, views, 2.0)[0][4], bias)
    strong = model.generate(route, route_len, views, grounding=50.0)
    detected = logp > np.log(0.5)
    for i, seq in enumerate(strong):
        for t, k in words.tolist():
            if t in seq:
                assert detected[i, k], (task.tokenizer.decode(seq), task.categories[k])


def test_round_trip_with_the_human_instructions_equals_the_human_score(follower):
    task, model = follower
    data = task.splits["val_unseen"]
    texts = {e.path_id: e.instruction for e in reversed(data.episodes)}  # reversed: the first one wins
    out = round_trip(task, model, data, texts)
    assert out["speaker"]["n"] == out["human"]["n"] == len({e.path_id for e in data.episodes})
    assert out["speaker"] == pytest.approx(out["human"])
    with pytest.raises(ValueError, match="no speaker instruction"):
        round_trip(task, model, data, {})


def test_eval_speaker_cli_reports_bleu_landmarks_and_round_trip(speaker_run, follower_run, tmp_path):
    run, _ = speaker_run
    metrics = tmp_path / "m.json"
    cmd = [sys.executable, "-m", "langnav.cli.main", "eval", "speaker", "--checkpoint", str(run / "checkpoints" / "best.pt"),
           "--split", "val_unseen", "--follower", str(follower_run / "checkpoints" / "best.pt"), "--metrics", str(metrics)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    m = json.loads(metrics.read_text())["val_unseen"]
    assert m["routes"] == 40 and 0 <= m["BLEU"] <= 100 and 0 <= m["landmarks"] <= 1
    assert set(m["round_trip"]) == {"speaker", "human"} and 0 <= m["round_trip"]["speaker"]["SR"] <= 1
    assert "round trip SR" in out.stdout


def test_eval_speaker_cli_defaults_to_the_eval_and_report_splits(speaker_run, tmp_path):
    run, _ = speaker_run
    metrics = tmp_path / "m.json"
    cmd = [sys.executable, "-m", "langnav.cli.main", "eval", "speaker", "--checkpoint", str(run / "checkpoints" / "best.pt"), "--metrics", str(metrics)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert set(json.loads(metrics.read_text())) >= {"val_seen", "val_unseen", "test"}


def test_eval_r2r_pragmatic_cli_loads_a_speaker_with_a_landmark_head(speaker_run, follower_run, tmp_path):
    run, _ = speaker_run
    metrics = tmp_path / "p.json"
    cmd = [sys.executable, "-m", "langnav.cli.main", "eval", "r2r", "--checkpoint", str(follower_run / "checkpoints" / "best.pt"),
           "--split", "val_unseen", "--pragmatic", "3", "--speaker", str(run / "checkpoints" / "best.pt"), "--metrics", str(metrics),
           "--lambda-sweep", "0,0.95"]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    m = json.loads(metrics.read_text())
    assert m["n"] == m["chosen_only"]["n"] > 0 and m["SR"] == pytest.approx(m["chosen_only"]["SR"])
    assert m["TL"] >= m["chosen_only"]["TL"]
    assert set(m["lambda_sweep"]) == {"0", "0.95"}
    same = m["lambda_sweep"]["0.95"]
    assert same["chosen_only"] == pytest.approx(m["chosen_only"])
    assert {k: v for k, v in same.items() if k != "chosen_only"} == pytest.approx({k: v for k, v in m.items() if k not in ("chosen_only", "lambda_sweep")})


def test_the_landmark_check_script_reports_test_with_a_route_interval_and_marks_the_chosen_split(speaker_run, tmp_path):
    run, _ = speaker_run
    out = tmp_path / "lm.json"
    script = Path(__file__).resolve().parents[3] / "scripts" / "check_speaker_landmarks.py"
    res = subprocess.run([sys.executable, str(script), "--speaker", str(run / "checkpoints" / "best.pt"), "--grounding", "0", "--grounding", "3", "--json", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    body = json.loads(out.read_text())
    chosen = str(speaker_config().train.select_metric).split("/")[0]
    assert body["report"] == "test" and body["selection"].split("/")[0] == chosen != "test"
    assert set(body["rows"]) == {"grounding 0", "grounding 3"}
    for splits in body["rows"].values():
        assert set(splits) == {"val_seen", "val_unseen", "test"}
        assert [s for s, b in splits.items() if b["chosen_on"]] == [chosen]
        for b in splits.values():
            iv = b["speaker_share_interval"]
            if b["speaker_mentions"]:
                assert iv["low"] <= b["speaker_share"] <= iv["high"]
    assert "not a figure to report" in next(line for line in res.stdout.splitlines() if line.startswith(f"grounding 0, {chosen}"))
    table = out.with_suffix(".md").read_text()
    assert "| grounding 3 | test |" in table and f"| {chosen} |" not in table  # the split chosen on is not shown
