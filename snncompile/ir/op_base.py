"""The machinery every op shares: Traits (what consumers read of an op type), OpError and the
field checks, and the size mixins. Op classes live in ops.py (graph plumbing, synapses, readouts,
int8) and neurons.py (one entry per neuron kind); consumers import them all from ops."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.ir.fixedpoint import DECAY_UNIT

RESET_MODES = ("subtract", "zero", "none")
RESET_TIMINGS = ("delayed", "immediate")
INT_RESET_MODES = ("subtract", "zero")
COMPARES = (">", ">=")  # a float neuron fires at v > thr (snnTorch, Loihi) or v >= thr


class OpError(SnnCompileError, ValueError):
    """An op built with an invalid field; the message names the op, the field and the value."""


@dataclass(frozen=True)
class Traits:
    """What every consumer needs to know about an op type.

    timing: "held"     the value is the same at every cycle of a step (the observation);
            "inherit"  stateless: runs with its inputs (once if they are held, every cycle if
                       they change per cycle, once per step after a readout);
            "cycle"    stateful: runs every cycle;
            "readout"  accumulates its input every cycle, its value exists once per step.
    state:  names of the state variables kept across cycles (reset at each control step).
    consumes / emits: "values" or "spikes"; "any" consumes either (a Dense counts synaptic
            events when fed by spikes, multiply-accumulates when fed by values).
    inputs: "none", "one", or "many" (neuron ops sum all their inputs: I = sum_k x_k in the
            order of the node's input list).
    integer: the op belongs to integer graphs (semantics in fixedpoint).
    neurons: the op is a layer of neurons (placed onto cores by the placement pass).
    role:   "input" / "output" for the graph's entry and exit nodes.
    """

    timing: str
    consumes: str = "values"
    emits: str = "values"
    inputs: str = "one"
    state: tuple = ()
    integer: bool = False
    neurons: bool = False
    role: str = ""  # "input" or "output": the graph's single entry and exit


    @property
    def stateful(self) -> bool:
        return bool(self.state)

    @property
    def readout(self) -> bool:
        return self.timing == "readout"


def _fail(op, message: str):
    raise OpError(f"{type(op).__name__}: {message}")


def _check_choice(op, name: str, choices) -> None:
    if getattr(op, name) not in choices:
        _fail(op, f"{name} must be one of {tuple(choices)}, got {getattr(op, name)!r}")


def _check_positive_int(op, name: str, upper: int = 64) -> None:
    value = getattr(op, name)
    if not isinstance(value, (int, np.integer)) or not 1 <= value <= upper:
        _fail(op, f"{name} must be an integer in [1, {upper}], got {value!r}")


def _check_unit_interval(op, name: str) -> None:
    value = getattr(op, name)
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value <= 1.0):
        _fail(op, f"{name} {value!r} outside [0, 1]")


def _check_leak(op, name: str) -> None:
    """A decay per layer (a float in [0, 1]) or per neuron (a float array of the op's size)."""
    value = getattr(op, name)
    if not isinstance(value, np.ndarray):
        return _check_unit_interval(op, name)
    if value.shape != (op.size,) or value.dtype.kind != "f":
        _fail(op, f"{name} per neuron must be a float array of shape ({op.size},), got "
                  f"{value.dtype} {value.shape}")
    if not np.all((value >= 0.0) & (value <= 1.0)):
        _fail(op, f"{name} values outside [0, 1] (e.g. {value[(value < 0) | (value > 1)][0]!r})")


def leak_of(value, dtype):
    """A decay field as the dtype computes with: one scalar, or one value per neuron."""
    return value.astype(dtype) if isinstance(value, np.ndarray) else dtype(value)


def per_neuron(op) -> list[str]:
    """The op's float fields that hold one value per neuron (e.g. a learned beta)."""
    return [f for f in ("alpha", "beta") if isinstance(getattr(op, f, None), np.ndarray)]


def _check_decay(op, name: str) -> None:
    value = getattr(op, name)
    if not isinstance(value, (int, np.integer)) or not 0 <= value <= DECAY_UNIT:
        _fail(op, f"{name} {value!r} outside the 12-bit range [0, {DECAY_UNIT}]")


def _check_matrix(op, rows_name: str = "bias") -> None:
    w, b = op.weight, getattr(op, rows_name)
    if not isinstance(w, np.ndarray) or w.ndim != 2:
        _fail(op, f"weight must be a 2-D array (out, in), got shape {np.shape(w)}")
    if not isinstance(b, np.ndarray) or b.shape != (w.shape[0],):
        _fail(op, f"{rows_name} shape {np.shape(b)} does not match {w.shape[0]} outputs")
    for name, values in (("weight", w), (rows_name, b)):
        if values.dtype.kind == "f" and not np.isfinite(values).all():
            _fail(op, f"{name} holds NaN or infinite values")


def _check_vector(op, name: str) -> None:
    v = getattr(op, name)
    if not isinstance(v, np.ndarray) or v.ndim != 1 or v.size == 0:
        _fail(op, f"{name} must be a non-empty 1-D array, got shape {np.shape(v)}")


def _check_size(op) -> None:
    if not isinstance(op.size, (int, np.integer)) or op.size < 1:
        _fail(op, f"size must be a positive integer, got {op.size!r}")


class _Matrix:
    """Ops computing W x + b: output size = rows of W, input size = columns."""

    @property
    def size(self) -> int:
        return int(self.weight.shape[0])

    @property
    def input_size(self) -> int:
        return int(self.weight.shape[1])


class _Vector:
    """Elementwise ops sized by a per-neuron parameter vector."""
    vector_field = ""

    @property
    def size(self) -> int:
        return int(getattr(self, self.vector_field).shape[0])

    @property
    def input_size(self) -> int:
        return self.size


class _Sized:
    """Elementwise ops with an explicit size."""

    @property
    def input_size(self) -> int:
        return int(self.size)


def _check_threshold(op) -> None:
    if not (isinstance(op.threshold, (int, float)) and math.isfinite(op.threshold)
            and op.threshold > 0):
        _fail(op, f"threshold {op.threshold!r} must be positive and finite")


def _check_int_neuron(op) -> None:
    _check_vector(op, "threshold")
    _check_choice(op, "reset", INT_RESET_MODES)
    _check_positive_int(op, "v_bits")
    if (np.asarray(op.threshold) <= 0).any():
        _fail(op, "thresholds must be positive integers")


def _brief(value):
    if isinstance(value, np.ndarray):
        lo, hi = value.min(), value.max()
        return _fmt(lo.item()) if lo == hi else f"[{_fmt(lo.item())}..{_fmt(hi.item())}]"
    return value


def _fmt(value) -> str:
    return repr(value) if isinstance(value, float) else str(value)
