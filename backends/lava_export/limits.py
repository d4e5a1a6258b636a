"""Lava's fixed-point neuron and synapse, as numbers: what the standard processes compute
(lava-nc 0.10, lava/proc/lif/models.py AbstractPyLifModelFixed + PyLifModelBitAcc,
lava/proc/dense/models.py AbstractPyDenseModelBitAcc, lava/utils/weightutils.py), and the
conditions under which they compute exactly what this project's integer ops compute.

Per timestep, in a LIF (bit-accurate model):
    u = wrap24(decay(u, du + 1) + (a_in << 6))      wrap24 maps onto (-2^23, 2^23], once
    v = clip(decay(v, dv) + u + (bias_mant << bias_exp), +-(2^23 - 1))
    s = v > (vth << 6);  v = 0 where s                (reset to zero, at once)
with decay(x, d) = sign(x) ((|x| (4096 - d)) >> 12), as snncompile.ir.fixedpoint.decay.
In a Dense: a_out[t] = shift(W s_in[t-1], weight_exp), weights clipped to 8 bits and, in sign
mode MIXED, their least significant bit dropped (truncate_weights): an odd weight w is stored
as 2w with weight_exp one lower, so nothing is dropped. A DelayDense (bit-accurate model
PyDelayDenseModelBitAcc) delivers the same current delays[i, j] timesteps later.
"""

from __future__ import annotations

ACT_SHIFT = 6  # a_in << 6 before it enters u (MSB alignment of the synaptic input)
VTH_SHIFT = 6  # the threshold compared with v is vth << 6
UV_BITS = 24  # u and v are 24 bits wide
DECAY_MAX = 4095  # du and dv are unsigned 12-bit registers
DU_OFFSET = 1  # Lava adds ds_offset = 1 to du (so du = 4095 decays u completely)
BIAS_MANT_BITS = 13  # signed bias mantissa, -4096 .. 4095
BIAS_EXP_BITS = 3  # bias exponent 0 .. 7
VTH_MAX = (1 << 17) - 1  # vth: unsigned 17 bits
A_OUT_BITS = 16  # the Dense's output a_out is declared 16 bits wide
A_IN_BITS = 16  # the LIF's a_in port: int16, precision 16 (AbstractPyLifModelFixed)
WEIGHT_MIN, WEIGHT_MAX = -128, 127  # 8-bit weights (stored doubled: -256 .. 254 in MIXED)
WEIGHT_EXP_MIN, WEIGHT_EXP_MAX = -8, 7  # Loihi's synaptic weight exponent range
DELAY_MAX = 63  # DelayDense: 6-bit synaptic delays (0: the next timestep, as Dense)

U_LIMIT = (1 << (UV_BITS - 1)) - 1  # |u| below this never wraps in Lava nor in the graph
V_LIMIT = (1 << (UV_BITS - 1)) - 1  # v saturates at +-V_LIMIT in both
A_OUT_LIMIT = (1 << (A_OUT_BITS - 1)) - 1
