"""The fast twin of the snnTorch spiking stack: one compiled kernel per observation row.

Two builds of the same kernels: C (csrc/, loaded by native.py, the default where a C compiler
exists) and the numba code below (the fallback); kernel_name() says which runs.

Why this shape: at PPO's batch of 5000, stepping three layers cycle by cycle in torch streams
(B, 64) membranes through memory 3 C times each way, and that traffic, not the matmuls, sets
the speed. Here each (network, observation) row runs all three layers through all C cycles with
its membranes in L1, and layers 2 and 3 are event-driven: a binary input spike adds one weight
row, the spikes walked in ascending order through a 64-bit mask (cheaper than compacting spike
indices). A forward that will be differentiated records the row's membranes (the spikes follow
from them: s = m > thr), so the backward only runs the adjoint of the membrane recursion in
reverse, accumulating weight gradients per thread.

The layer width is a compile-time constant (WIDTH, the paper's 64): with a fixed trip count
LLVM unrolls the 64-wide row operations and drops their runtime checks (measured 15 % faster
per PPO minibatch than the same code over runtime widths).

Semantics are snnTorch Leaky with the defaults the paper used (snnTorch 1.0,
_neurons/leaky.py): m[t] = beta m[t-1] + I[t] - thr s[t-1] (reset s[t-1] detached; with
reset_mechanism "zero", m[t] = beta (1 - s[t-1]) m[t-1] + I[t], the loihi1 target's reset),
s[t] = H(m[t] - thr) strict, atan surrogate alpha = 2, membranes zero for every observation.
Layer 1's current is held over the cycles and computed once with torch (F.linear, as nn.Linear).

Currents of layers 2 and 3: the weights of the spiking inputs summed from zero in ascending input
order, then the bias, which is the order nn.Linear's MKL sgemm gives on binary inputs (measured,
torch 2.13 on AVX2: bit for bit at batches of 8 and more, 1 or 2 threads). Another BLAS, CPU or
batch shape (MKL at batches under 4) may round a current differently by an ulp or so; the
membranes then differ by a few ulps (with cancellation, up to ~2e-6 near threshold on trained
policies), and a spike differs only where a membrane is that close to the threshold; one such
flip moves a rate by 1/C, an action by up to ~0.1. `snncompile check` explains such flips
(fused_trace gives it the kernels' own membranes).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numba
import numpy as np
import torch
import torch.nn.functional as F
from numba import njit, prange
from numba.cpython.unsafe.numbers import trailing_zeros

from snncompile.training.policies import native

ATAN_ALPHA = 2.0  # snntorch.surrogate.atan default
WIDTH = 64  # neurons per layer the kernels are compiled for
LAYERS = 3
MAX_CYCLES = 256  # timesteps: the C kernels' per-row buffers (csrc/lif_common.h)
# error_model="numpy": Python's ZeroDivisionError check on every float division is a branch in
# each loop, which keeps LLVM from vectorizing the surrogate (measured: scalar vdivss loops).
_KERNEL = dict(cache=True, error_model="numpy")


@njit(**_KERNEL, inline="always")
def _kept(beta, zero, spike):
    """The decay of a membrane after a cycle's spike: beta, or beta (1 - s) with the reset to
    zero (zero = 1: the membrane restarts from 0 after a spike)."""
    return beta * (np.float32(1.0) - spike) if zero else beta


@njit(**_KERNEL, inline="always")
def _lif_step(mem, prev, current, beta, threshold, zero):
    """One cycle of one layer in place: returns nothing; prev becomes this cycle's spikes.
    m = (beta m + I) - thr s[t-1] (subtract), or (beta (1 - s[t-1]) m + I) - 0 (zero): where
    no spike, the same bits either way."""
    sub = np.float32(0.0) if zero else threshold
    for n in range(WIDTH):
        m = _kept(beta, zero, prev[n]) * mem[n] + current[n] - prev[n] * sub
        mem[n] = m
        prev[n] = m - threshold > 0  # branchless: spikes are unpredictable


@njit(**_KERNEL, inline="always")
def _mask_of_membranes(mems, threshold):
    """A layer's spikes s = H(m - thr) (the LIF step's own comparison) as a WIDTH-bit mask, bit
    j = neuron j; the forward and the backward both read spikes this way from membranes."""
    mask = np.uint64(0)
    for j in range(WIDTH):
        mask |= np.uint64(mems[j] - threshold > 0) << np.uint64(j)
    return mask


@njit(**_KERNEL, inline="always")
def _next_input(mask):
    """(lowest set bit's index, mask without it): walks the spiking inputs in ascending order."""
    return trailing_zeros(mask), mask & (mask - np.uint64(1))


@njit(**_KERNEL, inline="always")
def _event_current(mask, weight_t, bias, out):
    """out = (the rows of weight_t (inputs x outputs) of the inputs set in mask, added in
    ascending input order from zero) + bias: nn.Linear's order under MKL's sgemm (bias last)."""
    for k in range(WIDTH):
        out[k] = 0.0
    while mask:
        j, mask = _next_input(mask)
        row = weight_t[j]
        for k in range(WIDTH):
            out[k] += row[k]
    for k in range(WIDTH):
        out[k] += bias[k]


@njit(**_KERNEL, inline="always")
def _arriving_mask(mems, t, delay, threshold):
    """The spikes a layer reads at timestep t: the layer below's (membranes mems (T, N)) of
    t - delay, none before the first arrives."""
    return _mask_of_membranes(mems[t - delay], threshold) if t >= delay else np.uint64(0)


@njit(**_KERNEL)
def _row_forward(i1, w2t, b2, w3t, b3, cycles, timesteps, delay, beta, threshold, zero, mems,
                 spikes, scratch):
    """Forward of one row over `timesteps`; mems/spikes (3, T, N) record every layer and
    timestep; layer l + 1 reads layer l's spikes `delay` timesteps late (StackSemantics).

    scratch (3, N) is caller-owned so that rows do not allocate."""
    mem, prev, current = scratch[0], scratch[1], scratch[2]
    for layer in range(LAYERS):
        for k in range(WIDTH):
            mem[k], prev[k] = 0.0, 0.0
        for t in range(timesteps):
            if layer == 0:
                current[:] = i1
            else:
                _event_current(_arriving_mask(mems[layer - 1], t, delay, threshold),
                               w2t if layer == 1 else w3t, b2 if layer == 1 else b3, current)
            _lif_step(mem, prev, current, beta, threshold, zero)
            for k in range(WIDTH):
                mems[layer, t, k] = mem[k]
                spikes[layer, t, k] = prev[k]


@njit(**_KERNEL, parallel=True)
def fused_forward(i1, w2t, b2, w3t, b3, cycles, timesteps, delay, beta, threshold, zero, rates,
                  totals, record, n_parts):
    """Spike rates of the last layer over its last `cycles` timesteps, (A, B, N), and each
    layer's spike total (A, B, 3), for every (network, observation) row.

    record is (A, B, 3, T, N) to keep every row's membranes for the backward, or (0, 0, 3, T,
    N) to keep none. Rows are dealt to n_parts workers (one per thread) that own their
    scratch."""
    n_net, n_obs, _ = i1.shape
    keep = record.shape[0] > 0
    for part in prange(n_parts):
        own_mems = np.empty((LAYERS, timesteps, WIDTH), dtype=i1.dtype)
        spikes = np.empty((LAYERS, timesteps, WIDTH), dtype=i1.dtype)
        scratch = np.empty((3, WIDTH), dtype=i1.dtype)
        for row in range(part, n_net * n_obs, n_parts):
            a, b = row // n_obs, row % n_obs
            mems = record[a, b] if keep else own_mems
            _row_forward(i1[a, b], w2t[a], b2[a], w3t[a], b3[a], cycles, timesteps, delay, beta,
                         threshold, zero, mems, spikes, scratch)
            for k in range(WIDTH):  # float32 count / C: snnTorch's rounding, bit for bit
                total = np.float32(0.0)
                for t in range(timesteps - cycles, timesteps):
                    total += spikes[2, t, k]
                rates[a, b, k] = total / np.float32(cycles)
            for layer in range(LAYERS):
                totals[a, b, layer] = spikes[layer].sum()


_SLOPE = np.float32(math.pi * ATAN_ALPHA / 2.0)
_HALF_ALPHA = np.float32(ATAN_ALPHA / 2.0)


@njit(**_KERNEL, inline="always")
def _surrogate(m, threshold):
    """atan surrogate dS/dU at U = m - thr (alpha = 2), in the precision of m."""
    x = _SLOPE * (m - threshold)
    return _HALF_ALPHA / (np.float32(1.0) + x * x)


@njit(**_KERNEL, fastmath=True, inline="always")
def _transposed_product(weight_t, vector, out):
    """out = W^T vector as dot products of weight_t's rows, four at a time: each load of
    vector[k] then feeds four independent sums (measured ~1.7x the one-row-at-a-time loop)."""
    for j in range(0, WIDTH, 4):
        s0 = s1 = s2 = s3 = np.float32(0.0)
        for k in range(WIDTH):
            v = vector[k]
            s0 += weight_t[j, k] * v
            s1 += weight_t[j + 1, k] * v
            s2 += weight_t[j + 2, k] * v
            s3 += weight_t[j + 3, k] * v
        out[j], out[j + 1], out[j + 2], out[j + 3] = s0, s1, s2, s3


# Gradients may be reassociated (fastmath): they need 1e-5, not bit-exactness; the spikes the
# backward uses come from the recorded membranes, compared exactly as in the forward.
@njit(**_KERNEL, fastmath=True)
def _layer_backward(grad_spk, mems, input_mems, weight_t, delay, beta, threshold, zero,
                    grad_w_t, grad_b, grad_in, acc):
    """Reverse-time adjoint of one layer for one row (weight_t is W transposed, inputs x outputs).

    grad_spk (T, N) = dL/ds; input_mems (T, N_in) are the recorded membranes of the layer below,
    whose spikes drove this one `delay` timesteps later. Accumulates dW^T (inputs x outputs)
    event-driven over those spikes and db; writes dL/d(input spikes) (T, N_in) into grad_in
    (zero for spikes sent too late to arrive). acc (N,) is scratch."""
    timesteps = grad_spk.shape[0]
    for k in range(WIDTH):
        acc[k] = 0.0
    for t in range(timesteps - delay, timesteps):
        for k in range(WIDTH):
            grad_in[t, k] = 0.0
    for t in range(timesteps - 1, -1, -1):
        for k in range(WIDTH):
            spike = np.float32(mems[t, k] - threshold > 0)
            acc[k] = grad_spk[t, k] * _surrogate(mems[t, k], threshold) + \
                _kept(beta, zero, spike) * acc[k]
        for k in range(WIDTH):
            grad_b[k] += acc[k]
        if t < delay:
            continue
        mask = _mask_of_membranes(input_mems[t - delay], threshold)
        while mask:
            j, mask = _next_input(mask)
            row = grad_w_t[j]
            for k in range(WIDTH):
                row[k] += acc[k]
        _transposed_product(weight_t, acc, grad_in[t - delay])


@njit(**_KERNEL, parallel=True, fastmath=True)
def fused_backward(record, w2t, w3t, cycles, delay, beta, threshold, zero, grad_rates,
                   grad_totals, grad_w2t, grad_b2, grad_w3t, grad_b3, grad_i1):
    """Gradients for every row of a recorded forward; per-thread partial sums in grad_* (P, A,
    ...) arrays. grad_totals (A, B, 3): the gradients of each layer's spike total (added to
    dL/ds of every spike of that layer)."""
    n_net, n_obs, _, timesteps, _ = record.shape
    n_parts = grad_w2t.shape[0]
    inv_cycles = np.float32(1.0) / np.float32(cycles)  # a float32 multiply, not a float64 divide
    for part in prange(n_parts):
        g3 = np.empty((timesteps, WIDTH), dtype=record.dtype)
        g2 = np.empty((timesteps, WIDTH), dtype=record.dtype)
        g1 = np.empty((timesteps, WIDTH), dtype=record.dtype)
        acc = np.empty(WIDTH, dtype=record.dtype)
        for row in range(part, n_net * n_obs, n_parts):
            a, b = row // n_obs, row % n_obs
            mems, gt = record[a, b], grad_totals[a, b]
            for t in range(timesteps):
                counted = t >= timesteps - cycles
                for k in range(WIDTH):
                    g3[t, k] = (grad_rates[a, b, k] * inv_cycles if counted else 0.0) + gt[2]
            _layer_backward(g3, mems[2], mems[1], w3t[a], delay, beta, threshold, zero,
                            grad_w3t[part, a], grad_b3[part, a], g2, acc)
            g2 += gt[1]
            _layer_backward(g2, mems[1], mems[0], w2t[a], delay, beta, threshold, zero,
                            grad_w2t[part, a], grad_b2[part, a], g1, acc)
            g1 += gt[0]
            for k in range(WIDTH):
                acc[k] = 0.0
            for t in range(timesteps - 1, -1, -1):
                for k in range(WIDTH):
                    spike = np.float32(mems[0, t, k] - threshold > 0)
                    acc[k] = g1[t, k] * _surrogate(mems[0, t, k], threshold) + \
                        _kept(beta, zero, spike) * acc[k]
                for k in range(WIDTH):  # held input: the gradients of all timesteps add up
                    grad_i1[a, b, k] += acc[k]


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


class _RecordPool:
    """Reuses the large membrane records between minibatches: a fresh 50-100 MB array per
    forward costs page faults comparable to the recomputation it saves. A record goes back to
    the pool only after its backward has run, so no live forward ever shares one."""

    def __init__(self):
        self._free: dict[tuple, list[np.ndarray]] = {}

    def take(self, shape: tuple) -> np.ndarray:
        free = self._free.get(shape)
        return free.pop() if free else np.empty(shape, dtype=np.float32)

    def give(self, record: np.ndarray) -> None:
        free = self._free.setdefault(record.shape, [])
        if len(free) < 2:
            free.append(record)


_POOL = _RecordPool()


KERNELS = ("c", "numba")


def kernel_name() -> str:
    """Which kernels the fused stack runs: SNNCOMPILE_KERNELS = c | numba | auto (default: the C
    kernels where this machine can build them, else numba; both give the same forward bits)."""
    choice = os.environ.get("SNNCOMPILE_KERNELS", "auto")
    if choice not in (*KERNELS, "auto"):
        raise ValueError(f"SNNCOMPILE_KERNELS must be one of c, numba, auto; got {choice!r}")
    if choice == "c" and not native.available():
        raise RuntimeError(f"SNNCOMPILE_KERNELS=c but the C kernels are unavailable: "
                           f"{native.unavailable_reason()}")
    if choice == "auto":
        return "c" if native.available() else "numba"
    return choice


@dataclass(frozen=True)
class StackSemantics:
    """What one fused forward computes besides its weights: C cycles of rate, the neurons'
    beta, threshold and reset (zero = 1: to zero, 0: subtract), and its timing: every layer
    runs `timesteps` timesteps (default C) and a spike reaches the next layer `delay`
    timesteps after it is sent; the rate counts the last C timesteps of the last layer.
    delay 0 and timesteps C: snnTorch's cycles; delay 1: Loihi's hardware timing (C + 2
    timesteps: the window "extend"; C: "truncate")."""

    cycles: int
    beta: float
    threshold: float
    zero: int = 0
    delay: int = 0
    timesteps: int | None = None

    @property
    def steps(self) -> int:
        return self.cycles if self.timesteps is None else self.timesteps

    def native(self) -> native.LifParams:
        return native.LifParams(self.cycles, self.steps, self.delay, self.zero,
                                np.float32(self.beta), np.float32(self.threshold))

    def numba_args(self) -> tuple:
        """(cycles, timesteps, delay, beta, threshold, zero) as the numba kernels take them."""
        return (self.cycles, self.steps, self.delay, np.float32(self.beta),
                np.float32(self.threshold), self.zero)

    def check(self) -> None:
        if not 1 <= self.cycles <= self.steps <= MAX_CYCLES or self.delay not in (0, 1):
            raise ValueError(f"the fused kernels run 1 to {MAX_CYCLES} timesteps, at least "
                             f"the {self.cycles} cycles of the rate, with a delay of 0 or 1; "
                             f"got {self.steps} timesteps, delay {self.delay}")


def _forward_kernel(kernel, i1, w2t, b2, w3t, b3, sem: StackSemantics, rates, totals, record):
    threads = numba.get_num_threads()
    if kernel == "c":
        native.forward(i1, w2t, b2, w3t, b3, sem.native(), rates, totals, record, threads)
    else:
        fused_forward(i1, w2t, b2, w3t, b3, *sem.numba_args(), rates,
                      np.empty((*i1.shape[:2], LAYERS), np.float32) if totals is None
                      else totals, record, min(threads, i1.shape[0] * i1.shape[1]))


def _record_shape(kernel, n_net, n_obs, timesteps) -> tuple:
    """What a differentiated forward keeps per row: the C kernels recompute layer 1."""
    layers = native.RECORDED_LAYERS if kernel == "c" else LAYERS
    return (n_net, n_obs, layers, timesteps, WIDTH)


def _backward_kernel(kernel, record, i1, w2, w3, sem: StackSemantics, grad_rates,
                     grad_totals):
    """(dW2^T, db2, dW3^T, db3, dL/dI1) from a recorded forward, w2, w3 as nn.Linear holds them;
    grad_totals (A, B, 3) or None."""
    threads = numba.get_num_threads()
    if kernel == "c":
        return native.backward(record, i1, w2, w3, sem.native(), grad_rates, grad_totals,
                               threads)
    n_net, n_obs = record.shape[:2]
    new = lambda *shape: np.zeros(shape, dtype=np.float32)  # noqa: E731
    gw2t, gw3t = new(threads, n_net, WIDTH, WIDTH), new(threads, n_net, WIDTH, WIDTH)
    gb2, gb3, gi1 = new(threads, n_net, WIDTH), new(threads, n_net, WIDTH), \
        new(n_net, n_obs, WIDTH)
    fused_backward(record, np.ascontiguousarray(w2.transpose(0, 2, 1)),
                   np.ascontiguousarray(w3.transpose(0, 2, 1)), sem.cycles, sem.delay,
                   np.float32(sem.beta), np.float32(sem.threshold), sem.zero, grad_rates,
                   new(n_net, n_obs, LAYERS) if grad_totals is None else grad_totals,
                   gw2t, gb2, gw3t, gb3, gi1)
    return gw2t.sum(0), gb2.sum(0), gw3t.sum(0), gb3.sum(0), gi1


def _check_stack(x, sem: StackSemantics, w2, w3) -> None:
    if x.dtype != torch.float32:
        raise TypeError(f"the fused spiking kernels run in float32, got {x.dtype}")
    if w2.shape[1:] != (WIDTH, WIDTH) or w3.shape[1:] != (WIDTH, WIDTH):
        raise ValueError(f"the fused kernels are compiled for {WIDTH} neurons per layer, got "
                         f"{tuple(w2.shape[1:])}; use implementation='snntorch'")
    sem.check()


def _layer1_currents(x, w1, b1) -> torch.Tensor:
    """(A, B, N) held currents of layer 1, one F.linear per network over the whole batch (the
    BLAS result can depend on the batch, so a trace must compute them as the forward does)."""
    return torch.stack([F.linear(x, w1[a], b1[a]) for a in range(w1.shape[0])])


def _layer1_membranes(i1: np.ndarray, sem: StackSemantics) -> np.ndarray:
    """(T, B, N) membranes of layer 1 from its held current i1 (B, N): the C kernels' lif_layer1
    arithmetic, (kept m + I) - sub s, float32 without contraction (they record layers 2, 3)."""
    beta, threshold = np.float32(sem.beta), np.float32(sem.threshold)
    mem, prev = np.zeros_like(i1), np.zeros_like(i1)
    out = np.empty((sem.steps, *i1.shape), dtype=np.float32)
    sub = np.float32(0.0) if sem.zero else threshold
    for t in range(sem.steps):
        kept = beta * (np.float32(1.0) - prev) if sem.zero else beta
        mem = kept * mem + i1 - prev * sub
        prev = (mem - threshold > 0).astype(np.float32)
        out[t] = mem
    return out


@torch.no_grad()
def fused_trace(x, sem: StackSemantics, w1, b1, w2, b2, w3, b3, chunk: int = 4096):
    """The kernel's own view of a stacked forward (arguments as FusedSpikingStack.forward):
    (rates (A, B, N), membranes (A, 3, T, B, N)), from the kernels that run (kernel_name()), so
    a check can see which membrane sat at the threshold. Spikes are membranes - thr > 0."""
    _check_stack(x, sem, w2, w3)
    i1 = _np(_layer1_currents(x.contiguous(), w1, b1))  # the whole batch, as the forward does
    n_net, n_obs = i1.shape[:2]
    kernel = kernel_name()
    w2t, w3t = _np(w2.transpose(1, 2)), _np(w3.transpose(1, 2))
    rates = np.empty_like(i1)
    mems = np.empty((n_net, LAYERS, sem.steps, n_obs, WIDTH), dtype=np.float32)
    for lo in range(0, n_obs, chunk):
        hi = min(n_obs, lo + chunk)
        part = np.ascontiguousarray(i1[:, lo:hi])
        record = np.empty(_record_shape(kernel, n_net, hi - lo, sem.steps), dtype=np.float32)
        part_rates = np.empty_like(part)
        _forward_kernel(kernel, part, w2t, _np(b2), w3t, _np(b3), sem, part_rates, None, record)
        rates[:, lo:hi] = part_rates
        recorded = record.transpose(0, 2, 3, 1, 4)  # (A, layers, T, rows, N)
        mems[:, LAYERS - recorded.shape[1]:, :, lo:hi] = recorded
        if recorded.shape[1] < LAYERS:  # the C kernels keep layers 2 and 3
            for a in range(n_net):
                mems[a, 0, :, lo:hi] = _layer1_membranes(part[a], sem)
    return rates, mems


class FusedSpikingStack(torch.autograd.Function):
    """A stacked networks of three Linear -> LIF layers (WIDTH each), observation held for the
    timesteps, rate readout of the last layer.

    forward(x (B, K), sem (StackSemantics), w1, b1, w2, b2, w3, b3) with w (A, N, N_in) and b
    (A, N) -> (rates (A, B, N), spike totals (A, B, 3): each layer's spikes summed over its
    timesteps and neurons, for a loss that prices spikes)."""

    @staticmethod
    def forward(ctx, x, sem, w1, b1, w2, b2, w3, b3):
        _check_stack(x, sem, w2, w3)
        i1 = _layer1_currents(x, w1, b1)
        rates = torch.empty_like(i1)
        totals = torch.empty((*i1.shape[:2], LAYERS), dtype=torch.float32)
        kernel = kernel_name()
        shape = _record_shape(kernel, i1.shape[0], i1.shape[1], sem.steps)
        record = _POOL.take(shape) if any(ctx.needs_input_grad) else \
            np.empty((0, 0, *shape[2:]), dtype=np.float32)
        _forward_kernel(kernel, _np(i1), _np(w2.transpose(1, 2)), _np(b2),
                        _np(w3.transpose(1, 2)), _np(b3), sem, _np(rates), _np(totals), record)
        ctx.save_for_backward(x, i1, w2, w3)
        ctx.record, ctx.kernel, ctx.sem = record, kernel, sem
        return rates, totals

    @staticmethod
    def backward(ctx, grad_rates, grad_totals):
        x, i1, w2, w3 = ctx.saved_tensors
        priced = grad_totals is not None and bool(torch.any(grad_totals != 0))
        gw2t, gb2, gw3t, gb3, gi1 = _backward_kernel(
            ctx.kernel, ctx.record, _np(i1), _np(w2), _np(w3), ctx.sem, _np(grad_rates),
            _np(grad_totals) if priced else None)
        _POOL.give(ctx.record)
        ctx.record = None
        grad_i1 = torch.from_numpy(gi1)
        n_net = grad_i1.shape[0]
        grad_w1 = torch.bmm(grad_i1.transpose(1, 2), x.unsqueeze(0).expand(n_net, -1, -1))
        grads = (grad_w1, grad_i1.sum(dim=1),
                 torch.from_numpy(gw2t).transpose(1, 2), torch.from_numpy(gb2),
                 torch.from_numpy(gw3t).transpose(1, 2), torch.from_numpy(gb3))
        return (None, None, *grads)
