"""Neuron kinds: each kind of neuron written once, in one table (KINDS).

An entry (NeuronKind) states in one place what every consumer needs of a kind:
- its float op and its integer op (frozen dataclasses below, update equations in their
  docstrings) and the widths of their state variables;
- its float step (numpy: what the reference backends run) and its integer step (one call into
  snncompile.ir.fixedpoint, where integer semantics live), both on a slice of the neurons so
  the Loihi model runs them core by core;
- its quantizer rule: the float op and its integer thresholds -> the integer op and the
  quantization report's figures;
- its C steps: the per-neuron call of the emitted C, integer and float, the extra state arrays
  they keep, and the C definition of the function where the runtime header has none;
- its vectorized row in the Loihi chip kernel (backends/loihi/csrc), or none: the kernel then
  runs its integer C template, generated into the kernel's chip_kinds.h;
- its NIR primitive (export and import) and the snnTorch modules that lower to it.
Consumers (numpy_ref, the Loihi model and kernel, quantize, the C emitter, nir_io) find a kind
with kind_of(op) and read these fields; none tests neuron op types or state names. A kind
enters the table through register(kind), which checks the contract below and each C step
compiled alone (snncompile.ir.kind_contract) and refuses a breach with KindError.

What every kind's ops have, which consumers read directly: the membrane in state "v" and the
spikes in "s" (the traces); a float op's `threshold`, `reset` (RESET_MODES), `reset_timing`
and `compare` (">" or ">=", fields or class attributes); an integer op's per-neuron
`threshold` array, `reset` ("subtract" or "zero") and `v_bits`. The steps' contract:
float_step(op, state, current) replaces state["v"] (and the kind's other state) and returns
the spikes; int_step(op, state,
current, neurons) writes the slice `neurons` of the kind's states in place and returns (spikes
of that slice, saturated membranes, wrapped currents); the caller stores state["s"].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from snncompile.ir import fixedpoint as fx
from snncompile.ir.op_base import (
    COMPARES,
    RESET_MODES,
    RESET_TIMINGS,
    Traits,
    _check_choice,
    _check_decay,
    _check_int_neuron,
    _check_leak,
    _check_positive_int,
    _check_size,
    _check_threshold,
    _check_unit_interval,
    _fail,
    _Sized,
    _Vector,
    leak_of,
)


@dataclass(frozen=True, eq=False)
class LIF(_Sized):
    """Leaky integrate-and-fire, per neuron, in execution order (snnTorch Leaky convention):

    I[t] = sum of the node's inputs, in input order (e.g. feed-forward + delayed recurrent:
           the recurrent LIF is this op with a second input Dense fed over a delay edge)
    r[t] = s[t-1]                        (reset_timing "delayed": the previous cycle's spike)
    v[t] = beta v[t-1] + I[t] - r[t] thr  (reset "subtract")
    v[t] = (1 - r[t]) beta v[t-1] + I[t]  (reset "zero")
    v[t] = beta v[t-1] + I[t]             (reset "none")
    s[t] = 1 if v[t] > thr else 0         (compare ">", strict; ">=": v[t] >= thr)
    reset_timing "immediate": r[t] = s[t], applied after s[t] is emitted
    (subtract: v[t] -= s[t] thr; zero: v[t] *= 1 - s[t]). v[-1] = 0 and s[-1] = 0 at the
    start of every control step.
    """

    size: int
    beta: float
    threshold: float
    reset: str = "subtract"
    reset_timing: str = "delayed"
    compare: str = ">"
    traits = Traits(timing="cycle", emits="spikes", inputs="many", state=("v", "s"),
                    neurons=True)

    def __post_init__(self):
        _check_size(self)
        _check_choice(self, "reset", RESET_MODES)
        _check_choice(self, "reset_timing", RESET_TIMINGS)
        _check_choice(self, "compare", COMPARES)
        _check_leak(self, "beta")
        _check_threshold(self)


@dataclass(frozen=True, eq=False)
class CubaLIF(_Sized):
    """Current-based LIF (Loihi's neuron, NIR CubaLIF, snnTorch Synaptic), delayed reset:

    I[t] = sum of the node's inputs, in input order
    r[t] = s[t-1]
    i[t] = alpha i[t-1] + I[t]             (synaptic current)
    v[t] = beta v[t-1] + i[t] - r[t] thr   (reset "subtract")
    v[t] = (1 - r[t]) beta v[t-1] + i[t]   (reset "zero": the membrane restarts from 0, as
                                            NIR's v <- v_reset = 0 and Loihi do)
    v[t] = beta v[t-1] + i[t]              (reset "none")
    s[t] = 1 if v[t] > thr else 0          (compare ">", strict; ">=": v[t] >= thr)
    i[-1] = v[-1] = s[-1] = 0 at the start of every control step.
    """

    size: int
    alpha: float
    beta: float
    threshold: float
    reset: str = "subtract"
    compare: str = ">"
    reset_timing = "delayed"  # not a field: the only timing (every float neuron op states it)
    traits = Traits(timing="cycle", emits="spikes", inputs="many", state=("i", "v", "s"),
                    neurons=True)

    def __post_init__(self):
        _check_size(self)
        _check_choice(self, "reset", RESET_MODES)
        _check_choice(self, "compare", COMPARES)
        _check_leak(self, "alpha")
        _check_leak(self, "beta")
        _check_threshold(self)


# an integer neuron with one membrane (IntLIF, IntFloorLIF, IntMultiSpikeLIF)
_INT_MEMBRANE_TRAITS = Traits(timing="cycle", emits="spikes", inputs="many", state=("v", "s"),
                              integer=True, neurons=True)


@dataclass(frozen=True, eq=False)
class _IntMembrane(_Vector):
    """The fields and checks an integer LIF-like op shares (IntLIF, IntFloorLIF)."""

    threshold: np.ndarray
    decay: int
    reset: str
    v_bits: int
    vector_field = "threshold"
    traits = _INT_MEMBRANE_TRAITS

    def __post_init__(self):
        _check_int_neuron(self)
        _check_decay(self, "decay")


@dataclass(frozen=True, eq=False)
class IntLIF(_IntMembrane):
    """Integer LIF, delayed reset (r[t] = s[t-1]), per neuron, in execution order:

    I[t] = sum of the node's inputs (int64: each input is at most 32 bits wide)
    v[t] = saturate(decay(v[t-1], d) + I[t] - r[t] thr, v_bits)      (reset "subtract")
    v[t] = saturate(decay((1 - r[t]) v[t-1], d) + I[t], v_bits)      (reset "zero")
    s[t] = 1 if v[t] > thr else 0                                     (strict)
    decay(v, d) = sign(v) ((|v| (4096 - d)) >> 12); thr is per neuron (per-channel scales)."""


@dataclass(frozen=True, eq=False)
class IntCubaLIF(_Vector):
    """Integer current-based LIF (Loihi's CUBA compartment), delayed reset r[t] = s[t-1]:

    I[t] = sum of the node's inputs (int64)
    u[t] = wrap(decay(u[t-1], du) + I[t], current_bits)              (u wraps, as on Loihi)
    v[t] = saturate(decay(v[t-1], dv) + u[t] - r[t] thr, v_bits)     (reset "subtract")
    v[t] = saturate(decay((1 - r[t]) v[t-1], dv) + u[t], v_bits)     (reset "zero")
    s[t] = 1 if v[t] > thr else 0                                     (strict)
    decay as in IntLIF; thr per neuron."""

    threshold: np.ndarray
    decay_current: int
    decay: int
    reset: str
    current_bits: int
    v_bits: int
    vector_field = "threshold"
    traits = Traits(timing="cycle", emits="spikes", inputs="many", state=("u", "v", "s"),
                    integer=True, neurons=True)

    def __post_init__(self):
        _check_int_neuron(self)
        _check_decay(self, "decay")
        _check_decay(self, "decay_current")
        _check_positive_int(self, "current_bits")


@dataclass(frozen=True, eq=False)
class FloorLIF(_Sized):
    """LIF with its membrane floored at zero (delayed reset), the worked example of adding a
    neuron kind (used by the tests; no lowering or NIR primitive):

    v[t] = max(0, beta v[t-1] + I[t] - r[t] thr)        (reset "subtract"; r[t] = s[t-1])
    v[t] = max(0, (1 - r[t]) beta v[t-1] + I[t])         (reset "zero")
    v[t] = max(0, beta v[t-1] + I[t])                    (reset "none")
    s[t] = 1 if v[t] > thr else 0;  v[-1] = s[-1] = 0 at the start of every control step.
    """

    size: int
    beta: float
    threshold: float
    reset: str = "subtract"
    reset_timing = "delayed"  # not a field: the only timing (every float neuron op states it)
    compare = ">"  # not a field: strict, as the integer form
    traits = Traits(timing="cycle", emits="spikes", inputs="many", state=("v", "s"),
                    neurons=True)

    def __post_init__(self):
        _check_size(self)
        _check_choice(self, "reset", RESET_MODES)
        _check_unit_interval(self, "beta")
        _check_threshold(self)


@dataclass(frozen=True, eq=False)
class IntFloorLIF(_IntMembrane):
    """Integer FloorLIF, IntLIF's fields: v[t] = max(0, IntLIF's v[t]) (saturated to v_bits
    first), s[t] = v[t] > thr; per neuron, delayed reset (fixedpoint.floor_lif_step)."""


MAX_FLOAT_COUNT = 1 << 24  # a float multi-spike count's bound: float32's exact integers


@dataclass(frozen=True, eq=False)
class MultiSpikeLIF(_Sized):
    """LIF that fires as many spikes in a step as its membrane holds thresholds (sinabs' IAF
    and LIF with their default spike_fn MultiSpike, sinabs/activation/spike_generation.py),
    reset by subtraction in the same step (sinabs' MembraneSubtract), its membrane held at or
    above v_min (sinabs' min_v_mem; None: no floor):

    v'[t] = beta v[t-1] + I[t]
    s[t]  = min(trunc(v'[t] / thr), 2^24) if v'[t] > 0 else 0   (a count: 0, 1, 2, ...; 2^24,
                                                           float32's exact integers, bounds it)
    v[t]  = max(v'[t] - s[t] thr - v_min, 0) + v_min      (sinabs' order of operations;
                                                           max(v, v_min) up to rounding)
    v[-1] = 0 at the start of every control step. Its spikes are counts (the kind's
    spike_counts): consumers that carry one-bit spikes refuse it.
    """

    size: int
    beta: float
    threshold: float
    v_min: float | None = None
    reset = "subtract"  # not fields: sinabs' MembraneSubtract, in the spiking step itself
    reset_timing = "immediate"
    compare = ">="  # trunc(v / thr) >= 1 exactly when v >= thr
    traits = Traits(timing="cycle", emits="spikes", inputs="many", state=("v", "s"),
                    neurons=True)

    def __post_init__(self):
        _check_size(self)
        _check_leak(self, "beta")
        _check_threshold(self)
        if isinstance(self.v_min, (np.floating, np.integer)):
            object.__setattr__(self, "v_min", float(self.v_min))
        if self.v_min is not None and not (isinstance(self.v_min, (int, float)) and
                                           -math.inf < self.v_min < self.threshold):
            _fail(self, f"v_min {self.v_min!r} must be None or a finite value below the "
                        "threshold")


@dataclass(frozen=True, eq=False)
class IntMultiSpikeLIF(_Vector):
    """Integer MultiSpikeLIF (fixedpoint.multispike_step), per neuron:

    v'[t] = saturate(decay(v[t-1], d) + I[t], v_bits)
    s[t]  = v'[t] // thr if v'[t] > 0 else 0                     (a count)
    v[t]  = max(v'[t] - s[t] thr, v_min)
    thr and v_min per neuron (v_min = -2^(v_bits - 1): no floor); decay as in IntLIF."""

    threshold: np.ndarray
    v_min: np.ndarray
    decay: int
    v_bits: int
    reset = "subtract"
    vector_field = "threshold"
    traits = _INT_MEMBRANE_TRAITS

    def __post_init__(self):
        _check_int_neuron(self)
        _check_decay(self, "decay")
        if not (isinstance(self.v_min, np.ndarray) and self.v_min.shape == self.threshold.shape
                and np.all(self.v_min < self.threshold)
                and np.all(self.v_min >= -(1 << (self.v_bits - 1)))):
            _fail(self, f"v_min must be one integer per neuron, below its threshold and at "
                        f"least -2^{self.v_bits - 1} (the membrane's width)")


# ---- the table's record ----


@dataclass(frozen=True)
class CStep:
    """One neuron's update in the emitted C. `call` is a C expression whose value is the spike
    (0 or 1), formatted with the node's C name {n}, the op's scalar fields (floats as float32
    literals) and the emitter's encodings {reset} and {reset_timing}. It reads `current` and
    the arrays mem_{n}, spk_{n}, thr_{n} (integer graphs), and `<name>_{n}` for each extra
    state array in `state`. `definition`: C the call needs, written once into the unit ("" when
    the runtime header snn_fixedpoint.h defines it). `layer_kernel`: a whole-layer runtime
    kernel the emitter may use instead when the layer fits it ("" for none)."""

    call: str
    state: tuple = ()
    definition: str = ""
    layer_kernel: str = ""


@dataclass(frozen=True)
class NeuronKind:
    """Everything about one kind of neuron (see the module docstring)."""

    name: str
    float_op: type
    int_op: type
    float_step: Callable  # (op, state, current) -> spikes; updates state's v (and the kind's)
    int_step: Callable  # (op, state, current, neurons) -> (spikes, saturated, wrapped)
    state_widths: Callable  # op -> {state variable: bits, None for float}
    quantize: Callable  # (float op, int thresholds, reset, profile) -> (int op, figures)
    input_gain: Callable  # (float op, cycles) -> the gain of its state on a constant input
    c_int: CStep
    c_float: CStep
    # its vectorized row in the chip kernel, int op -> (code, decay_v, decay_u, v_bits, u_bits);
    # None: the kernel runs the kind's integer C template (backends/loihi/sim_native.py)
    chip_kernel: Callable | None = None
    nir_export: Callable | None = None  # (float op, metadata, nir, tau, dt) -> a NIR node
    nir_import: tuple = ()  # ((NIR class name, (importer, name, node) -> float op), ...)
    # the snnTorch modules lower/torch_seq.py lowers to it: a declaration for the reader, which
    # tests/test_neuron_kinds.py checks against torch_seq's own dispatch table
    lowerings: tuple = ()
    # int op -> (du, dv) of Lava's LIF process (lava.proc.lif: u decays by du + 1 of 4096, v by
    # dv) that runs the kind in backends/lava_export; None: the Lava export refuses the kind
    lava: Callable | None = None
    # int op -> the model attributes of SANA-FE's leaky_integrate_fire soma that runs the kind
    # in backends/loihi/sanafe_bridge.py; None: the bridge refuses the kind
    sanafe: Callable | None = None
    # its spikes are counts (0, 1, 2, ...), not one bit: the spike lists of the emitted C and
    # the chip's spike messages carry one bit, so those consumers refuse the kind
    spike_counts: bool = False
    # the reset its integer op computes exactly ("immediate": in the spiking cycle itself)
    int_reset_timing: str = "delayed"
    # the comparison its integer op computes (a float op firing at v >= thr is given
    # thr - 1 where this is ">")
    int_compare: str = ">"


# ---- LIF ----


def sum_float_inputs(xs):
    """I = sum of a neuron node's inputs in input order (the float ops' I[t])."""
    total = xs[0]
    for x in xs[1:]:
        total = total + x
    return total


_DELAYED_RESET = {
    "subtract": lambda beta, v, x, r, thr: beta * v + x - r * thr,
    "zero": lambda beta, v, x, r, thr: (1 - r) * (beta * v) + x,
    "none": lambda beta, v, x, r, thr: beta * v + x,
}
_IMMEDIATE_RESET = {
    "subtract": lambda v, s, thr: v - s * thr,
    "zero": lambda v, s, thr: v * (1 - s),
    "none": lambda v, s, thr: v,
}


def _fires(op, v, thr) -> np.ndarray:
    """The spikes of membranes v: v > thr, or v >= thr where the op's compare is ">="."""
    return ((v >= thr) if op.compare == ">=" else (v > thr)).astype(v.dtype)


def _lif_float(op: LIF, state: dict, x) -> np.ndarray:
    v, prev = state["v"], state["s"]
    dtype = v.dtype.type
    beta, thr = leak_of(op.beta, dtype), dtype(op.threshold)
    if op.reset_timing == "delayed":
        v = _DELAYED_RESET[op.reset](beta, v, x, prev, thr)
    else:
        v = beta * v + x
    s = _fires(op, v, thr)
    if op.reset_timing == "immediate":
        v = _IMMEDIATE_RESET[op.reset](v, s, thr)
    state["v"] = v
    return s


def _lif_int(op: IntLIF, state: dict, current, neurons=slice(None)):
    v, s, saturated = fx.lif_step(state["v"][:, neurons], state["s"][:, neurons],
                                  current[:, neurons], op.decay, op.threshold[neurons], op.reset,
                                  op.v_bits)
    state["v"][:, neurons] = v
    return s, saturated, 0


def _membrane_figures(op, reset: str) -> dict:
    d = fx.decay_constant(op.beta)
    return dict(decay=d, beta=op.beta, beta_effective=fx.effective_beta(d),
                beta_error=abs(fx.effective_beta(d) - op.beta), reset=reset)


def _lif_quantize(op: LIF, threshold: np.ndarray, reset: str, profile):
    figures = _membrane_figures(op, reset)
    return IntLIF(threshold, figures["decay"], reset, profile.v_bits), figures


def _widths(op) -> dict:
    """Spikes 1 bit; an integer op's u and v their declared widths; float state None."""
    if not op.traits.integer:
        return {name: (1 if name == "s" else None) for name in op.traits.state}
    declared = {"s": 1, "u": getattr(op, "current_bits", None), "v": op.v_bits}
    return {name: declared[name] for name in op.traits.state}


def _membrane_nir(op, tau, dt) -> dict:
    """NIR's membrane fields in snnTorch's convention: r = tau_mem / dt, no leak or reset
    potential."""
    n = op.size
    return dict(r=_per_neuron(n, tau(op.beta) / dt), v_leak=np.zeros(n),
                v_threshold=np.full(n, op.threshold), v_reset=np.zeros(n))


def _per_neuron(n: int, values) -> np.ndarray:
    """A NIR field: one value per neuron from a scalar or an array."""
    return np.broadcast_to(np.asarray(values, dtype=np.float64), (n,)).copy()


def _lif_to_nir(op: LIF, meta: dict, nir, tau, dt):
    n = op.size
    if np.all(np.asarray(op.beta) >= 1.0):
        return nir.IF(r=np.ones(n), v_threshold=np.full(n, op.threshold), **meta)
    return nir.LIF(tau=_per_neuron(n, tau(op.beta)), **_membrane_nir(op, tau, dt), **meta)


def _lif_from_nir(importer, name: str, node) -> LIF:
    if importer.convention.multi_spike:  # sinabs: the multi-spike kind below
        return multispike_from_nir(importer, name, node)
    size = int(np.size(node.v_threshold))
    if importer.convention.stream:  # NIR's ODE, discretized (snncompile.ir.nir_conventions)
        beta = importer.membrane(name, node)
        return LIF(size, beta, importer.threshold(name, node),
                   *importer.stream_reset(name, node, "immediate"), importer.convention.compare)
    threshold = importer.uniform(name, "v_threshold", node.v_threshold)
    importer.convention_check(name, node, "tau" if hasattr(node, "tau") else None)
    beta = 1.0
    if hasattr(node, "tau"):  # snnTorch convention: tau = dt / (1 - beta), r = 1/(1 - beta)
        beta = 1.0 - importer.dt / importer.uniform(name, "tau", node.tau)
    importer.assumed.add(f"reset={importer.reset!r}, reset_timing={importer.reset_timing!r}")
    return LIF(size, beta, threshold, importer.reset, importer.reset_timing)


LIF_KIND = NeuronKind(
    name="lif", float_op=LIF, int_op=IntLIF, float_step=_lif_float, int_step=_lif_int,
    state_widths=_widths, quantize=_lif_quantize, input_gain=lambda op, cycles: 1.0,
    c_int=CStep("snn_lif_step32(&mem_{n}[i], spk_{n}[i], current, {decay}, thr_{n}[i], "
                "{reset}, {v_bits})", layer_kernel="lif32"),
    c_float=CStep("snn_lif_float(&mem_{n}[i], spk_{n}[i], current, {beta}, {threshold}, "
                  "{reset}, {reset_timing}, {inclusive})"),
    chip_kernel=lambda op: (0, op.decay, 0, op.v_bits, 1),
    nir_export=_lif_to_nir, nir_import=(("LIF", _lif_from_nir), ("IF", _lif_from_nir)),
    lowerings=("snntorch.Leaky", "snntorch.RLeaky"),
    lava=lambda op: (4095, op.decay),  # 4095 + 1: u keeps no charge, it is the timestep's input
    sanafe=lambda op: {"leak_decay": fx.effective_beta(op.decay),
                       "reset_mode": {"subtract": "soft", "zero": "hard"}[op.reset]})


# ---- current-based LIF ----


def _cuba_float(op: CubaLIF, state: dict, x) -> np.ndarray:
    dtype = state["v"].dtype.type
    beta, thr = leak_of(op.beta, dtype), dtype(op.threshold)
    i = leak_of(op.alpha, dtype) * state["i"] + x
    v = _DELAYED_RESET[op.reset](beta, state["v"], i, state["s"], thr)
    state["i"], state["v"] = i, v
    return _fires(op, v, thr)


def _cuba_int(op: IntCubaLIF, state: dict, current, neurons=slice(None)):
    u, v, s, saturated, wrapped = fx.cuba_lif_step(
        state["u"][:, neurons], state["v"][:, neurons], state["s"][:, neurons],
        current[:, neurons], op.decay_current, op.decay, op.threshold[neurons], op.reset,
        op.current_bits, op.v_bits)
    state["u"][:, neurons], state["v"][:, neurons] = u, v
    return s, saturated, wrapped


def _cuba_quantize(op: CubaLIF, threshold: np.ndarray, reset: str, profile):
    figures = _membrane_figures(op, reset)
    du = fx.decay_constant(op.alpha)  # the synaptic current decays too
    figures.update(decay_current=du, alpha=op.alpha, alpha_effective=fx.effective_beta(du))
    return IntCubaLIF(threshold, du, figures["decay"], reset, profile.current_bits,
                      profile.v_bits), figures


def _cuba_to_nir(op: CubaLIF, meta: dict, nir, tau, dt):
    n = op.size
    return nir.CubaLIF(tau_syn=_per_neuron(n, tau(op.alpha)),
                       tau_mem=_per_neuron(n, tau(op.beta)), **_membrane_nir(op, tau, dt),
                       w_in=_per_neuron(n, tau(op.alpha) / dt), **meta)


def _cuba_from_nir(importer, name: str, node) -> CubaLIF:
    size = int(np.size(node.v_threshold))
    if importer.convention.stream:  # NIR's ODEs, discretized (snncompile.ir.nir_conventions)
        alpha, beta = importer.synaptic_membrane(name, node)
        threshold = importer.threshold(name, node)
        reset, _ = importer.stream_reset(name, node, "delayed")
        return CubaLIF(size, alpha, beta, threshold, reset, importer.convention.compare)
    threshold = importer.uniform(name, "v_threshold", node.v_threshold)
    if importer.reset_timing != "delayed":
        importer.refuse(name, "(CubaLIF): only the delayed reset is supported")
    if importer.reset == "zero":  # snnTorch 1.0, _neurons/synaptic.py: Synaptic._base_zero
        importer.refuse(name, "(CubaLIF): snnTorch's Synaptic reset to zero also drops the "
                              "step's input (mem = (1 - r) (beta mem + syn)), which "
                              "snncompile's CubaLIF ((1 - r) beta v + i) does not compute")
    importer.convention_check(name, node, "tau_mem")
    tau_syn = importer.uniform(name, "tau_syn", node.tau_syn)
    w_in = importer.uniform(name, "w_in", node.w_in)
    if not np.isclose(w_in, tau_syn / importer.dt):
        importer.refuse(name, f"(CubaLIF): w_in {w_in} is not tau_syn / dt = "
                              f"{tau_syn / importer.dt} (snnTorch's convention)")
    alpha = 1.0 - importer.dt / tau_syn
    beta = 1.0 - importer.dt / importer.uniform(name, "tau_mem", node.tau_mem)
    importer.assumed.add(f"reset={importer.reset!r}, reset_timing='delayed'")
    return CubaLIF(size, alpha, beta, threshold, importer.reset)


CUBA_KIND = NeuronKind(
    name="cuba-lif", float_op=CubaLIF, int_op=IntCubaLIF, float_step=_cuba_float,
    int_step=_cuba_int, state_widths=_widths, quantize=_cuba_quantize,
    # sum of alpha^k over the cycles, in closed form (a stream's n cycles may be many)
    input_gain=lambda op, cycles: float(cycles) if op.alpha >= 1.0 else
    float((1.0 - op.alpha ** cycles) / (1.0 - op.alpha)),
    c_int=CStep("snn_cuba_lif_step32(&cur_{n}[i], &mem_{n}[i], spk_{n}[i], current, "
                "{decay_current}, {decay}, thr_{n}[i], {reset}, {current_bits}, {v_bits})",
                state=("cur",)),
    c_float=CStep("snn_cuba_lif_float(&cur_{n}[i], &mem_{n}[i], spk_{n}[i], current, {alpha}, "
                  "{beta}, {threshold}, {reset}, {inclusive})", state=("cur",)),
    chip_kernel=lambda op: (1, op.decay, op.decay_current, op.v_bits, op.current_bits),
    nir_export=_cuba_to_nir, nir_import=(("CubaLIF", _cuba_from_nir),),
    lowerings=("snntorch.Synaptic",),
    lava=lambda op: (op.decay_current - 1, op.decay))  # Lava decays u by du + 1


# ---- LIF with a floor at zero (the worked example of a new kind) ----


def _floor_float(op: FloorLIF, state: dict, x) -> np.ndarray:
    dtype = state["v"].dtype.type
    beta, thr = dtype(op.beta), dtype(op.threshold)
    v = _DELAYED_RESET[op.reset](beta, state["v"], x, state["s"], thr)
    state["v"] = v = np.where(v < 0, dtype(0), v)
    return (v > thr).astype(v.dtype)


def _floor_int(op: IntFloorLIF, state: dict, current, neurons=slice(None)):
    v, s, saturated = fx.floor_lif_step(state["v"][:, neurons], state["s"][:, neurons],
                                        current[:, neurons], op.decay, op.threshold[neurons],
                                        op.reset, op.v_bits)
    state["v"][:, neurons] = v
    return s, saturated, 0


def _floor_quantize(op: FloorLIF, threshold: np.ndarray, reset: str, profile):
    figures = _membrane_figures(op, reset)
    return IntFloorLIF(threshold, figures["decay"], reset, profile.v_bits), figures


FLOOR_KIND = NeuronKind(
    name="floor-lif", float_op=FloorLIF, int_op=IntFloorLIF, float_step=_floor_float,
    int_step=_floor_int, state_widths=_widths, quantize=_floor_quantize,
    input_gain=lambda op, cycles: 1.0,
    c_int=CStep("snn_floor_lif_step32(&mem_{n}[i], spk_{n}[i], current, {decay}, thr_{n}[i], "
                "{reset}, {v_bits})", definition="""\
/* fixedpoint.floor_lif_step for one neuron */
static inline int snn_floor_lif_step32(int32_t *v, int prev_spike, int64_t current, int32_t d,
                                       int32_t thr, int reset, int v_bits) {
    const int s = snn_lif_step32(v, prev_spike, current, d, thr, reset, v_bits);
    if (*v < 0) *v = 0;
    return s;
}

"""),
    c_float=CStep("snn_floor_lif_float(&mem_{n}[i], spk_{n}[i], current, {beta}, {threshold}, "
                  "{reset})", definition="""\
/* the float FloorLIF for one neuron: snn_lif_float's delayed reset, then the floor */
static inline int snn_floor_lif_float(float *v, int prev_spike, float x, float beta,
                                      float thr, int reset) {
    const int s = snn_lif_float(v, prev_spike, x, beta, thr, reset, 0, 0);
    if (*v < 0.0f) *v = 0.0f;
    return s;
}

"""))


# ---- multi-spike LIF (sinabs' MultiSpike) ----


def _multispike_float(op: MultiSpikeLIF, state: dict, x) -> np.ndarray:
    dtype = state["v"].dtype.type
    thr = dtype(op.threshold)
    v = leak_of(op.beta, dtype) * state["v"] + x
    with np.errstate(invalid="ignore"):  # an infinite membrane: the count saturates
        s = np.where(v > 0, np.minimum(np.trunc(v / thr), dtype(MAX_FLOAT_COUNT)), dtype(0))
    v = v - s * thr
    if op.v_min is not None:
        v_min = dtype(op.v_min)
        v = np.maximum(v - v_min, dtype(0)) + v_min
    state["v"] = v
    return s


def _multispike_int(op: IntMultiSpikeLIF, state: dict, current, neurons=slice(None)):
    v, s, saturated = fx.multispike_step(state["v"][:, neurons], current[:, neurons], op.decay,
                                         op.threshold[neurons], op.v_min[neurons], op.v_bits)
    state["v"][:, neurons] = v
    return s, saturated, 0


def _multispike_quantize(op: MultiSpikeLIF, threshold: np.ndarray, reset: str, profile):
    """v_min in each neuron's membrane units (its integer threshold per float threshold)."""
    figures = _membrane_figures(op, reset)
    lowest = -(1 << (profile.v_bits - 1))  # below the saturated membrane: no floor
    if op.v_min is None:
        v_min = np.full(threshold.shape, lowest, dtype=np.int64)
    else:
        v_min = np.maximum(fx.round_to_int(op.v_min / op.threshold *
                                           threshold.astype(np.float64)), lowest)
    figures.update(v_min=op.v_min)
    return IntMultiSpikeLIF(threshold, v_min, figures["decay"], profile.v_bits), figures


def _multispike_to_nir(op: MultiSpikeLIF, meta: dict, nir, tau, dt):
    """sinabs reads an IF as this op with v_min = -threshold and a LIF with no floor (its
    from_nir); the exact op (v_min included) is in the metadata."""
    n = op.size
    if np.all(np.asarray(op.beta) >= 1.0):
        return nir.IF(r=np.ones(n), v_threshold=np.full(n, op.threshold), **meta)
    return nir.LIF(tau=_per_neuron(n, tau(op.beta)), **_membrane_nir(op, tau, dt), **meta)


def multispike_from_nir(importer, name: str, node) -> MultiSpikeLIF:
    """sinabs' from_nir (sinabs/nir.py): an IF is IAFSqueeze (v += I, min_v_mem =
    -v_threshold), a LIF LIFSqueeze (v = exp(-1 / tau) v + I, no floor), both MultiSpike with
    MembraneSubtract; r, v_reset and (IF) nothing else of the file is read."""
    size = int(np.size(node.v_threshold))
    beta = importer.membrane(name, node)
    threshold = importer.threshold(name, node)
    floor = -threshold if type(node).__name__ == "IF" else None
    importer.assumed.add("sinabs' MultiSpike: floor(v / threshold) spikes a step, reset by "
                         "subtraction in the step; IF floored at -threshold (min_v_mem)")
    return MultiSpikeLIF(size, beta, threshold, floor)


MULTISPIKE_KIND = NeuronKind(
    name="multispike-lif", float_op=MultiSpikeLIF, int_op=IntMultiSpikeLIF,
    float_step=_multispike_float, int_step=_multispike_int, state_widths=_widths,
    quantize=_multispike_quantize, input_gain=lambda op, cycles: 1.0,
    c_int=CStep("snn_multispike_step32(&mem_{n}[i], current, {decay}, thr_{n}[i], "
                "v_min_{n}[i], {v_bits})", definition="""\
/* fixedpoint.multispike_step for one neuron: returns its spike count */
static inline int32_t snn_multispike_step32(int32_t *v, int64_t current, int32_t d,
                                            int32_t thr, int32_t v_min, int v_bits) {
    const int32_t raw = (int32_t)snn_saturate((int64_t)snn_decay32(*v, d) + current, v_bits);
    const int32_t spikes = raw > 0 ? raw / thr : 0;
    const int32_t left = raw - spikes * thr;
    *v = left > v_min ? left : v_min;
    return SNN_SPIKE_COUNT(spikes);
}

"""),
    c_float=CStep("snn_multispike_float(&mem_{n}[i], current, {beta}, {threshold}, "
                  "{v_min})", definition="""\
/* the float MultiSpikeLIF for one neuron (no floor: v_min = -INFINITY), its spike count */
static inline float snn_multispike_float(float *v, float x, float beta, float thr,
                                         float v_min) {
    const float raw = beta * *v + x;
    float spikes = raw > 0.0f ? truncf(raw / thr) : 0.0f;
    if (spikes > 16777216.0f) spikes = 16777216.0f; /* 2^24: float32's exact integers */
    const float left = raw - spikes * thr;
    if (isinf(v_min)) {
        *v = left;
    } else { /* np.maximum(., 0): a NaN stays NaN */
        const float above = left - v_min;
        *v = (above > 0.0f || above != above ? above : 0.0f) + v_min;
    }
    return spikes;
}

"""),
    nir_export=_multispike_to_nir, spike_counts=True, int_reset_timing="immediate",
    int_compare=">=")


class KindError(ValueError):
    """A neuron kind refused at registration: its name and the contract point it breaks."""


KINDS: dict[str, NeuronKind] = {}
_BY_OP: dict[type, NeuronKind] = {}


def register(kind: NeuronKind) -> NeuronKind:
    """Adds `kind` to KINDS once its contract holds (snncompile.ir.kind_contract: its ops'
    fields and states, its integer semantics, its C steps formatted and compiled alone);
    KindError with the reason otherwise, and for a name or an op already registered."""
    from snncompile.ir import kind_contract

    reason = kind_contract.violation(kind)
    if reason is None and kind.name in KINDS:
        reason = "a kind of that name is registered"
    taken = [op.__name__ for op in (kind.float_op, kind.int_op) if op in _BY_OP]
    if reason is None and taken:
        reason = f"{', '.join(taken)} already belong to kind {_BY_OP[kind.int_op].name!r}" \
            if kind.int_op in _BY_OP else f"{', '.join(taken)} already belong to a kind"
    if reason:
        raise KindError(f"neuron kind {kind.name!r}: {reason}")
    KINDS[kind.name] = kind
    _BY_OP[kind.float_op] = _BY_OP[kind.int_op] = kind
    return kind


for _kind in (LIF_KIND, CUBA_KIND, FLOOR_KIND, MULTISPIKE_KIND):
    register(_kind)
FLOAT_NEURON_OPS = tuple(kind.float_op for kind in KINDS.values())
INT_NEURON_OPS = tuple(kind.int_op for kind in KINDS.values())


def kind_of(op) -> NeuronKind:
    """The kind of a neuron op (float or integer); KeyError names the op type otherwise."""
    try:
        return _BY_OP[type(op)]
    except KeyError:
        raise KeyError(f"{type(op).__name__} is not a neuron op of any kind in "
                       f"snncompile.ir.neurons.KINDS ({', '.join(KINDS)})") from None
