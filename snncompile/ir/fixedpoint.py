"""THE integer semantics: every integer backend (numpy-int, the Loihi simulator, the C runtime)
computes exactly these functions, one for one. numpy int64 arrays in, int64 arrays out.

Widths of every intermediate are stated per function. All intermediates fit in int64 for the
widths the ops allow (weights <= 32 bits, currents and membranes <= 32 bits, fan-in < 2^24), so
numpy never overflows; a C runtime mirrors each function on int64_t, and does the wrap on
uint64_t (modulo 2^64, then modulo 2^bits), so no step has signed-overflow undefined behaviour.

Overflow policy, per variable:
- synaptic current (IntDense output, IntCubaLIF's u): wraps modulo 2^current_bits into
  [-2^(bits-1), 2^(bits-1)), as Loihi's u does (Davies et al. 2018; Lava PyLifModelBitAcc);
- membrane v: saturates at +-(2^(v_bits-1) - 1), as Loihi's v does;
- injected layer-1 current (Quantize): saturates at its encoding's range, decided in float64
  before any conversion (NaN -> 0, +-inf -> +-limit), so no input is undefined;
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
    """x modulo 2^bits, as a two's-complement value in [-2^(bits-1), 2^(bits-1))."""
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
    """Loihi decay: sign(v) * ((|v| * (4096 - d)) >> 12), truncation toward zero.
    |v| < 2^32 and 4096 - d <= 2^12, so the product needs at most 44 bits."""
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
    """x * 2^amount for amount >= 0; arithmetic right shift (floor) for amount < 0.
    In C: a multiply by (int64_t)1 << amount (no left shift of a negative value)."""
    x = np.asarray(x, dtype=np.int64)
    return x * (1 << amount) if amount >= 0 else x >> -amount


def round_to_int(x: np.ndarray) -> np.ndarray:
    """Round half away from zero (the C runtime's lround), as int64."""
    x = np.asarray(x, dtype=np.float64)
    return (np.sign(x) * np.floor(np.abs(x) + 0.5)).astype(np.int64)


def saturating_round(x: np.ndarray, bits: int) -> tuple[np.ndarray, int]:
    """round_half_away(x) saturated to +-(2^(bits-1) - 1), decided in float64 before any
    conversion to an integer, so every input has one defined result: NaN -> 0, +-inf and
    values beyond the range -> +-limit. bits <= 53 (the limit is exact in float64).
    Returns (int64 values, how many were saturated or NaN)."""
    if bits > 53:
        raise ValueError(f"saturating_round takes at most 53 bits, got {bits}")
    limit = float((1 << (bits - 1)) - 1)
    x = np.asarray(x, dtype=np.float64)
    outside = np.isnan(x) | (np.abs(x) >= limit + 0.5)
    clipped = np.clip(np.where(np.isnan(x), 0.0, x), -limit, limit)
    return round_to_int(clipped), int(np.count_nonzero(outside))


def quantize(x: np.ndarray, scale: float, bits: int) -> tuple[np.ndarray, int]:
    """saturating_round(x * scale, bits): (values, number saturated); x * scale in float64."""
    with np.errstate(invalid="ignore", over="ignore"):  # inf * scale, NaN: defined above
        scaled = np.asarray(x, dtype=np.float64) * scale
    return saturating_round(scaled, bits)


def encode_mant_exp(value: np.ndarray, mant_bits: int, exp_bits: int):
    """Loihi-style value = mant << exp with a signed mant_bits mantissa and exp in
    [0, 2^exp_bits - 1]; the smallest exponent that fits each value. Returns (mant, exp).
    exp = how many of limit << 0, limit << 1, ... lie below |value| (capped at the top)."""
    value = np.asarray(value, dtype=np.int64)
    limit = (1 << (mant_bits - 1)) - 1
    bounds = np.array([limit << e for e in range(1 << exp_bits)], dtype=np.int64)
    exp = np.minimum(np.searchsorted(bounds, np.abs(value), side="left"), (1 << exp_bits) - 1)
    mant = np.clip(round_to_int(value / (1 << exp).astype(np.float64)), -limit, limit)
    return mant, exp


def inject(x: np.ndarray, scale: np.ndarray, bits: int, mant_bits: int, exp_bits: int):
    """The Quantize op: the float layer-1 current as an integer injected current.

    q = saturating_round(x * scale, bits) (NaN -> 0, +-inf -> +-limit); with exp_bits > 0,
    q -> mant << exp (Loihi's bias encoding, mant signed mant_bits, exp < 2^exp_bits).
    Returns (q, saturated count)."""
    q, saturated = quantize(x, scale, bits)
    if exp_bits:
        mant, exp = encode_mant_exp(q, mant_bits, exp_bits)
        q = mant << exp
    return q, saturated


def int_dense(x: np.ndarray, weight_t: np.ndarray, bias: np.ndarray, amount: int,
              current_bits: int):
    """The IntDense op: y = wrap(shift(W x, amount) + b, current_bits), weight_t = W^T (in, out).

    x: spikes (0/1) or counts <= C, or 32-bit values; W x accumulates in int64 (fan-in < 2^24,
    |w| < 2^8 or 2^32 for 32-bit weights with 1-bit inputs); returns (y, wrapped count)."""
    raw = shift(x @ weight_t, amount) + bias
    return wrap(raw, current_bits), wrap_count(raw, current_bits)


def sum_inputs(inputs: list[np.ndarray]) -> np.ndarray:
    """A neuron's input current: sum of its inputs in list order, int64 (each < 2^32)."""
    total = np.asarray(inputs[0], dtype=np.int64)
    for x in inputs[1:]:
        total = total + x
    return total


def lif_step(v, prev_spikes, current, d: int, threshold, reset: str, v_bits: int):
    """One cycle of the integer LIF with delayed reset (the s[t-1] of the float LIF):

    v = saturate(decay(v, d) + current - r thr)  (subtract)   r = s[t-1]
    v = saturate(decay((1 - r) v, d) + current)   (zero)
    s = v > thr (strict). The unsaturated sum needs v_bits + 2 bits. Returns (v, s, number of
    saturated membranes)."""
    if reset == "subtract":
        raw = decay(v, d) + current - prev_spikes * threshold
    else:  # "zero"
        raw = decay(v * (1 - prev_spikes), d) + current
    v_new = saturate(raw, v_bits)
    return v_new, (v_new > threshold).astype(np.int64), saturation_count(raw, v_bits)


def cuba_lif_step(u, v, prev_spikes, current, du: int, dv: int, threshold, reset: str,
                  current_bits: int, v_bits: int):
    """One cycle of the integer current-based LIF (Loihi CUBA), delayed reset r = s[t-1]:

    u = wrap(decay(u, du) + current, current_bits)
    v, s = lif_step(v, r, u, dv, ...)   (v saturates at v_bits)
    Returns (u, v, s, saturated membranes, wrapped currents)."""
    raw_u = decay(u, du) + current
    u_new = wrap(raw_u, current_bits)
    v_new, s, saturated = lif_step(v, prev_spikes, u_new, dv, threshold, reset, v_bits)
    return u_new, v_new, s, saturated, wrap_count(raw_u, current_bits)


def accumulate_counts(counts: np.ndarray, spikes: np.ndarray) -> np.ndarray:
    """The IntRateReadout's per-cycle update: n += s (int64; n <= C never overflows)."""
    return np.asarray(counts, dtype=np.int64) + spikes


def dense_float32(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """y = b + sum_j W[:, j] x[j] in float32, summed in index order with separate multiply
    and add (no FMA): what a C loop compiled with -ffp-contract=off computes, bit for bit."""
    x = np.asarray(x, dtype=np.float32)
    w = np.asarray(weight, dtype=np.float32)
    acc = np.broadcast_to(np.asarray(bias, dtype=np.float32), (x.shape[0], w.shape[0])).copy()
    with np.errstate(over="ignore", invalid="ignore"):  # IEEE inf and NaN, as the C computes
        for j in range(w.shape[1]):
            acc += x[:, j:j + 1] * w[:, j]
    return acc


def spike_dense_float32(spikes: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """y = b + the sum of W[:, j] over the inputs j that spiked, in index order, float32: the
    event-driven float layer of the emitted C (no product, no FMA; skipping the zero inputs
    is the only difference from dense_float32)."""
    s = np.asarray(spikes) != 0
    w = np.asarray(weight, dtype=np.float32)
    acc = np.broadcast_to(np.asarray(bias, dtype=np.float32), (s.shape[0], w.shape[0])).copy()
    for j in range(w.shape[1]):
        rows = s[:, j]
        acc[rows] += w[:, j]
    return acc


def dequantize(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The Dequantize op: y = x * scale in float64."""
    return x * scale
