/* Shared definitions of the C fused spiking kernels: 64-wide rows as eight 8-float vectors
 * (GCC/Clang vector extensions; the compiler picks the instructions for the host). */
#ifndef LIF_COMMON_H
#define LIF_COMMON_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define WIDTH 64
#define LANES 8
#define VECS (WIDTH / LANES)
#define LAYERS 3
#define RECORDED_LAYERS 2 /* layers 2 and 3; layer 1 is recomputed by the backward */
#define MAX_CYCLES 256 /* timesteps per row: the per-row buffers */

/* One forward's shape and neuron constants. Every layer runs `timesteps` timesteps (the held
 * layer-1 current throughout); delay = 1 makes a spike reach the next layer one timestep after
 * it is sent (Loihi's hardware timing), so layer l + 1 at t reads layer l's spikes of t - 1
 * (none at t = 0: its bias alone). The rate counts the last layer's spikes of the last `cycles`
 * timesteps. timesteps = cycles and delay = 0: the reference's aligned cycles. */
typedef struct {
    int cycles;
    int timesteps;
    int delay;
    int zero_reset;
    float beta;
    float thr;
} lif_params;

typedef float v8 __attribute__((vector_size(32)));
typedef int32_t vi8 __attribute__((vector_size(32)));

static inline v8 load8(const float *p) { v8 v; memcpy(&v, p, sizeof v); return v; }
static inline void store8(float *p, v8 v) { memcpy(p, &v, sizeof v); }
static inline v8 splat(float x) { return (v8){x, x, x, x, x, x, x, x}; }

/* 1.0 where m - thr > 0 (the reference's strict comparison), else 0.0. */
static inline v8 spikes_of(v8 m, float thr)
{
    vi8 fired = (m - splat(thr)) > splat(0.0f);
    return (v8)(fired & (vi8)splat(1.0f));
}

/* The 64 spikes of a layer (eight vectors of 0.0 / 1.0) as a bit mask, bit j = neuron j. */
static inline uint64_t mask_of(const v8 *spikes)
{
    uint64_t mask = 0;
    for (int v = 0; v < VECS; v++) {
#ifdef __AVX__
        /* the sign bit of 1.0 is clear, so compare first: movmsk reads sign bits */
        vi8 on = (vi8)spikes[v] != (vi8)splat(0.0f);
        unsigned bits = (unsigned)__builtin_ia32_movmskps256((v8)on);
#else
        unsigned bits = 0;
        for (int l = 0; l < LANES; l++) bits |= (unsigned)(spikes[v][l] != 0.0f) << l;
#endif
        mask |= (uint64_t)bits << (LANES * v);
    }
    return mask;
}

/* The decay of a membrane after the spikes s of its cycle: beta, or with the reset to zero
 * beta (1 - s) (the membrane restarts from 0 after a spike, snnTorch Leaky's "zero"). */
static inline v8 kept_decay(float beta, int zero_reset, v8 s)
{
    return zero_reset ? splat(beta) * (splat(1.0f) - s) : splat(beta);
}

/* The mask of input spikes a layer reads at timestep t: the layer below's of t - delay. */
static inline uint64_t arriving(const uint64_t *masks, int t, int delay)
{
    return t >= delay ? masks[t - delay] : 0;
}

void lif_layer1(const lif_params *p, const float *i1, float *mems, uint64_t *masks);

#endif
