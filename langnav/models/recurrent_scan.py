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
        # Each step's views made once (indexing in the loop costs more than the arithmetic at these sizes).
        xb, ks = (xw + b).unbind(0), keep.unbind(0)
        hi, ci, tc, outs, ac = (x.unbind(0) for x in (h_in, c_in, tanh_c, out, acts))
        i_, f_, g_, o_ = (x.unbind(0) for x in acts.chunk(4, dim=-1))
        if_ = acts[..., : 2 * H].unbind(0)
        for t in range(T):
            torch.mul(h, ks[t], out=hi[t])
            torch.mul(c, ks[t], out=ci[t])
            torch.addmm(xb[t], hi[t], wt, out=ac[t])
            if_[t].sigmoid_()
            g_[t].tanh_()
            o_[t].sigmoid_()
            c = torch.addcmul(f_[t] * ci[t], i_[t], g_[t])
            torch.tanh(c, out=tc[t])
            h = torch.mul(o_[t], tc[t], out=outs[t])
        ctx.save_for_backward(acts, h_in, c_in, tanh_c, keep, w)
        return out

    @staticmethod
    def backward(ctx: Any, grad_out: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        acts, h_in, c_in, tanh_c, keep, w = ctx.saved_tensors
        T, n, H = h_in.shape
        i, f, g, o = acts.chunk(4, dim=-1)
        # Every factor that does not depend on the gradient flowing back, for all steps at once:
        # d pre-activations = dc · (g σ'(i), c_in σ'(f), i tanh'(g)) and dh · tanh(c) σ'(o).
        by_dc = torch.stack([g * i * (1 - i), c_in * f * (1 - f), i * (1 - g * g)], 2)  # (T, n, 3, H)
        by_dh = tanh_c * o * (1 - o)
        dc_of_dh = o * (1 - tanh_c * tanh_c)
        carry = f * keep  # dc_{t-1} = dc_t · f_t, where the state was kept
        d_pre = acts.new_empty(T, n, 4 * H)
        d_pre3 = d_pre[..., : 3 * H].view(T, n, 3, H)
        dh = grad_out.new_zeros(n, H)
        dc = grad_out.new_zeros(n, H)
        go, a_, b_, c_, k_, f_ = (x.unbind(0) for x in (grad_out, dc_of_dh, by_dc, by_dh, keep, carry))
        dp, dp3, dpo = d_pre.unbind(0), d_pre3.unbind(0), d_pre[..., 3 * H :].unbind(0)
        for t in range(T - 1, -1, -1):
            dh = dh + go[t]
            dc = torch.addcmul(dc, dh, a_[t])
            torch.mul(dc.unsqueeze(1), b_[t], out=dp3[t])
            torch.mul(dh, c_[t], out=dpo[t])
            dh = torch.mm(dp[t], w).mul_(k_[t])
            dc = dc * f_[t]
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
        gh = xw.new_empty(T, n, 3 * H)  # W_hh h + b_hh
        gates = xw.new_empty(T, n, 3 * H)  # r, z, n
        out = xw.new_empty(T, n, H)
        wt = w.t()
        ks, hi, ghs, outs = keep.unbind(0), h_in.unbind(0), gh.unbind(0), out.unbind(0)
        x_rz, x_n = xw[..., : 2 * H].unbind(0), xw[..., 2 * H :].unbind(0)
        gh_rz, gh_n = gh[..., : 2 * H].unbind(0), gh[..., 2 * H :].unbind(0)
        rz, r_, z_, n_ = gates[..., : 2 * H].unbind(0), gates[..., :H].unbind(0), gates[..., H : 2 * H].unbind(0), gates[..., 2 * H :].unbind(0)
        for t in range(T):
            torch.mul(h, ks[t], out=hi[t])
            torch.addmm(b, hi[t], wt, out=ghs[t])
            torch.add(x_rz[t], gh_rz[t], out=rz[t]).sigmoid_()
            torch.addcmul(x_n[t], r_[t], gh_n[t], out=n_[t]).tanh_()
            h = torch.lerp(n_[t], hi[t], z_[t], out=outs[t])  # (1 − z) n + z h
        ctx.save_for_backward(gates, gh, h_in, keep, w)
        return out

    @staticmethod
    def backward(ctx: Any, grad_out: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        gates, gh, h_in, keep, w = ctx.saved_tensors
        T, n, H = h_in.shape
        r, z, nn_ = gates.chunk(3, dim=-1)
        hn = gh[..., 2 * H :]
        # The factors that do not depend on the gradient flowing back, for all steps at once.
        dn_of_dh = (1 - z) * (1 - nn_ * nn_)
        dr_of_dn = hn * r * (1 - r)
        dz_of_dh = (h_in - nn_) * z * (1 - z)
        d_gh = torch.empty_like(gates)  # grad of W_hh h + b_hh: dr, dz, dn · r
        d_n = torch.empty_like(h_in)  # grad of xw_n
        dh = grad_out.new_zeros(n, H)
        go, a_, b_, c_, r_, z_, k_, dn_ = (x.unbind(0) for x in (grad_out, dn_of_dh, dr_of_dn, dz_of_dh, r, z, keep, d_n))
        dg, dg_r, dg_z, dg_n = d_gh.unbind(0), d_gh[..., :H].unbind(0), d_gh[..., H : 2 * H].unbind(0), d_gh[..., 2 * H :].unbind(0)
        for t in range(T - 1, -1, -1):
            dh = dh + go[t]
            dn = torch.mul(dh, a_[t], out=dn_[t])
            torch.mul(dn, b_[t], out=dg_r[t])
            torch.mul(dh, c_[t], out=dg_z[t])
            torch.mul(dn, r_[t], out=dg_n[t])
            dh = torch.addmm(dh * z_[t], dg[t], w).mul_(k_[t])
        flat = d_gh.reshape(T * n, 3 * H)
        dw = flat.t() @ h_in.reshape(T * n, H) if ctx.needs_input_grad[3] else None
        db = flat.sum(0) if ctx.needs_input_grad[4] else None
        d_x = torch.cat([d_gh[..., : 2 * H], d_n], -1)
        return d_x, dh if ctx.needs_input_grad[1] else None, None, dw, db
