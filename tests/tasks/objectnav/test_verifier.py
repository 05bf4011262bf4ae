"""The ObjectNav success verifier: the detector probabilities and their three conversions, the data's
labels against the house annotations, both heads on separable toys, the SGE fit, the metrics
against hand counts, ``langnav train verifier`` end to end, and the verifier-gated STOP (a rejected
STOP replaced, everything else left alone; ``langnav eval objectnav --verifier``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from langnav.cli.main import main
from langnav.env import STOP
from langnav.errors import LangnavError
from langnav.models.verifier import SGEVerifier, Verifier, VerifierModelConfig
from langnav.tasks.objectnav.verifier.data import VerifierExamples, attended_views, roll
from langnav.tasks.objectnav.verifier.gate import LoadedVerifier, VerifierGate
from langnav.tasks.objectnav.verifier.semantics import CONVERSIONS, SemanticsConfig, convert, house_semantics, partner_matrix, region_probabilities
from langnav.tasks.objectnav.verifier.task import VerifierTask, fit_sge, verifier_metrics
from langnav.world.houses.perception import view_boxes
from tests.helpers.tiny import OBJECTNAV, sets

VERIFIER = ["data.unseen_episodes=40", "train.stages=[{name: verifier, iterations: 200}]"]


@pytest.fixture(scope="module")
def agent(tmp_path_factory) -> Path:
    """A tiny object-search checkpoint (256 env steps)."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("verifier-agent") / "run"
    stage = "train.stages=[{name: ppo, loop: on_policy, iterations: 0, env_steps: 256, ppo: {num_envs: 4, rollout_steps: 16}}]"
    assert main(["train", "objectnav", "--out", str(run), *sets(*OBJECTNAV), "--set", stage, "--set", "train.eval_every=1000"]) == 0
    return run / "checkpoints" / "best.pt"


@pytest.fixture(scope="module")
def run(agent: Path, tmp_path_factory) -> Path:
    """``langnav train verifier`` (dot head, weighted input) on the tiny agent."""
    out = tmp_path_factory.mktemp("verifier-run") / "run"
    assert main(["train", "verifier", "--agent", str(agent), "--out", str(out), *sets(*VERIFIER)]) == 0
    return out


@pytest.fixture(scope="module")
def task(run: Path) -> VerifierTask:
    """The verifier task set up from the run's checkpoint (the agent rolled again)."""
    t, _ = VerifierTask.from_checkpoint(run / "checkpoints" / "best.pt")
    return t


# ----- the probability model ----------------------------------------------------------------------------
def test_region_probabilities_follow_the_model() -> None:
    """One view of four categories: 0 truly seen and reported, 1 reported but absent (a partner of
    the visible 0), 2 reported and absent (no visible partner), 3 visible and missed."""
    C = 4
    truth, det = np.zeros((36, C)), np.zeros((36, C))
    truth[0, 0], det[0, 0] = 0.5, 0.5
    det[0, 1] = 0.3
    det[0, 2] = 0.3
    truth[0, 3] = 0.4
    partners = partner_matrix([[1], [0], [], []], C)
    cfg = SemanticsConfig()
    area, p = region_probabilities(truth, det, partners, cfg, np.random.default_rng(0))
    assert np.allclose(p.sum(-1), 1.0) and np.allclose(area[0], [0.25, 0.09, 0.09, 0.16]) and not area[1:].any()
    q = p[0, np.arange(C), np.arange(C)]
    assert cfg.true_confidence[0] <= q[0] <= cfg.true_confidence[1]
    assert cfg.false_confidence[0] <= q[1] <= cfg.false_confidence[1] and cfg.false_confidence[0] <= q[2] <= cfg.false_confidence[1]
    assert cfg.missed_confidence[0] <= q[3] <= cfg.missed_confidence[1]
    # the rest: true detection → its partner and background; confused false positive → the visible
    # partner; lone false positive and miss → background only
    assert p[0, 0, 1] == pytest.approx(cfg.partner_share * (1 - q[0])) and p[0, 0, 4] == pytest.approx((1 - cfg.partner_share) * (1 - q[0]))
    assert p[0, 1, 0] == pytest.approx(cfg.partner_share * (1 - q[1]))
    assert p[0, 2, 4] == pytest.approx(1 - q[2]) and p[0, 3, 4] == pytest.approx(1 - q[3])
    w = convert(area, p, "weighted")
    a = convert(area, p, "argmax")
    assert np.allclose(w.sum(1), 1.0) and np.allclose(a.sum(1), 1.0)
    assert w[0, 3] == pytest.approx(0.16 * q[3]) and a[0, 3] == 0.0  # argmax drops the weak evidence of a miss
    assert a[0, 0] >= 0.25 and w[0, 4] > 1 - area[0].sum()
    s = convert(area, p, "sampled", samples=5, rng=np.random.default_rng(1))
    assert np.allclose(s.sum(1), 1.0) and np.allclose(s * 5 / 0.01, np.round(s * 5 / 0.01), atol=1e-6)  # region areas / 5 units


def test_house_semantics_ground_truth_and_determinism() -> None:
    rng = np.random.default_rng(0)
    truth = np.where(rng.random((3, 36, 5)) < 0.3, rng.uniform(0.1, 0.5, (3, 36, 5)), 0.0)
    det = np.where(rng.random((3, 36, 5)) < 0.3, rng.uniform(0.1, 0.5, (3, 36, 5)), 0.0)
    partners = partner_matrix([[1], [0], [], [], []], 5)
    gt = house_semantics(truth, None, partners, SemanticsConfig(), detector_seed=0, house_seed=7)
    for k in CONVERSIONS:  # one-hot regions: every conversion is the true shares
        assert np.allclose(gt[k][..., :5], truth**2 / np.maximum((truth**2).sum(-1, keepdims=True), 1.0), atol=1e-6)
    a = house_semantics(truth, det, partners, SemanticsConfig(), detector_seed=0, house_seed=7)
    b = house_semantics(truth, det, partners, SemanticsConfig(), detector_seed=0, house_seed=7)
    c = house_semantics(truth, det, partners, SemanticsConfig(), detector_seed=1, house_seed=7)
    assert all(np.array_equal(a[k], b[k]) for k in CONVERSIONS) and not np.array_equal(a["weighted"], c["weighted"])
    assert not np.allclose(a["argmax"], a["weighted"]) and not np.allclose(a["sampled"], a["weighted"])


# ----- the data ----------------------------------------------------------------------------------------
def test_labels_match_the_house_annotations(task: VerifierTask) -> None:
    """Every label is whether a box of the target lies in the view within the success distance
    (read from view_boxes directly), and every negative is a failed episode's final viewpoint."""
    at = task.agent_task
    radius = at.config.data.success_distance_m
    houses = {h.name: h for h in at.build_houses().houses}
    boxes = {}
    for split, ex in task.splits.items():
        assert len(ex) and set(np.unique(ex.label)) == {0, 1}
        for v, k, c, y, h in zip(ex.viewpoint, ex.view, ex.target, ex.label, ex.house):
            if h not in boxes:
                boxes[h] = view_boxes(houses[h])
            local = int(v - at.world.offsets[at.world.scan_index(h)])
            objs, _, dist = boxes[h].view(local, int(k))
            cats = [houses[h].objects[o].category for o in objs]
            shows = any(cat == at.categories[c] and d <= radius for cat, d in zip(cats, dist))
            assert shows == bool(y), (split, h, local, k, at.categories[c])
    # negatives of the training houses: final viewpoints of failed train episodes, at the attended view
    rolled = roll(at, task.agent, list(at.splits["train"]))
    by_id = {e.episode_id: i for i, e in enumerate(rolled.episodes)}
    views = attended_views(at, rolled.final, rolled.goals, rolled.faced, "detected")
    for ex in (task.splits["train"], task.splits["val_seen"]):
        for v, k, c, y, e, s in zip(ex.viewpoint, ex.view, ex.target, ex.label, ex.episode, ex.source):
            if y == 1:
                assert e == "" and s == "positive"
                continue
            i = by_id[e]
            assert not rolled.success[i] and rolled.final[i] == v and views[i] == k and rolled.goals[i] == c
            assert s == ("failed_stop" if rolled.stopped[i] else "truncated")
    for ex in task.splits.values():  # the default geometry input: the view's 15 values, then every category's depth reading
        assert np.array_equal(ex.geometry, np.concatenate([at.geometry[ex.viewpoint, ex.view], at.proximity[ex.viewpoint, ex.view]], -1).astype(np.float32))
    # positives are matched to negatives by house and target (train and val_seen are one draw)
    for ex in (VerifierExamples.concat([task.splits["train"], task.splits["val_seen"]]), task.splits["val_unseen"], task.splits["unseen"]):
        neg = sorted((h, int(c)) for h, c, y in zip(ex.house, ex.target, ex.label) if y == 0)
        pos = {(h, int(c)) for h, c, y in zip(ex.house, ex.target, ex.label) if y == 1}
        assert pos <= set(neg)
    # val_unseen (chosen on) in the agent's val_unseen houses, unseen (reported) in its test houses
    houses = task.agent_task.data.split_houses
    assert set(task.splits["unseen"].house).isdisjoint(task.splits["train"].house)
    assert set(task.splits["val_unseen"].house).isdisjoint(task.splits["train"].house)
    assert set(task.splits["val_unseen"].house).isdisjoint(task.splits["unseen"].house)
    assert set(task.splits["val_unseen"].house) <= set(houses["val_unseen"]) and set(task.splits["unseen"].house) <= set(houses["test"])


def test_successful_stop_positives(task: VerifierTask) -> None:
    """``data.positives=stops``: the final observations of the successful episodes, each truly
    showing the target within the success distance; the rest of the successes are counted out."""
    from langnav.tasks.objectnav.failures.analysis import FailureAnalysis
    from langnav.tasks.objectnav.verifier.data import ExampleBuilder
    from langnav.tasks.objectnav.verifier.semantics import TaskSemantics

    at = task.agent_task
    houses = at.build_houses().houses
    builder = ExampleBuilder(at, TaskSemantics(at, houses), FailureAnalysis(at, houses=houses), depth_readings=True)
    from langnav.tasks.objectnav.verifier.data import Rolled

    r = roll(at, task.agent, list(at.splits["train"]))  # the tiny agent rarely succeeds: move half of its episodes' ends to a success viewpoint
    final = np.where(np.arange(len(r.final)) % 2 == 0, at.nearest_success(r.final, r.goals), r.final)
    stopped = np.ones(len(final), bool)
    rolled = Rolled(r.episodes, r.goals, r.trajectories, final, r.faced, stopped, stopped & at.is_success(final, r.goals))
    assert rolled.success.sum() >= len(final) // 2 - 1
    pos, excluded = builder.from_successes(rolled, "detected")
    assert len(pos) + excluded == int(rolled.success.sum()) and len(pos)
    by_id = {e.episode_id: i for i, e in enumerate(rolled.episodes)}
    views = attended_views(at, rolled.final, rolled.goals, rolled.faced, "detected")
    for v, k, c, e in zip(pos.viewpoint, pos.view, pos.target, pos.episode):
        i = by_id[e]
        assert rolled.success[i] and rolled.final[i] == v and views[i] == k and rolled.goals[i] == c
    assert set(pos.source) == {"successful_stop"} and (pos.label == 1).all() and builder.near(pos.viewpoint, pos.view, pos.target).all()
    assert pos.geometry.shape[1] == at.geometry.shape[-1] + len(at.categories)


# ----- the models --------------------------------------------------------------------------------------
def toy(n: int, C: int, tied: bool, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Views with one category present; label = the target is the one present (tied) or category 0 is (not tied)."""
    g = torch.Generator().manual_seed(seed)
    present = torch.randint(0, C, (n,), generator=g)
    target = torch.where(torch.rand(n, generator=g) < 0.5, present, torch.randint(0, C, (n,), generator=g))
    shares = torch.zeros(n, C + 1)
    shares[torch.arange(n), present] = 0.6
    shares[:, C] = 0.8
    label = (present == target) if tied else (present == 0)
    return shares, torch.rand(n, 15, generator=g) * 0.1, target, label.long()


def fitted_accuracy(model: torch.nn.Module, train: tuple, held_out: tuple, steps: int) -> float:
    """Balanced accuracy on ``held_out`` after ``steps`` full-batch Adam steps on ``train``
    (each a (shares, geometry, target, label) tuple)."""
    x, geo, t, y = train
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(steps):
        loss = torch.nn.functional.cross_entropy(model(x, geo, t), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    xv, gv, tv, yv = held_out
    with torch.no_grad():
        pred = model(xv, gv, tv).argmax(1)
    return verifier_metrics(pred.numpy(), yv.numpy(), tv.numpy(), [f"c{k}" for k in range(int(tv.max()) + 1)])["balanced_accuracy"]


@pytest.mark.parametrize("head, tied", [("dot", True), ("concat", False)])
def test_heads_learn_a_separable_toy(head: str, tied: bool) -> None:
    """Both heads over the whole view (the concat head's toy does not depend on the target, so the
    goal channel alone could not solve it)."""
    torch.manual_seed(0)
    C = 5
    model = Verifier(VerifierModelConfig(head=head, inputs="view"), C + 1, C, 15)
    acc = fitted_accuracy(model, toy(2000, C, tied), toy(500, C, tied, seed=1), 300)
    assert acc > 0.95, acc


def band_toy(n: int, C: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The goal detected in every view at a random depth; found only within 0.5-2 m: a band of the
    goal's depth reading (proximity 1 / (1 + d)), with the other categories' readings as distractors."""
    g = torch.Generator().manual_seed(seed)
    target = torch.randint(0, C, (n,), generator=g)
    shares = torch.rand(n, C + 1, generator=g) * 0.3
    d = torch.rand(n, C, generator=g) * 5.0
    geometry = torch.cat([torch.rand(n, 15, generator=g) * 0.1, 1.0 / (1.0 + d)], 1)
    near = d[torch.arange(n), target]
    return shares, geometry, target, ((near > 0.5) & (near <= 2.0)).long()


@pytest.mark.parametrize("head", ["dot", "concat"])
def test_goal_channel_needs_the_encoder_for_a_depth_band(head: str) -> None:
    """Found = the goal's depth reading within a band: the MLP encoder over the goal channel learns
    it, the linear head (no encoder) cannot; the goal channel reads the target's own reading."""
    C = 4
    train, held_out = band_toy(3000, C), band_toy(1000, C, seed=1)
    acc = {}
    for name, encoder in (("mlp", [32, 32]), ("linear", [])):
        torch.manual_seed(0)
        model = Verifier(VerifierModelConfig(head=head, encoder=encoder), C + 1, C, 15 + C, depth_readings=True)
        assert model.encoder[0].in_features == 2 if encoder else len(model.encoder) == 0
        acc[name] = fitted_accuracy(model, train, held_out, 400)
    assert acc["mlp"] > 0.95 and acc["linear"] < 0.8, acc


def test_goal_channel_without_depth_readings_reads_the_share_only() -> None:
    model = Verifier(VerifierModelConfig(encoder=[8]), 5, 4, 15)
    assert model.encoder[0].in_features == 1 and model.depth_offset == -1
    with pytest.raises(ValueError, match="depth readings"):
        Verifier(VerifierModelConfig(), 5, 4, 3, depth_readings=True)


def examples(shares: np.ndarray, target: np.ndarray, label: np.ndarray) -> VerifierExamples:
    n = len(label)
    return VerifierExamples({k: shares.astype(np.float32) for k in CONVERSIONS}, np.zeros((n, 15), np.float32), target, label, np.zeros(n, np.int64), np.zeros(n, np.int64), ["h"] * n, ["positive"] * n, [""] * n, [""] * n)


def test_sge_fits_per_category_and_pooled_thresholds() -> None:
    """Category 0 is found above a share of 0.2, category 1 above 0.6: only the per-category fit gets both."""
    rng = np.random.default_rng(0)
    n = 800
    target = rng.integers(0, 2, n)
    x = rng.uniform(0, 1, n)
    label = (x > np.where(target == 0, 0.2, 0.6)).astype(np.int64)
    shares = np.zeros((n, 3))
    shares[np.arange(n), target] = x
    ex = examples(shares, target, label)
    per, single = SGEVerifier(2), SGEVerifier(2, single=True)
    fit_sge(per, ex, "weighted", 2)
    fit_sge(single, ex, "weighted", 2)
    assert single.weight[0] == single.weight[1] and per.weight[0] != per.weight[1]
    acc = {}
    for name, model in (("per", per), ("single", single)):
        pred = model(torch.from_numpy(shares.astype(np.float32)), torch.zeros(n, 15), torch.from_numpy(target)).argmax(1).numpy()
        acc[name] = verifier_metrics(pred, label, target, ["a", "b"])["balanced_accuracy"]
    assert acc["per"] > 0.9 and acc["per"] > acc["single"]


def test_metrics_against_hand_counts() -> None:
    pred = np.array([1, 1, 0, 0, 1, 0])
    label = np.array([1, 0, 0, 1, 1, 0])
    target = np.array([0, 0, 0, 1, 1, 1])
    m = verifier_metrics(pred, label, target, ["sofa", "toilet"], ["", "false_detection", "false_detection", "", "", "loop"])
    assert m["n"] == 6 and m["n_positive"] == 3 and m["accuracy"] == pytest.approx(4 / 6)
    assert m["positive_accuracy"] == pytest.approx(2 / 3) and m["negative_accuracy"] == pytest.approx(2 / 3)
    assert m["balanced_accuracy"] == pytest.approx(2 / 3) and m["false_detection_rejected"] == 0.5
    assert m["positive_accuracy/sofa"] == 1.0 and m["negative_accuracy/sofa"] == 0.5 and m["balanced_accuracy/sofa"] == 0.75
    assert m["positive_accuracy/toilet"] == 0.5 and m["negative_accuracy/toilet"] == 1.0 and m["accuracy/toilet"] == pytest.approx(2 / 3)


def test_train_verifier_writes_the_metrics(run: Path, agent: Path, tmp_path: Path) -> None:
    data = json.loads((run / "verifier_data.json").read_text())
    for split in ("train", "val_seen", "val_unseen", "unseen"):
        st = data["splits"][split]
        assert st["n"] == st["positives"] + st["negatives"] and 0 < st["positive_share"] < 1
        m = json.loads((run / "metrics" / f"{split}.json").read_text())
        assert {"accuracy", "positive_accuracy", "negative_accuracy", "balanced_accuracy", "n"} <= set(m)
        assert any(k.startswith("balanced_accuracy/") for k in m) and m["n"] == st["n"]
    assert json.loads((run / "meta.json").read_text())["task"] == "verifier"
    # the SGE head through the CLI: one fitting iteration, the same data
    sge = tmp_path / "sge"
    assert main(["train", "verifier", "--agent", str(agent), "--out", str(sge), "--head", "sge", "--input", "argmax", *sets(*VERIFIER[:1])]) == 0  # no stages: SGE fits in one
    m = json.loads((sge / "metrics" / "unseen.json").read_text())
    assert 0.0 <= m["balanced_accuracy"] <= 1.0 and json.loads((sge / "verifier_data.json").read_text())["splits"] == data["splits"]
    assert (sge / "log.csv").read_text().count("\n") == 2  # header and the one iteration


def test_failed_stop_negatives_with_depth_readings(agent: Path, tmp_path: Path, capsys) -> None:
    """``data.negatives=stopped`` keeps only failed STOPs; ``data.depth_readings`` adds every
    category's depth reading to the geometry, and the gate of such a checkpoint feeds it the same."""
    out = tmp_path / "stopped"
    extra = ["data.negatives=stopped", "data.depth_readings=true", "data.unseen_episodes=120"]
    assert main(["train", "verifier", "--agent", str(agent), "--out", str(out), *sets(*VERIFIER[1:], *extra)]) == 0, capsys.readouterr().err
    data = json.loads((out / "verifier_data.json").read_text())["splits"]
    for split in ("train", "unseen"):
        assert data[split]["negatives_truncated"] == 0 and data[split]["negatives_failed_stop"] == data[split]["negatives"] > 0
    from langnav.tasks.objectnav.verifier.gate import load_verifier

    loaded = load_verifier(out / "checkpoints" / "best.pt")
    assert loaded.depth_readings and loaded.model.encoder[0].in_features == 2  # the goal channel: share and depth reading
    capsys.readouterr()
    m = tmp_path / "gate.json"
    assert main(["eval", "objectnav", "--checkpoint", str(agent), "--verifier", str(out / "checkpoints" / "best.pt"), "--split", "val_seen", "--metrics", str(m)]) == 0, capsys.readouterr().err
    assert "SR_without_gate" in json.loads(m.read_text())["val_seen"]


# ----- the gate ----------------------------------------------------------------------------------------
class Says(torch.nn.Module):
    """A stand-in verifier: 'found' exactly for the targets in ``yes``."""

    def __init__(self, yes: set[int]) -> None:
        super().__init__()
        self.yes = yes

    def forward(self, shares, geometry, target):
        ok = torch.tensor([int(t) in self.yes for t in target.tolist()])
        return torch.stack([(~ok).float(), ok.float()], 1)


def test_gate_replaces_a_rejected_stop_and_leaves_the_rest(task: VerifierTask) -> None:
    at = task.agent_task
    eps = at.splits["val_seen"][:4]
    starts, goals, heads = at.episode_arrays(eps)
    goals = np.array([0, 1, 0, 1])
    from langnav.env import BatchNavEnv

    env = BatchNavEnv(at.world, None, at.env_config)
    obs = env.reset(starts, heads)
    live = at.episode_state(4)
    live["goals"] = goals
    logits = torch.tensor(obs["action_mask"], dtype=torch.float32).log()  # -inf where masked
    logits[:, 0] = 5.0
    logits[:, 1] = torch.where(torch.from_numpy(obs["action_mask"][:, 1]), torch.tensor(3.0), torch.tensor(float("-inf")))
    actions = torch.tensor([STOP, STOP, 1, STOP])
    gate = VerifierGate(at, LoadedVerifier(Says({1}), list(at.categories), "weighted", "detected", SemanticsConfig(), "says.pt"), n=4)
    out = gate(obs, live, logits, actions)
    # agents 0 and 2 of goal 0: 0's STOP is rejected → its next best (action 1); 2 was not stopping;
    # agents 1 and 3 of goal 1: accepted, unchanged
    assert out.tolist() == [1, STOP, 1, STOP] and gate.vetoes.tolist() == [1, 0, 0, 0]
    # explore: the best move to a neighbour not yet visited
    visited = obs["cand_visited"].copy()
    visited[0, 0] = True
    k = int(np.flatnonzero(obs["cand_mask"][0] & ~visited[0])[0]) if (obs["cand_mask"][0] & ~visited[0]).any() else None
    gate = VerifierGate(at, LoadedVerifier(Says(set()), list(at.categories), "weighted", "detected", SemanticsConfig(), "no.pt"), n=4, action="explore", patience=1)
    out = gate({**obs, "cand_visited": visited}, live, logits, torch.tensor([STOP, 1, STOP, STOP]))
    if k is not None:
        assert int(out[0]) != STOP and bool(obs["cand_mask"][0, int(out[0]) - 1]) and not visited[0, int(out[0]) - 1]
    assert int(out[1]) == 1
    # patience 1: a second STOP of the same episode goes through
    again = gate({**obs, "cand_visited": visited}, live, logits, torch.tensor([STOP, STOP, STOP, STOP]))
    assert int(again[0]) == STOP


def test_greedy_gate_none_and_identity_are_the_ungated_policy(task: VerifierTask) -> None:
    at, model = task.agent_task, task.agent
    n = len(at.splits["val_seen"])
    env0, s0 = at.rollout_split("val_seen", at.greedy(model, n))
    env1, s1 = at.rollout_split("val_seen", at.greedy(model, n, gate=lambda obs, live, logits, a: a))
    assert [t.tolist() for t in env0.trajectory_indices()] == [t.tolist() for t in env1.trajectory_indices()] and np.array_equal(s0, s1)


def test_eval_objectnav_with_the_verifier(run: Path, agent: Path, tmp_path: Path, capsys) -> None:
    metrics = tmp_path / "gated.json"
    code = main(["eval", "objectnav", "--checkpoint", str(agent), "--verifier", str(run / "checkpoints" / "best.pt"), "--split", "val_unseen", "--metrics", str(metrics), "--gate-action", "explore"])
    assert code == 0
    m = json.loads(metrics.read_text())["val_unseen"]
    for key in ("SR", "SPL", "SR_without_gate", "SPL_without_gate", "false_detections", "false_detections_without_gate", "false_detection_change", "vetoes"):
        assert key in m
    assert m["false_detection_change"] == m["false_detections"] - m["false_detections_without_gate"]
    plain = tmp_path / "plain.json"
    assert main(["eval", "objectnav", "--checkpoint", str(agent), "--split", "val_unseen", "--metrics", str(plain)]) == 0
    p = json.loads(plain.read_text())["val_unseen"]
    assert p["SR"] == m["SR_without_gate"] and p["SPL"] == m["SPL_without_gate"]
    assert "with the gate" in capsys.readouterr().out


def test_checkpoints_from_before_the_goal_channel_read_as_the_linear_whole_view_head() -> None:
    old = VerifierTask.saved_config({"config": {"model": {"head": "dot"}, "data": {"input": "argmax"}}})
    assert old["model"] == {"head": "dot", "inputs": "view", "encoder": []} and old["data"] == {"depth_readings": False, "input": "argmax"}
    with_depth = VerifierTask.saved_config({"config": {"model": {"head": "dot"}, "data": {"depth_readings": True}}})
    assert with_depth["data"]["depth_readings"] is True
    new = {"model": {"head": "concat", "inputs": "goal", "encoder": [8]}, "data": {}}
    assert VerifierTask.saved_config({"config": new}) == new


def test_the_report_reads_a_verifier_run(run: Path, tmp_path: Path) -> None:
    """``langnav report`` on a verifier run folder: its metrics per split and its curves."""
    assert main(["report", str(run), "--out", str(tmp_path / "page"), "--no-maps"]) == 0
    text = (tmp_path / "page" / "index.html").read_text()
    assert "(verifier, seed 0)" in text and "<table" in text


def test_sge_with_depth_draws_the_band_that_share_alone_cannot() -> None:
    """The ``sge_depth`` control: where a success is a detection whose depth reading lies in a
    band, SGE on the share alone is near chance and the regression with the reading is not."""
    from langnav.models.verifier import SGEVerifier, VerifierModelConfig, build_verifier
    from langnav.tasks.objectnav.verifier.data import VerifierExamples
    from langnav.tasks.objectnav.verifier.task import fit_sge

    rng = np.random.default_rng(0)
    n, C, G = 4000, 3, 15
    target = rng.integers(C, size=n)
    shares = np.zeros((n, C + 1), np.float32)
    shares[np.arange(n), target] = rng.uniform(0.3, 1.0, n)  # every view detects its target
    geometry = np.zeros((n, G + C), np.float32)
    reading = rng.uniform(0.0, 1.0, n)
    geometry[np.arange(n), G + target] = reading
    label = ((reading > 0.4) & (reading < 0.8)).astype(np.int64)  # within the success distance, not the surface under a false detection
    ex = VerifierExamples({"weighted": shares}, geometry, target, label, np.zeros(n, np.int64), np.zeros(n, np.int64), [""] * n, [""] * n)

    def accuracy(model) -> float:
        fit_sge(model, ex, "weighted", C)
        with torch.no_grad():
            pred = model(torch.from_numpy(shares), torch.from_numpy(geometry), torch.from_numpy(target)).argmax(1).numpy()
        return float(np.mean([(pred[label == k] == k).mean() for k in (0, 1)]))  # balanced

    plain = build_verifier(VerifierModelConfig(head="sge"), C + 1, C, G + C, depth_readings=True)
    depth = build_verifier(VerifierModelConfig(head="sge_depth"), C + 1, C, G + C, depth_readings=True)
    assert isinstance(depth, SGEVerifier) and depth.depth_at == G
    assert accuracy(plain) < 0.6 and accuracy(depth) > 0.85
    with pytest.raises(LangnavError, match="depth_readings"):
        build_verifier(VerifierModelConfig(head="sge_depth"), C + 1, C, G, depth_readings=False)
