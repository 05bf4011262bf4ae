"""The heads of the Semantically Grounded Navigator: their labels (current room, room sequence,
passed-room questions), the room-sequence decoder's masks, the two-staged navigator step (RE feeds
stage 2 detached; what SIL may update), the task's named loss terms per head, and the presets that
switch the heads."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from langnav.config import apply_overrides, load_yaml_overrides
from langnav.errors import LangnavError
from langnav.models.room_heads import RoomRecognizer, RoomSequenceDecoder
from langnav.models.roomnav import NUM_LOW_LEVEL, RoomNavigator, RoomNavigatorConfig
from langnav.tasks.roomnav.labels import current_room_labels, passed_questions, sequence_targets
from langnav.tasks.roomnav.config import RoomNavConfig
from langnav.tasks.roomnav.task import RoomNavTask
from langnav.tasks.stages import StageConfig
from tests.helpers.tiny import ROOMNAV_MODEL, roomnav_config

HEADS = ("cp_next", "cp_rs", "re", "sg_crd", "sg_pn")
TERM_OF = {"cp_next": "next_room", "cp_rs": "room_sequence", "re": "recognizer", "sg_crd": "current_room", "sg_pn": "passed_room"}


def tiny_config(heads=HEADS, action_space: str = "panoramic") -> RoomNavConfig:
    cfg = roomnav_config()
    cfg.train.batch_size = 8
    cfg.task.action_space = action_space
    if action_space == "low_level":
        cfg.task.max_steps = 30
    cfg.model = RoomNavigatorConfig(**ROOMNAV_MODEL, **{h: True for h in heads})
    return cfg


@pytest.fixture(scope="module")
def task() -> RoomNavTask:
    t = RoomNavTask(tiny_config())
    t.setup(None)
    return t


def navigator(num_types: int = 5, action_space: str = "panoramic", **heads: bool) -> RoomNavigator:
    tokens = torch.zeros(num_types, 2, dtype=torch.long)
    tokens[:, 0] = torch.arange(num_types) + 3
    tokens[1, 1] = 2  # a two-word name
    return RoomNavigator(RoomNavigatorConfig(**ROOMNAV_MODEL, **heads), 20, 6, 7, action_space, room_tokens=tokens)


def step_inputs(model: RoomNavigator, batch: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    instr = model.encode(torch.randint(3, 20, (batch, 4), generator=g), torch.full((batch,), 4))
    pano = torch.randn(batch, 36, 6, generator=g)
    rel = (torch.rand(batch, 36, generator=g) * 2 - 1) * torch.pi
    if model.action_space == "panoramic":
        cand, mask = torch.randn(batch, 4, 13, generator=g), torch.ones(batch, 5, dtype=torch.bool)
    else:
        cand, mask = torch.empty(0), torch.ones(batch, NUM_LOW_LEVEL, dtype=torch.bool)
    return instr, pano, rel, cand, mask


def run_step(model: RoomNavigator, instr, pano, rel, cand, mask, re_panorama=None):
    plan = None
    if model.decoder is not None:
        states, _, plan_mask = model.plan(instr, pano, rel)
        plan = (states, plan_mask)
    return model.step(instr, model.initial_state(len(instr)), model.start_action(len(instr)), pano, rel, cand, mask, plan=plan, re_panorama=re_panorama)


# ----- labels ---------------------------------------------------------------------------------------
def test_current_room_labels_match_a_direct_computation(task: RoomNavTask):
    rooms = task.rooms
    world = rooms.world
    labels = current_room_labels(rooms)
    T = len(rooms.types)
    assert labels.shape == (world.num_viewpoints, T) and labels.dtype == np.float32
    assert set(np.unique(labels)) <= {0.0, 1.0}
    two_types = 0
    for v in range(world.num_viewpoints):
        if rooms.vp_type[v] >= 0:
            expected = {int(rooms.vp_type[v])}
        else:
            lo, hi = int(world.offsets[world.scan_of[v]]), int(world.offsets[world.scan_of[v]] + world.sizes[world.scan_of[v]])
            house = np.arange(lo, hi)
            nbrs = house[world.adjacent(np.full(len(house), v), house)]
            expected = {int(rooms.vp_type[u]) for u in nbrs if rooms.vp_type[u] >= 0}
            two_types += len(expected) >= 2
        assert set(np.flatnonzero(labels[v]).tolist()) == expected, (v, rooms.vp_type[v])
    inside = rooms.vp_type >= 0
    assert (labels[inside].sum(1) == 1).all()
    assert (~inside).any() and two_types > 0, "the house should have a doorway between two room types"


def test_the_task_uses_the_current_room_labels(task: RoomNavTask):
    assert np.array_equal(task.crd_labels, current_room_labels(task.rooms))


def test_sequence_targets_reverse_end_pad_and_cut(task: RoomNavTask):
    rooms = task.rooms
    T = len(rooms.types)
    tid = rooms.type_id
    seqs = [("kitchen", "hallway", "bedroom"), ("office",), ("porch", "hallway", "kitchen", "hallway", "living room", "bathroom")]
    out = sequence_targets(rooms, seqs, max_rooms=4)
    assert out.dtype == np.int64 and out.shape == (3, 5)
    assert out[0].tolist() == [tid("bedroom"), tid("hallway"), tid("kitchen"), T, -1]
    assert out[1].tolist() == [tid("office"), T, -1, -1, -1]
    # 6 rooms, 4 kept: the target end (bathroom, living room, hallway, kitchen), then the end token
    assert out[2].tolist() == [tid("bathroom"), tid("living room"), tid("hallway"), tid("kitchen"), T]
    # the episodes' own sequences: the first target is the episode's target room
    eps = task.splits["train"].episodes
    real = sequence_targets(rooms, [e.room_sequence for e in eps], max_rooms=8)
    assert (real[:, 0] == [tid(e.target) for e in eps]).all()
    for row, e in zip(real, eps):
        n = min(len(e.room_sequence), 8)
        assert row[n] == T and (row[n + 1 :] == -1).all() and (row[:n] >= 0).all() and (row[:n] < T).all()


def test_passed_questions_answer_whether_the_room_was_passed():
    rng = np.random.default_rng(0)
    B, T = 4000, 6
    passed = rng.random((B, T)) < 0.4
    present = passed | (rng.random((B, T)) < 0.5)
    passed[0], present[0] = False, False  # nothing passed, nothing present
    passed[1], present[1] = False, True  # nothing passed
    passed[2], present[2] = True, True  # every type passed: only "yes" possible
    rooms, answers = passed_questions(passed, present, np.random.default_rng(1))
    assert rooms.shape == answers.shape == (B,) and rooms.dtype == np.int64 and answers.dtype == np.float32
    assert ((rooms >= 0) & (rooms < T)).all()
    asked_passed = passed[np.arange(B), rooms]
    assert np.array_equal(answers == 1.0, asked_passed)
    assert set(np.unique(answers)) <= {0.0, 1.0}
    none = ~passed.any(1)
    assert none[:2].all() and (answers[none] == 0).all()
    assert answers[2] == 1
    # a "no" is a room of the house when the house has one left
    no_in_house = (present & ~passed).any(1)
    assert present[np.arange(B), rooms][(answers == 0) & no_in_house].all()
    both = passed.any(1) & (present & ~passed).any(1)
    assert both.sum() > 2000
    assert abs(answers[both].mean() - 0.5) < 0.05


# ----- the room-sequence decoder ----------------------------------------------------------------------
def test_decoder_teacher_forced_mask_is_the_targets():
    torch.manual_seed(0)
    dec = RoomSequenceDecoder(context_dim=6, num_types=4, room_dim=3, hidden=5, max_length=4)
    targets = torch.tensor([[2, 1, 4, -1, -1], [0, 4, -1, -1, -1], [3, 3, 0, 1, 4]])
    states, logits, mask = dec(torch.randn(3, 6), targets)
    assert states.shape == (3, 5, 5) and logits.shape == (3, 5, 5)
    assert torch.equal(mask, targets >= 0)


def test_decoder_greedy_mask_ends_at_the_first_end_token():
    ends_inside = 0
    for seed in range(12):
        torch.manual_seed(seed)
        dec = RoomSequenceDecoder(context_dim=6, num_types=2, room_dim=3, hidden=5, max_length=5)
        states, logits, mask = dec(torch.randn(16, 6) * 3)
        assert states.shape == (16, 6, 5) and logits.shape == (16, 6, 3) and mask.shape == (16, 6)
        tokens = logits.argmax(-1)
        for b in range(16):
            ends = (tokens[b] == dec.end).nonzero().flatten().tolist()
            first = ends[0] if ends else tokens.shape[1] - 1
            expected = torch.arange(tokens.shape[1]) <= first
            assert torch.equal(mask[b], expected), (seed, b, tokens[b].tolist(), mask[b].tolist())
            ends_inside += bool(ends) and 0 < ends[0] < tokens.shape[1] - 1 and len(ends) < tokens.shape[1] - ends[0]
    assert ends_inside > 0, "no decoding ended mid-sequence with tokens after its end"


def test_decoder_greedy_mask_with_an_end_first_or_never():
    dec = RoomSequenceDecoder(context_dim=3, num_types=3, room_dim=2, hidden=4, max_length=3)
    with torch.no_grad():
        dec.out.weight.zero_()
        dec.out.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 5.0]))  # always the end token
    _, _, mask = dec(torch.randn(2, 3))
    assert mask.tolist() == [[True, False, False, False]] * 2
    with torch.no_grad():
        dec.out.bias.copy_(torch.tensor([0.0, 5.0, 0.0, 0.0]))  # never
    _, _, mask = dec(torch.randn(2, 3))
    assert mask.all()


# ----- the navigator ----------------------------------------------------------------------------------
def test_baseline_has_no_head_modules():
    model = RoomNavigator(RoomNavigatorConfig(**ROOMNAV_MODEL), 20, 6, 7)
    assert model.config.heads == [] and model.slot_dim == 0
    for name in ("recognizer", "decoder", "plan_attention", "next_head", "crd_head", "question"):
        assert getattr(model, name) is None, name
    names = {n.split(".")[0] for n, _ in model.named_parameters()}
    assert not names & {"recognizer", "decoder", "plan_attention", "next_head", "crd_head", "question"}
    instr, pano, rel, cand, mask = step_inputs(model)
    out = run_step(model.eval(), instr, pano, rel, cand, mask)
    assert set(out.extras) == {"visual", "stage1", "options", "state"}
    assert torch.equal(out.extras["stage1"], out.extras["state"])


@pytest.mark.parametrize("head", HEADS)
def test_a_head_without_room_tokens_is_an_error(head: str):
    with pytest.raises(ValueError, match=head):
        RoomNavigator(RoomNavigatorConfig(**ROOMNAV_MODEL, **{head: True}), 20, 6, 7)


def test_slot_holds_the_recognizer_beliefs_and_the_next_room():
    T = 5
    assert navigator(T, re=True).slot_dim == 4 * T
    assert navigator(T, cp_next=True).slot_dim == T
    assert navigator(T, re=True, cp_next=True).slot_dim == 5 * T
    assert navigator(T, sg_crd=True, sg_pn=True, cp_rs=True).slot_dim == 0


def test_two_stages_the_recognizer_feeds_stage_two_only():
    model = navigator(5, **dict.fromkeys(HEADS, True)).eval()
    instr, pano, rel, cand, mask = step_inputs(model)
    with torch.no_grad():
        a = run_step(model, instr, pano, rel, cand, mask)
        b = run_step(model, instr, pano, rel, cand, mask, re_panorama=pano + 3 * torch.randn_like(pano))
    assert a.extras["re_logits"].shape == (3, 4, 5)
    assert a.extras["next_logits"].shape == (3, 5) and a.extras["crd_logits"].shape == (3, 5)
    assert a.logits.shape == (3, 5)
    # stage 1 (and what it feeds: current-room detection, the next room) ignores the recognizer
    assert torch.equal(a.extras["stage1"], b.extras["stage1"])
    assert torch.equal(a.extras["crd_logits"], b.extras["crd_logits"])
    assert torch.equal(a.extras["next_logits"], b.extras["next_logits"])
    # the recognizer saw something else, and stage 2 (state, actions) read its beliefs
    assert not torch.allclose(a.extras["re_logits"], b.extras["re_logits"])
    assert not torch.allclose(a.extras["state"], b.extras["state"])
    assert not torch.allclose(a.hidden[0], b.hidden[0]) and not torch.allclose(a.hidden[1], b.hidden[1])
    assert not torch.allclose(a.logits, b.logits)
    # the acting state is stage 2's, not stage 1's
    assert not torch.allclose(a.extras["state"], a.extras["stage1"])
    # the beliefs: softmax over the current room, sigmoid per sector label
    beliefs = RoomRecognizer.beliefs(a.extras["re_logits"])
    assert beliefs.shape == (3, 20) and torch.allclose(beliefs[:, :5].sum(-1), torch.ones(3))


def test_recognizer_beliefs_are_detached():
    model = navigator(5, re=True, cp_next=True, sg_crd=True).train()
    instr, pano, rel, cand, mask = step_inputs(model)
    out = run_step(model, instr, pano, rel, cand, mask)
    out.logits[mask].sum().backward()
    for name, p in model.recognizer.named_parameters():
        assert p.grad is None or not p.grad.any(), f"recognizer.{name} got a gradient from the actions"
    assert model.cell.weight_ih.grad is not None and model.cell.weight_ih.grad.any()
    assert model.next_head.weight.grad is not None and model.next_head.weight.grad.any()  # CP_Nxt's softmax is not detached
    model.zero_grad()
    out = run_step(model, instr, pano, rel, cand, mask)
    out.extras["re_logits"].sum().backward()  # the recognizer does learn from its own logits
    assert model.recognizer.heads.weight.grad.any()


def test_navigator_parameters_exclude_the_recognizer_and_the_action_scoring():
    model = navigator(5, **dict.fromkeys(HEADS, True))
    ids = {id(p) for p in model.navigator_parameters()}
    assert len(ids) == len(model.navigator_parameters())
    for module in (model.cell, model.encoder, model.visual, model.crd_head, model.question):
        assert {id(p) for p in module.parameters()} <= ids
    for module in (model.recognizer, model.cand_proj, model.cand_score):
        assert not {id(p) for p in module.parameters()} & ids
    assert id(model.stop_embedding) not in ids


def test_room_embeddings_are_the_mean_of_the_name_words(task: RoomNavTask):
    model = task.build_model()
    types = task.rooms.types
    multi = [k for k, t in enumerate(types) if len(t.split()) > 1]
    assert multi, types
    emb = model.room_embeddings()
    table = model.encoder.embedding.weight
    assert emb.shape == (len(types), model.config.word_dim)
    for k, name in enumerate(types):
        ids = [task.tokenizer.encode(w, eos=False)[0] for w in name.split()]
        assert torch.allclose(emb[k], table[ids].mean(0), atol=1e-6), name
    k = types.index("living room")
    assert not torch.allclose(emb[k], table[task.tokenizer.encode("living", eos=False)[0]])


def test_passed_logits_read_the_room_embedding():
    model = navigator(5, sg_pn=True).eval()
    state = torch.randn(2, 16)
    a = model.passed_logits(state, torch.tensor([0, 1]))
    b = model.passed_logits(state, torch.tensor([2, 1]))
    assert a.shape == (2,) and torch.allclose(a[1], b[1]) and not torch.allclose(a[0], b[0])
    with pytest.raises(ValueError, match="sg_pn"):
        navigator(5, re=True).passed_logits(state, torch.tensor([0, 1]))


@pytest.mark.parametrize("action_space", ["panoramic", "low_level"])
def test_both_action_spaces_step_with_every_head(action_space: str):
    model = navigator(5, action_space, **dict.fromkeys(HEADS, True)).eval()
    instr, pano, rel, cand, mask = step_inputs(model)
    out = run_step(model, instr, pano, rel, cand, mask)
    assert out.logits.shape == (3, 5 if action_space == "panoramic" else NUM_LOW_LEVEL)
    assert torch.isfinite(out.logits).all()
    assert {"re_logits", "next_logits", "crd_logits", "stage1"} <= set(out.extras)
    with pytest.raises(ValueError, match="plan"):
        model.step(instr, model.initial_state(3), model.start_action(3), pano, rel, cand, mask)


# ----- the task's loss terms --------------------------------------------------------------------------
def test_loss_names_per_head():
    stage = StageConfig(name="t", iterations=1)
    assert RoomNavTask(tiny_config(heads=())).loss_names(stage) == ["action"]
    assert RoomNavTask(tiny_config()).loss_names(stage) == ["action", "next_room", "room_sequence", "recognizer", "current_room", "passed_room"]
    for head in HEADS:
        assert RoomNavTask(tiny_config(heads=(head,))).loss_names(stage) == ["action", TERM_OF[head]]


@pytest.mark.parametrize("feedback", ["teacher", "mix"])
def test_a_training_batch_with_every_head(task: RoomNavTask, feedback: str):
    torch.manual_seed(0)
    model = task.build_model().train()
    stage = StageConfig(name="t", iterations=1, feedback=feedback)
    terms, info = task.losses(model, stage, np.random.default_rng(0))
    assert list(terms) == task.loss_names(stage)
    for name, value in terms.items():
        assert value.dim() == 0 and torch.isfinite(value) and value > 0, (name, value)
    assert 0 <= info["train_SR"] <= 1
    sum(terms.values()).backward()
    grads = {n: p.grad for n, p in model.named_parameters()}
    assert all(torch.isfinite(g).all() for g in grads.values() if g is not None)
    for prefix in ("recognizer.", "decoder.", "next_head.", "crd_head.", "question.", "cell.", "cand_score."):
        assert any(g is not None and g.any() for n, g in grads.items() if n.startswith(prefix)), prefix


def test_the_recognizer_learns_only_from_its_own_term(task: RoomNavTask):
    torch.manual_seed(0)
    model = task.build_model().train()
    terms, _ = task.losses(model, StageConfig(name="t", iterations=1), np.random.default_rng(0))
    (terms["action"] + terms["current_room"] + terms["passed_room"] + terms["next_room"] + terms["room_sequence"]).backward()
    assert all(p.grad is None or not p.grad.any() for p in model.recognizer.parameters())


def test_a_training_batch_of_the_baseline():
    t = RoomNavTask(tiny_config(heads=()))
    t.setup(None)
    model = t.build_model()
    terms, _ = t.losses(model, StageConfig(name="t", iterations=1), np.random.default_rng(0))
    assert list(terms) == ["action"] and torch.isfinite(terms["action"]) and terms["action"] > 0
    terms["action"].backward()


def test_low_level_rollouts_with_every_head():
    t = RoomNavTask(tiny_config(action_space="low_level"))
    t.setup(None)
    torch.manual_seed(0)
    model = t.build_model()
    assert model.action_space == "low_level"
    terms, _ = t.losses(model, StageConfig(name="t", iterations=1), np.random.default_rng(0))
    assert list(terms) == t.loss_names(StageConfig(name="t", iterations=1))
    assert all(torch.isfinite(v) and v > 0 for v in terms.values()), terms
    sum(terms.values()).backward()
    metrics = t.evaluate(model, "val_unseen")
    assert metrics["n"] == 8 and "sil_steps" not in metrics


# ----- defaults and presets ---------------------------------------------------------------------------
PRESET_HEADS = {"baseline": [], "cp": ["cp_next", "cp_rs"], "sg": ["re", "sg_crd", "sg_pn"], "full": list(HEADS)}


def test_default_config_heads():
    """The default of ``langnav train roomnav`` is the full navigator (every head on), which the
    ``full`` preset writes out (its header says it is the default); the baseline is a preset."""
    from langnav.resources import preset_names, preset_path

    heads = RoomNavConfig().model.heads
    # presets ship with the package: a missing one is a bug, not a reason to skip
    assert "full" in preset_names("roomnav"), f"configs/roomnav/full.yaml is missing (presets: {', '.join(preset_names('roomnav'))})"
    assert heads == list(HEADS), heads
    path = preset_path("roomnav", "full")
    assert apply_overrides(RoomNavConfig(), load_yaml_overrides(path), source=str(path)).model == RoomNavConfig().model


@pytest.mark.parametrize("name", list(PRESET_HEADS))
def test_preset_switches_exactly_its_heads(name: str):
    from langnav.resources import preset_names, preset_path

    assert name in preset_names("roomnav"), f"configs/roomnav/{name}.yaml is missing (presets: {', '.join(preset_names('roomnav'))})"
    path = preset_path("roomnav", name)
    cfg = apply_overrides(RoomNavConfig(), load_yaml_overrides(path), source=str(path))  # as `--preset NAME` applies it
    assert cfg.model.heads == PRESET_HEADS[name], (name, cfg.model.heads)
    assert RoomNavTask(cfg).loss_names(cfg.train.stages[0]) == ["action"] + [TERM_OF[h] for h in PRESET_HEADS[name]]
    for stage in cfg.train.stages:  # a weight naming a term that is off would stop the run at its start
        assert set(stage.loss_weights) <= set(RoomNavTask(cfg).loss_names(stage)), (name, stage.name, stage.loss_weights)


def test_unknown_preset_lists_the_known_ones():
    from langnav.resources import preset_path

    with pytest.raises(LangnavError, match="baseline"):
        preset_path("roomnav", "no_such_preset")
