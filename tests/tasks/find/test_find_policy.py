"""The end-to-end baseline of ``find`` (``langnav train find_policy``): one recurrent policy that
reads the request's words — no category one-hot, no goal channel — succeeds only at the requested
instance, sees every category's and colour's share per view, runs on the find table's episodes,
and its row in the table has no instance or verifier stage."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from langnav.env import BatchNavEnv
from langnav.tasks.find.policy import POSE_DIM, FindPolicyTask
from langnav.tasks.find.table import ROWS, RowResult, SeedParts, claims, markdown, run_end_to_end, run_rows
from tests.tasks.find.conftest import SUCCESS_M


@pytest.fixture(scope="module")
def policy(runs):
    return FindPolicyTask.from_checkpoint(runs["e2e"] / "checkpoints" / "best.pt")


def _observe(task: FindPolicyTask, episodes):
    starts, goals, heads = task.episode_arrays(episodes)
    env = BatchNavEnv(task.world, None, task.env_config)
    obs = env.reset(starts, heads)
    live = task.episode_state(len(episodes))
    live["starts"], live["goals"], live["start_heading"] = starts, goals, heads
    return obs, live


def test_a_run_reports_the_requested_instance_found_and_keeps_its_vocabulary(runs) -> None:
    test = json.loads((runs["e2e"] / "metrics" / "test.json").read_text())
    assert test["n"] == 12 and 0.0 <= test["SR"] <= 1.0 and test["DTS"] >= 0.0
    assert "find" in (runs["e2e"] / "vocab.txt").read_text().split()


def test_the_goal_is_the_requests_words_and_the_policy_reads_them(policy) -> None:
    task, model = policy
    episodes = task.splits["val_unseen"]
    texts = {task.slot_texts[e.inserted] for e in episodes}
    assert len(texts) > 1
    obs, live = _observe(task, episodes)
    x = task.inputs(obs, live)
    assert x["goal"].shape == (len(episodes), task.goal_dim())
    C = len(task.categories)  # the pose, then every category's and colour's largest share: no category one-hot, no "goal seen"
    assert x["goal"].shape[1] == POSE_DIM + 2 * C + task.colours.shape[-1]
    assert torch.equal(x["goal"][:, POSE_DIM : POSE_DIM + C], torch.from_numpy(task.detections[obs["viewpoint"]].max(1)))
    assert x["cand"].shape[-1] == model.cand[0].in_features
    first = [task.slot_texts[e.inserted] for e in episodes]
    for k, e in enumerate(episodes):
        ids = x["tokens"][k, : int(x["lengths"][k])].tolist()
        assert task.tokenizer.decode(ids).split() == task.tokenizer.decode(task.tokenizer.encode(first[k])).split()
    with torch.no_grad():
        a = model(model.initial_state(len(episodes)), model.initial_prev(len(episodes)), **x).logits
        other = dict(x, tokens=x["tokens"].roll(1, 0), lengths=x["lengths"].roll(1, 0))
        b = model(model.initial_state(len(episodes)), model.initial_prev(len(episodes)), **other).logits
    assert not torch.allclose(a[torch.isfinite(a)], b[torch.isfinite(b)])  # other words, other actions


def test_success_is_the_requested_instance_not_any_of_its_category(policy) -> None:
    task, _ = policy
    w = task.world
    checked = 0
    for e in task.splits["val_unseen"] + task.splits["test"]:
        s = w.scan_index(e.scan)
        lo, n = int(w.offsets[s]), int(w.sizes[s])
        slot = len(task.categories) + e.inserted
        here = task.is_success(np.arange(lo, lo + n), np.full(n, slot))
        category = task.success_table[lo : lo + n, task.cat_index[e.category]]
        assert here.any() and not (here & ~category).any()  # the instance's viewpoints see its category
        if (category & ~here).any():  # another instance of the category is seen from there: no success
            checked += 1
    assert checked > 0


def test_every_view_carries_the_share_of_each_colour_in_it(policy) -> None:
    task, _ = policy
    lo, house, boxes = task._node_houses[0]
    colours = list(house.priors.colours)
    owners = boxes.owners()
    area = (boxes.boxes[:, 2] - boxes.boxes[:, 0]) * (boxes.boxes[:, 3] - boxes.boxes[:, 1])
    k = int(np.argmax(area))
    vp, view = divmod(int(owners[k]), 36)
    colour = colours.index(house.objects[int(boxes.objects[k])].colour)
    assert task.colours[lo + vp, view, colour] > 0.1
    empty = np.flatnonzero(np.diff(boxes.offsets) == 0)
    if len(empty):
        vp, view = divmod(int(empty[0]), 36)
        assert not task.colours[lo + vp, view].any()


def test_it_runs_on_the_find_tables_episodes_and_its_row_has_no_instance_stage(policy, world, runs) -> None:
    task, model = policy
    synth, episodes = world
    eps = episodes[:5]
    before = {k: len(v) for k, v in task.splits.items()}
    per, paths = task.run_find_episodes(model, eps)
    assert {k: len(v) for k, v in task.splits.items()} == before  # its own splits are back
    assert per["SR"].shape == (5,) and [p[0] for p in paths] == [e.start for e in eps]
    for p, e in zip(paths, eps):
        house = next(h for h in synth.houses if h.name == e.scan)
        assert all(b in house.scan.neighbours[a] for a, b in zip(p, p[1:]))  # moves along edges
    ok = per["SR"] > 0
    assert all(paths[i][-1] in eps[i].success for i in np.flatnonzero(ok))

    row = run_end_to_end(synth.houses, eps, [lambda: policy, lambda: policy], success_distance_m=SUCCESS_M)
    assert row.metrics["SR"].shape == (2, 5) and np.isnan(row.metrics["stage_instance"]).all() and (row.metrics["questions"] == 0).all()
    (oracles,) = run_rows(synth.houses, eps, [SeedParts(), SeedParts()], success_distance_m=SUCCESS_M, margin=0.05, rows=ROWS[-1:])  # needs no component
    results = [RowResult(ROWS[0], oracles.metrics, []), row]  # standing in for the modular agent's row
    text = markdown(results, seeds=2, episodes=5, margin=0.05)
    line = next(x for x in text.splitlines() if x.startswith("| end-to-end |"))
    assert line.count("—") == 2
    assert [c["claim"] for c in claims(results)] == ["modular > end-to-end (SR)"]
    one = run_end_to_end(synth.houses, eps, [lambda: policy], success_distance_m=SUCCESS_M)  # fewer seeds than the components: paired by number
    (c,) = claims([results[0], one])
    assert c["difference"].seeds == 1 and "1 seed" in one.row.what


def test_a_request_read_once_steps_as_its_words_do(policy) -> None:
    """The request vector a step returns, passed back instead of the tokens (the imitation loss
    reads each request once per episode), gives the same decisions; without either it is an error."""
    task, model = policy
    episodes = task.splits["val_unseen"]
    obs, live = _observe(task, episodes)
    x = task.inputs(obs, live)
    h, prev = model.initial_state(len(episodes)), model.initial_prev(len(episodes))
    with torch.no_grad():
        first = model(h, prev, **x)
        words = {k: v for k, v in x.items() if k not in ("tokens", "lengths")}
        again = model(h, prev, **words, request=first.extras["request"])
        assert first.extras["request"].shape == (len(episodes), model.config.hidden)
        assert torch.equal(first.logits, again.logits) and torch.equal(first.value, again.value)
        with pytest.raises(ValueError, match="give tokens and lengths"):
            model(h, prev, **words)


def test_imitation_labels_every_step_with_the_teacher_who_reaches_the_instance(policy) -> None:
    from langnav.tasks.stages import StageConfig

    task, model = policy
    model.train()
    try:
        rng = np.random.default_rng(0)
        terms, logs = task.losses(model, StageConfig(name="il", feedback="teacher"), rng)
        assert logs["train_SR"] == 1.0  # following the teacher always finds the requested instance
        loss = terms["imitation"]
        assert torch.isfinite(loss) and loss > 0
        model.zero_grad()
        loss.backward()
        assert model.reader.weight_ih_l0.grad.abs().sum() > 0  # the words are learnt from
        _, mixed = task.losses(model, StageConfig(name="il", feedback="mix", teacher_prob=0.5), rng)
        assert 0.0 <= mixed["train_SR"] <= 1.0
    finally:
        model.zero_grad()
        model.eval()


def test_evaluation_stops_only_when_stop_has_half_the_probability(policy) -> None:
    task, model = policy
    episodes = task.splits["val_unseen"][:4]
    obs, live = _observe(task, episodes)
    seen = []
    choose = task.greedy(model, len(episodes), on_step=lambda o, lv, logits, a: seen.append((torch.softmax(logits, -1), a)))
    actions = choose(obs, live, None)
    p, a = seen[0]
    for k in range(len(episodes)):
        if p[k, 0] >= 0.5:
            assert actions[k] == 0
        else:
            moves = p[k].clone()
            moves[0] = -1
            assert actions[k] == int(moves.argmax()) and actions[k] != 0


def test_object_search_episodes_it_does_not_read_are_not_asked_of_the_houses(policy) -> None:
    """Its episodes are the requests: of object search's own it asks one per split, so houses with
    few (start, category) pairs never fall short of ``data.train_episodes``, which it does not read."""
    from dataclasses import replace

    trained, _ = policy
    task = FindPolicyTask(replace(trained.config, data=replace(trained.config.data, train_episodes=100_000, val_episodes=100_000)))
    data = task.build_search_data(task.build_houses())
    assert all(len(eps) <= 1 for eps in data.episodes.values()) and list(data.categories) == list(trained.categories)
