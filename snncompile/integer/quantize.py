"""quantize(graph, profile, calibration) -> a new integer graph (the float graph is untouched).

A walk over the float graph in node order with one builder per float op type; what a Dense
becomes follows from its input's traits (held values: the layer-1 current; spikes: synapses
into a neuron layer; a readout: the output head). Per layer:
- layer 1: the float observation's current W1 x + b1 stays float (HostDense: computed on the host
  or embedded core for Loihi, on the FPU for the MCU), then is quantized to the profile's
  injected-current encoding (Loihi: bias mantissa << exponent) with a power-of-two scale chosen
  from the current range seen in calibration flight;
- hidden layers: int8 weights with a per-layer power-of-two scale (Loihi) or per-output-channel
  scales (MCU); the membrane, bias and threshold of the layer live in the same integer units
  (weight units << the profile's input shift); beta -> 12-bit decay;
- further inputs of a neuron layer (e.g. a delayed recurrent Dense) land in the same membrane
  units: their weights get the power-of-two shift that fits them;
- CubaLIF: alpha -> the current's 12-bit decay; the synaptic current wraps like Loihi's u;
- readout: spike counts times integer output weights, accumulated in integers, scaled to
  floats once at the end (Dequantize).
Semantics the target cannot express fail with a message, or are approximated when allowed
(`allow_approx={"reset": "zero"}`) and listed in the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.integer.targets import TargetProfile, in_words
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.ir.lint import verify
from snncompile.ir.neurons import KINDS, kind_of
from snncompile.ir.op_base import per_neuron
from snncompile.ir.schedule import schedule


class QuantizationError(SnnCompileError):
    """A graph that cannot be expressed on the target; the message names node and limit."""


@dataclass
class LayerReport:
    """Static quantization figures of one node."""

    node: str
    kind: str
    figures: dict = field(default_factory=dict)


def _fail(name: str, message: str):
    raise QuantizationError(f"node {name!r}: {message}")


def _weight_scale(name: str, weight: np.ndarray, profile: TargetProfile) -> np.ndarray:
    """Per-output-row scale s with round(W * s) in the weight range (power of two per layer)."""
    peak = np.abs(weight).max(axis=1) if profile.per_channel_weights else \
        np.full(weight.shape[0], np.abs(weight).max())
    if not np.all(peak > 0):
        _fail(name, "a layer (or output channel) whose weights are all zero has no scale; "
                    "remove it or give it weights")
    # A power-of-two scale is folded into the layer's bias and threshold; whether those fit
    # their encodings is checked where they are built (_threshold, _bias) and by the DRC.
    return fx.weight_scale(weight, profile.weight_bits, profile.per_channel_weights)


def _int_weights(name: str, weight: np.ndarray, scale: np.ndarray, profile) -> tuple:
    limit = (1 << (profile.weight_bits - 1)) - 1
    raw = fx.round_to_int(weight * scale[:, None])
    clipped = int(np.count_nonzero(np.abs(raw) > limit))
    return np.clip(raw, -limit, limit).astype(np.int8 if profile.weight_bits <= 8 else np.int32), \
        clipped


def _injected_limit(profile: TargetProfile, stream: bool = False) -> tuple[int, int]:
    """(largest injected-current magnitude, saturation bits) of the layer-1 current encoding."""
    step = _stream_step(profile, stream)
    if step:
        return ((1 << (profile.stream_input_bits - 1)) - 1) << step, profile.stream_input_bits
    if profile.bias_exp_bits:
        top_exp = (1 << profile.bias_exp_bits) - 1
        limit = ((1 << (profile.bias_mant_bits - 1)) - 1) << top_exp
        return limit, profile.bias_mant_bits + top_exp
    return (1 << (profile.current_bits - 1)) - 1, profile.current_bits


def _stream_step(profile: TargetProfile, stream: bool) -> int:
    """A Loihi's held input is a bias, written once per control step; a stream's input changes
    every timestep and arrives as synaptic input, which the neuron takes << input_shift: the
    injected current is then a multiple of 2^input_shift (0: no step)."""
    return profile.input_shift if stream and profile.family == "loihi" else 0


def _synaptic_bias(values: np.ndarray, step: int, profile: TargetProfile) -> np.ndarray:
    """A bias into a current-based neuron's u, in a stream on a Loihi: synaptic input like the
    stream's own (a chip's compartment bias goes to v, and u takes a_in << step): a multiple
    of 2^step within the stream_input_bits a_in."""
    limit = (1 << (profile.stream_input_bits - 1)) - 1
    return np.clip(fx.round_to_int(values / (1 << step)), -limit, limit) * (1 << step)


def _threshold_limit(profile: TargetProfile) -> int:
    by_encoding = ((1 << profile.threshold_mant_bits) - 1) << profile.threshold_shift
    return min(by_encoding, (1 << (profile.v_bits - 1)) // 4)  # headroom above threshold


def _first_scale(name: str, peak: float, threshold: float, cycles: int,
                 profile: TargetProfile, gain: float = 1.0, stream: bool = False) -> float:
    """Power-of-two membrane scale of layer 1 from the calibrated current peak: the current must
    fit the injection encoding, the threshold its encoding, and a membrane integrating the peak
    for `cycles` cycles (its horizon: C for held input, longer in a stream; at most one
    threshold removed per cycle) the v range. `gain`:
    how much a neuron's own synaptic current amplifies its input (1 for LIF; for CubaLIF the
    sum of alpha^k over the cycles)."""
    inject_limit, _ = _injected_limit(profile, stream)
    if not np.isfinite(peak) or peak <= 0:
        _fail(name, f"calibration current peak {peak} gives no usable range")
    v_limit = (1 << (profile.v_bits - 1)) - 1
    k = min(np.floor(np.log2(inject_limit / peak)),
            np.floor(np.log2(_threshold_limit(profile) / threshold)),
            np.floor(np.log2(v_limit / (cycles * (gain * peak + threshold)))))
    if 2.0 ** k * threshold < (1 << profile.threshold_shift):
        _fail(name, f"current peak {peak:.4g} and threshold {threshold} do not fit the "
                    f"{profile.name} encodings together (scale 2^{int(k)})")
    return 2.0 ** k


def _threshold(name: str, threshold: float, scale: np.ndarray, profile) -> np.ndarray:
    step = 1 << profile.threshold_shift
    thr = fx.round_to_int(threshold * scale / step) * step
    if (thr > _threshold_limit(profile)).any() or (thr <= 0).any():
        _fail(name, f"threshold {threshold} at scale {scale.max():.4g} is {thr.max()} in integer "
                    f"units, outside (0, {_threshold_limit(profile)}] of {profile.name}")
    return thr


def _bias(values: np.ndarray, profile: TargetProfile) -> np.ndarray:
    q = fx.round_to_int(values)
    if profile.bias_exp_bits:
        mant, exp = fx.encode_mant_exp(q, profile.bias_mant_bits, profile.bias_exp_bits)
        return mant << exp
    return fx.saturate(q, profile.bias_mant_bits)


def _reset_mode(name: str, op: ops.LIF, profile: TargetProfile, allow: dict, notes: list) -> str:
    if op.reset in profile.reset_modes:
        return op.reset
    wanted = allow.get("reset")
    if wanted in profile.reset_modes:
        notes.append(f"{name}: reset {op.reset!r} approximated by {wanted!r} on {profile.name}")
        return wanted
    _fail(name, f"{profile.name} has no {op.reset!r} reset (supports {list(profile.reset_modes)});"
                f" allow_approx={{'reset': {profile.reset_modes[0]!r}}} (--allow-approx "
                f"reset={profile.reset_modes[0]}) approximates it")


def check_resets(graph: Graph, profile: TargetProfile, allow_approx: dict | None = None) -> None:
    """Fail before any calibration on a neuron kind the target does not run, or a reset mode
    it lacks that no approximation allows, or a decay per neuron (quantize would fail there
    later)."""
    _check_kinds(graph, profile)
    _check_layer_decays(graph, profile)
    for name in graph.neuron_nodes():
        _reset_mode(name, graph.op(name), profile, dict(allow_approx or {}), [])


def _fitting_shift(name: str, weight: np.ndarray, scale: np.ndarray, profile) -> int:
    """Smallest shift k with round(W * scale / 2^k) inside the weight range: a further input
    of a neuron layer lands in that layer's membrane units."""
    limit = (1 << (profile.weight_bits - 1)) - 1
    peak = float((np.abs(weight) * scale[:, None]).max())
    if peak == 0:
        _fail(name, "a layer whose weights are all zero has no scale; remove it or give it "
                    "weights")
    amount = int(np.ceil(np.log2(peak / limit)))
    if not -31 <= amount <= 31:
        _fail(name, f"its weights are {peak / limit:.3g} times the {profile.weight_bits}-bit "
                    "weight range in its neuron layer's membrane units (a shift of "
                    f"{amount}; the synapses shift by -31 to 31): rescale this input or the "
                    "layer's first input")
    return amount


class _Builder:
    """Walks the float graph and emits the integer graph plus per-layer figures."""

    def __init__(self, graph: Graph, profile: TargetProfile, calibration: np.ndarray, allow,
                 stream_steps: int | None = None):
        self.src, self.profile, self.allow = graph, profile, dict(allow or {})
        self.stream_steps = stream_steps  # steps per calibration stream (None: every row)
        self.calibration = np.asarray(calibration, dtype=np.float64)
        self.plan = schedule(graph)
        attrs = dict(graph.attrs, target=profile.name, first_layer_on=profile.first_layer_on)
        self.out, self.reports, self.notes = Graph(attrs), [], []
        self.scale = {}  # neuron node -> membrane units per float unit, per neuron
        self.renamed = {}  # float node -> the integer node standing for its output
        self.loops = []  # delayed inputs from nodes not built yet: (source, target, delay)

    def report(self, name: str, kind: str, **figures) -> None:
        self.reports.append(LayerReport(name, kind, figures))

    def emit(self, name: str, op, node: str | None = None) -> str:
        """Add `op` as `node` (default `name`), wired like the float node `name`."""
        node = node or name
        inputs = [(self.renamed.get(e.source, e.source), e.delay)
                  for e in self.src.input_edges(name)]
        self.out.add(node, op, [(s, d) for s, d in inputs if s in self.out])
        self.loops += [(s, node, d) for s, d in inputs if s not in self.out]
        self.renamed[name] = node
        return node

    def close_loops(self) -> None:
        """Delayed inputs from nodes built later (recurrence), in their port order."""
        for source, target, delay in self.loops:
            self.out.connect(source, target, delay)

    def neuron_of(self, dense: str) -> str:
        """The neuron layer a synaptic Dense feeds (exactly one)."""
        found = [n for n in self.src.consumers(dense) if self.src.op(n).traits.neurons]
        if len(found) != 1 or len(self.src.consumers(dense)) != 1:
            _fail(dense, f"integer targets need each {type(self.src.op(dense)).__name__} to feed "
                         f"exactly one neuron layer (it feeds {self.src.consumers(dense)})")
        return found[0]

    def dense(self, fc: str, op) -> None:
        source = self.src.op(self.src.input_edges(fc)[0].source)
        if source.traits.readout:
            return self.readout_head(fc, op)
        if isinstance(source, ops.LI):
            return self.integrator_head(fc, op)
        consumers = self.src.consumers(fc)
        if len(consumers) == 1 and isinstance(self.src.op(consumers[0]), ops.LI):
            return self.integrator_synapses(fc, op, consumers[0], source)
        neuron = self.neuron_of(fc)
        port = self.src.inputs(neuron).index(fc)
        if fc in self.plan.held:
            return self.first_layer(fc, op, neuron)
        if not self.fed_by_spikes(fc):
            _fail(fc, "integer targets take Dense layers fed by the observation, by spikes (or "
                      "their SumPool2d, Flatten) or by a rate readout")
        return self.synapses(fc, op, neuron, port)

    def fed_by_spikes(self, name: str) -> bool:
        """Its input is spikes, through any SumPool2d (spike counts) and Flatten between."""
        source = self.src.input_edges(name)[0].source
        while isinstance(self.src.op(source), (ops.SumPool2d, ops.Flatten)) and \
                not getattr(self.src.op(source), "average", False):
            source = self.src.input_edges(source)[0].source
        return self.src.op(source).traits.emits == "spikes"

    def conv2d(self, name: str, op: ops.Conv2d) -> None:
        """Synapses into one neuron layer (its first input): integer kernels with one scale per
        output channel where the target has them (else one per layer), the layer's membrane
        units per channel; fed by spikes or by the input's event counts."""
        neuron, p = self.neuron_of(name), self.profile
        if self.src.inputs(neuron)[0] != name:
            _fail(name, "integer targets take a Conv2d as its neuron layer's first input")
        if self.src.op(self.src.input_edges(name)[0].source).traits.role == "input":
            self.event_input(name, self.src.input_edges(name)[0].source)
        elif not self.fed_by_spikes(name):
            _fail(name, "integer targets take a Conv2d fed by spikes (a neuron layer, or its "
                        "SumPool2d) or by the input's event counts")
        flat = op.weight.reshape(op.weight.shape[0], -1)
        w_scale = _weight_scale(name, flat, p)
        w_int, clipped = _int_weights(name, flat, w_scale, p)
        channel_scale = w_scale * (1 << p.input_shift)
        self.scale[neuron] = np.repeat(channel_scale, op.positions)
        bias = _bias(op.bias * channel_scale, p)
        self.emit(name, ops.IntConv2d(op.in_shape, w_int.reshape(op.weight.shape), bias,
                                      p.input_shift, p.current_bits, op.stride, op.padding,
                                      op.dilation, op.groups))
        self.report(name, "convolution", **_weight_figures(w_scale, w_int, clipped, p),
                    bias_max_error=float(np.abs(bias / channel_scale - op.bias).max()))

    def event_input(self, conv: str, source: str) -> None:
        """The input as event counts: calibration must hold non-negative integers only (an
        event camera's frames), taken unscaled (Quantize x 1, saturating at 16 bits)."""
        seen = self.calibration
        if (seen < 0).any() or (seen != np.round(seen)).any():
            _fail(conv, "integer targets take a Conv2d of the input only where the input is "
                        "event counts (the calibration holds values that are not non-negative "
                        "integers, e.g. "
                        f"{seen[(seen < 0) | (seen != np.round(seen))].flat[0]:g})")
        node = f"{conv}_events"
        self.out.add(node, ops.Quantize(np.ones(seen.shape[-1]), 16), self.renamed.get(source,
                                                                                       source))
        self.renamed[source] = node
        self.report(node, "input events", injected_as="event counts (16-bit, unscaled)",
                    calibration_peak=float(seen.max()), range_use=float(seen.max()) / 32767)

    def pool2d(self, name: str, op: ops.SumPool2d) -> None:
        if op.average:
            _fail(name, "an average pool divides by its window, which integer graphs do not; "
                        "integer targets take SumPool2d (sums of spike counts)")
        if not self.fed_by_spikes(name):
            _fail(name, "integer targets take a SumPool2d of spikes")
        self.emit(name, ops.IntSumPool2d(op.in_shape, op.kernel_size, op.stride, op.padding))
        self.report(name, "pooling", computed="window sums of spike counts (exact)")

    def flatten(self, name: str, op: ops.Flatten) -> None:
        """Nothing to compute (values are flat): its consumers read its input's node."""
        source = self.src.input_edges(name)[0].source
        self.renamed[name] = self.renamed.get(source, source)

    def first_layer(self, fc: str, op, neuron: str) -> None:
        if self.src.inputs(neuron)[0] != fc:
            _fail(fc, "the layer-1 current must be its neuron layer's first input")
        currents = self.calibration @ op.weight.T.astype(np.float64) + op.bias
        peak = float(np.abs(currents).max())
        cell = self.src.op(neuron)
        horizon, gain = self.integration(cell)
        stream = bool(self.src.attrs.get("stream"))
        scale = _first_scale(fc, peak, cell.threshold, horizon, self.profile, gain, stream)
        self.scale[neuron] = np.full(op.size, scale)
        limit, bits = _injected_limit(self.profile, stream)
        self.emit(fc, ops.HostDense(op.weight.astype(np.float32), op.bias.astype(np.float32)))
        step = _stream_step(self.profile, stream)
        if step:  # synaptic input: q = round(x scale / 2^step) 2^step
            inject = ops.Quantize(self.scale[neuron] / (1 << step), bits, step_bits=step)
        else:
            exp_bits = self.profile.bias_exp_bits
            inject = ops.Quantize(self.scale[neuron].copy(), bits, self.profile.bias_mant_bits
                                  if exp_bits else 0, exp_bits)
        self.report(fc, "input current", computed_on=self.profile.first_layer_on,
                    injected_as=f"synaptic input, a multiple of 2^{step} ({bits}-bit a_in)"
                    if step else "bias" if self.profile.bias_exp_bits else "current",
                    scale_exponent=int(np.log2(scale)), calibration_peak=peak,
                    range_use=peak * scale / limit)
        self.out.add(f"{fc}_inject", inject, fc)
        self.renamed[fc] = f"{fc}_inject"

    def integration(self, cell) -> tuple[int, float]:
        """(cycles the membrane integrates its input over, the gain of the kind's own state on
        a constant input over the run): C cycles from zero for held input; in a stream the
        state carries over the whole stream (n = its steps x C), so a leaky membrane sums up
        to 1 / (1 - beta) cycles (the geometric series), an integrator (beta = 1) all n, and a
        CubaLIF's current builds up over all n cycles."""
        kind = kind_of(cell)
        if not self.src.attrs.get("stream"):
            return self.src.cycles, kind.input_gain(cell, self.src.cycles)
        n = (self.stream_steps or len(self.calibration)) * self.src.cycles
        cycles = n if cell.beta >= 1.0 else int(min(n, np.ceil(1.0 / (1.0 - cell.beta))))
        return cycles, kind.input_gain(cell, n)

    def synapses(self, fc: str, op, neuron: str, port: int) -> None:
        p = self.profile
        if port == 0:  # the feed-forward input sets the layer's membrane units
            w_scale = _weight_scale(fc, op.weight, p)
            self.scale[neuron] = w_scale * (1 << p.input_shift)
            amount = p.input_shift
        elif neuron not in self.scale:
            _fail(fc, f"the first input of {neuron!r} must be built before its other inputs")
        else:
            amount = _fitting_shift(fc, op.weight, self.scale[neuron], p)
            w_scale = self.scale[neuron] / 2.0 ** amount
        scale = self.scale[neuron]
        w_int, clipped = _int_weights(fc, op.weight, w_scale, p)
        into_u = kind_of(self.src.op(neuron)).name == "cuba-lif"
        step = _stream_step(p, bool(self.src.attrs.get("stream"))) if into_u else 0
        bias = _bias(op.bias * scale, p) if not step else _synaptic_bias(op.bias * scale, step, p)
        self.emit(fc, ops.IntDense(w_int, bias, amount, p.current_bits))
        self.report(fc, "synapses", **_weight_figures(w_scale, w_int, clipped, p),
                    bias_max_error=float(np.abs(bias / scale - op.bias).max()))

    def neurons(self, name: str, op) -> None:
        kind = kind_of(op)
        if op.reset_timing != kind.int_reset_timing:
            if op.reset != "zero":
                _fail(name, "integer LIFs implement the delayed reset only (snnTorch's "
                            "default); an immediate reset is exact in integers only for the "
                            "reset to zero")
            # v[t+1] = beta * 0 + I either way: the same spikes and membranes, except the
            # membrane of a spiking cycle itself (0 after an immediate reset)
            self.notes.append(f"{name}: the immediate reset to zero runs as the delayed one "
                              "(exact: the same spikes; the membrane of a spiking cycle reads "
                              "before its reset)")
        if name not in self.scale:
            _fail(name, "integer targets take neuron layers fed by a Dense")
        reset = _reset_mode(name, op, self.profile, self.allow, self.notes)
        thr = _threshold(name, op.threshold, self.scale[name], self.profile)
        if op.compare != kind.int_compare:  # v >= thr computed by strict integer neurons
            thr = self.inclusive(name, thr, reset)
        int_op, kind_figures = kind.quantize(op, thr, reset, self.profile)
        self.emit(name, int_op)
        self.report(name, "neurons", threshold_int=[int(thr.min()), int(thr.max())],
                    threshold_rel_error=float(np.abs(thr / self.scale[name] - op.threshold).max()
                                              / op.threshold), **kind_figures)

    def integrator_synapses(self, fc: str, op, integrator: str, source) -> None:
        """Spikes into a leaky integrator: integer weights shifted left as far as the
        integrator's bound (every input spiking every cycle: sum |w| / (1 - beta)) leaves
        headroom in v_bits, 16 bits at most (the integrator keeps that much resolution)."""
        if source.traits.emits != "spikes" or self.src.input_edges(fc)[0].delay or \
                self.src.inputs(integrator) != [fc]:
            _fail(fc, "integer targets take a leaky integrator (LI) fed by one Dense of a "
                      "spiking layer, without delay")
        p, beta = self.profile, self.src.op(integrator).beta
        w_scale = _weight_scale(fc, op.weight, p)
        w_int, clipped = _int_weights(fc, op.weight, w_scale, p)
        d = fx.decay_constant(beta)
        # in weight units; IntDense adds its bias after the shift, so it is rounded below at
        # the integrator's own scale
        row_sum = np.abs(w_int.astype(np.int64)).sum(axis=1) + np.abs(op.bias * w_scale)
        gain = 1.0 / (1.0 - fx.effective_beta(d)) if d else float("inf")
        bound = float(row_sum.max()) * gain
        if not np.isfinite(bound):
            _fail(integrator, "an integer integrator (beta = 1) has no bound on its membrane; "
                              "integer targets take LI with beta < 1")
        amount = int(min(16, np.floor(np.log2((1 << (p.v_bits - 2)) / max(bound, 1.0)))))
        if amount < 0:
            _fail(integrator, f"its membrane can reach {bound:.0f} weight units, beyond "
                              f"{p.v_bits} bits")
        scale = self.scale[integrator] = w_scale * (1 << amount)
        bias = fx.round_to_int(op.bias * scale)
        self.emit(fc, ops.IntDense(w_int, bias, amount, p.current_bits))
        self.report(fc, "synapses", **_weight_figures(w_scale, w_int, clipped, p),
                    bias_max_error=float(np.abs(bias / scale - op.bias).max()),
                    integrator_shift=amount)

    def integrator(self, name: str, op: ops.LI) -> None:
        """IntLI on the membrane units of its synapses, then its value back to real units (the
        host reads it: a Dense head or the output)."""
        if name not in self.scale:
            _fail(name, "integer targets take a leaky integrator (LI) fed by a Dense of spikes")
        d, p = fx.decay_constant(op.beta), self.profile
        node = self.emit(name, ops.IntLI(op.size, d, p.v_bits))
        self.out.add(f"{name}_value", ops.Dequantize(1.0 / self.scale[name]), node)
        self.renamed[name] = f"{name}_value"
        self.report(name, "integrator", decay=d, beta=op.beta, beta_effective=fx.effective_beta(d),
                    beta_error=abs(fx.effective_beta(d) - op.beta), computed_on="host")

    def integrator_head(self, head: str, op) -> None:
        """A Dense of a leaky integrator's (dequantized) membranes: float32 on the host or the
        MCU's FPU, as the layer-1 current."""
        self.emit(head, ops.HostDense(op.weight.astype(np.float32), op.bias.astype(np.float32)))
        self.report(head, "readout", computed_on="host", head="float32 of the integrator's "
                                                              "membranes")

    def inclusive(self, name: str, thr: np.ndarray, reset: str) -> np.ndarray:
        """v >= T is v > T - 1 in integers: exact where any integer threshold is encodable and
        the threshold is not also what a spike subtracts (the reset to zero)."""
        if reset == "subtract":
            _fail(name, "fires at v >= threshold and subtracts it: integer neurons subtract the "
                        "threshold they compare with, and v >= T is v > T - 1, so a spike would "
                        "leave one unit behind; integer targets take v >= threshold with the "
                        "reset to zero")
        if self.profile.threshold_shift:
            _fail(name, f"fires at v >= threshold; {self.profile.name}'s integer neurons fire at "
                        f"v > threshold, and T - 1 for a threshold T is not encodable there "
                        f"(thresholds are multiples of 2^{self.profile.threshold_shift})")
        if (thr <= 1).any():
            _fail(name, f"fires at v >= threshold {int(thr.min())} in integer units: v > "
                        f"{int(thr.min()) - 1} is not a positive threshold")
        self.notes.append(f"{name}: v >= threshold computed as v > threshold - 1 (exact in "
                          "integers)")
        return thr - 1

    def readout_head(self, head: str, op) -> None:
        p, cycles = self.profile, self.src.cycles
        w_scale = _weight_scale(head, op.weight, p)
        w_int, clipped = _int_weights(head, op.weight, w_scale, p)
        bias = fx.round_to_int(op.bias * w_scale * cycles)
        self.emit(head, ops.IntDense(w_int, bias, 0, 32))
        self.report(head, "readout", **_weight_figures(w_scale, w_int, clipped, p),
                    bias_max_error=float(np.abs(bias / (w_scale * cycles) - op.bias).max()))
        self.out.add(f"{head}_scale", ops.Dequantize(1.0 / (w_scale * cycles)), head)
        self.renamed[head] = f"{head}_scale"

    def readout(self, name: str, op) -> None:
        """Spike counts n; where the rates themselves are the result (a spiking output layer,
        not a readout head), y = n (1 / C) as the float graph's n / C, within one rounding."""
        node = self.emit(name, ops.IntRateReadout(op.size))
        heads = [n for n in self.src.consumers(name) if isinstance(self.src.op(n), ops.Dense)]
        if len(heads) < len(self.src.consumers(name)):
            if heads:
                _fail(name, "integer targets take a rate readout that feeds either a Dense head "
                            "or the output, not both")
            per_count = np.full(op.size, 1.0 / self.src.cycles)
            self.out.add(f"{name}_rate", ops.Dequantize(per_count), node)
            self.renamed[name] = f"{name}_rate"
            self.report(name, "readout", rates="spike counts x 1/C (a spiking output layer)")

    def copy(self, name: str, op) -> None:
        self.emit(name, type(op)(op.size))


BUILDERS = {ops.Input: _Builder.copy, ops.Dense: _Builder.dense,
            ops.RateReadout: _Builder.readout, ops.Output: _Builder.copy,
            ops.LI: _Builder.integrator, ops.Conv2d: _Builder.conv2d,
            ops.SumPool2d: _Builder.pool2d, ops.Flatten: _Builder.flatten,
            **{kind.float_op: _Builder.neurons for kind in KINDS.values()}}


def _weight_figures(scale: np.ndarray, w_int: np.ndarray, clipped: int, profile) -> dict:
    limit = (1 << (profile.weight_bits - 1)) - 1
    per_channel = profile.per_channel_weights
    return {"weight_scale": [float(scale.min()), float(scale.max())] if per_channel
            else f"2^{int(np.log2(scale[0]))}", "weight_range_use": float(np.abs(w_int).max()
                                                                          / limit),
            "clipped_weights": clipped}


def _check_kinds(graph: Graph, profile: TargetProfile) -> None:
    """Neuron kinds the chip cannot run (its profile's neuron_kinds) fail before any build; so
    does a kind firing spike counts on a mesh chip whose spikes carry one bit."""
    for name in graph.neuron_nodes():
        kind = kind_of(graph.op(name))
        if not profile.runs(kind.name):
            raise QuantizationError(f"node {name!r}: {profile.name} has no {kind.name!r} neurons "
                                    f"(it runs {in_words(profile.neuron_kinds)})")
        if kind.spike_counts and profile.mesh and not profile.carries_spike_counts:
            raise QuantizationError(f"node {name!r}: {kind.name!r} neurons fire spike counts, "
                                    f"and {profile.name}'s spikes carry one bit (no graded "
                                    "spikes)")


def _check_layer_decays(graph: Graph, profile: TargetProfile) -> None:
    """Integer neurons keep one decay per layer (IntLIF.decay): a beta per neuron is refused."""
    for name in graph.neuron_nodes():
        varying = per_neuron(graph.op(name))
        if varying:
            raise QuantizationError(f"node {name!r}: {varying[0]} differs per neuron; "
                                    f"{profile.name}'s integer neurons take one decay per layer "
                                    "(the float backends run it)")


def _neuron_op_names() -> str:
    return ", ".join(kind.float_op.__name__ for kind in KINDS.values())


def quantize(graph: Graph, profile: TargetProfile, calibration: np.ndarray,
             allow_approx: dict | None = None, stream_steps: int | None = None):
    """(integer graph, per-layer LayerReports, approximation notes); graph is not modified.
    `calibration`: the inputs seen (N, in); for a graph whose inputs are a stream,
    `stream_steps` is the length of the streams they came from (None: all N rows, one
    stream), which bounds how long a state integrates."""
    if not profile.integer:
        raise QuantizationError(f"target {profile.name} is a float target: nothing to quantize")
    stateless = not verify(graph).neuron_nodes() and \
        not graph.nodes_where(lambda op: isinstance(op, ops.LI))
    if profile.int8_ann and stateless:  # an ANN: int8 ops
        from snncompile.integer.quantize_int8 import quantize_int8  # (it imports this module)

        return quantize_int8(graph, profile, calibration)
    for name in verify(graph).nodes():
        if type(graph.op(name)) not in BUILDERS:
            raise QuantizationError(f"node {name!r} ({type(graph.op(name)).__name__}) has no "
                                    f"integer form on {profile.name}, which takes spiking "
                                    f"graphs (Dense, Conv2d, SumPool2d, Flatten, "
                                    f"{_neuron_op_names()}, LI, RateReadout); ANNs "
                                    "compile "
                                    "for cortex-m7 (int8), cortex-m7-float or float")
    _check_kinds(graph, profile)
    _check_layer_decays(graph, profile)
    builder = _Builder(graph, profile, calibration, allow_approx, stream_steps)
    for name in graph.nodes():
        BUILDERS[type(graph.op(name))](builder, name, graph.op(name))
    builder.close_loops()
    return verify(builder.out), builder.reports, builder.notes
