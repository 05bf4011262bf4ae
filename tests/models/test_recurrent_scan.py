"""The sequence scan of the candidate policy's cell: the same outputs and gradients as torch's own
cell stepped with autograd, with the state zeroed where episodes start."""

import pytest
import torch
from torch import nn

from langnav.models.recurrent_scan import scan


def _reference(cell: nn.Module, kind: str, x: torch.Tensor, state: torch.Tensor, reset: torch.Tensor) -> torch.Tensor:
    """torch's cell, step by step, the state zeroed before each step where ``reset`` is set."""
    H = cell.hidden_size
    outs = []
    for t in range(x.shape[0]):
        state = torch.where(reset[t, :, None], torch.zeros_like(state), state)
        if kind == "lstm":
            h, c = cell(x[t], (state[:, :H], state[:, H:]))
            state = torch.cat([h, c], -1)
        else:
            h = state = cell(x[t], state)
        outs.append(h)
    return torch.stack(outs)


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_scan_gives_the_cells_outputs_and_gradients(kind):
    torch.manual_seed(0)
    T, n, D, H = 9, 6, 7, 5
    cell = (nn.LSTMCell if kind == "lstm" else nn.GRUCell)(D, H).double()
    x = torch.randn(T, n, D, dtype=torch.double, requires_grad=True)
    state = torch.randn(n, 2 * H if kind == "lstm" else H, dtype=torch.double, requires_grad=True)
    reset = torch.rand(T, n) < 0.3
    reset[0, 0] = reset[4, :] = True  # a start at the first step, and every agent at once
    weights = torch.randn(T, n, H, dtype=torch.double)

    expected = _reference(cell, kind, x, state, reset)
    ref_grads = torch.autograd.grad((expected * weights).sum(), [x, state, *cell.parameters()])

    xw = nn.functional.linear(x, cell.weight_ih, cell.bias_ih)
    got = scan(kind, xw, state, reset, cell.weight_hh, cell.bias_hh)
    grads = torch.autograd.grad((got * weights).sum(), [x, state, *cell.parameters()])

    torch.testing.assert_close(got, expected)
    for name, g, r in zip(["x", "state", "weight_ih", "weight_hh", "bias_ih", "bias_hh"], grads, ref_grads):
        torch.testing.assert_close(g, r, msg=lambda m, name=name: f"{kind} d/d{name}: {m}")
    state_grad = grads[1]
    assert float(state_grad[0].abs().sum()) == 0.0  # agent 0 restarted at step 0: its initial state is unused


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_scan_passes_torch_gradcheck(kind):
    torch.manual_seed(1)
    T, n, H = 5, 3, 4
    gates = 4 if kind == "lstm" else 3
    xw = torch.randn(T, n, gates * H, dtype=torch.double, requires_grad=True)
    state = torch.randn(n, 2 * H if kind == "lstm" else H, dtype=torch.double, requires_grad=True)
    w = torch.randn(gates * H, H, dtype=torch.double, requires_grad=True)
    b = torch.randn(gates * H, dtype=torch.double, requires_grad=True)
    reset = torch.rand(T, n) < 0.3
    assert torch.autograd.gradcheck(lambda *a: scan(kind, a[0], a[1], reset, a[2], a[3]), (xw, state, w, b))
