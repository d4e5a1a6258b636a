/* Backward of the fused spiking stack from a recorded forward, one network, rows [0, n_rows).
 * Layer 1 is recomputed with the forward's own function (lif_forward.c, no contraction), so its
 * spikes here are the forward's.
 *
 * The adjoint of m[t] = beta m[t-1] + I[t] - thr s[t-1] (reset detached), run in reverse:
 * acc[t] = dL/ds[t] * surrogate(m[t]) + beta acc[t+1] is dL/dI[t] (with the reset to zero,
 * beta (1 - s[t]) acc[t+1]: a spike cuts the membrane's memory); weight gradients add acc[t]
 * to the rows of the inputs that spiked at t - delay; dL/d(input spikes)[t] = W^T acc[t +
 * delay] (zero for a spike sent too late to arrive), plus the gradient of the layer's spike
 * total where the loss reads totals (energy-aware training: dL/ds += dL/dtotal).
 * Gradients need 1e-5, not bit-exactness: compiled with -ffp-contract=fast (FMA). */
#include "lif_common.h"

#define SLOPE 3.14159265358979323846f /* pi * alpha / 2 with alpha = 2 (snnTorch atan) */
#define HALF_ALPHA 1.0f

static inline v8 surrogate(v8 m, float thr)
{
    v8 x = splat(SLOPE) * (m - splat(thr));
    return splat(HALF_ALPHA) / (splat(1.0f) + x * x);
}

static uint64_t mask_of_membranes(const float *mems, float thr)
{
    v8 spikes[VECS];
    for (int v = 0; v < VECS; v++) spikes[v] = spikes_of(load8(mems + LANES * v), thr);
    return mask_of(spikes);
}

/* row j of grad_w_t += delta for every input j set in mask */
static inline void add_to_rows(float *grad_w_t, uint64_t mask, const v8 *delta)
{
    for (; mask; mask &= mask - 1) {
        float *row = grad_w_t + (size_t)__builtin_ctzll(mask) * WIDTH;
        for (int v = 0; v < VECS; v++) store8(row + LANES * v, load8(row + LANES * v) + delta[v]);
    }
}

/* One reverse step: acc = dL/ds[t] * surrogate(m[t]) + beta acc, kept in acc_all[t]. */
static inline void adjoint_step(int t, const lif_params *p, const float *grad_spk,
                                const float *mems, v8 *acc, float *acc_all)
{
    for (int v = 0; v < VECS; v++) {
        v8 m = load8(mems + t * WIDTH + LANES * v);
        acc[v] = load8(grad_spk + t * WIDTH + LANES * v) * surrogate(m, p->thr)
                 + kept_decay(p->beta, p->zero_reset, spikes_of(m, p->thr)) * acc[v];
        store8(acc_all + t * WIDTH + LANES * v, acc[v]);
    }
}

/* The input spikes that drove timestep t: the layer below's of t - delay (none before). */
static inline uint64_t input_mask(const float *input_mems, int t, const lif_params *p)
{
    int sent = t - p->delay;
    return sent >= 0 ? mask_of_membranes(input_mems + sent * WIDTH, p->thr) : 0;
}

/* acc_all[t] = dL/dI[t] of one layer; grad_b and grad_w_t (inputs x outputs) accumulate.
 * grad_spk (T, W). Timesteps go in pairs: an input that spiked in both gets the pair's sum in
 * one read-modify-write of its weight row (the row updates are what bounds this loop). */
static void layer_adjoint(const lif_params *p, const float *grad_spk, const float *mems,
                          const float *input_mems, float *grad_w_t, float *grad_b,
                          float *acc_all)
{
    v8 acc[VECS], bias_sum[VECS];
    for (int v = 0; v < VECS; v++) acc[v] = bias_sum[v] = splat(0.0f);
    int t = p->timesteps - 1;
    for (; t >= 1; t -= 2) {
        v8 late[VECS], early[VECS], both[VECS];
        adjoint_step(t, p, grad_spk, mems, acc, acc_all);
        for (int v = 0; v < VECS; v++) late[v] = acc[v];
        adjoint_step(t - 1, p, grad_spk, mems, acc, acc_all);
        for (int v = 0; v < VECS; v++) {
            early[v] = acc[v];
            both[v] = late[v] + early[v];
            bias_sum[v] += both[v];
        }
        uint64_t m_late = input_mask(input_mems, t, p);
        uint64_t m_early = input_mask(input_mems, t - 1, p);
        add_to_rows(grad_w_t, m_late & m_early, both);
        add_to_rows(grad_w_t, m_late & ~m_early, late);
        add_to_rows(grad_w_t, m_early & ~m_late, early);
    }
    if (t == 0) {
        adjoint_step(0, p, grad_spk, mems, acc, acc_all);
        for (int v = 0; v < VECS; v++) bias_sum[v] += acc[v];
        add_to_rows(grad_w_t, input_mask(input_mems, 0, p), acc);
    }
    for (int v = 0; v < VECS; v++) store8(grad_b + LANES * v, load8(grad_b + LANES * v) + bias_sum[v]);
}

/* grad_in[t] = W^T acc_all[t] for cycles timesteps, W (outputs x inputs): a broadcast of
 * acc[t][k] times row k of W, two at a time so each loaded row feeds sixteen accumulators. */
static void transposed_products(int cycles, const float *weight, const float *acc_all,
                                float *grad_in)
{
    int t = 0;
    for (; t + 1 < cycles; t += 2) {
        v8 g0[VECS], g1[VECS];
        for (int v = 0; v < VECS; v++) g0[v] = g1[v] = splat(0.0f);
        for (int k = 0; k < WIDTH; k++) {
            v8 a0 = splat(acc_all[t * WIDTH + k]), a1 = splat(acc_all[(t + 1) * WIDTH + k]);
            for (int v = 0; v < VECS; v++) {
                v8 w = load8(weight + k * WIDTH + LANES * v);
                g0[v] += a0 * w;
                g1[v] += a1 * w;
            }
        }
        for (int v = 0; v < VECS; v++) {
            store8(grad_in + t * WIDTH + LANES * v, g0[v]);
            store8(grad_in + (t + 1) * WIDTH + LANES * v, g1[v]);
        }
    }
    for (; t < cycles; t++) {
        v8 g0[VECS];
        for (int v = 0; v < VECS; v++) g0[v] = splat(0.0f);
        for (int k = 0; k < WIDTH; k++) {
            v8 a0 = splat(acc_all[t * WIDTH + k]);
            for (int v = 0; v < VECS; v++) g0[v] += a0 * load8(weight + k * WIDTH + LANES * v);
        }
        for (int v = 0; v < VECS; v++) store8(grad_in + t * WIDTH + LANES * v, g0[v]);
    }
}

/* grad_in[t] = dL/d(input spikes)[t] = W^T acc_all[t + delay] (0 where t + delay is past the
 * last timestep) + grad_total, the gradient of the input layer's spike total. */
static void input_gradient(const lif_params *p, const float *weight, const float *acc_all,
                           float grad_total, float *grad_in)
{
    int arriving = p->timesteps - p->delay;
    transposed_products(arriving, weight, acc_all + (size_t)p->delay * WIDTH, grad_in);
    memset(grad_in + (size_t)arriving * WIDTH, 0, sizeof(float) * p->delay * WIDTH);
    if (grad_total != 0.0f)
        for (int k = 0; k < p->timesteps * WIDTH; k++) grad_in[k] += grad_total;
}

/* record (n_rows, 2, T, W) from lif_forward and i1 (n_rows, W) its layer-1 currents; w2, w3
 * (W, W) as nn.Linear stores them (outputs x inputs); grad_rates (n_rows, W); grad_totals
 * (n_rows, 3), the gradients of the forward's spike totals, or NULL. Accumulates gw2t, gw3t
 * (inputs x outputs), gb2, gb3; writes grad_i1 (n_rows, W) = dL/d(layer-1 current), summed
 * over the held timesteps. */
void lif_backward(int n_rows, const lif_params *p, const float *record, const float *i1,
                  const float *w2, const float *w3, const float *grad_rates,
                  const float *grad_totals, float *gw2t, float *gb2, float *gw3t, float *gb3,
                  float *grad_i1)
{
    float grad3[MAX_CYCLES * WIDTH], mems1[MAX_CYCLES * WIDTH];
    float acc_all[MAX_CYCLES * WIDTH], grad_in[MAX_CYCLES * WIDTH];
    const int T = p->timesteps, counted_from = T - p->cycles;
    size_t layer_size = (size_t)T * WIDTH;
    for (int r = 0; r < n_rows; r++) {
        const float *rec = record + (size_t)r * RECORDED_LAYERS * layer_size;
        const float *mems2 = rec, *mems3 = rec + layer_size;
        const float *gt = grad_totals ? grad_totals + (size_t)r * LAYERS : 0;
        lif_layer1(p, i1 + (size_t)r * WIDTH, mems1, 0);
        for (int t = 0; t < T; t++)
            for (int k = 0; k < WIDTH; k++)
                grad3[t * WIDTH + k] = (t >= counted_from ?
                                        grad_rates[(size_t)r * WIDTH + k] / p->cycles : 0.0f)
                                       + (gt ? gt[2] : 0.0f);
        layer_adjoint(p, grad3, mems3, mems2, gw3t, gb3, acc_all);
        input_gradient(p, w3, acc_all, gt ? gt[1] : 0.0f, grad_in);
        layer_adjoint(p, grad_in, mems2, mems1, gw2t, gb2, acc_all);
        input_gradient(p, w2, acc_all, gt ? gt[0] : 0.0f, grad_in);
        v8 acc[VECS], total[VECS];
        for (int v = 0; v < VECS; v++) acc[v] = total[v] = splat(0.0f);
        for (int t = T - 1; t >= 0; t--)
            for (int v = 0; v < VECS; v++) {
                v8 m = load8(mems1 + t * WIDTH + LANES * v);
                acc[v] = load8(grad_in + t * WIDTH + LANES * v) * surrogate(m, p->thr)
                         + kept_decay(p->beta, p->zero_reset, spikes_of(m, p->thr)) * acc[v];
                total[v] += acc[v]; /* held input: the gradients of all timesteps add up */
            }
        for (int v = 0; v < VECS; v++) store8(grad_i1 + (size_t)r * WIDTH + LANES * v, total[v]);
    }
}
