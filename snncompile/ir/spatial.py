"""The arithmetic of convolution and pooling (ops.Conv2d, ops.SumPool2d) on flat channel-major
vectors (batch, channels x rows x columns), in the dtype of the input: float32 or float64 for
float graphs, int64 (exact) for integers.

Both gather each output's window with numpy's sliding_window_view over the zero-padded input
and reduce it: a convolution as one tensor contraction per group (numpy's einsum: a BLAS-
dependent order in float, like the float Dense), a pool as a sum over the window.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


def windows(x: np.ndarray, in_shape: tuple, kernel: tuple, stride: tuple, padding: tuple,
            dilation: tuple = (1, 1)) -> np.ndarray:
    """(B, C, out_rows, out_cols, k_r, k_c) windows of the flat input x (B, C H W)."""
    images = x.reshape(x.shape[0], *in_shape)
    padded = np.pad(images, ((0, 0), (0, 0), (padding[0], padding[0]), (padding[1], padding[1])))
    span = tuple(dilation[k] * (kernel[k] - 1) + 1 for k in range(2))
    views = sliding_window_view(padded, span, axis=(2, 3))
    return views[:, :, ::stride[0], ::stride[1], ::dilation[0], ::dilation[1]]


EXACT_IN_FLOAT64 = 2 ** 53  # integers below this are exact in float64, sums of them too


def correlate(x: np.ndarray, op) -> np.ndarray:
    """The sum of ops.Conv2d's equation without its bias, (B, C_out, H_out, W_out), in x's
    dtype (int64: exact, the integer IntConv2d's sum). Integer sums whose every partial sum
    is bounded below 2^53 (max |x| x the largest kernel's sum of |w|) are computed in float64
    (BLAS) and are exact all the same; larger ones in int64."""
    if x.dtype == np.int64 and _bounded(x, op.weight):
        return correlate(x.astype(np.float64), op).astype(np.int64)
    weight = op.weight.astype(x.dtype, copy=False)
    taps = windows(x, op.in_shape, op.weight.shape[2:], op.stride, op.padding, op.dilation)
    per_in, per_out = op.in_shape[0] // op.groups, op.weight.shape[0] // op.groups
    groups = [np.einsum("bcijuv,ocuv->boij", taps[:, g * per_in:(g + 1) * per_in],
                        weight[g * per_out:(g + 1) * per_out], optimize=True)
              for g in range(op.groups)]
    return np.concatenate(groups, axis=1)


def _bounded(x: np.ndarray, weight: np.ndarray) -> bool:
    largest = max(-int(x.min(initial=0)), int(x.max(initial=0)))  # |INT64_MIN| in Python ints
    per_output = np.abs(weight.astype(np.float64)).reshape(weight.shape[0], -1).sum(axis=1)
    return largest * float(per_output.max(initial=0)) < EXACT_IN_FLOAT64


def conv2d(x: np.ndarray, op) -> np.ndarray:
    """y = op's cross-correlation of x (ops.Conv2d's equation), flat (B, C_out H_out W_out)."""
    y = correlate(x, op) + op.bias.astype(x.dtype)[None, :, None, None]
    return y.reshape(x.shape[0], -1)


def pool2d(x: np.ndarray, op) -> np.ndarray:
    """y = the window sums of x per channel (ops.SumPool2d), or their means (average)."""
    y = windows(x, op.in_shape, op.kernel_size, op.stride, op.padding).sum(axis=(4, 5))
    if op.average:
        y = y / x.dtype.type(op.kernel_size[0] * op.kernel_size[1])
    return y.reshape(x.shape[0], -1)


def synaptic_events(spikes: np.ndarray, op) -> int:
    """Synaptic events of a convolution fed by spikes: every input spike (a count of k: k
    spikes, as a Dense counts them) reaches each output (position and channel of its group)
    whose window holds it."""
    taps = windows(spikes, op.in_shape, op.weight.shape[2:], op.stride, op.padding,
                   op.dilation)
    per_out = op.weight.shape[0] // op.groups
    return int(taps.sum()) * per_out
