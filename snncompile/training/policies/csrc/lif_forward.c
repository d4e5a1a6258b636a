/* Forward of the fused spiking stack, one network, rows [0, n_rows).
 *
 * The same arithmetic as the numba kernels in fused_lif.py, in the same order, so both give the
 * same bits: layer currents are the weight rows of the inputs that spiked, added from zero in
 * ascending input order, then the bias (nn.Linear's order under MKL's sgemm);
 * m[t] = (beta m[t-1] + I[t]) - thr s[t-1] (subtract reset) or (beta (1 - s[t-1]) m[t-1] +
 * I[t]) - 0 (zero_reset: the same bits as beta m + I where no spike, 0 + I after one);
 * s[t] = (m[t] - thr > 0).
 * Compile with -ffp-contract=off: a fused multiply-add would round differently.
 *
 * Why C next to numba: GCC's vector types keep a row's 64 currents in registers while the
 * spiking inputs' weight rows are added (numba cannot tell LLVM that the weight and current
 * arrays do not alias, so it stores and reloads the currents for every input spike). */
#include "lif_common.h"

/* Layer 1 of one row, driven by the held current i1 for p->timesteps; its membranes go to mems
 * (T, W) when mems is not NULL, its spikes to masks. Also called by the backward to recompute
 * layer 1 (cheaper than storing it), so it lives here, compiled without contraction. */
void lif_layer1(const lif_params *p, const float *i1, float *mems, uint64_t *masks)
{
    const float sub = p->zero_reset ? 0.0f : p->thr; /* what a spike subtracts */
    v8 x[VECS], m[VECS], prev[VECS];
    for (int v = 0; v < VECS; v++) {
        x[v] = load8(i1 + LANES * v);
        m[v] = splat(0.0f);
        prev[v] = splat(0.0f);
    }
    for (int t = 0; t < p->timesteps; t++) {
        for (int v = 0; v < VECS; v++) {
            m[v] = kept_decay(p->beta, p->zero_reset, prev[v]) * m[v] + x[v]
                   - prev[v] * splat(sub);
            prev[v] = spikes_of(m[v], p->thr);
            if (mems) store8(mems + t * WIDTH + LANES * v, m[v]);
        }
        if (masks) masks[t] = mask_of(prev);
    }
}

/* A layer driven by the spikes of the one below (in_masks, read with the delay); writes its
 * own spikes to out_masks and, when counts is not NULL (the last layer), adds those of the
 * rate's window (the last p->cycles timesteps) to counts. */
static void event_layer(const lif_params *p, const float *weight_t, const float *bias,
                        const uint64_t *in_masks, float *rec, uint64_t *out_masks, v8 *counts)
{
    const float sub = p->zero_reset ? 0.0f : p->thr;
    const int counted_from = p->timesteps - p->cycles;
    v8 m[VECS], prev[VECS];
    for (int v = 0; v < VECS; v++) {
        m[v] = splat(0.0f);
        prev[v] = splat(0.0f);
    }
    for (int t = 0; t < p->timesteps; t++) {
        v8 current[VECS];
        for (int v = 0; v < VECS; v++) current[v] = splat(0.0f);
        for (uint64_t mask = arriving(in_masks, t, p->delay); mask; mask &= mask - 1) {
            const float *row = weight_t + (size_t)__builtin_ctzll(mask) * WIDTH;
            for (int v = 0; v < VECS; v++) current[v] += load8(row + LANES * v);
        }
        for (int v = 0; v < VECS; v++) current[v] += load8(bias + LANES * v);
        for (int v = 0; v < VECS; v++) {
            m[v] = kept_decay(p->beta, p->zero_reset, prev[v]) * m[v] + current[v]
                   - prev[v] * splat(sub);
            prev[v] = spikes_of(m[v], p->thr);
            if (rec) store8(rec + t * WIDTH + LANES * v, m[v]);
            if (counts && t >= counted_from) counts[v] += prev[v];
        }
        out_masks[t] = mask_of(prev);
    }
}

static float spikes_in(const uint64_t *masks, int timesteps)
{
    long total = 0;
    for (int t = 0; t < timesteps; t++) total += __builtin_popcountll(masks[t]);
    return (float)total;
}

/* i1 (n_rows, W): layer-1 currents; w2t, w3t (W, W): weights transposed (inputs x outputs);
 * rates (n_rows, W): out; totals (n_rows, 3): each layer's spikes over all timesteps and
 * neurons, or NULL; record (n_rows, 2, T, W): the membranes of layers 2 and 3, or NULL. */
void lif_forward(int n_rows, const lif_params *p, const float *i1,
                 const float *w2t, const float *b2, const float *w3t, const float *b3,
                 float *rates, float *totals, float *record)
{
    uint64_t masks[LAYERS][MAX_CYCLES];
    size_t layer_size = (size_t)p->timesteps * WIDTH;
    for (int r = 0; r < n_rows; r++) {
        float *rec = record ? record + (size_t)r * RECORDED_LAYERS * layer_size : 0;
        v8 counts[VECS];
        for (int v = 0; v < VECS; v++) counts[v] = splat(0.0f);
        lif_layer1(p, i1 + (size_t)r * WIDTH, 0, masks[0]);
        event_layer(p, w2t, b2, masks[0], rec, masks[1], 0);
        event_layer(p, w3t, b3, masks[1], rec ? rec + layer_size : 0, masks[2], counts);
        for (int v = 0; v < VECS; v++)
            store8(rates + (size_t)r * WIDTH + LANES * v, counts[v] / splat((float)p->cycles));
        if (totals)
            for (int l = 0; l < LAYERS; l++)
                totals[(size_t)r * LAYERS + l] = spikes_in(masks[l], p->timesteps);
    }
}
