"""The fast twin of the snnTorch spiking stack: layer-wise LIF scans with a hand-written backward.

The paper's network has no recurrence between layers, so instead of stepping all three layers
cycle by cycle (3 C small matmuls and 3 C passes over (B, 64) membranes each way), we run one
layer through all C cycles, then the next: each layer is one big matmul over the B*C spike rows
plus one compiled scan that keeps a row's 64 membranes in registers for all C cycles. The
backward pass is the same scan run in reverse (adjoint of the membrane recursion), plus matmuls.

Semantics are snnTorch Leaky with the defaults the paper used (facts file, "snnTorch Leaky
semantics"): m[t] = beta m[t-1] + I[t] - thr * s[t-1] (s[t-1] detached), s[t] = H(m[t] - thr)
strict, atan surrogate with alpha = 2, membranes start at zero for every observation.

Layout: tensors are (A, B, C, N) with A networks (actor and critic stacked), B observations,
C cycles, N neurons, so that each observation's C x N block is contiguous.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit, prange

ATAN_ALPHA = 2.0  # snntorch.surrogate.atan default


@njit(cache=True, parallel=True)
def lif_scan_forward(current, beta, threshold, spikes, surrogate):
    """Membrane recursion over C for every (network, observation) row; writes spikes and dS/dU.

    current may have a zero stride over C (layer 1: the held observation's constant current)."""
    n_net, n_obs, n_cyc, n_neu = spikes.shape
    half_alpha = current.dtype.type(ATAN_ALPHA / 2.0)
    slope = current.dtype.type(math.pi * ATAN_ALPHA / 2.0)
    one = current.dtype.type(1.0)
    for row in prange(n_net * n_obs):
        a, b = row // n_obs, row % n_obs
        mem = np.zeros(n_neu, dtype=current.dtype)
        prev = np.zeros(n_neu, dtype=current.dtype)
        for t in range(n_cyc):
            for n in range(n_neu):
                m = beta * mem[n] + current[a, b, t, n] - prev[n] * threshold
                shifted = m - threshold
                s = one if shifted > 0 else current.dtype.type(0.0)
                mem[n], prev[n] = m, s
                spikes[a, b, t, n] = s
                surrogate[a, b, t, n] = half_alpha / (one + (slope * shifted) ** 2)


@njit(cache=True, parallel=True)
def lif_scan_backward(grad_spikes, surrogate, beta, grad_current):
    """Adjoint of the recursion: dL/dI[t] = dL/ds[t] dS/dU[t] + beta dL/dI[t+1] (reset detached)."""
    n_net, n_obs, n_cyc, n_neu = surrogate.shape
    for row in prange(n_net * n_obs):
        a, b = row // n_obs, row % n_obs
        acc = np.zeros(n_neu, dtype=surrogate.dtype)
        for t in range(n_cyc - 1, -1, -1):
            for n in range(n_neu):
                acc[n] = grad_spikes[a, b, t, n] * surrogate[a, b, t, n] + beta * acc[n]
                grad_current[a, b, t, n] = acc[n]


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().numpy()


def _scan(current: torch.Tensor, beta, threshold, cycles: int):
    """Run lif_scan_forward; current is (A, B, C, N) or (A, B, N) held over the cycles."""
    if current.dim() == 3:
        current = current.unsqueeze(2).expand(-1, -1, cycles, -1)
    spikes = torch.empty(current.shape, dtype=current.dtype)
    surrogate = torch.empty_like(spikes)
    lif_scan_forward(_np(current), beta, threshold, _np(spikes), _np(surrogate))
    return spikes, surrogate


def _scan_back(grad_spikes: torch.Tensor, surrogate: torch.Tensor, beta) -> torch.Tensor:
    grad_current = torch.empty_like(surrogate)
    lif_scan_backward(_np(grad_spikes), _np(surrogate), beta, _np(grad_current))
    return grad_current


def _dense(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Per-network affine map: x (A, R, K), weight (A, N, K), bias (A, N) -> (A, R, N)."""
    return torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))


class FusedSpikingStack(torch.autograd.Function):
    """A stacked networks of Linear -> LIF layers, observation held for C cycles, rate readout.

    forward(x (B, K), cycles, beta, threshold, w1, b1, w2, b2, ...) -> rates (A, B, N_last)."""

    @staticmethod
    def forward(ctx, x, cycles, beta, threshold, *params):
        n_net, batch = params[0].shape[0], x.shape[0]
        dtype = np.float32 if x.dtype == torch.float32 else np.float64
        beta_c, thr_c = dtype(beta), dtype(threshold)
        layer_in = x.unsqueeze(0).expand(n_net, -1, -1)
        current = _dense(layer_in, params[0], params[1])  # held: computed once, not C times
        saved = [layer_in]
        for layer in range(len(params) // 2):
            if layer > 0:
                flat = spikes.reshape(n_net, batch * cycles, -1)
                saved.append(flat)
                current = _dense(flat, params[2 * layer], params[2 * layer + 1])
                current = current.reshape(n_net, batch, cycles, -1)
            spikes, surrogate = _scan(current, beta_c, thr_c, cycles)
            saved.append(surrogate)
        ctx.cycles, ctx.beta = cycles, beta_c
        ctx.save_for_backward(*saved, *params[0::2])
        return spikes.mean(dim=2)

    @staticmethod
    def backward(ctx, grad_rates):
        n_layers = len(ctx.saved_tensors) // 3
        saved = ctx.saved_tensors
        inputs, surrogates, weights = saved[0::2][:n_layers], saved[1::2][:n_layers], saved[-n_layers:]
        cycles, beta = ctx.cycles, ctx.beta
        n_net, batch = grad_rates.shape[:2]
        grad_spikes = (grad_rates / cycles).unsqueeze(2).expand(-1, -1, cycles, -1)
        grads = [None] * (2 * n_layers)
        for layer in range(n_layers - 1, -1, -1):
            grad_current = _scan_back(grad_spikes.contiguous(), surrogates[layer], beta)
            if layer == 0:  # constant current: gradients of all cycles add up
                grad_current = grad_current.sum(dim=2)
            else:
                grad_current = grad_current.reshape(n_net, batch * cycles, -1)
            grads[2 * layer] = torch.bmm(grad_current.transpose(1, 2), inputs[layer])
            grads[2 * layer + 1] = grad_current.sum(dim=1)
            if layer > 0:
                grad_spikes = torch.bmm(grad_current, weights[layer]).reshape(
                    n_net, batch, cycles, -1)
        return (None, None, None, None, *grads)
