/* snncompile C runtime: the integer semantics of snncompile/ir/fixedpoint.py, function for
 * function, for the emitted policies (host and Cortex-M7). C99, no undefined behaviour: wraps
 * are done on uint64_t, left shifts of signed values are multiplications, every intermediate
 * fits int64_t for the widths the ops allow (see fixedpoint.py). Header-only (static inline).
 */
#ifndef SNN_FIXEDPOINT_H
#define SNN_FIXEDPOINT_H

#include <math.h>
#include <stdint.h>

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

#endif
