/* Exported wrappers of the runtime's static inline functions, so the tests can call them
 * through ctypes and compare them with snncompile/ir/fixedpoint.py. Not part of emitted code. */
#include "snn_fixedpoint.h"

int64_t shim_wrap(int64_t x, int bits) { return snn_wrap(x, bits); }
int64_t shim_saturate(int64_t x, int bits) { return snn_saturate(x, bits); }
int64_t shim_decay(int64_t v, int64_t d) { return snn_decay(v, d); }
int64_t shim_shift(int64_t x, int k) { return snn_shift(x, k); }
int64_t shim_round(double x) { return snn_round(x); }
int64_t shim_inject(float x, double scale, int bits, int mant_bits, int exp_bits) {
    return snn_inject(x, scale, bits, mant_bits, exp_bits);
}
int shim_lif_step(int64_t *v, int prev, int64_t current, int64_t d, int64_t thr, int reset,
                  int v_bits) {
    return snn_lif_step(v, prev, current, d, thr, reset, v_bits);
}
int64_t shim_decay32(int32_t v, int32_t d) { return snn_decay32(v, d); }
