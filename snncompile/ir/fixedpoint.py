"""THE integer semantics: every integer backend (numpy-int, the chip model, the C runtime)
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
- int8 ANN values (TFLite's scheme): clamped to the layer's activation range, the observation
  saturated to int8 (NaN -> its zero point); accumulators never leave int32 (Int8Dense's rule).

Decay (Loihi, 12 bits): decay(v) = sign(v) * ((|v| * (4096 - d)) >> 12), i.e. the product is
truncated toward zero on the magnitude. d = round(4096 (1 - beta)).
"""

from __future__ import annotations

import numpy as np

from snncompile.ir import spatial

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
    # trunc(x +- 0.5) = sign(x) floor(|x| + 0.5): the sum rounds symmetrically in IEEE
    return np.trunc(x + np.copysign(0.5, x)).astype(np.int64)


def weight_scale(weight: np.ndarray, bits: int, per_channel: bool) -> np.ndarray:
    """Per-output-row scale s with round(W s) in the signed `bits` range: limit / peak per
    row (per_channel), else one power of two for the layer, 2^floor(log2(limit / peak)).
    Every peak must be positive (the quantizer names a zero row)."""
    limit = (1 << (bits - 1)) - 1
    peak = np.abs(weight).max(axis=1) if per_channel else np.full(weight.shape[0],
                                                                  np.abs(weight).max())
    if per_channel:
        return limit / peak
    return np.full(weight.shape[0], 2.0 ** int(np.floor(np.log2(limit / peak[0]))))


def snap_weights(weight: np.ndarray, bits: int, per_channel: bool) -> np.ndarray:
    """W on its integer grid, in real units (float64): clip(round(W s), +-limit) / s with
    weight_scale's s; what a quantized layer computes with (training for a target uses it)."""
    w = np.asarray(weight, dtype=np.float64)
    scale = weight_scale(w, bits, per_channel)[:, None]
    limit = (1 << (bits - 1)) - 1
    return np.clip(round_to_int(w * scale), -limit, limit) / scale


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


def inject(x: np.ndarray, scale: np.ndarray, bits: int, mant_bits: int, exp_bits: int,
           step_bits: int = 0):
    """The Quantize op: the float layer-1 current as an integer injected current.

    q = saturating_round(x * scale, bits) (NaN -> 0, +-inf -> +-limit); with exp_bits > 0,
    q -> mant << exp (Loihi's bias encoding, mant signed mant_bits, exp < 2^exp_bits); with
    step_bits > 0, q -> q * 2^step_bits (synaptic input, shifted as the neuron takes it).
    Returns (q, saturated count)."""
    q, saturated = quantize(x, scale, bits)
    if exp_bits:
        mant, exp = encode_mant_exp(q, mant_bits, exp_bits)
        q = mant << exp
    return q * (1 << step_bits), saturated


def int_dense(x: np.ndarray, weight_t: np.ndarray, bias: np.ndarray, amount: int,
              current_bits: int):
    """The IntDense op: y = wrap(shift(W x, amount) + b, current_bits), weight_t = W^T (in, out).

    x: spikes (0/1) or counts <= C, or 32-bit values; W x accumulates in int64 (fan-in < 2^24,
    |w| < 2^8 or 2^32 for 32-bit weights with 1-bit inputs); returns (y, wrapped count)."""
    raw = shift(x @ weight_t, amount) + bias
    return wrap(raw, current_bits), wrap_count(raw, current_bits)


def int_conv2d(x: np.ndarray, op) -> tuple[np.ndarray, int]:
    """The IntConv2d op: per output position, IntDense's y = wrap(shift(W x, shift) + b,
    current_bits) over the position's window (spatial.correlate: exact, in int64 or, where
    every partial sum is below 2^53, in float64). x: integer
    spikes, counts or values (B, C_in H W); returns (y flat (B, C_out H_out W_out), wrapped)."""
    total = spatial.correlate(np.asarray(x, dtype=np.int64), op)
    raw = shift(total, op.shift) + op.bias.astype(np.int64)[None, :, None, None]
    raw = raw.reshape(raw.shape[0], -1)
    return wrap(raw, op.current_bits), wrap_count(raw, op.current_bits)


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


def floor_lif_step(v, prev_spikes, current, d: int, threshold, reset: str, v_bits: int):
    """lif_step with the membrane floored at zero after it saturates: v = max(v, 0), so no
    inhibition drives it below rest (the worked example of a new neuron kind). The floor keeps
    v within v_bits. Returns (v, s, saturated membranes)."""
    v_new, _, saturated = lif_step(v, prev_spikes, current, d, threshold, reset, v_bits)
    v_new = np.maximum(v_new, 0)
    return v_new, (v_new > threshold).astype(np.int64), saturated


def multispike_step(v, current, d: int, threshold, v_min, v_bits: int):
    """One cycle of the integer multi-spike LIF (sinabs' MultiSpike in integers):

    v' = saturate(decay(v, d) + current, v_bits)
    s  = v' // thr where v' > 0, else 0       (a count: floor and trunc agree for v' > 0)
    v  = max(v' - s thr, v_min)                (reset by subtraction in the same cycle)
    v' - s thr lies in [0, thr) for v' > 0, so v stays within v_bits. Returns (v, s, saturated
    membranes)."""
    raw = decay(v, d) + current
    v_new = saturate(raw, v_bits)
    spikes = np.where(v_new > 0, v_new // threshold, 0)
    return np.maximum(v_new - spikes * threshold, v_min), spikes, saturation_count(raw, v_bits)


def li_step(v, current, d: int, v_bits: int):
    """One cycle of the integer leaky integrator (no threshold, no reset):
    v = saturate(decay(v, d) + current, v_bits). Returns (v, number of saturated membranes)."""
    raw = decay(v, d) + current
    return saturate(raw, v_bits), saturation_count(raw, v_bits)


def accumulate_counts(counts: np.ndarray, spikes: np.ndarray) -> np.ndarray:
    """The IntRateReadout's per-cycle update: n += s (int64; n <= C never overflows)."""
    return np.asarray(counts, dtype=np.int64) + spikes


def dense_float32(x: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """y = b + sum_j W[:, j] x[j] in float32, summed in index order with separate multiply
    and add (no FMA): what a C loop compiled with -ffp-contract=off computes, bit for bit."""
    columns = np.ascontiguousarray(np.asarray(x, dtype=np.float32).T)  # x[:, j] contiguous
    w_t = np.ascontiguousarray(np.asarray(weight, dtype=np.float32).T)
    acc = np.broadcast_to(np.asarray(bias, dtype=np.float32),
                          (columns.shape[1], w_t.shape[1])).copy()
    term = np.empty_like(acc)
    with np.errstate(over="ignore", invalid="ignore"):  # IEEE inf and NaN, as the C computes
        for j in range(w_t.shape[0]):
            np.multiply(columns[j][:, None], w_t[j], out=term)
            acc += term
    return acc


def conv2d_float32(x: np.ndarray, op) -> np.ndarray:
    """ops.Conv2d in float32 in a fixed order, no BLAS, no FMA (the emitted float C's event
    scatter): per output, acc = b, then acc = acc + W x for each nonzero input of its window
    in (channel, row, column) order; zero inputs and the padding add nothing."""
    x = np.asarray(x, dtype=np.float32)
    taps = spatial.windows(x, op.in_shape, op.weight.shape[2:], op.stride, op.padding,
                           op.dilation)
    w = np.asarray(op.weight, dtype=np.float32)
    per_in, per_out = op.in_shape[0] // op.groups, w.shape[0] // op.groups
    acc = np.broadcast_to(np.asarray(op.bias, np.float32)[None, :, None, None],
                          (x.shape[0], *op.out_shape)).copy()
    with np.errstate(over="ignore", invalid="ignore"):  # IEEE inf and NaN, as the C computes
        for g in range(op.groups):
            outs = slice(g * per_out, (g + 1) * per_out)
            for c in range(per_in):
                for u in range(w.shape[2]):
                    for v in range(w.shape[3]):
                        xs = taps[:, g * per_in + c, :, :, u, v][:, None]
                        added = acc[:, outs] + w[outs, c, u, v][None, :, None, None] * xs
                        acc[:, outs] = np.where(xs != 0, added, acc[:, outs])
    return acc.reshape(x.shape[0], -1)


def pool2d_float32(x: np.ndarray, op) -> np.ndarray:
    """ops.SumPool2d in float32 in a fixed order (the emitted float C's): per output, acc = 0,
    then acc = acc + x for each nonzero input of its window in (row, column) order; average:
    acc / (k_r k_c)."""
    x = np.asarray(x, dtype=np.float32)
    taps = spatial.windows(x, op.in_shape, op.kernel_size, op.stride, op.padding)
    acc = np.zeros(taps.shape[:4], dtype=np.float32)
    with np.errstate(over="ignore", invalid="ignore"):
        for u in range(op.kernel_size[0]):
            for v in range(op.kernel_size[1]):
                xs = taps[..., u, v]
                acc = np.where(xs != 0, acc + xs, acc)
        if op.average:
            acc = acc / np.float32(op.kernel_size[0] * op.kernel_size[1])
    return acc.reshape(x.shape[0], -1)


def spike_dense_float32(spikes: np.ndarray, weight: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """y = b + the sum of s_j W[:, j] over the inputs j that spiked, in index order, float32:
    the event-driven float layer of the emitted C (a one-bit spike adds its column, 1 x w = w
    exactly; a count s_j adds s_j x w, the product rounded first; no FMA; skipping the zero
    inputs is the only difference from dense_float32)."""
    counts = np.asarray(spikes, dtype=np.float32)
    w = np.asarray(weight, dtype=np.float32)
    acc = np.broadcast_to(np.asarray(bias, dtype=np.float32), (counts.shape[0], w.shape[0])).copy()
    for j in range(w.shape[1]):
        rows = counts[:, j] != 0
        acc[rows] += counts[rows, j, None] * w[:, j]
    return acc


def dequantize(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The Dequantize op: y = x * scale in float64."""
    return x * scale


# ---- int8 ANNs: TFLite's full-integer scheme, as CMSIS-NN computes it ----
# real = scale (q - zero_point); int8 activations with a zero point, int8 weights symmetric per
# output channel (zero point 0), int32 bias and accumulator; the accumulator is requantized by
# a fixed-point multiplier m in [2^30, 2^31) and a shift s: real multiplier m 2^(s - 31).

INT8_MIN, INT8_MAX = -128, 127
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1


def quantize_multiplier(real: float) -> tuple[int, int]:
    """TFLite's QuantizeMultiplier: real = m 2^(shift - 31) with m in [2^30, 2^31), m the rounded
    (half away) mantissa; a mantissa that rounds to 2^31 becomes 2^30 with shift + 1; a real
    below 2^-32 gives (0, 0). real >= 0."""
    if real < 0 or not np.isfinite(real):
        raise ValueError(f"a requantization multiplier must be finite and >= 0, got {real}")
    if real == 0:
        return 0, 0
    mantissa, shift = np.frexp(real)  # real = mantissa 2^shift, mantissa in [0.5, 1)
    m = int(round_to_int(mantissa * (1 << 31)))
    if m == 1 << 31:
        m, shift = m // 2, shift + 1
    return (0, 0) if shift < -31 else (m, int(shift))


def saturating_rounding_doubling_high_mul(a, b) -> np.ndarray:
    """gemmlowp's SaturatingRoundingDoublingHighMul (ARM's VQRDMULH): the high 32 bits of 2 a b,
    rounded: (a b + nudge) / 2^31 truncated toward zero, nudge = 2^30 for a b >= 0 and 1 - 2^30
    otherwise; a = b = INT32_MIN (2 a b = 2^63, no int32) saturates to INT32_MAX.
    a, b int32; a b needs 63 bits (|a b| <= 2^62) and the nudged sum fits int64; result int32."""
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    product = a * b
    nudged = product + np.where(product >= 0, 1 << 30, 1 - (1 << 30))
    high = np.sign(nudged) * (np.abs(nudged) >> 31)  # C's integer division truncates
    return np.where((a == INT32_MIN) & (b == INT32_MIN), INT32_MAX, high)


def rounding_divide_by_pot(x, exponent) -> np.ndarray:
    """gemmlowp's RoundingDivideByPOT: x / 2^exponent rounded to nearest, ties away from zero:
    floor(x / 2^e) + (remainder > threshold), remainder = x mod 2^e, threshold = (2^e - 1) >> 1,
    one more for x < 0. x int32, exponent in [0, 31] (per element); every term fits int32."""
    x, exponent = np.asarray(x, np.int64), np.asarray(exponent, np.int64)
    mask = np.left_shift(1, exponent) - 1
    threshold = (mask >> 1) + (x < 0)
    return (x >> exponent) + ((x & mask) > threshold)


def multiply_by_quantized_multiplier(x, multiplier, shift) -> np.ndarray:
    """TFLite's MultiplyByQuantizedMultiplier = CMSIS-NN's arm_nn_requantize (double rounding):
    rounding_divide_by_pot(SRDHM(x 2^left, m), right), left = max(s, 0), right = max(-s, 0):
    about x m 2^(s - 31). x int32; x 2^left wraps modulo 2^32 as a 32-bit core's shift does
    (TFLite leaves that overflow undefined; Int8Dense's rules keep it from happening)."""
    shift = np.asarray(shift, np.int64)
    left = np.left_shift(1, np.maximum(shift, 0))
    shifted = wrap(np.asarray(x, np.int64) * left, 32)
    return rounding_divide_by_pot(saturating_rounding_doubling_high_mul(shifted, multiplier),
                                  np.maximum(-shift, 0))


def requantize_int8(acc, multiplier, shift, zero_point: int, act_min: int, act_max: int):
    """An int32 accumulator to int8: y = clamp(zp + MBQM(acc, m, s), act_min, act_max) (TFLite's
    fully connected output stage; a ReLU is act_min = zp). zp + MBQM needs 33 bits (int64).
    Returns (y, clamped count): values above act_max, or below act_min when act_min is not the
    ReLU's floor (below the zero point's value 0 is the ReLU itself, not a saturation)."""
    raw = multiply_by_quantized_multiplier(acc, multiplier, shift) + zero_point
    clamped = np.count_nonzero(raw > act_max)
    if act_min != zero_point:
        clamped += np.count_nonzero(raw < act_min)
    return np.clip(raw, act_min, act_max), int(clamped)


def int8_dense(x, weight_t, bias, input_zero_point, multiplier, shift, output_zero_point: int,
               act_min: int, act_max: int):
    """The Int8Dense op: acc = b + (x - zp_in) W^T, then requantize_int8 per output channel.
    x int8 (B, in), weight_t = W^T (in, out) int8, zp_in per input; |acc| < 2^31 by the op's
    rules (|b| + 256 sum |W| < 2^31), int64 here. Returns (y, clamped count)."""
    acc = (np.asarray(x, np.int64) - input_zero_point) @ weight_t + bias
    return requantize_int8(acc, multiplier, shift, output_zero_point, act_min, act_max)


def folded_bias(weight: np.ndarray, bias: np.ndarray, input_zero_point) -> np.ndarray:
    """b - W zp_in: the bias with the input zero point folded in (CMSIS-NN's kernel sums), so
    that b + (x - zp) W^T = folded + x W^T; both sums are exact in int32 for every int8 x and in
    every order (each partial sum is at most |b| + 256 sum |W| < 2^31)."""
    return np.asarray(bias, np.int64) - np.asarray(weight, np.int64) @ \
        np.asarray(input_zero_point, np.int64)


def quantize_int8(x, scale, zero_point) -> tuple[np.ndarray, int]:
    """The Int8Quantize op (TFLite's AffineQuantize): q = clamp(round_half_away(x / scale) + zp,
    -128, 127) with x and scale float32 and the division in float32, decided before any
    conversion: NaN -> 0 (q = zp), +-inf and every |x / scale| > 256 saturate (|zp| <= 128, so
    clipping x / scale to +-256 first changes no result). Returns (q int64, saturated count)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        ratio = np.asarray(x, np.float32) / np.asarray(scale, np.float32)
    nan = np.isnan(ratio)
    clipped = np.clip(np.where(nan, 0.0, ratio), -256.0, 256.0).astype(np.float64)
    raw = round_to_int(clipped) + np.asarray(zero_point, np.int64)
    outside = np.count_nonzero((raw < INT8_MIN) | (raw > INT8_MAX))
    return np.clip(raw, INT8_MIN, INT8_MAX), int(outside + np.count_nonzero(nan))


def dequantize_int8(q, scale, zero_point) -> np.ndarray:
    """The Int8Dequantize op: y = (q - zp) scale in float64 (q - zp exact, one rounding)."""
    return (np.asarray(q, np.int64) - zero_point).astype(np.float64) * scale
