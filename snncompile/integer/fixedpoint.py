"""THE integer semantics: every integer backend (numpy-int, the Loihi simulator, the C runtime)
computes exactly these functions. numpy int64 arrays in, int64 arrays out.

Overflow policy, per variable:
- synaptic current (IntDense accumulation and the injected layer-1 current): wraps at
  `current_bits` two's complement, as Loihi's u does (Davies et al. 2018; Lava PyLifModelBitAcc);
- membrane v: saturates at +-(2^(v_bits-1) - 1), as Loihi's v does;
- spike counts of the rate readout: never overflow (at most C per neuron);
- weights, biases and thresholds: chosen at compile time to fit; quantize() reports clipping.

Decay (Loihi, 12 bits): decay(v) = sign(v) * ((|v| * (4096 - d)) >> 12), i.e. the product is
truncated toward zero on the magnitude. d = round(4096 (1 - beta)).
"""

from __future__ import annotations

import numpy as np

DECAY_BITS = 12
DECAY_UNIT = 1 << DECAY_BITS


def wrap(x: np.ndarray, bits: int) -> np.ndarray:
    """Two's-complement wrap of integers to `bits` bits."""
    half = 1 << (bits - 1)
    return ((np.asarray(x, dtype=np.int64) + half) & ((1 << bits) - 1)) - half


def saturate(x: np.ndarray, bits: int) -> np.ndarray:
    """Clamp to the symmetric range +-(2^(bits-1) - 1)."""
    limit = (1 << (bits - 1)) - 1
    return np.clip(np.asarray(x, dtype=np.int64), -limit, limit)


def saturation_count(x: np.ndarray, bits: int) -> int:
    """How many values lie outside +-(2^(bits-1) - 1) (would be saturated)."""
    limit = (1 << (bits - 1)) - 1
    return int(np.count_nonzero(np.abs(np.asarray(x, dtype=np.int64)) > limit))


def wrap_count(x: np.ndarray, bits: int) -> int:
    """How many values would change when wrapped to `bits` bits."""
    x = np.asarray(x, dtype=np.int64)
    return int(np.count_nonzero(wrap(x, bits) != x))


def decay(v: np.ndarray, d: int) -> np.ndarray:
    """Loihi decay: sign(v) * ((|v| * (4096 - d)) >> 12), truncation toward zero."""
    v = np.asarray(v, dtype=np.int64)
    return np.sign(v) * ((np.abs(v) * (DECAY_UNIT - int(d))) >> DECAY_BITS)


def decay_constant(beta: float) -> int:
    """12-bit decay d for a float leak beta (v <- beta v): d = round(4096 (1 - beta))."""
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta {beta} outside [0, 1]")
    return int(round(DECAY_UNIT * (1.0 - beta)))


def effective_beta(d: int) -> float:
    """The leak that decay constant d implements (ignoring truncation)."""
    return (DECAY_UNIT - d) / DECAY_UNIT


def shift(x: np.ndarray, amount: int) -> np.ndarray:
    """x * 2^amount for amount >= 0; arithmetic right shift (floor) for amount < 0."""
    x = np.asarray(x, dtype=np.int64)
    return x << amount if amount >= 0 else x >> -amount


def round_to_int(x: np.ndarray) -> np.ndarray:
    """Round half away from zero (the C runtime's lround), as int64."""
    x = np.asarray(x, dtype=np.float64)
    return (np.sign(x) * np.floor(np.abs(x) + 0.5)).astype(np.int64)


def quantize(x: np.ndarray, scale: float, bits: int) -> tuple[np.ndarray, int]:
    """(round(x * scale) saturated to `bits`, number of saturated values)."""
    q = round_to_int(np.asarray(x, dtype=np.float64) * scale)
    return saturate(q, bits), saturation_count(q, bits)


def encode_mant_exp(value: np.ndarray, mant_bits: int, exp_bits: int):
    """Loihi-style value = mant << exp with a signed mant_bits mantissa and exp in
    [0, 2^exp_bits - 1]; the smallest exponent that fits each value. Returns (mant, exp)."""
    value = np.asarray(value, dtype=np.int64)
    limit = (1 << (mant_bits - 1)) - 1
    exp = np.zeros_like(value)
    for e in range(1 << exp_bits):
        too_big = np.abs(value) > (limit << e)
        exp = np.where(too_big, e + 1, exp)
    exp = np.minimum(exp, (1 << exp_bits) - 1)
    mant = np.clip(round_to_int(value / (1 << exp).astype(np.float64)), -limit, limit)
    return mant, exp


def lif_step(v, prev_spikes, current, d: int, threshold: int, reset: str, v_bits: int):
    """One cycle of the integer LIF with delayed reset (the s[t-1] of the float LIF):

    v = saturate(decay(v, d) + current - r thr)  (subtract)   r = s[t-1]
    v = saturate(decay((1 - r) v, d) + current)   (zero)
    s = v > thr (strict).  Returns (v, s, number of saturated membranes)."""
    if reset == "subtract":
        raw = decay(v, d) + current - prev_spikes * threshold
    elif reset == "zero":
        raw = decay(v * (1 - prev_spikes), d) + current
    else:
        raw = decay(v, d) + current
    v_new = saturate(raw, v_bits)
    return v_new, (v_new > threshold).astype(np.int64), saturation_count(raw, v_bits)


def dense_float32(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """y = b + sum_j W[:, j] x[j] in float32, summed in index order with separate multiply
    and add (no FMA): what a C loop compiled with -ffp-contract=off computes, bit for bit."""
    x = np.asarray(x, dtype=np.float32)
    w = np.asarray(weight, dtype=np.float32)
    acc = np.broadcast_to(np.asarray(bias, dtype=np.float32), (x.shape[0], w.shape[0])).copy()
    for j in range(w.shape[1]):
        acc += x[:, j:j + 1] * w[:, j]
    return acc
