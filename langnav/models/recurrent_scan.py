"""A recurrent cell run over a whole sequence with a hand-written backward: PPO's update re-runs
the policy's LSTM or GRU over ``T`` steps of ``n`` agents, and autograd's per-step graph (three
small matrix products a step, zero-filled gradients of every chunk and ``where``, per-step
accumulation of the weight gradient) cost more than the arithmetic.

:func:`scan` takes the input projection of every step at once (``W_ih x + b_ih``, one matrix
product ahead of the recurrence), resets the state to zero where an episode starts, and returns
each step's output h. Its backward runs the recurrence backwards with one matrix product a step
and forms the recurrent weight's gradient in one product over all steps. The formulas and the
gate order are torch's ``nn.LSTMCell`` / ``nn.GRUCell``:

* LSTM: ``i, f, g, o = σ, σ, tanh, σ of (xw + W_hh h + b_hh)``; ``c' = f c + i g``; ``h' = o tanh c'``;
* GRU: ``r, z = σ(xw_r + W_hr h + b_hr), σ(xw_z + W_hz h + b_hz)``;
  ``n = tanh(xw_n + r (W_hn h + b_hn))``; ``h' = (1 − z) n + z h``.
"""

from __future__ import annotations

from typing import Any

import torch


def scan(kind: str, xw: torch.Tensor, state: torch.Tensor, reset: torch.Tensor, weight_hh: torch.Tensor, bias_hh: torch.Tensor) -> torch.Tensor:
    """(T, n, H) outputs of ``kind`` (``"lstm"`` or ``"gru"``) over projected inputs ``xw`` (T, n,
    gates·H), from ``state`` (n, H; an LSTM's (h, c) as (n, 2H)), the state zeroed before each step
    where ``reset`` (T, n) is set."""
    keep = (~reset.bool()).to(xw.dtype).unsqueeze(-1)
    fn = _LSTMScan if kind == "lstm" else _GRUScan
    return fn.apply(xw, state, keep, weight_hh, bias_hh)


class _LSTMScan(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, xw: torch.Tensor, state: torch.Tensor, keep: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        T, n, _ = xw.shape
        H = w.shape[1]
        h, c = state[:, :H], state[:, H:]
        acts = xw.new_empty(T, n, 4 * H)  # σ(i), σ(f), tanh(g), σ(o)
        h_in, c_in, tanh_c = xw.new_empty(T, n, H), xw.new_empty(T, n, H), xw.new_empty(T, n, H)
        out = xw.new_empty(T, n, H)
        wt = w.t()
        for t in range(T):
            torch.mul(h, keep[t], out=h_in[t])
            torch.mul(c, keep[t], out=c_in[t])
            a = acts[t]
            torch.addmm(xw[t] + b, h_in[t], wt, out=a)
            a[:, : 2 * H].sigmoid_()
            a[:, 2 * H : 3 * H].tanh_()
            a[:, 3 * H :].sigmoid_()
            i, f, g, o = a.chunk(4, dim=-1)
            c = f * c_in[t] + i * g
            torch.tanh(c, out=tanh_c[t])
            h = torch.mul(o, tanh_c[t], out=out[t])
        ctx.save_for_backward(acts, h_in, c_in, tanh_c, keep, w)
        return out

    @staticmethod
    def backward(ctx: Any, grad_out: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        acts, h_in, c_in, tanh_c, keep, w = ctx.saved_tensors
        T, n, H = h_in.shape
        d_pre = torch.empty_like(acts)
        dh = grad_out.new_zeros(n, H)
        dc = grad_out.new_zeros(n, H)
        for t in range(T - 1, -1, -1):
            i, f, g, o = acts[t].chunk(4, dim=-1)
            dh = dh + grad_out[t]
            dc = dc + dh * o * (1 - tanh_c[t] ** 2)
            di, df, dg, do = d_pre[t].chunk(4, dim=-1)
            torch.mul(dc * g, i * (1 - i), out=di)
            torch.mul(dc * c_in[t], f * (1 - f), out=df)
            torch.mul(dc * i, 1 - g * g, out=dg)
            torch.mul(dh * tanh_c[t], o * (1 - o), out=do)
            dh = (d_pre[t] @ w) * keep[t]
            dc = dc * f * keep[t]
        flat = d_pre.reshape(T * n, 4 * H)
        dw = flat.t() @ h_in.reshape(T * n, H) if ctx.needs_input_grad[3] else None
        db = flat.sum(0) if ctx.needs_input_grad[4] else None
        d_state = torch.cat([dh, dc], -1) if ctx.needs_input_grad[1] else None
        return d_pre, d_state, None, dw, db


class _GRUScan(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, xw: torch.Tensor, state: torch.Tensor, keep: torch.Tensor, w: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        T, n, _ = xw.shape
        H = w.shape[1]
        h = state
        h_in = xw.new_empty(T, n, H)
        gates = xw.new_empty(T, n, 3 * H)  # r, z, n
        hn = xw.new_empty(T, n, H)  # W_hn h + b_hn
        out = xw.new_empty(T, n, H)
        wt = w.t()
        for t in range(T):
            torch.mul(h, keep[t], out=h_in[t])
            gh = torch.addmm(b, h_in[t], wt)
            hn[t] = gh[:, 2 * H :]
            g = gates[t]
            torch.add(xw[t, :, : 2 * H], gh[:, : 2 * H], out=g[:, : 2 * H])
            g[:, : 2 * H].sigmoid_()
            r, z = g[:, :H], g[:, H : 2 * H]
            torch.tanh(xw[t, :, 2 * H :] + r * hn[t], out=g[:, 2 * H :])
            h = torch.lerp(g[:, 2 * H :], h_in[t], z, out=out[t])  # (1 − z) n + z h
        ctx.save_for_backward(gates, hn, h_in, keep, w)
        return out

    @staticmethod
    def backward(ctx: Any, grad_out: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        gates, hn, h_in, keep, w = ctx.saved_tensors
        T, n, H = h_in.shape
        d_x = torch.empty_like(gates)  # grad of xw
        d_gh = torch.empty_like(gates)  # grad of W_hh h + b_hh
        dh = grad_out.new_zeros(n, H)
        for t in range(T - 1, -1, -1):
            r, z, nn_ = gates[t].chunk(3, dim=-1)
            dh = dh + grad_out[t]
            dn = dh * (1 - z) * (1 - nn_ * nn_)
            dr = dn * hn[t] * r * (1 - r)
            dz = dh * (h_in[t] - nn_) * z * (1 - z)
            d_x[t, :, :H], d_x[t, :, H : 2 * H], d_x[t, :, 2 * H :] = dr, dz, dn
            d_gh[t, :, :H], d_gh[t, :, H : 2 * H] = dr, dz
            torch.mul(dn, r, out=d_gh[t, :, 2 * H :])
            dh = (dh * z + d_gh[t] @ w) * keep[t]
        flat = d_gh.reshape(T * n, 3 * H)
        dw = flat.t() @ h_in.reshape(T * n, H) if ctx.needs_input_grad[3] else None
        db = flat.sum(0) if ctx.needs_input_grad[4] else None
        return d_x, dh if ctx.needs_input_grad[1] else None, None, dw, db
