"""The on-policy math against closed forms computed by hand: GAE returns, the clipped PPO / A2C loss
terms (``langnav/training/onpolicy.py``), ``Rollout.select`` and ``weighted_sum`` (``langnav/tasks/base.py``)."""

from __future__ import annotations

import math

import pytest
import torch

from langnav.errors import LangnavError
from langnav.tasks.base import Rollout, weighted_sum
from langnav.tasks.stages import PPOConfig
from langnav.training.onpolicy import compute_gae, explained_variance, ppo_terms

T, N = 4, 2
GAE_ATOL = 1e-5
"""compute_gae works in float32 (it casts the rollout's tensors with ``.float()``)."""

# Env 0 ends its episode (terminated by the agent) at t = 1, then runs a new one past the rollout's end.
# Env 1 is cut by the step limit at t = 2 (bootstrapped from the cut state's value), then starts anew.
REWARDS = [[1.0, 0.5], [2.0, -1.0], [-0.5, 3.0], [4.0, 0.25]]
VALUES = [[0.3, 1.2], [0.7, -0.4], [0.1, 0.9], [2.5, 0.6]]
DONES = [[False, False], [True, False], [False, True], [False, False]]
TRUNCATED = [[False, False], [False, False], [False, True], [False, False]]
TRUNCATED_VALUES = [[0.0, 0.0], [0.0, 0.0], [0.0, 1.7], [0.0, 0.0]]
LAST_VALUES = [0.8, -0.6]


def make_rollout(**changes) -> Rollout:
    """The T=4, N=2 rollout above (float32, as collected rollouts are)."""
    fields = dict(
        obs={"x": torch.arange(T * N * 3, dtype=torch.float32).reshape(T, N, 3)},
        actions=torch.tensor([[0, 1], [2, 0], [1, 1], [0, 2]]),
        log_probs=torch.full((T, N), -0.7, dtype=torch.float32),
        values=torch.tensor(VALUES, dtype=torch.float32),
        rewards=torch.tensor(REWARDS, dtype=torch.float32),
        dones=torch.tensor(DONES),
        episode_starts=torch.tensor([[True, True], [False, False], [True, False], [False, True]]),
        last_values=torch.tensor(LAST_VALUES, dtype=torch.float32),
        truncated=torch.tensor(TRUNCATED),
        truncated_values=torch.tensor(TRUNCATED_VALUES, dtype=torch.float32),
    )
    fields.update(changes)
    return Rollout(**fields)


def gae_by_hand(gamma: float, lam: float, truncation: bool = True) -> tuple[list[list[float]], list[list[float]]]:
    """The module docstring's formula, one element at a time, in plain Python."""
    adv = [[0.0] * N for _ in range(T)]
    for n in range(N):
        next_adv = 0.0
        for t in reversed(range(T)):
            if DONES[t][n]:
                next_value = TRUNCATED_VALUES[t][n] if truncation and TRUNCATED[t][n] else 0.0
            elif t == T - 1:
                next_value = LAST_VALUES[n]
            else:
                next_value = VALUES[t + 1][n]
            delta = REWARDS[t][n] + gamma * next_value - VALUES[t][n]
            next_adv = delta + gamma * lam * (0.0 if DONES[t][n] else 1.0) * next_adv
            adv[t][n] = next_adv
    returns = [[adv[t][n] + VALUES[t][n] for n in range(N)] for t in range(T)]
    return adv, returns


def discounted_returns_by_hand(gamma: float) -> list[list[float]]:
    """λ = 1: R_t = Σ_k γ^k r_{t+k} to the episode's end, + γ^K × (0 | cut-state value | last_values)."""
    out = [[0.0] * N for _ in range(T)]
    for n in range(N):
        for t in range(T):
            total, discount, k = 0.0, 1.0, t
            while True:
                total += discount * REWARDS[k][n]
                discount *= gamma
                if DONES[k][n]:
                    total += discount * (TRUNCATED_VALUES[k][n] if TRUNCATED[k][n] else 0.0)
                    break
                if k == T - 1:
                    total += discount * LAST_VALUES[n]
                    break
                k += 1
            out[t][n] = total
    return out


# ----- GAE ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("gamma, lam", [(0.99, 0.95), (0.9, 0.5), (0.8, 0.0), (1.0, 1.0)])
def test_gae_matches_the_formula_element_by_element(gamma, lam):
    rollout = compute_gae(make_rollout(), gamma, lam)
    adv, ret = gae_by_hand(gamma, lam)
    torch.testing.assert_close(rollout.advantages, torch.tensor(adv, dtype=torch.float32), rtol=0, atol=GAE_ATOL)
    torch.testing.assert_close(rollout.returns, torch.tensor(ret, dtype=torch.float32), rtol=0, atol=GAE_ATOL)


def test_gae_written_out_for_env_0():
    """Closed form for env 0 with γ = 0.9, λ = 0.5 (terminal at t=1, bootstrap from last_values)."""
    g, lam = 0.9, 0.5
    d3 = 4.0 + g * 0.8 - 2.5
    d2 = -0.5 + g * 2.5 - 0.1
    d1 = 2.0 + g * 0.0 - 0.7  # terminal: no bootstrap, and nothing flows back across it
    d0 = 1.0 + g * 0.7 - 0.3
    expected = [d0 + g * lam * d1, d1, d2 + g * lam * d3, d3]
    rollout = compute_gae(make_rollout(), g, lam)
    torch.testing.assert_close(rollout.advantages[:, 0], torch.tensor(expected, dtype=torch.float32), rtol=0, atol=GAE_ATOL)


def test_gae_bootstraps_a_truncated_step_from_the_cut_state():
    g, lam = 0.9, 0.5
    rollout = compute_gae(make_rollout(), g, lam)
    assert rollout.advantages[2, 1].item() == pytest.approx(3.0 + g * 1.7 - 0.9, abs=GAE_ATOL)
    # without truncation information the same step counts as terminal (no bootstrap)
    plain = compute_gae(make_rollout(truncated=None, truncated_values=None), g, lam)
    adv, ret = gae_by_hand(g, lam, truncation=False)
    torch.testing.assert_close(plain.advantages, torch.tensor(adv, dtype=torch.float32), rtol=0, atol=GAE_ATOL)
    assert plain.advantages[2, 1].item() == pytest.approx(3.0 - 0.9, abs=GAE_ATOL)


def test_lambda_one_gamma_one_gives_monte_carlo_returns():
    rollout = compute_gae(make_rollout(), 1.0, 1.0)
    mc = [
        # env 0: episode 1 ends (terminal) at t=1; episode 2 runs into last_values
        [1.0 + 2.0, 0.5 + -1.0 + 3.0 + 1.7],
        [2.0, -1.0 + 3.0 + 1.7],
        [-0.5 + 4.0 + 0.8, 3.0 + 1.7],  # env 1: cut at t=2, bootstrapped from the cut state
        [4.0 + 0.8, 0.25 + -0.6],
    ]
    torch.testing.assert_close(rollout.returns, torch.tensor(mc, dtype=torch.float32), rtol=0, atol=GAE_ATOL)
    torch.testing.assert_close(rollout.returns, torch.tensor(discounted_returns_by_hand(1.0), dtype=torch.float32), rtol=0, atol=GAE_ATOL)
    torch.testing.assert_close(rollout.advantages, rollout.returns - rollout.values, rtol=0, atol=GAE_ATOL)


def test_lambda_one_gives_discounted_returns():
    rollout = compute_gae(make_rollout(), 0.9, 1.0)
    torch.testing.assert_close(rollout.returns, torch.tensor(discounted_returns_by_hand(0.9), dtype=torch.float32), rtol=0, atol=GAE_ATOL)


def test_gae_fills_and_returns_the_same_rollout_and_leaves_inputs_alone():
    rollout = make_rollout()
    values = rollout.values.clone()
    out = compute_gae(rollout, 0.99, 0.95)
    assert out is rollout
    assert out.advantages.shape == out.returns.shape == (T, N)
    torch.testing.assert_close(rollout.values, values, rtol=0, atol=0)


def test_gae_per_environment_commutes_with_select():
    envs = torch.tensor([1])
    whole = compute_gae(make_rollout(), 0.95, 0.9).select(envs)
    part = compute_gae(make_rollout().select(envs), 0.95, 0.9)
    torch.testing.assert_close(part.advantages, whole.advantages, rtol=0, atol=GAE_ATOL)
    torch.testing.assert_close(part.returns, whole.returns, rtol=0, atol=GAE_ATOL)


# ----- PPO / A2C loss terms -------------------------------------------------------------------------
EPS = 0.2
RATIOS = [[0.5, 0.9, 1.1, 1.5], [0.5, 0.9, 1.1, 1.5]]
"""Below, inside (twice) and above [1 − ε, 1 + ε]."""
ADVANTAGES = [[2.0, 2.0, 2.0, 2.0], [-2.0, -2.0, -2.0, -2.0]]
OLD_LOG_PROBS = [[-1.0, -0.5, -2.0, -0.3], [-0.2, -1.5, -0.9, -0.6]]
ENTROPY = [[1.0, 0.5, 0.2, 0.8], [1.2, 0.1, 0.3, 0.7]]


def ppo_batch(values_old=None, returns=None) -> tuple[Rollout, torch.Tensor]:
    """A (2, 4) minibatch whose new log-probabilities give RATIOS; and those log-probabilities."""
    old = torch.tensor(OLD_LOG_PROBS, dtype=torch.float64)
    new = old + torch.tensor(RATIOS, dtype=torch.float64).log()
    shape = (2, 4)
    batch = Rollout(
        obs={},
        actions=torch.zeros(shape, dtype=torch.long),
        log_probs=old,
        values=torch.zeros(shape, dtype=torch.float64) if values_old is None else torch.tensor(values_old, dtype=torch.float64),
        rewards=torch.zeros(shape, dtype=torch.float64),
        dones=torch.zeros(shape, dtype=torch.bool),
        episode_starts=torch.zeros(shape, dtype=torch.bool),
        last_values=torch.zeros(4, dtype=torch.float64),
        advantages=torch.tensor(ADVANTAGES, dtype=torch.float64),
        returns=torch.zeros(shape, dtype=torch.float64) if returns is None else torch.tensor(returns, dtype=torch.float64),
    )
    return batch, new


def cfg(**kw) -> PPOConfig:
    return PPOConfig(**{"clip": EPS, "normalize_advantage": False, "value_coef": 1.0, "entropy_coef": 0.0, **kw})


def clipped_objective_by_hand(ratios, advantages, eps) -> float:
    """−mean(min(ρA, clip(ρ, 1 − ε, 1 + ε) A))."""
    flat = [
        min(r * a, min(max(r, 1 - eps), 1 + eps) * a)
        for rr, aa in zip(ratios, advantages)
        for r, a in zip(rr, aa)
    ]
    return -sum(flat) / len(flat)


def test_ppo_policy_term_is_the_clipped_surrogate():
    batch, new = ppo_batch()
    terms, logs = ppo_terms(batch, new, torch.zeros(2, 4, dtype=torch.float64), torch.tensor(ENTROPY), cfg())
    # A = +2: ρ=0.5 → ρA = 1 (the min); 0.9, 1.1 → ρA; ρ=1.5 → clipped 1.2·2 = 2.4.
    # A = −2: ρ=0.5 → clipped 0.8·−2 = −1.6 (the min); 0.9, 1.1 → ρA; ρ=1.5 → ρA = −3.
    by_table = -(1.0 + 1.8 + 2.2 + 2.4 + -1.6 + -1.8 + -2.2 + -3.0) / 8
    assert clipped_objective_by_hand(RATIOS, ADVANTAGES, EPS) == pytest.approx(by_table, abs=1e-12)
    assert terms["policy"].item() == pytest.approx(by_table, abs=1e-12)
    assert set(terms) == {"policy", "value", "entropy"}


def test_ppo_policy_gradient_vanishes_where_the_clip_binds():
    batch, new = ppo_batch()
    new = new.clone().requires_grad_(True)
    terms, _ = ppo_terms(batch, new, torch.zeros(2, 4, dtype=torch.float64), torch.zeros(2, 4), cfg())
    terms["policy"].backward()
    ratios, adv = torch.tensor(RATIOS, dtype=torch.float64), torch.tensor(ADVANTAGES, dtype=torch.float64)
    # d/dlogπ of −ρA/M is −ρA/M where the unclipped term is the min, 0 where the clipped one is
    binds = torch.tensor([[False, False, False, True], [True, False, False, False]])
    expected = torch.where(binds, torch.zeros_like(ratios), -ratios * adv / 8)
    torch.testing.assert_close(new.grad, expected, rtol=0, atol=1e-12)


def test_clip_fraction_and_approx_kl():
    batch, new = ppo_batch()
    _, logs = ppo_terms(batch, new, torch.zeros(2, 4, dtype=torch.float64), torch.tensor(ENTROPY), cfg())
    assert logs["clip_fraction"] == pytest.approx(4 / 8)  # ρ = 0.5 and 1.5 in both rows
    kl = sum((r - 1) - math.log(r) for row in RATIOS for r in row) / 8
    assert logs["approx_kl"] == pytest.approx(kl, abs=1e-12)
    _, wide = ppo_terms(batch, new, torch.zeros(2, 4, dtype=torch.float64), torch.tensor(ENTROPY), cfg(clip=0.6))
    assert wide["clip_fraction"] == 0.0
    _, narrow = ppo_terms(batch, new, torch.zeros(2, 4, dtype=torch.float64), torch.tensor(ENTROPY), cfg(clip=0.05))
    assert narrow["clip_fraction"] == 1.0


def test_a2c_policy_term_is_log_prob_times_advantage():
    batch, new = ppo_batch()
    terms, _ = ppo_terms(batch, new, torch.zeros(2, 4, dtype=torch.float64), torch.tensor(ENTROPY), cfg(algo="a2c"))
    expected = -sum(lp * a for rr, aa in zip(new.tolist(), ADVANTAGES) for lp, a in zip(rr, aa)) / 8
    assert terms["policy"].item() == pytest.approx(expected, abs=1e-12)


def test_normalized_advantages_are_standardized_per_minibatch():
    batch, new = ppo_batch()
    batch.advantages = torch.tensor([[1.0, 2.0, 3.0, 4.0], [-1.0, 0.5, 6.0, 2.0]], dtype=torch.float64)
    terms, _ = ppo_terms(batch, new, torch.zeros(2, 4, dtype=torch.float64), torch.zeros(2, 4), cfg(normalize_advantage=True))
    flat = batch.advantages.flatten().tolist()
    mean = sum(flat) / 8
    std = math.sqrt(sum((a - mean) ** 2 for a in flat) / 7)  # sample std, as torch.Tensor.std
    norm = [[(a - mean) / (std + 1e-8) for a in row] for row in batch.advantages.tolist()]
    assert terms["policy"].item() == pytest.approx(clipped_objective_by_hand(RATIOS, norm, EPS), abs=1e-9)


# value clipping: old value 0, ε = 0.2; each column one case
VALUE_OLD = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
VALUE_NEW = [[1.0, -1.0, 0.1, 0.5], [0.3, -0.3, 0.05, 2.0]]
RETURNS = [[1.0, 1.0, 1.0, 0.0], [-1.0, 1.0, 0.5, 3.0]]


def test_value_term_is_half_mean_squared_error():
    batch, new = ppo_batch(VALUE_OLD, RETURNS)
    terms, logs = ppo_terms(batch, new, torch.tensor(VALUE_NEW, dtype=torch.float64), torch.zeros(2, 4), cfg())
    sq = [(r - v) ** 2 for rr, vv in zip(RETURNS, VALUE_NEW) for r, v in zip(rr, vv)]
    assert terms["value"].item() == pytest.approx(0.5 * sum(sq) / 8, abs=1e-12)
    assert logs["value_error"] == pytest.approx(0.5 * sum(sq) / 8, abs=1e-12)


def test_value_clipping_takes_the_larger_squared_error():
    batch, new = ppo_batch(VALUE_OLD, RETURNS)
    terms, logs = ppo_terms(batch, new, torch.tensor(VALUE_NEW, dtype=torch.float64), torch.zeros(2, 4), cfg(value_clip=True))
    # row 0: V 0→1, R 1: unclipped 0, clipped (V=0.2) 0.64 → 0.64 | V→−1, R 1: 4 vs 1.44 → 4
    #        V→0.1 (inside), R 1: 0.81 | V→0.5, R 0: 0.25 vs 0.04 → 0.25
    # row 1: V→0.3, R −1: 1.69 vs 1.44 → 1.69 | V→−0.3, R 1: 1.69 vs 1.44 → 1.69
    #        V→0.05 (inside), R 0.5: 0.2025 | V→2, R 3: 1 vs 7.84 → 7.84
    errors = [0.64, 4.0, 0.81, 0.25, 1.69, 1.69, 0.2025, 7.84]
    assert terms["value"].item() == pytest.approx(0.5 * sum(errors) / 8, abs=1e-12)
    assert logs["value_error"] == pytest.approx(0.5 * sum(errors) / 8, abs=1e-12)
    by_formula = []
    for rr, vv, oo in zip(RETURNS, VALUE_NEW, VALUE_OLD):
        for r, v, o in zip(rr, vv, oo):
            v_clip = o + min(max(v - o, -EPS), EPS)
            by_formula.append(max((r - v) ** 2, (r - v_clip) ** 2))
    assert by_formula == pytest.approx(errors, abs=1e-12)
    # A2C never clips its value update
    a2c, _ = ppo_terms(batch, new, torch.tensor(VALUE_NEW, dtype=torch.float64), torch.zeros(2, 4), cfg(value_clip=True, algo="a2c"))
    plain, _ = ppo_terms(batch, new, torch.tensor(VALUE_NEW, dtype=torch.float64), torch.zeros(2, 4), cfg())
    assert a2c["value"].item() == pytest.approx(plain["value"].item(), abs=1e-12)


def test_coefficients_multiply_the_value_and_entropy_terms():
    batch, new = ppo_batch(VALUE_OLD, RETURNS)
    value, entropy = torch.tensor(VALUE_NEW, dtype=torch.float64), torch.tensor(ENTROPY, dtype=torch.float64)
    sq = [(r - v) ** 2 for rr, vv in zip(RETURNS, VALUE_NEW) for r, v in zip(rr, vv)]
    mean_h = sum(sum(row) for row in ENTROPY) / 8
    for value_coef, entropy_coef in [(0.5, 0.01), (2.0, 0.3), (0.0, 0.0)]:
        terms, logs = ppo_terms(batch, new, value, entropy, cfg(value_coef=value_coef, entropy_coef=entropy_coef))
        assert terms["value"].item() == pytest.approx(value_coef * 0.5 * sum(sq) / 8, abs=1e-12)
        assert terms["entropy"].item() == pytest.approx(-entropy_coef * mean_h, abs=1e-12)
        assert terms["policy"].item() == pytest.approx(clipped_objective_by_hand(RATIOS, ADVANTAGES, EPS), abs=1e-12)
        # the logs are unscaled
        assert logs["entropy"] == pytest.approx(mean_h, abs=1e-12)
        assert logs["value_error"] == pytest.approx(0.5 * sum(sq) / 8, abs=1e-12)


def test_explained_variance():
    returns = torch.tensor([1.0, 2.0, 4.0, 7.0])
    assert explained_variance(returns.clone(), returns) == pytest.approx(1.0)
    assert explained_variance(torch.zeros(4), returns) == pytest.approx(0.0)
    values = torch.tensor([1.5, 1.5, 4.5, 6.5])
    var = lambda xs: sum((x - sum(xs) / len(xs)) ** 2 for x in xs) / (len(xs) - 1)  # noqa: E731
    resid = [r - v for r, v in zip(returns.tolist(), values.tolist())]
    assert explained_variance(values, returns) == pytest.approx(1 - var(resid) / var(returns.tolist()), abs=1e-6)
    assert math.isnan(explained_variance(torch.zeros(3), torch.ones(3)))


# ----- Rollout.select -------------------------------------------------------------------------------
def test_select_keeps_whole_sequences_of_the_chosen_columns():
    t, n, h = 3, 4, 5
    full = Rollout(
        obs={"feat": torch.randn(t, n, 7), "mask": torch.rand(t, n, 2) > 0.5},
        actions=torch.randint(0, 5, (t, n)),
        log_probs=torch.randn(t, n),
        values=torch.randn(t, n),
        rewards=torch.randn(t, n),
        dones=torch.rand(t, n) > 0.5,
        episode_starts=torch.rand(t, n) > 0.5,
        last_values=torch.randn(n),
        hidden=torch.randn(n, h),
        env_steps=t * n,
        truncated=torch.rand(t, n) > 0.5,
        truncated_values=torch.randn(t, n),
        advantages=torch.randn(t, n),
        returns=torch.randn(t, n),
    )
    envs = torch.tensor([2, 0])
    part = full.select(envs)
    assert part.shape == (t, 2)
    for name in ("actions", "log_probs", "values", "rewards", "dones", "episode_starts", "truncated", "truncated_values", "advantages", "returns"):
        got, want = getattr(part, name), getattr(full, name)
        assert got.shape == (t, 2), name
        assert torch.equal(got[:, 0], want[:, 2]) and torch.equal(got[:, 1], want[:, 0]), name
    for key in full.obs:
        assert part.obs[key].shape == (t, 2) + full.obs[key].shape[2:]
        assert torch.equal(part.obs[key], full.obs[key][:, envs])
    assert torch.equal(part.last_values, full.last_values[envs])
    assert torch.equal(part.hidden, full.hidden[envs])  # hidden rows are environments (N first)
    assert full.shape == (t, n) and full.obs["feat"].shape == (t, n, 7)  # the original is untouched


def test_select_indexes_a_tuple_hidden_state_and_keeps_missing_fields_missing():
    t, n = 2, 3
    hidden = (torch.randn(n, 4), torch.randn(n, 4))
    full = Rollout(
        obs={},
        actions=torch.zeros(t, n, dtype=torch.long),
        log_probs=torch.zeros(t, n),
        values=torch.arange(t * n, dtype=torch.float32).reshape(t, n),
        rewards=torch.zeros(t, n),
        dones=torch.zeros(t, n, dtype=torch.bool),
        episode_starts=torch.zeros(t, n, dtype=torch.bool),
        last_values=torch.tensor([10.0, 11.0, 12.0]),
        hidden=hidden,
    )
    part = full.select(torch.tensor([1]))
    assert isinstance(part.hidden, tuple) and len(part.hidden) == 2
    assert torch.equal(part.hidden[0], hidden[0][[1]]) and torch.equal(part.hidden[1], hidden[1][[1]])
    assert torch.equal(part.values, torch.tensor([[1.0], [4.0]]))
    assert torch.equal(part.last_values, torch.tensor([11.0]))
    assert part.truncated is part.truncated_values is part.advantages is part.returns is None
    assert full.select(torch.tensor([0, 2])).hidden[0].shape == (2, 4)
    feed_forward = Rollout(**{**full.__dict__, "hidden": None})
    assert feed_forward.select(torch.tensor([0])).hidden is None


# ----- weighted_sum ---------------------------------------------------------------------------------
def test_weighted_sum_weights_named_terms_and_logs_them_unweighted():
    a = torch.tensor(2.0, requires_grad=True)
    terms = {"policy": a * 1.0, "value": torch.tensor(3.0), "entropy": torch.tensor(-0.5)}
    total, logs = weighted_sum(terms, {"value": 0.5, "entropy": 4.0})
    assert total.item() == pytest.approx(2.0 + 0.5 * 3.0 + 4.0 * -0.5)  # policy: missing weight is 1
    assert logs == {"policy_loss": 2.0, "value_loss": 3.0, "entropy_loss": -0.5}
    total.backward()
    assert a.grad.item() == pytest.approx(1.0)
    plain, _ = weighted_sum(terms, {})
    assert plain.item() == pytest.approx(2.0 + 3.0 - 0.5)


def test_weighted_sum_rejects_an_unknown_weight_listing_the_terms():
    terms = {"policy": torch.tensor(1.0), "value": torch.tensor(2.0)}
    with pytest.raises(LangnavError) as err:
        weighted_sum(terms, {"valeu": 0.5}, task="pointnav")
    message = str(err.value)
    assert "valeu" in message and "policy" in message and "value" in message and "pointnav" in message
    with pytest.raises(LangnavError):
        weighted_sum({}, {}, task="pointnav")


def test_preemption_rule_waits_for_the_share_of_ranks_and_the_minimum_collect():
    import torch

    from langnav.tasks.stages import PPOConfig
    from langnav.training.onpolicy import preemption_rule

    store = torch.distributed.HashStore()
    cfg = PPOConfig(rollout_steps=32, min_collect=0.25, sync_fraction=0.5)
    stop = preemption_rule(store, "collected/7", 4, cfg)  # 2 of 4 ranks must be done; at least 8 steps
    assert not stop(20)
    store.add("collected/7", 1)
    assert not stop(20)  # one rank done: not yet
    store.add("collected/7", 1)
    assert not stop(6) and stop(7) and stop(31)  # two done: stop, but only past 8 steps
    assert not preemption_rule(store, "collected/8", 4, cfg)(31)  # another collect has its own counter
    two = preemption_rule(store, "collected/9", 2, PPOConfig(sync_fraction=0.6))
    store.add("collected/9", 1)
    assert not two(31)  # 0.6 of 2 ranks rounds up to both
