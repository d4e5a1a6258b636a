"""IR operations: one frozen dataclass per op, its discrete update stated in the docstring.

A graph runs once per control step. Nodes upstream of a RateReadout run once per cycle, C times
(the observation is held); the readout and everything after it run once per step. Arrays are
numpy; scalars are plain Python values. Float and integer semantics are different op types, so
no consumer branches on a flag.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

RESET_MODES = ("subtract", "zero", "none")
RESET_TIMINGS = ("delayed", "immediate")


class _SizedByWeight:
    """Ops whose output size is the number of rows of their weight matrix."""

    @property
    def size(self) -> int:
        return int(self.weight.shape[0])


class _SizedByVector:
    """Ops whose output size is the length of their per-neuron parameter vector."""
    vector_field = ""

    @property
    def size(self) -> int:
        return int(getattr(self, self.vector_field).shape[0])


@dataclass(frozen=True, eq=False)
class Input:
    """x[t] = observation, the same at every cycle of a control step (held input)."""

    size: int


@dataclass(frozen=True, eq=False)
class Dense(_SizedByWeight):
    """y = W x + b, with W of shape (out, in) and b of shape (out,)."""

    weight: np.ndarray
    bias: np.ndarray


@dataclass(frozen=True, eq=False)
class ReLU:
    """y = max(x, 0)."""

    size: int


@dataclass(frozen=True, eq=False)
class LIF:
    """Leaky integrate-and-fire, per neuron, in execution order (snnTorch Leaky convention):

    r[t] = s[t-1]                        (reset_timing "delayed": the previous cycle's spike)
    v[t] = beta v[t-1] + I[t] - r[t] thr  (reset "subtract")
    v[t] = (1 - r[t]) beta v[t-1] + I[t]  (reset "zero")
    v[t] = beta v[t-1] + I[t]             (reset "none")
    s[t] = 1 if v[t] > thr else 0         (strict)
    reset_timing "immediate": r[t] = s[t], applied after s[t] is emitted
    (subtract: v[t] -= s[t] thr; zero: v[t] *= 1 - s[t]). v[-1] = 0 and s[-1] = 0 at the
    start of every control step.
    """

    size: int
    beta: float
    threshold: float
    reset: str = "subtract"
    reset_timing: str = "delayed"

    def __post_init__(self):
        if self.reset not in RESET_MODES:
            raise ValueError(f"LIF reset must be one of {RESET_MODES}, got {self.reset!r}")
        if self.reset_timing not in RESET_TIMINGS:
            raise ValueError(f"LIF reset_timing must be one of {RESET_TIMINGS}, "
                             f"got {self.reset_timing!r}")


@dataclass(frozen=True, eq=False)
class RateReadout:
    """y = (1 / C) sum over the C cycles of s[t]: the firing rate, once per control step."""

    size: int


@dataclass(frozen=True, eq=False)
class Output:
    """The graph's result: y = x (named by the node, e.g. "action" or "value")."""

    size: int


# ---- integer ops (semantics of every integer function: snncompile.fixedpoint) ----


@dataclass(frozen=True, eq=False)
class HostDense(_SizedByWeight):
    """y = b + sum_j W[:, j] x[j] in float32, summed in index order j = 0, 1, ... with no fused
    multiply-add: the float observation's layer-1 current as a host or MCU FPU computes it."""

    weight: np.ndarray
    bias: np.ndarray


@dataclass(frozen=True, eq=False)
class Quantize(_SizedByVector):
    """q = saturate(round_half_away(x * scale), bits), per element (scale is per neuron); with
    exp_bits > 0, q is then rounded to the nearest mant << exp (signed mant_bits mantissa,
    exp in [0, 2^exp_bits)), Loihi's bias encoding for the injected current."""

    scale: np.ndarray
    bits: int
    mant_bits: int = 0
    exp_bits: int = 0
    vector_field = "scale"


@dataclass(frozen=True, eq=False)
class IntDense(_SizedByWeight):
    """y = wrap(((W x) << shift) + b, current_bits) with integer W (out, in) and b (out,)."""

    weight: np.ndarray
    bias: np.ndarray
    shift: int
    current_bits: int


@dataclass(frozen=True, eq=False)
class IntLIF(_SizedByVector):
    """Integer LIF, delayed reset (r[t] = s[t-1]), per neuron, in execution order:

    v[t] = saturate(decay(v[t-1], d) + I[t] - r[t] thr, v_bits)      (reset "subtract")
    v[t] = saturate(decay((1 - r[t]) v[t-1], d) + I[t], v_bits)      (reset "zero")
    s[t] = 1 if v[t] > thr else 0                                     (strict)
    decay(v, d) = sign(v) ((|v| (4096 - d)) >> 12); thr is per neuron (per-channel scales)."""

    threshold: np.ndarray
    decay: int
    reset: str
    v_bits: int
    vector_field = "threshold"


@dataclass(frozen=True, eq=False)
class IntRateReadout:
    """n = sum over the C cycles of s[t]: integer spike counts, once per control step."""

    size: int


@dataclass(frozen=True, eq=False)
class Dequantize(_SizedByVector):
    """y = x * scale (float64, per element): integer accumulators back to real values."""

    scale: np.ndarray
    vector_field = "scale"


FLOAT_OPS = (Input, Dense, ReLU, LIF, RateReadout, Output)
INT_OPS = (HostDense, Quantize, IntDense, IntLIF, IntRateReadout, Dequantize)
OP_TYPES = {cls.__name__: cls for cls in FLOAT_OPS + INT_OPS}


def _brief(value):
    if isinstance(value, np.ndarray):
        lo, hi = value.min(), value.max()
        return _fmt(lo.item()) if lo == hi else f"[{_fmt(lo.item())}..{_fmt(hi.item())}]"
    return value


def array_fields(op) -> dict[str, np.ndarray]:
    """The op's numpy-array fields by name."""
    return {f.name: getattr(op, f.name) for f in fields(op)
            if isinstance(getattr(op, f.name), np.ndarray)}


def scalar_fields(op) -> dict:
    """The op's non-array fields by name (plain JSON values)."""
    return {f.name: getattr(op, f.name) for f in fields(op)
            if not isinstance(getattr(op, f.name), np.ndarray)}


def ops_equal(a, b) -> bool:
    """Same type, same scalars, bitwise-equal arrays (dtype included)."""
    if type(a) is not type(b) or scalar_fields(a) != scalar_fields(b):
        return False
    return all(x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)
               for x, y in zip(array_fields(a).values(), array_fields(b).values()))


def op_size(op) -> int:
    """Number of values the op produces."""
    return int(op.size)


def describe(op) -> str:
    """Short one-line description used by the text form and in error messages."""
    name = type(op).__name__
    extra = {k: v for k, v in scalar_fields(op).items() if k != "size"}
    if isinstance(op, (Dense, HostDense, IntDense)):
        head = [f"{op.weight.shape[1]}->{op.weight.shape[0]}"]
    else:
        head = [f"n={op_size(op)}"]
        extra.update({k: _brief(v) for k, v in array_fields(op).items()})
    return f"{name}({', '.join(head + [f'{k}={_fmt(v)}' for k, v in extra.items()])})"


def _fmt(value) -> str:
    return repr(value) if isinstance(value, float) else str(value)
