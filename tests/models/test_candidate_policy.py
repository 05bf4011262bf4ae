"""The candidate actor-critic: the batched sequence path (PPO's update) gives what the step path
(the rollout) gave, with states reset at episode starts."""

import pytest
import torch

from langnav.models.policy import CandidatePolicy, CandidatePolicyConfig


@pytest.mark.parametrize("recurrent", ["gru", "lstm"])
@pytest.mark.parametrize("space", ["panoramic", "low_level"])
def test_forward_sequence_matches_step_by_step(recurrent, space):
    torch.manual_seed(0)
    T, n, K, D, G = 7, 5, 4, 6, 3
    model = CandidatePolicy(CandidatePolicyConfig(hidden=16, recurrent=recurrent, action_space=space), D, G)
    A = K + 1 if space == "panoramic" else 6
    cand = torch.randn(T, n, K, D)
    cand_mask = torch.rand(T, n, K) > 0.3
    cand_mask[..., 0] = True
    goal = torch.randn(T, n, G)
    action_mask = torch.ones(T, n, A, dtype=torch.bool)
    if space == "panoramic":
        action_mask[..., 1:] = cand_mask
    starts = torch.rand(T, n) < 0.25
    hidden0, prev0 = torch.randn(n, model.initial_state(1).shape[1]), torch.randn(n, 16)
    actions = torch.zeros(T, n, dtype=torch.long)
    rows = torch.arange(n)
    hidden, prev = hidden0, prev0
    step_logits, step_values = [], []
    for t in range(T):
        hidden = torch.where(starts[t, :, None], model.initial_state(n), hidden)
        prev = torch.where(starts[t, :, None], model.initial_prev(n), prev)
        out = model(hidden, prev, cand[t], cand_mask[t], goal[t], action_mask[t])
        actions[t] = torch.distributions.Categorical(logits=out.logits).sample()
        step_logits.append(out.logits)
        step_values.append(out.value)
        hidden, prev = out.hidden, out.extras["options"][rows, actions[t]]
    logits, values = model.forward_sequence(hidden0, prev0, actions, starts, cand=cand, cand_mask=cand_mask, goal=goal, action_mask=action_mask)
    assert logits.shape == (T, n, A) and values.shape == (T, n)
    expected = torch.stack(step_logits)
    finite = torch.isfinite(expected)
    assert torch.equal(finite, torch.isfinite(logits))
    torch.testing.assert_close(logits[finite], expected[finite], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(values, torch.stack(step_values), rtol=1e-5, atol=1e-5)
