"""The fast twin of SpikingRecurrentCore: the stateful spiking stack over whole sequences in
numba kernels, forward and backward through time.

Why: RecurrentPPO trains on a few long sequences per minibatch (an episode of the quadcopter is
up to ~1,200 steps), so stepping the stack in torch costs a dozen small ops per layer and
timestep, and the Python and autograd overhead of each, not the arithmetic, sets the speed.
Here each sequence runs all layers through all its timesteps with its state in cache, layers 2..L
event-driven (a spike adds one weight column), in parallel over the sequences.

Semantics are SpikingRecurrentCore's (snnTorch Leaky, tests/test_stateful.py holds both to it):
per timestep t and cycle c, where an episode starts (keep[t] = 0, at c = 0) the state is zeroed
first; m = beta m + I - thr s_prev (s_prev detached), s = H(m - thr), atan surrogate
1 / (1 + (pi (m - thr))^2); layer 1's current is computed by torch (F.linear) for the whole
sequence, layers 2..L sum their spiking inputs' weights in ascending input order, then the bias
(nn.Linear's BLAS may round a current an ulp apart, and a membrane within that of threshold
then spikes differently: tests compare the two within that).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit, prange

_KERNEL = dict(cache=True, error_model="numpy")


@njit(**_KERNEL, parallel=True)
def _forward(first, weight_t, bias, mem, spk, keep, cycles, beta, thr, trace):
    """first (T, N, H); weight_t (L-1, H, H) as W^T (input, output); bias (L-1, H); mem, spk
    (L, N, H) updated in place; keep (T, N); trace (T C, L, N, H) membranes, or size 0.
    Returns rates (T, N, H)."""
    steps, batch, width = first.shape
    layers = mem.shape[0]
    rates = np.zeros((steps, batch, width), np.float32)
    record = trace.shape[0] > 0
    for n in prange(batch):
        current = np.empty(width, np.float32)
        for t in range(steps):
            if keep[t, n] == 0.0:
                mem[:, n, :] = 0.0
                spk[:, n, :] = 0.0
            for c in range(cycles):
                for layer in range(layers):
                    if layer == 0:
                        current[:] = first[t, n]
                    else:
                        current[:] = 0.0
                        for j in range(width):
                            if spk[layer - 1, n, j] != 0.0:
                                current += weight_t[layer - 1, j]
                        current += bias[layer - 1]
                    for i in range(width):
                        m = beta * mem[layer, n, i] + current[i] - spk[layer, n, i] * thr
                        mem[layer, n, i] = m
                        spk[layer, n, i] = 1.0 if m - thr > 0.0 else 0.0
                    if record:
                        trace[t * cycles + c, layer, n] = mem[layer, n]
                rates[t, n] += spk[layers - 1, n]
            rates[t, n] /= cycles
    return rates


@njit(**_KERNEL, parallel=True)
def _backward(grad_rates, trace, weight_t, keep, cycles, beta, thr):
    """Adjoint of _forward from its membrane trace: (d first (T, N, H), dW^T per sequence
    (N, L-1, H, H), db per sequence (N, L-1, H)); the caller sums over the sequences."""
    steps, batch, width = grad_rates.shape
    layers = trace.shape[1]
    d_first = np.zeros((steps, batch, width), np.float32)
    d_weight_t = np.zeros((batch, max(layers - 1, 1), width, width), np.float32)
    d_bias = np.zeros((batch, max(layers - 1, 1), width), np.float32)
    for n in prange(batch):
        carry = np.zeros((layers, width), np.float32)  # beta keep dm of the cycle after
        d_spk = np.zeros(width, np.float32)
        d_mem = np.empty(width, np.float32)
        for k in range(steps * cycles - 1, -1, -1):
            t, c = k // cycles, k % cycles
            for layer in range(layers - 1, -1, -1):
                if layer == layers - 1:
                    d_spk[:] = grad_rates[t, n] / cycles
                for i in range(width):
                    u = trace[k, layer, n, i] - thr
                    d_mem[i] = d_spk[i] / (1.0 + (math.pi * u) ** 2) + carry[layer, i]
                kept = keep[t, n] if c == 0 else 1.0
                carry[layer] = beta * kept * d_mem
                if layer == 0:
                    d_first[t, n] += d_mem
                    continue
                d_spk[:] = 0.0
                for j in range(width):  # the layer below: its spikes, its gradient
                    if trace[k, layer - 1, n, j] - thr > 0.0:
                        d_weight_t[n, layer - 1, j] += d_mem
                    total = np.float32(0.0)
                    for i in range(width):
                        total += weight_t[layer - 1, j, i] * d_mem[i]
                    d_spk[j] = total
                d_bias[n, layer - 1] += d_mem
    return d_first, d_weight_t, d_bias


class FusedStatefulStack(torch.autograd.Function):
    """(first, weights (L-1, H, H), biases (L-1, H), mem, spk, keep) -> (rates, mem, spk);
    gradients flow to first, weights and biases (the states are constants of PPO's update)."""

    @staticmethod
    def forward(ctx, first, weights, biases, mem, spk, keep, cycles, beta, thr):
        weight_t = weights.detach().transpose(1, 2).contiguous().numpy()
        mem, spk = mem.detach().numpy().copy(), spk.detach().numpy().copy()
        steps, batch, width = first.shape
        record = any(ctx.needs_input_grad[:3])  # grad mode is off inside forward
        trace = np.zeros((steps * cycles, mem.shape[0], batch, width) if record else
                         (0, 1, 1, 1), np.float32)
        keep_np = keep.detach().numpy().astype(np.float32)
        rates = _forward(first.detach().contiguous().numpy(), weight_t,
                         biases.detach().contiguous().numpy(), mem, spk, keep_np, cycles,
                         np.float32(beta), np.float32(thr), trace)
        ctx.save_for_backward(weights)
        ctx.trace, ctx.keep, ctx.weight_t = trace, keep_np, weight_t
        ctx.settings = (cycles, beta, thr)
        return torch.from_numpy(rates), torch.from_numpy(mem), torch.from_numpy(spk)

    @staticmethod
    def backward(ctx, grad_rates, grad_mem, grad_spk):
        cycles, beta, thr = ctx.settings
        d_first, d_weight_t, d_bias = _backward(
            grad_rates.contiguous().numpy().astype(np.float32), ctx.trace, ctx.weight_t,
            ctx.keep, cycles, np.float32(beta), np.float32(thr))
        d_weights = torch.from_numpy(d_weight_t.sum(axis=0)).transpose(1, 2).contiguous()
        d_biases = torch.from_numpy(d_bias.sum(axis=0))
        return (torch.from_numpy(d_first), d_weights, d_biases, None, None, None, None, None,
                None)
