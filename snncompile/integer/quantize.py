"""quantize(graph, profile, calibration) -> a new integer graph (the float graph is untouched).

Per layer, for a spiking chain Input -> Dense -> LIF -> (Dense -> LIF)* -> RateReadout -> Dense
-> Output:
- layer 1: the float observation's current W1 x + b1 stays float (HostDense: computed on the host
  or embedded core for Loihi, on the FPU for the MCU), then is quantized to the profile's
  injected-current encoding (Loihi: bias mantissa << exponent) with a power-of-two scale chosen
  from the current range seen in calibration flight;
- hidden layers: int8 weights with a per-layer power-of-two scale (Loihi) or per-output-channel
  scales (MCU); the membrane, bias and threshold of the layer live in the same integer units
  (weight units << the profile's input shift); beta -> 12-bit decay;
- readout: spike counts times integer output weights, accumulated in integers, scaled to
  floats once at the end (Dequantize).
Semantics the target cannot express fail with a message, or are approximated when allowed
(`allow_approx={"reset": "zero"}`) and listed in the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snncompile.integer import fixedpoint as fx
from snncompile.ir import ops
from snncompile.errors import SnnCompileError
from snncompile.ir.graph import Graph
from snncompile.integer.targets import TargetProfile
from snncompile.ir.lint import verify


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


def _chain(graph: Graph) -> list[str]:
    order = graph.nodes()
    kinds = [type(graph.op(n)).__name__ for n in order]
    body = kinds[1:-4]
    ok = (kinds[0] == "Input" and kinds[-4:] == ["LIF", "RateReadout", "Dense", "Output"]
          and len(body) % 2 == 1 and all(k == ("Dense" if i % 2 == 0 else "LIF")
                                         for i, k in enumerate(body + ["LIF"])))
    if not ok:
        bad = next((n for n, k in zip(order, kinds) if k not in ("Input", "Dense", "LIF",
                                                                 "RateReadout", "Output")), None)
        where = f"node {bad!r} ({graph.op(bad).__class__.__name__}) has no integer form; " \
            if bad else ""
        raise QuantizationError(f"{where}integer targets take spiking chains Input -> (Dense -> "
                                "LIF)+ -> RateReadout -> Dense -> Output; use target "
                                "cortex-m7-float or float for this graph")
    return order


def _weight_scale(name: str, weight: np.ndarray, profile: TargetProfile) -> np.ndarray:
    """Per-output-row scale s with round(W * s) in the weight range (power of two per layer)."""
    limit = (1 << (profile.weight_bits - 1)) - 1
    peak = np.abs(weight).max(axis=1) if profile.per_channel_weights else \
        np.full(weight.shape[0], np.abs(weight).max())
    if not np.all(peak > 0):
        _fail(name, "a layer (or output channel) whose weights are all zero has no scale; "
                    "remove it or give it weights")
    if profile.per_channel_weights:
        return limit / peak
    # The power-of-two scale is folded into the layer's bias and threshold; whether those fit
    # their encodings is checked where they are built (_threshold, _bias) and by the DRC.
    exponent = int(np.floor(np.log2(limit / peak[0])))
    return np.full(weight.shape[0], 2.0 ** exponent)


def _int_weights(name: str, weight: np.ndarray, scale: np.ndarray, profile) -> tuple:
    limit = (1 << (profile.weight_bits - 1)) - 1
    raw = fx.round_to_int(weight * scale[:, None])
    clipped = int(np.count_nonzero(np.abs(raw) > limit))
    return np.clip(raw, -limit, limit).astype(np.int8 if profile.weight_bits <= 8 else np.int32), \
        clipped


def _injected_limit(profile: TargetProfile) -> tuple[int, int]:
    """(largest injected-current magnitude, saturation bits) of the layer-1 current encoding."""
    if profile.bias_exp_bits:
        top_exp = (1 << profile.bias_exp_bits) - 1
        limit = ((1 << (profile.bias_mant_bits - 1)) - 1) << top_exp
        return limit, profile.bias_mant_bits + top_exp
    return (1 << (profile.current_bits - 1)) - 1, profile.current_bits


def _threshold_limit(profile: TargetProfile) -> int:
    by_encoding = ((1 << profile.threshold_mant_bits) - 1) << profile.threshold_shift
    return min(by_encoding, (1 << (profile.v_bits - 1)) // 4)  # headroom above threshold


def _first_scale(name: str, peak: float, threshold: float, cycles: int,
                 profile: TargetProfile) -> float:
    """Power-of-two membrane scale of layer 1 from the calibrated current peak: the current must
    fit the injection encoding, the threshold its encoding, and a membrane integrating the peak
    for all C cycles (beta ~ 1, at most one threshold removed per cycle) the v range."""
    inject_limit, _ = _injected_limit(profile)
    if not np.isfinite(peak) or peak <= 0:
        _fail(name, f"calibration current peak {peak} gives no usable range")
    v_limit = (1 << (profile.v_bits - 1)) - 1
    k = min(np.floor(np.log2(inject_limit / peak)),
            np.floor(np.log2(_threshold_limit(profile) / threshold)),
            np.floor(np.log2(v_limit / (cycles * (peak + threshold)))))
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
                f" pass --allow-approx reset={profile.reset_modes[0]} to approximate it")


class _Builder:
    """Walks the float chain and emits the integer graph plus per-layer figures."""

    def __init__(self, graph: Graph, profile: TargetProfile, calibration: np.ndarray, allow):
        self.src, self.profile, self.allow = graph, profile, dict(allow or {})
        self.calibration = np.asarray(calibration, dtype=np.float64)
        attrs = dict(graph.attrs, target=profile.name, first_layer_on=profile.first_layer_on)
        self.out, self.reports, self.notes = Graph(attrs), [], []
        self.scale = None  # membrane units per float unit of the layer being built

    def report(self, name: str, kind: str, **figures) -> None:
        self.reports.append(LayerReport(name, kind, figures))

    def first_layer(self, fc: str, prev: str) -> str:
        op = self.src.op(fc)
        currents = self.calibration @ op.weight.T.astype(np.float64) + op.bias
        peak = float(np.abs(currents).max())
        threshold = self.src.op(self.src.consumers(fc)[0]).threshold
        scale = _first_scale(fc, peak, threshold, self.src.cycles, self.profile)
        self.scale = np.full(op.size, scale)
        limit, bits = _injected_limit(self.profile)
        self.out.add(fc, ops.HostDense(op.weight.astype(np.float32), op.bias.astype(np.float32)),
                     prev)
        exp_bits = self.profile.bias_exp_bits
        inject = ops.Quantize(self.scale.copy(), bits, self.profile.bias_mant_bits if exp_bits
                              else 0, exp_bits)
        self.report(fc, "input current", computed_on=self.profile.first_layer_on,
                    scale_exponent=int(np.log2(scale)), calibration_peak=peak,
                    range_use=peak * scale / limit)
        return self.out.add(f"{fc}_inject", inject, fc)

    def hidden_dense(self, fc: str, prev: str) -> str:
        op, p = self.src.op(fc), self.profile
        w_scale = _weight_scale(fc, op.weight, p)
        w_int, clipped = _int_weights(fc, op.weight, w_scale, p)
        self.scale = w_scale * (1 << p.input_shift)
        bias = _bias(op.bias * self.scale, p)
        self.out.add(fc, ops.IntDense(w_int, bias, p.input_shift, p.current_bits), prev)
        self.report(fc, "synapses", **_weight_figures(w_scale, w_int, clipped, p),
                    bias_max_error=float(np.abs(bias / self.scale - op.bias).max()))
        return fc

    def lif(self, name: str, prev: str) -> str:
        op = self.src.op(name)
        if op.reset_timing != "delayed":
            _fail(name, "integer LIFs implement the delayed reset only (snnTorch's default)")
        reset = _reset_mode(name, op, self.profile, self.allow, self.notes)
        thr = _threshold(name, op.threshold, self.scale, self.profile)
        d = fx.decay_constant(op.beta)
        self.out.add(name, ops.IntLIF(thr, d, reset, self.profile.v_bits), prev)
        self.report(name, "neurons", threshold_int=[int(thr.min()), int(thr.max())],
                    threshold_rel_error=float(np.abs(thr / self.scale - op.threshold).max()
                                              / op.threshold),
                    decay=d, beta=op.beta, beta_effective=fx.effective_beta(d),
                    beta_error=abs(fx.effective_beta(d) - op.beta), reset=reset)
        return name

    def readout_head(self, rate: str, head: str, prev: str) -> str:
        op, p, cycles = self.src.op(head), self.profile, self.src.cycles
        self.out.add(rate, ops.IntRateReadout(self.src.op(rate).size), prev)
        w_scale = _weight_scale(head, op.weight, p)
        w_int, clipped = _int_weights(head, op.weight, w_scale, p)
        bias = fx.round_to_int(op.bias * w_scale * cycles)
        self.out.add(head, ops.IntDense(w_int, bias, 0, 32), rate)
        self.report(head, "readout", **_weight_figures(w_scale, w_int, clipped, p),
                    bias_max_error=float(np.abs(bias / (w_scale * cycles) - op.bias).max()))
        return self.out.add(f"{head}_scale", ops.Dequantize(1.0 / (w_scale * cycles)), head)


def _weight_figures(scale: np.ndarray, w_int: np.ndarray, clipped: int, profile) -> dict:
    limit = (1 << (profile.weight_bits - 1)) - 1
    per_channel = profile.per_channel_weights
    return {"weight_scale": [float(scale.min()), float(scale.max())] if per_channel
            else f"2^{int(np.log2(scale[0]))}", "weight_range_use": float(np.abs(w_int).max()
                                                                          / limit),
            "clipped_weights": clipped}


def quantize(graph: Graph, profile: TargetProfile, calibration: np.ndarray,
             allow_approx: dict | None = None):
    """(integer graph, per-layer LayerReports, approximation notes); graph is not modified."""
    if not profile.integer:
        raise QuantizationError(f"target {profile.name} is a float target: nothing to quantize")
    order = _chain(verify(graph))
    b = _Builder(graph, profile, calibration, allow_approx)
    prev = b.out.add(order[0], ops.Input(graph.op(order[0]).size))
    prev = b.first_layer(order[1], prev)
    prev = b.lif(order[2], prev)
    for fc, lif in zip(order[3:-4:2], order[4:-3:2]):
        prev = b.lif(lif, b.hidden_dense(fc, prev))
    prev = b.readout_head(order[-3], order[-2], prev)
    b.out.add(order[-1], ops.Output(graph.op(order[-1]).size), prev)
    return verify(b.out), b.reports, b.notes
