/* snncompile C runtime: the integer semantics of snncompile/ir/fixedpoint.py, function for
 * function, and the float32 ops in the fixed order of the numpy-f32-seq reference, for the emitted policies (host and Cortex-M7). C99, no undefined behaviour: wraps
 * are done on uint64_t, left shifts of signed values are multiplications, every intermediate
 * fits int64_t for the widths the ops allow (see fixedpoint.py). Header-only (static inline).
 */
#ifndef SNN_FIXEDPOINT_H
#define SNN_FIXEDPOINT_H

#include <math.h>
#include <stdint.h>
#include <string.h>
#if defined(__ARM_FEATURE_SIMD32)
#include <arm_acle.h>
#endif

#define SNN_DECAY_BITS 12
#define SNN_DECAY_UNIT 4096

/* fixedpoint.wrap: x modulo 2^bits into [-2^(bits-1), 2^(bits-1)), bits in [1, 63] */
static inline int64_t snn_wrap(int64_t x, int bits) {
    const uint64_t half = (uint64_t)1 << (bits - 1);
    const uint64_t mask = ((uint64_t)1 << bits) - 1;
    const uint64_t y = ((uint64_t)x + half) & mask;
    return (int64_t)y - (int64_t)half;
}

/* fixedpoint.saturate: clamp to +-(2^(bits-1) - 1) */
static inline int64_t snn_saturate(int64_t x, int bits) {
    const int64_t limit = ((int64_t)1 << (bits - 1)) - 1;
    return x > limit ? limit : (x < -limit ? -limit : x);
}

/* fixedpoint.decay: sign(v) ((|v| (4096 - d)) >> 12), |v| < 2^32 so the product < 2^44 */
static inline int64_t snn_decay(int64_t v, int64_t d) {
    const int64_t magnitude = ((v < 0 ? -v : v) * (SNN_DECAY_UNIT - d)) >> SNN_DECAY_BITS;
    return v < 0 ? -magnitude : magnitude;
}

/* fixedpoint.shift: x 2^k for k >= 0 (a multiplication), floor(x / 2^-k) for k < 0 */
static inline int64_t snn_shift(int64_t x, int k) {
    if (k >= 0) return x * ((int64_t)1 << k);
    const int64_t d = (int64_t)1 << -k;
    return x >= 0 ? x / d : -((-x + d - 1) / d);
}

/* fixedpoint.round_to_int: round half away from zero, in double */
static inline int64_t snn_round(double x) {
    const double r = floor(fabs(x) + 0.5);
    return (int64_t)(x < 0 ? -r : r);
}

/* fixedpoint.encode_mant_exp + the mant << exp of fixedpoint.inject */
static inline int64_t snn_mant_exp(int64_t q, int mant_bits, int exp_bits) {
    const int64_t limit = ((int64_t)1 << (mant_bits - 1)) - 1;
    const int top = (1 << exp_bits) - 1;
    const int64_t magnitude = q < 0 ? -q : q;
    int e = 0;
    while (e < top && magnitude > (limit << e)) e++;
    int64_t mant = snn_round((double)q / (double)((int64_t)1 << e));
    mant = mant > limit ? limit : (mant < -limit ? -limit : mant);
    return mant * ((int64_t)1 << e);
}

/* fixedpoint.inject: saturate(round(x scale), bits), then the mantissa/exponent encoding */
static inline int64_t snn_inject(float x, double scale, int bits, int mant_bits,
                                 int exp_bits) {
    const int64_t q = snn_saturate(snn_round((double)x * scale), bits);
    return exp_bits ? snn_mant_exp(q, mant_bits, exp_bits) : q;
}

/* fixedpoint.int_dense, event-driven: acc (int64) += count x weight row, for every input j
 * with a non-zero count; then y = wrap(shift(acc, k) + b, bits) */
static inline void snn_add_row(int64_t *acc, const int8_t *row, int64_t count, int n) {
    for (int i = 0; i < n; i++) acc[i] += count * row[i];
}

static inline int64_t snn_dense_out(int64_t acc, int shift, int64_t bias, int bits) {
    if (bits == 32 && shift >= 0 && shift < 32 && bias == (int32_t)bias) {
        /* wrap to 32 bits = arithmetic modulo 2^32: on uint32_t, the same value */
        const uint32_t wrapped = ((uint32_t)acc << shift) + (uint32_t)bias;
        return wrapped >= 0x80000000u ? (int64_t)wrapped - 0x100000000LL : (int64_t)wrapped;
    }
    return snn_wrap(snn_shift(acc, shift) + bias, bits);
}

/* fixedpoint.lif_step for one neuron: reset 0 subtract, 1 zero; returns the spike */
static inline int snn_lif_step(int64_t *v, int prev_spike, int64_t current, int64_t d,
                               int64_t thr, int reset, int v_bits) {
    const int64_t raw = reset == 0 ? snn_decay(*v, d) + current - prev_spike * thr
                                   : snn_decay(*v * (1 - prev_spike), d) + current;
    *v = snn_saturate(raw, v_bits);
    return *v > thr;
}

/* fixedpoint.cuba_lif_step for one neuron */
static inline int snn_cuba_lif_step(int64_t *u, int64_t *v, int prev_spike, int64_t current,
                                    int64_t du, int64_t dv, int64_t thr, int reset,
                                    int current_bits, int v_bits) {
    *u = snn_wrap(snn_decay(*u, du) + current, current_bits);
    return snn_lif_step(v, prev_spike, *u, dv, thr, reset, v_bits);
}

/* 32-bit variants for states of at most 32 bits (every target's v_bits and current_bits):
 * the same values as the int64 functions above, in the instructions of a 32-bit core (one
 * 32 x 32 -> 64 multiply for the decay, 32-bit accumulators for 8-bit weight rows). */
static inline int64_t snn_decay32(int32_t v, int32_t d) {
    /* |v| on uint32_t: -2^31 (a wrapped current) has no int32_t magnitude */
    const uint32_t magnitude = v < 0 ? 0u - (uint32_t)v : (uint32_t)v;
    const uint64_t kept = ((uint64_t)magnitude * (uint32_t)(SNN_DECAY_UNIT - d))
                          >> SNN_DECAY_BITS;
    return v < 0 ? -(int64_t)kept : (int64_t)kept;
}

static inline int snn_lif_step32(int32_t *v, int prev_spike, int64_t current, int32_t d,
                                 int32_t thr, int reset, int v_bits) {
    const int64_t kept = (reset == 1 && prev_spike) ? 0 : snn_decay32(*v, d);
    const int64_t raw = kept + current - (reset == 0 && prev_spike ? thr : 0);
    *v = (int32_t)snn_saturate(raw, v_bits);
    return *v > thr;
}

static inline int snn_cuba_lif_step32(int32_t *u, int32_t *v, int prev_spike, int64_t current,
                                      int32_t du, int32_t dv, int32_t thr, int reset,
                                      int current_bits, int v_bits) {
    *u = (int32_t)snn_wrap((int64_t)snn_decay32(*u, du) + current, current_bits);
    return snn_lif_step32(v, prev_spike, *u, dv, thr, reset, v_bits);
}

/* acc += one 8-bit weight row (a delivered spike), 32-bit lanes: fan-in x 127 < 2^31 */
static inline void snn_add_spike_row(int32_t *acc, const int8_t *row, int n) {
    for (int i = 0; i < n; i++) acc[i] += row[i];
}

/* acc += one 8-bit weight row into 16-bit lanes, for layers whose every output provably fits
 * 16 bits (sum over the row of |w| < 2^15, checked by the emitter). Lanes are interleaved in
 * quads, output i of quad k in acc[snn_lane(i)]: on a DSP core (Cortex-M7) each 4 weights are
 * one word, sign-extended in two SXTB16 and added in two SADD16; elsewhere the same sums in
 * plain C. Rows are padded to a multiple of 4 with zeros. */
static inline int snn_lane(int i) {
    return (i & ~3) | ((i & 1) << 1) | ((i >> 1) & 1);
}

static inline void snn_add_spike_row16(int16_t *acc, const int8_t *row, int n4) {
#if defined(__ARM_FEATURE_SIMD32)
    for (int k = 0; k < n4; k++) {
        uint32_t w, a, b;
        memcpy(&w, row + 4 * k, 4);
        memcpy(&a, acc + 4 * k, 4);
        memcpy(&b, acc + 4 * k + 2, 4);
        a = __sadd16(a, __sxtb16(w));            /* bytes 0 and 2 */
        b = __sadd16(b, __sxtb16((w >> 8) | (w << 24)));  /* bytes 1 and 3 */
        memcpy(acc + 4 * k, &a, 4);
        memcpy(acc + 4 * k + 2, &b, 4);
    }
#else
    for (int k = 0; k < n4; k++) {
        acc[4 * k] = (int16_t)(acc[4 * k] + row[4 * k]);
        acc[4 * k + 1] = (int16_t)(acc[4 * k + 1] + row[4 * k + 2]);
        acc[4 * k + 2] = (int16_t)(acc[4 * k + 2] + row[4 * k + 1]);
        acc[4 * k + 3] = (int16_t)(acc[4 * k + 3] + row[4 * k + 3]);
    }
#endif
}

/* acc += count x row (spike counts of a readout, at most C) */
static inline void snn_add_count_row(int32_t *acc, const int8_t *row, int32_t count, int n) {
    for (int i = 0; i < n; i++) acc[i] += count * row[i];
}

/* fixedpoint.dense_float32 for one output: b + sum_j w[j] x[j], in index order, float32, no
 * fused multiply-add (compile with -ffp-contract=off) */
static inline float snn_dense_float32(const float *x, const float *w, float b, int n) {
    float acc = b;
    for (int j = 0; j < n; j++) {
        const float product = x[j] * w[j];
        acc = acc + product;
    }
    return acc;
}

/* ---- float32 ops, in numpy-f32-seq's order (compile with -ffp-contract=off) ---- */

/* acc += the float32 weight row of one spiking input (fixedpoint.spike_dense_float32) */
static inline void snn_add_float_row(float *acc, const float *row, int n) {
    for (int i = 0; i < n; i++) acc[i] = acc[i] + row[i];
}

/* ops.LIF: reset 0 subtract, 1 zero, 2 none; immediate 0 (delayed) or 1 */
static inline int snn_lif_float(float *v, int prev_spike, float x, float beta, float thr,
                                int reset, int immediate) {
    const float r = (float)prev_spike, leaked = beta * *v;
    float vn;
    if (immediate || reset == 2) {
        vn = leaked + x;
    } else if (reset == 0) {
        const float drive = leaked + x;
        vn = drive - r * thr;
    } else {
        vn = (1.0f - r) * leaked + x;
    }
    const int s = vn > thr;
    if (immediate && reset == 0) vn = vn - (float)s * thr;
    if (immediate && reset == 1) vn = vn * (1.0f - (float)s);
    *v = vn;
    return s;
}

/* ops.CubaLIF (delayed reset): i = alpha i + I, then the LIF update with i as its input */
static inline int snn_cuba_lif_float(float *i_syn, float *v, int prev_spike, float x,
                                     float alpha, float beta, float thr, int reset) {
    const float kept = alpha * *i_syn;
    *i_syn = kept + x;
    return snn_lif_float(v, prev_spike, *i_syn, beta, thr, reset, 0);
}

#endif
