"""The fast twin of the snnTorch spiking stack: one compiled kernel per observation row.

Why this shape: at PPO's batch of 5000, stepping three layers cycle by cycle in torch streams
(B, 64) membranes through memory 3 C times each way, and that traffic, not the matmuls, sets
the speed. Here each (network, observation) row runs all three layers through all C cycles with
its membranes in registers, and layers 2 and 3 are event-driven: a binary input spike adds one
weight row. The backward pass recomputes the row's forward (cheaper than storing it) and runs
the adjoint of the membrane recursion in reverse, accumulating weight gradients per thread.

Semantics are snnTorch Leaky with the defaults the paper used (facts file, "snnTorch Leaky
semantics"): m[t] = beta m[t-1] + I[t] - thr s[t-1] (reset s[t-1] detached),
s[t] = H(m[t] - thr) strict, atan surrogate alpha = 2, membranes zero for every observation.
Layer 1's current is held over the cycles and computed once with torch (F.linear, as nn.Linear).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch
import torch.nn.functional as F
from numba import njit, prange

ATAN_ALPHA = 2.0  # snntorch.surrogate.atan default


@njit(cache=True, inline="always")
def _lif_step(mem, prev, current, beta, threshold):
    """One cycle of one layer in place: returns nothing; prev becomes this cycle's spikes."""
    for n in range(mem.shape[0]):
        m = beta * mem[n] + current[n] - prev[n] * threshold
        mem[n] = m
        prev[n] = m - threshold > 0  # branchless: spikes are unpredictable


@njit(cache=True, inline="always")
def _active_inputs(spikes, active):
    """Indices of the inputs that spiked, compacted without branches; returns their count."""
    count = 0
    for j in range(spikes.shape[0]):
        active[count] = j
        count += spikes[j] != 0.0
    return count


@njit(cache=True, inline="always")
def _event_current(spikes, weight_t, bias, out, active):
    """out = bias + sum of the rows of weight_t (inputs x outputs) whose input spiked."""
    n = out.shape[0]
    for k in range(n):
        out[k] = bias[k]
    for q in range(_active_inputs(spikes, active)):
        row = weight_t[active[q]]
        for k in range(n):
            out[k] += row[k]


@njit(cache=True)
def _row_forward(i1, w2t, b2, w3t, b3, cycles, beta, threshold, mems, spikes, scratch):
    """Forward of one row; mems/spikes (3, C, N) record every layer and cycle.

    scratch (3, N) is caller-owned so that rows do not allocate."""
    n = i1.shape[0]
    mem, prev, current = scratch[0], scratch[1], scratch[2]
    active = np.empty(n, dtype=np.int64)
    for layer in range(3):
        for k in range(n):
            mem[k], prev[k] = 0.0, 0.0
        for t in range(cycles):
            if layer == 0:
                current[:] = i1
            else:
                _event_current(spikes[layer - 1, t], w2t if layer == 1 else w3t,
                               b2 if layer == 1 else b3, current, active)
            _lif_step(mem, prev, current, beta, threshold)
            for k in range(n):
                mems[layer, t, k] = mem[k]
                spikes[layer, t, k] = prev[k]


@njit(cache=True, parallel=True)
def fused_forward(i1, w2t, b2, w3t, b3, cycles, beta, threshold, rates, n_parts):
    """Spike rates of the last layer, (A, B, N), for every (network, observation) row.

    Rows are dealt to n_parts workers (one per thread) that each own their scratch memory."""
    n_net, n_obs, n = i1.shape
    for part in prange(n_parts):
        mems = np.empty((3, cycles, n), dtype=i1.dtype)
        spikes = np.empty((3, cycles, n), dtype=i1.dtype)
        scratch = np.empty((3, n), dtype=i1.dtype)
        for row in range(part, n_net * n_obs, n_parts):
            a, b = row // n_obs, row % n_obs
            _row_forward(i1[a, b], w2t[a], b2[a], w3t[a], b3[a], cycles, beta, threshold, mems,
                         spikes, scratch)
            for k in range(n):
                total = 0.0
                for t in range(cycles):
                    total += spikes[2, t, k]
                rates[a, b, k] = total / cycles


_SLOPE = np.float32(math.pi * ATAN_ALPHA / 2.0)
_HALF_ALPHA = np.float32(ATAN_ALPHA / 2.0)


@njit(cache=True, inline="always")
def _surrogate(m, threshold):
    """atan surrogate dS/dU at U = m - thr (alpha = 2), in the precision of m."""
    x = _SLOPE * (m - threshold)
    return _HALF_ALPHA / (np.float32(1.0) + x * x)


# Gradients may be reassociated (fastmath): they need 1e-5, not bit-exactness; the forward
# recomputation (_row_forward) is compiled without fastmath so spikes stay bit-exact.
@njit(cache=True, fastmath=True)
def _layer_backward(grad_spk, mems, inputs, weight_t, beta, threshold, grad_w_t, grad_b,
                    grad_in):
    """Reverse-time adjoint of one layer for one row (weight_t is W transposed, inputs x outputs).

    grad_spk (C, N) = dL/ds; accumulates dW^T (inputs x outputs) event-driven over input spikes
    and db; writes dL/d(input spikes) (C, N_in) into grad_in unless it is empty."""
    cycles, n = grad_spk.shape
    acc = np.zeros(n, dtype=mems.dtype)
    active = np.empty(inputs.shape[1], dtype=np.int64)
    for t in range(cycles - 1, -1, -1):
        for k in range(n):
            acc[k] = grad_spk[t, k] * _surrogate(mems[t, k], threshold) + beta * acc[k]
        for k in range(n):
            grad_b[k] += acc[k]
        for q in range(_active_inputs(inputs[t], active)):
            row = grad_w_t[active[q]]
            for k in range(n):
                row[k] += acc[k]
        for j in range(grad_in.shape[1]):  # dL/d(input spike j) = sum_k W[k, j] acc[k]
            total = np.float32(0.0)
            for k in range(n):
                total += weight_t[j, k] * acc[k]
            grad_in[t, j] = total


@njit(cache=True, parallel=True, fastmath=True)
def fused_backward(i1, w2t, b2, w3t, b3, cycles, beta, threshold, grad_rates,
                   grad_w2t, grad_b2, grad_w3t, grad_b3, grad_i1):
    """Gradients for every row; per-thread partial sums in grad_* (P, A, ...) arrays."""
    n_net, n_obs, n = i1.shape
    n_parts = grad_w2t.shape[0]
    for part in prange(n_parts):
        mems = np.empty((3, cycles, n), dtype=i1.dtype)
        spikes = np.empty((3, cycles, n), dtype=i1.dtype)
        g3 = np.empty((cycles, n), dtype=i1.dtype)
        g2 = np.empty((cycles, n), dtype=i1.dtype)
        g1 = np.empty((cycles, n), dtype=i1.dtype)
        scratch = np.empty((3, n), dtype=i1.dtype)
        for row in range(part, n_net * n_obs, n_parts):
            a, b = row // n_obs, row % n_obs
            _row_forward(i1[a, b], w2t[a], b2[a], w3t[a], b3[a], cycles, beta, threshold, mems,
                         spikes, scratch)
            for t in range(cycles):
                for k in range(n):
                    g3[t, k] = grad_rates[a, b, k] / cycles
            _layer_backward(g3, mems[2], spikes[1], w3t[a], beta, threshold, grad_w3t[part, a],
                            grad_b3[part, a], g2)
            _layer_backward(g2, mems[1], spikes[0], w2t[a], beta, threshold, grad_w2t[part, a],
                            grad_b2[part, a], g1)
            acc = np.zeros(n, dtype=i1.dtype)
            for t in range(cycles - 1, -1, -1):
                for k in range(n):
                    acc[k] = g1[t, k] * _surrogate(mems[0, t, k], threshold) + beta * acc[k]
                for k in range(n):  # held input: the gradients of all cycles add up
                    grad_i1[a, b, k] += acc[k]


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


class FusedSpikingStack(torch.autograd.Function):
    """A stacked networks of three Linear -> LIF layers (equal widths), observation held for C
    cycles, rate readout of the last layer.

    forward(x (B, K), cycles, beta, threshold, w1, b1, w2, b2, w3, b3) with w (A, N, N_in) and
    b (A, N) -> rates (A, B, N)."""

    @staticmethod
    def forward(ctx, x, cycles, beta, threshold, w1, b1, w2, b2, w3, b3):
        if x.dtype != torch.float32:
            raise TypeError(f"the fused spiking kernels run in float32, got {x.dtype}")
        beta_c, thr_c = np.float32(beta), np.float32(threshold)
        i1 = torch.stack([F.linear(x, w1[a], b1[a]) for a in range(w1.shape[0])])
        rates = torch.empty_like(i1)
        w2t, w3t = _np(w2.transpose(1, 2)), _np(w3.transpose(1, 2))
        fused_forward(_np(i1), w2t, _np(b2), w3t, _np(b3), cycles, beta_c, thr_c, _np(rates),
                      min(numba.get_num_threads(), i1.shape[0] * i1.shape[1]))
        ctx.save_for_backward(x, i1, w1, w2, b2, w3, b3)
        ctx.constants = (cycles, beta_c, thr_c)
        return rates

    @staticmethod
    def backward(ctx, grad_rates):
        x, i1, w1, w2, b2, w3, b3 = ctx.saved_tensors
        cycles, beta, threshold = ctx.constants
        parts = numba.get_num_threads()
        n_net, n = w2.shape[0], w2.shape[1]
        new = lambda *shape: np.zeros(shape, dtype=_np(i1).dtype)  # noqa: E731
        gw2t, gw3t = new(parts, n_net, n, n), new(parts, n_net, n, n)
        gb2, gb3, gi1 = new(parts, n_net, n), new(parts, n_net, n), new(*i1.shape)
        fused_backward(_np(i1), _np(w2.transpose(1, 2)), _np(b2), _np(w3.transpose(1, 2)),
                       _np(b3), cycles, beta, threshold,
                       _np(grad_rates), gw2t, gb2, gw3t, gb3, gi1)
        grad_i1 = torch.from_numpy(gi1)
        grad_w1 = torch.bmm(grad_i1.transpose(1, 2), x.unsqueeze(0).expand(n_net, -1, -1))
        grads = (grad_w1, grad_i1.sum(dim=1),
                 torch.from_numpy(gw2t.sum(0)).transpose(1, 2), torch.from_numpy(gb2.sum(0)),
                 torch.from_numpy(gw3t.sum(0)).transpose(1, 2), torch.from_numpy(gb3.sum(0)))
        return (None, None, None, None, *grads)
