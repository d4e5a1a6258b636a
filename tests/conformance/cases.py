"""Conformance cases: tiny graphs with hand-computed golden outputs, spikes and membranes.

Every value below was computed by hand from the op docstrings (snncompile.ir.ops); float cases
use values exact in binary, so float32 and float64 backends must match them exactly. Each case
holds one observation; `spikes` and `membranes` list one value per cycle of the named node's
first neuron, or, for a layer of several neurons, one such list per neuron.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.ir.neurons import FloorLIF, IntFloorLIF, IntMultiSpikeLIF


@dataclass(frozen=True)
class Case:
    name: str
    build: object  # () -> Graph
    obs: tuple
    outputs: tuple
    spikes: dict = field(default_factory=dict)
    membranes: dict = field(default_factory=dict)
    integer: bool = False
    int8: bool = False  # an int8 ANN (no neurons): integer, for the MCU targets

    @property
    def kind(self) -> str:
        """"float", "integer" (spiking) or "int8-ann": what a backend may exclude."""
        return "int8-ann" if self.int8 else "integer" if self.integer else "float"


def _one(value) -> np.ndarray:
    return np.array([value], dtype=np.float64)


def _float_neuron(neuron, cycles: int, recurrent=None, delay: int = 1) -> Graph:
    """x -> fc (w = 1) -> neuron [+ rec over a delay edge] -> rate -> y."""
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("lif", neuron, "fc")
    if recurrent is not None:
        graph.add("rec", ops.Dense(np.array([[recurrent[0]]]), _one(recurrent[1])),
                  [("lif", delay)])
        graph.connect("rec", "lif")
    graph.add("rate", ops.RateReadout(1), "lif")
    graph.add("y", ops.Output(1), "rate")
    return graph


def _int_head(graph: Graph, source: str, cycles: int, size: int = 1) -> None:
    """source's spike counts -> an identity head -> counts / C -> y."""
    graph.add("rate", ops.IntRateReadout(size), source)
    graph.add("head", ops.IntDense(np.eye(size, dtype=np.int8), np.zeros(size, np.int64), 0,
                                   32), "rate")
    graph.add("scale", ops.Dequantize(np.full(size, 1 / cycles)), "head")
    graph.add("y", ops.Output(size), "scale")


def _int_neuron(neuron, cycles: int, scale: float = 64.0, bits: int = 24,
                recurrent=None, delay: int = 1) -> Graph:
    """x -> HostDense (w = 1) -> Quantize -> neuron [+ rec over `delay`] -> counts -> head."""
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.HostDense(np.ones((1, 1), np.float32), np.zeros(1, np.float32)), "x")
    graph.add("q", ops.Quantize(_one(scale), bits), "fc")
    graph.add("lif", neuron, "q")
    if recurrent is not None:
        graph.add("rec", ops.IntDense(np.array([[recurrent[0]]], np.int8),
                                      np.array([recurrent[1]], np.int64), 0, 24),
                  [("lif", delay)])
        graph.connect("rec", "lif")
    _int_head(graph, "lif", cycles)
    return graph


def _int_three_neurons() -> Graph:
    """x -> HostDense (w = 1, 0.5, -1) -> Quantize (64) -> 3 LIFs (thresholds 64, 40, 64) ->
    counts -> identity head -> y / 6."""
    graph = Graph({"cycles": 6})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.HostDense(np.array([[1.0], [0.5], [-1.0]], np.float32),
                                  np.zeros(3, np.float32)), "x")
    graph.add("q", ops.Quantize(np.full(3, 64.0), 24), "fc")
    graph.add("lif", ops.IntLIF(np.array([64, 40, 64]), 2048, "subtract", 24), "q")
    _int_head(graph, "lif", 6, 3)
    return graph


def _int_chain(cycles: int, lif1, synapses, lif2) -> Graph:
    """x -> HostDense (w = 1) -> Quantize (64) -> lif1 -> synapses -> lif2 -> counts -> head."""
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.HostDense(np.ones((1, 1), np.float32), np.zeros(1, np.float32)), "x")
    graph.add("q", ops.Quantize(_one(64.0), 24), "fc")
    graph.add("lif1", lif1, "q")
    graph.add("fc2", synapses, "lif1")
    graph.add("lif", lif2, "fc2")
    _int_head(graph, "lif", cycles)
    return graph


def _int_two_layers() -> Graph:
    """Layer 1 (threshold 16, beta 0) spikes every cycle on a current of 48; its synapses (100)
    drive layer 2 (threshold 90, d = 2048): the case of the chip's timing modes."""
    return _int_chain(3, ops.IntLIF(np.array([16]), 4096, "subtract", 24),
                      ops.IntDense(np.array([[100]], np.int8), np.zeros(1, np.int64), 0, 24),
                      ops.IntLIF(np.array([90]), 2048, "subtract", 24))


def _value_delay(integer: bool) -> Graph:
    """x -> lif1 -> fc2 -> lif2, lif2 reading fc2's output of two cycles before (a delayed
    value edge, not delayed spikes), C = 4; float or integer."""
    graph = Graph({"cycles": 4})
    graph.add("x", ops.Input(1))
    if integer:
        graph.add("fc", ops.HostDense(np.ones((1, 1), np.float32), np.zeros(1, np.float32)), "x")
        graph.add("q", ops.Quantize(_one(64.0), 24), "fc")
        graph.add("lif1", ops.IntLIF(np.array([16]), 4096, "subtract", 24), "q")
        graph.add("fc2", ops.IntDense(np.array([[100]], np.int8), np.zeros(1, np.int64), 0, 24),
                  "lif1")
        graph.add("lif", ops.IntLIF(np.array([90]), 2048, "subtract", 24), [("fc2", 2)])
        _int_head(graph, "lif", 4)
        return graph
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("lif1", ops.LIF(1, 0.5, 1.0), "fc")
    graph.add("fc2", ops.Dense(np.ones((1, 1)), np.zeros(1)), "lif1")
    graph.add("lif", ops.LIF(1, 0.5, 1.0), [("fc2", 2)])
    graph.add("rate", ops.RateReadout(1), "lif")
    graph.add("y", ops.Output(1), "rate")
    return graph


def _dense_relu() -> Graph:
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(2))
    graph.add("fc", ops.Dense(np.array([[1.0, -2.0], [0.5, 0.5]]), np.array([0.25, -1.0])), "x")
    graph.add("relu", ops.ReLU(2), "fc")
    graph.add("y", ops.Output(2), "relu")
    return graph


def _int_wrap() -> Graph:
    """Layer 1 spikes every other cycle; its synapses (100 << 1 = 200) wrap at 8 bits to -56."""
    return _int_chain(4, ops.IntLIF(np.array([32]), 4096, "subtract", 24),
                      ops.IntDense(np.array([[100]], np.int8), np.zeros(1, np.int64), 1, 8),
                      ops.IntLIF(np.array([1000]), 0, "zero", 24))


def _int8_ann() -> Graph:
    """x (2) -> Int8Quantize -> Int8Dense (ReLU folded) -> Int8Dense -> Int8Dequantize -> y (2).

    quantize: q0 = round(1.25 / 0.5) + 0 = round(2.5) = 3 (half away); q1 = round(-0.8 / 0.25)
        + 10 = round(-3.2) + 10 = 7.
    fc1 (zp_in 0, 10; zp_out -5 = activation_min, the ReLU):
        acc0 = 6 + 3 (3 - 0) - 2 (7 - 10) = 21; m = 2^30 (0.5), s = -1: SRDHM(21, 2^30) = 10.5
        -> 11 (ties up), RoundingDivideByPOT(11, 1) = 5.5 -> 6 (ties away; 21 / 4 = 5.25 would
        round to 5 once: the double rounding of TFLite); y0 = -5 + 6 = 1;
        acc1 = -7 - 1 (3) + 4 (7 - 10) = -22; m = 0.75 2^31, s = 0: SRDHM = -16.5 -> -16 (ties
        up); y1 = -5 - 16 = -21 -> -5 (the ReLU clamp).
    fc2 (zp_in -5; zp_out 3):
        acc0 = -62 + 7 (1 + 5) - 3 (-5 + 5) = -20; m = 2^30, s = -2: SRDHM = -10,
        RoundingDivideByPOT(-10, 2) = -2.5 -> -3; y0 = 3 - 3 = 0;
        acc1 = 0 + 127 (6) + 127 (0) = 762; m = 2^31 - 1, s = 3: 762 << 3 = 6096, SRDHM(6096,
        2^31 - 1) = 6096 - 6096 / 2^31 -> 6096; y1 = 3 + 6096 -> 127 (saturates).
    dequantize (scale 0.5, zp 3): (0 - 3) 0.5 = -1.5, (127 - 3) 0.5 = 62."""
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(2))
    graph.add("q", ops.Int8Quantize(np.array([0.5, 0.25], np.float32), np.array([0, 10])), "x")
    graph.add("fc1", ops.Int8Dense(np.array([[3, -2], [-1, 4]], np.int8), np.array([6, -7]),
                                   np.array([0, 10]), np.array([1 << 30, 3 << 29]),
                                   np.array([-1, 0]), -5, -5, 127), "q")
    graph.add("fc2", ops.Int8Dense(np.array([[7, -3], [127, 127]], np.int8), np.array([-62, 0]),
                                   np.array([-5, -5]), np.array([1 << 30, (1 << 31) - 1]),
                                   np.array([-2, 3]), 3, -128, 127), "fc1")
    graph.add("dq", ops.Int8Dequantize(np.full(2, 0.5), np.full(2, 3)), "fc2")
    graph.add("y", ops.Output(2), "dq")
    return graph


BETA_HALF = dict(beta=0.5, threshold=1.0)
FLOAT_CASES = [
    Case("dense_relu", _dense_relu, (1.0, 0.5), (0.25, 0.0)),
    Case("lif_subtract_delayed", lambda: _float_neuron(ops.LIF(1, reset="subtract", **BETA_HALF),
                                                       6), (0.75,), (2 / 6,),
         {"lif": [0, 1, 0, 0, 1, 0]},
         {"lif": [0.75, 1.125, 0.3125, 0.90625, 1.203125, 0.3515625]}),
    # compare ">=" (x = 1, C = 4): v = 1 fires at once, 0.5, 1.25 (fires), 0.625; the strict
    # ">" would fire at t = 1, 3 instead (v = 1, 1.5, 0.75, 1.375): the same rate
    Case("lif_fires_at_threshold", lambda: _float_neuron(ops.LIF(1, reset="subtract",
                                                                 compare=">=", **BETA_HALF), 4),
         (1.0,), (0.5,), {"lif": [1, 0, 1, 0]}, {"lif": [1.0, 0.5, 1.25, 0.625]}),
    Case("lif_zero_delayed", lambda: _float_neuron(ops.LIF(1, reset="zero", **BETA_HALF), 6),
         (0.75,), (3 / 6,), {"lif": [0, 1, 0, 1, 0, 1]},
         {"lif": [0.75, 1.125, 0.75, 1.125, 0.75, 1.125]}),
    Case("lif_none", lambda: _float_neuron(ops.LIF(1, reset="none", **BETA_HALF), 6), (0.75,),
         (5 / 6,), {"lif": [0, 1, 1, 1, 1, 1]},
         {"lif": [0.75, 1.125, 1.3125, 1.40625, 1.453125, 1.4765625]}),
    Case("lif_subtract_immediate", lambda: _float_neuron(
        ops.LIF(1, reset="subtract", reset_timing="immediate", **BETA_HALF), 6), (0.75,),
        (3 / 6,), {"lif": [0, 1, 0, 1, 0, 1]},
        {"lif": [0.75, 0.125, 0.8125, 0.15625, 0.828125, 0.1640625]}),
    Case("lif_zero_immediate", lambda: _float_neuron(
        ops.LIF(1, reset="zero", reset_timing="immediate", **BETA_HALF), 6), (0.75,), (3 / 6,),
        {"lif": [0, 1, 0, 1, 0, 1]}, {"lif": [0.75, 0.0, 0.75, 0.0, 0.75, 0.0]}),
    Case("cuba_lif_subtract", lambda: _float_neuron(ops.CubaLIF(1, 0.5, 0.5, 1.0, "subtract"), 5),
         (0.5,), (2 / 5,), {"lif": [0, 0, 1, 0, 1]},
         {"lif": [0.5, 1.0, 1.375, 0.625, 1.28125]}),
    Case("cuba_lif_zero", lambda: _float_neuron(ops.CubaLIF(1, 0.5, 0.5, 1.0, "zero"), 5),
         (0.5,), (2 / 5,), {"lif": [0, 0, 1, 0, 1]},
         {"lif": [0.5, 1.0, 1.375, 0.9375, 1.4375]}),
    Case("recurrent_lif_delay_1", lambda: _float_neuron(
        ops.LIF(1, reset="subtract", **BETA_HALF), 6, recurrent=(-0.5, 0.25)), (0.75,),
        (3 / 6,), {"lif": [0, 1, 0, 1, 0, 1]},
        {"lif": [1.0, 1.5, 0.25, 1.125, 0.0625, 1.03125]}),
    Case("recurrent_lif_delay_2", lambda: _float_neuron(
        ops.LIF(1, reset="subtract", **BETA_HALF), 6, recurrent=(-0.5, 0.25), delay=2),
        (0.75,), (2 / 6,), {"lif": [0, 1, 0, 0, 1, 0]},
        {"lif": [1.0, 1.5, 0.75, 0.875, 1.4375, 0.71875]}),
    # FloorLIF: I = 1.0 - 2 s[t-1]; after a spike 0.75 - 1 - 1 = -1.25 is floored to 0 (a LIF
    # would keep -1.25, then 0.375, and spike at t = 4 from 1.1875)
    # lif1 (v = 0.5 v + 1.5 - s[t-1]) spikes every cycle; lif2 reads fc2 = s two cycles late:
    # I = 0, 0, 1, 1 -> v = 0, 0, 1 (not above 1), 1.5 (spike)
    Case("value_delay_2", lambda: _value_delay(False), (1.5,), (1 / 4,),
         {"lif1": [1, 1, 1, 1], "lif": [0, 0, 0, 1]}, {"lif": [0, 0, 1, 1.5]}),
    Case("floor_lif_inhibited", lambda: _float_neuron(
        FloorLIF(1, reset="subtract", **BETA_HALF), 6, recurrent=(-2.0, 0.25)), (0.75,),
        (2 / 6,), {"lif": [0, 1, 0, 0, 1, 0]}, {"lif": [1.0, 1.5, 0.0, 1.0, 1.5, 0.0]}),
]

INT_CASES = [
    Case("int_lif_subtract", lambda: _int_neuron(ops.IntLIF(np.array([64]), 2048, "subtract",
                                                            24), 6),
         (0.75,), (2 / 6,), {"lif": [0, 1, 0, 0, 1, 0]}, {"lif": [48, 72, 20, 58, 77, 22]}, True),
    Case("int_lif_zero", lambda: _int_neuron(ops.IntLIF(np.array([64]), 2048, "zero", 24), 6),
         (0.75,), (3 / 6,), {"lif": [0, 1, 0, 1, 0, 1]}, {"lif": [48, 72, 48, 72, 48, 72]}, True),
    Case("int_decay_truncates_toward_zero", lambda: _int_neuron(
        ops.IntLIF(np.array([64]), 2048, "subtract", 24), 6), (-0.75,), (0.0,),
        {"lif": [0] * 6}, {"lif": [-48, -72, -84, -90, -93, -94]}, True),
    Case("int_membrane_saturates", lambda: _int_neuron(
        ops.IntLIF(np.array([1000]), 0, "subtract", 8), 3, scale=100.0), (1.0,), (0.0,),
        {"lif": [0, 0, 0]}, {"lif": [100, 127, 127]}, True),
    Case("int_injection_saturates", lambda: _int_neuron(
        ops.IntLIF(np.array([1000]), 0, "subtract", 24), 3, scale=200.0, bits=8), (1.0,),
        (0.0,), {"lif": [0, 0, 0]}, {"lif": [127, 254, 381]}, True),
    Case("int_current_wraps", _int_wrap, (1.0,), (0.0,), {"lif1": [1, 0, 1, 0], "lif": [0] * 4},
         {"lif1": [64, 32, 64, 32], "lif": [-56, -56, -112, -112]}, True),
    Case("int_cuba_lif", lambda: _int_neuron(
        ops.IntCubaLIF(np.array([128]), 2048, 2048, "subtract", 24, 24), 6), (0.75,), (2 / 6,),
        {"lif": [0, 0, 1, 0, 0, 1]}, {"lif": [48, 96, 132, 28, 107, 147]}, True),
    Case("int_cuba_current_wraps", lambda: _int_neuron(
        ops.IntCubaLIF(np.array([10 ** 6]), 0, 0, "subtract", 8, 24), 4, scale=100.0),
        (1.0,), (0.0,), {"lif": [0] * 4}, {"lif": [100, 44, 88, -24]}, True),
    # 32-bit membranes and currents (the MCU targets: the C backend's 32-bit kernels)
    Case("int32_lif_subtract", lambda: _int_neuron(
        ops.IntLIF(np.array([64]), 2048, "subtract", 32), 6, bits=32), (0.75,), (2 / 6,),
        {"lif": [0, 1, 0, 0, 1, 0]}, {"lif": [48, 72, 20, 58, 77, 22]}, True),
    Case("int32_membrane_saturates_symmetrically", lambda: _int_neuron(
        ops.IntLIF(np.array([(1 << 31) - 1]), 0, "subtract", 32), 3, scale=float(1 << 30),
        bits=32), (-1.0,), (0.0,), {"lif": [0, 0, 0]},
        {"lif": [-(1 << 30), -(1 << 31) + 1, -(1 << 31) + 1]}, True),
    Case("int32_lif_zero_fast_decay", lambda: _int_neuron(
        ops.IntLIF(np.array([60]), 3072, "zero", 32), 6, bits=32), (0.75,), (2 / 6,),
        {"lif": [0, 0, 1, 0, 0, 1]}, {"lif": [48, 60, 63, 48, 60, 63]}, True),
    Case("int_recurrent_lif", lambda: _int_neuron(
        ops.IntLIF(np.array([64]), 2048, "subtract", 24), 6, recurrent=(-32, 16)), (0.75,),
        (3 / 6,), {"lif": [0, 1, 0, 1, 0, 1]}, {"lif": [64, 96, 16, 72, 4, 66]}, True),
    # rec = 16 - 32 s[t - delay]; current 48 + rec
    Case("int_recurrent_lif_delay_2", lambda: _int_neuron(
        ops.IntLIF(np.array([64]), 2048, "subtract", 24), 6, recurrent=(-32, 16), delay=2),
        (0.75,), (2 / 6,), {"lif": [0, 1, 0, 0, 1, 0]}, {"lif": [64, 96, 48, 56, 92, 46]}, True),
    Case("int_recurrent_lif_delay_3", lambda: _int_neuron(
        ops.IntLIF(np.array([64]), 2048, "subtract", 24), 6, recurrent=(-32, 16), delay=3),
        (0.75,), (3 / 6,), {"lif": [0, 1, 0, 1, 0, 1]}, {"lif": [64, 96, 48, 88, 12, 70]}, True),
    # currents 48, 24, -48: neuron 1 crosses 40 once, neuron 2 decays toward zero from below
    Case("int_three_neurons", _int_three_neurons, (0.75,), (2 / 6, 1 / 6, 0.0),
         {"lif": [[0, 1, 0, 0, 1, 0], [0, 0, 1, 0, 0, 0], [0] * 6]},
         {"lif": [[48, 72, 20, 58, 77, 22], [24, 36, 42, 5, 26, 37],
                  [-48, -72, -84, -90, -93, -94]]}, True),
    # IntFloorLIF: I = 48 + 16 - 120 s[t-1]; after a spike 48 - 56 - 64 = -72 is floored to 0
    Case("int_floor_lif_inhibited", lambda: _int_neuron(
        IntFloorLIF(np.array([64]), 2048, "subtract", 24), 6, recurrent=(-120, 16)),
        (0.75,), (2 / 6,), {"lif": [0, 1, 0, 0, 1, 0]}, {"lif": [64, 96, 0, 64, 96, 0]}, True),
    # a delayed value edge: lif1 spikes every cycle (48 - 16 r on threshold 16), fc2 = 100 s,
    # lif2 reads it two cycles late: I = 0, 0, 100, 100 -> v = 0, 0, 100 (spike), 50 + 100 - 90
    Case("int_value_delay_2", lambda: _value_delay(True), (0.75,), (1 / 4,),
         {"lif1": [1, 1, 1, 1], "lif": [0, 0, 1, 0]}, {"lif": [0, 0, 100, 60]}, True),
    Case("int_two_layers", _int_two_layers, (0.75,), (2 / 3,),
         {"lif1": [1, 1, 1], "lif": [1, 0, 1]}, {"lif1": [48, 32, 32], "lif": [100, 60, 130]},
         True),
]

# The chip's hardware timing (backends/loihi/sim.py): a spike reaches the next layer one
# timestep later. "truncate" runs C = 3 timesteps (layer 2 gets input at t = 1, 2 only);
# "extend" runs C + depth - 1 = 4 and counts the last 3. Same graph as int_two_layers.
HARDWARE_CASES = {
    "truncate": Case("int_two_layers_hardware_truncate", _int_two_layers, (0.75,), (1 / 3,),
                     {"lif1": [1, 1, 1], "lif": [0, 1, 0]},
                     {"lif1": [48, 32, 32], "lif": [0, 100, 60]}, True),
    "extend": Case("int_two_layers_hardware_extend", _int_two_layers, (0.75,), (2 / 3,),
                   {"lif1": [1, 1, 1, 1], "lif": [0, 1, 0, 1]},
                   {"lif1": [48, 32, 32, 32], "lif": [0, 100, 60, 130]}, True),
}

def _float_integrator(cycles: int) -> Graph:
    """x -> fc (w = 1) -> lif (beta 1/2, subtract) -> fc_li (w = 1/2) -> LI (beta 1/2) -> y."""
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("lif", ops.LIF(1, reset="subtract", **BETA_HALF), "fc")
    graph.add("fc_li", ops.Dense(np.full((1, 1), 0.5), np.zeros(1)), "lif")
    graph.add("li", ops.LI(1, 0.5), "fc_li")
    graph.add("y", ops.Output(1), "li")
    return graph


def _int_integrator(cycles: int, v_bits: int = 24) -> Graph:
    """The integer twin: lif as int_lif_subtract, fc_li = shift(3 s, 2) = 12 s, IntLI halving
    toward zero (d = 2048), the membrane read out x 1/4."""
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.HostDense(np.ones((1, 1), np.float32), np.zeros(1, np.float32)), "x")
    graph.add("q", ops.Quantize(_one(64.0), 24), "fc")
    graph.add("lif", ops.IntLIF(np.array([64]), 2048, "subtract", 24), "q")
    graph.add("fc_li", ops.IntDense(np.full((1, 1), 3, np.int8), np.zeros(1, np.int64), 2, 32),
              "lif")
    graph.add("li", ops.IntLI(1, 2048, v_bits), "fc_li")
    graph.add("value", ops.Dequantize(_one(0.25)), "li")
    graph.add("y", ops.Output(1), "value")
    return graph


def _float_accumulator() -> Graph:
    """x -> fc (w = 1) -> LI (beta 1: NIR's integrator I) -> y."""
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("li", ops.LI(1, 1.0), "fc")
    graph.add("y", ops.Output(1), "li")
    return graph


# Leaky integrators (LI: v = beta v + I, the value is v), by hand, x = 0.75 for 5 cycles:
# lif (as lif_subtract_delayed) v = 0.75, 1.125 (spike), 0.3125, 0.90625, 1.203125 (spike);
# li = 0, 0.5, 0.25, 0.125, 0.0625 + 0.5 = 0.5625. Integer: lif v = 48, 72 (spike), 20, 58,
# 77 (spike); li = 0, 12, 6, 3, 1 + 12 = 13 -> x 1/4 = 3.25; with v_bits 4 (|v| <= 7):
# 0, 7, 3, 1, 0 + 12 -> 7 -> 1.75.
LI_CASES = [
    Case("li_of_spikes", lambda: _float_integrator(5), (0.75,), (0.5625,),
         {"lif": [0, 1, 0, 0, 1]}),
    Case("int_li_of_spikes", lambda: _int_integrator(5), (0.75,), (3.25,),
         {"lif": [0, 1, 0, 0, 1]}, {"lif": [48, 72, 20, 58, 77]}, True),
    Case("int_li_saturates", lambda: _int_integrator(5, v_bits=4), (0.75,), (1.75,),
         {"lif": [0, 1, 0, 0, 1]}, integer=True),
]

INT8_CASES = [Case("int8_ann", _int8_ann, (1.25, -0.8), (-1.5, 62.0), integer=True, int8=True)]



# Convolution by hand. X3 = [[1, 0, 2], [0, 1, 0], [3, 0, 1]] (one channel), kernel
# [[1, 2], [3, 4]], stride 2, padding 1: the windows of the zero-padded input are [[0, 0],
# [0, 1]], [[0, 0], [0, 2]], [[0, 0], [0, 3]], [[1, 0], [0, 1]], so the currents are 4, 8, 12, 5
# at every cycle; beta 1, threshold 10, reset subtract (delayed): v = 4, 8, 12 (spike);
# 8, 16 (spike), 14 (spike); 12 (spike), 14 (spike), 16 (spike); 5, 10, 15 (spike).
X3 = (1.0, 0.0, 2.0, 0.0, 1.0, 0.0, 3.0, 0.0, 1.0)
KERNEL = np.array([[[[1, 2], [3, 4]]]])
CONV_SPIKES = [[0, 0, 1], [0, 1, 1], [1, 1, 1], [0, 0, 1]]
CONV_MEMBRANES = [[4, 8, 12], [8, 16, 14], [12, 14, 16], [5, 10, 15]]


def _float_conv() -> Graph:
    graph = Graph({"cycles": 3})
    graph.add("x", ops.Input(9))
    graph.add("conv", ops.Conv2d((1, 3, 3), KERNEL.astype(float), np.zeros(1), (2, 2), (1, 1)),
              "x")
    graph.add("lif", ops.LIF(4, 1.0, 10.0, "subtract"), "conv")
    graph.add("rate", ops.RateReadout(4), "lif")
    graph.add("y", ops.Output(4), "rate")
    return graph


def _float_groups_pool() -> Graph:
    """2 x 2 x 2 input, 1x1 kernels 2 and -3 in two groups (bias 1, 0.5): currents 3, 5, 7, 9
    and -2.5, 0.5, 0.5, -2.5; their 2x2 window sums 24 and -4 into LIFs of threshold 20 (beta
    1): v = 24 (spike), 28 (spike); -4, -8."""
    graph = Graph({"cycles": 2})
    graph.add("x", ops.Input(8))
    graph.add("conv", ops.Conv2d((2, 2, 2), np.array([[[[2.0]]], [[[-3.0]]]]),
                                 np.array([1.0, 0.5]), groups=2), "x")
    graph.add("pool", ops.SumPool2d((2, 2, 2), (2, 2), (2, 2)), "conv")
    graph.add("lif", ops.LIF(2, 1.0, 20.0, "subtract"), "pool")
    graph.add("rate", ops.RateReadout(2), "lif")
    graph.add("y", ops.Output(2), "rate")
    return graph


def _events_head(graph: Graph, size: int) -> None:
    graph.add("x", ops.Input(size))
    graph.add("events", ops.Quantize(np.ones(size), 16), "x")


def _int_conv() -> Graph:
    """The float conv case in integers: events x 1, IntConv2d, IntLIF (decay 0: beta 1)."""
    graph = Graph({"cycles": 3})
    _events_head(graph, 9)
    graph.add("conv", ops.IntConv2d((1, 3, 3), KERNEL.astype(np.int8), np.zeros(1, np.int64), 0,
                                    32, (2, 2), (1, 1)), "events")
    graph.add("lif", ops.IntLIF(np.full(4, 10), 0, "subtract", 24), "conv")
    _int_head(graph, "lif", 3, 4)
    return graph


def _int_counts_pool() -> Graph:
    """Events 1, 0, 2, 1 (2 x 2) x kernel 3: currents 3, 0, 6, 3 into multi-spike neurons of
    threshold 2 (floor -2): counts 1, 0, 3, 1 then 2, 0, 3, 2 (membranes 1, 0, 0, 1 then 0s);
    their 2x2 sum 5, 7 through w = 1 into an IntLIF of threshold 4: v = 5 (spike), 5 + 7 - 4
    = 8 (spike)."""
    graph = Graph({"cycles": 2})
    _events_head(graph, 4)
    graph.add("conv", ops.IntConv2d((1, 2, 2), np.full((1, 1, 1, 1), 3, np.int8),
                                    np.zeros(1, np.int64), 0, 32), "events")
    graph.add("ms", IntMultiSpikeLIF(np.full(4, 2), np.full(4, -2), 0, 24), "conv")
    graph.add("pool", ops.IntSumPool2d((1, 2, 2), (2, 2), (2, 2)), "ms")
    graph.add("fc", ops.IntDense(np.ones((1, 1), np.int8), np.zeros(1, np.int64), 0, 32), "pool")
    graph.add("lif", ops.IntLIF(np.array([4]), 0, "subtract", 24), "fc")
    _int_head(graph, "lif", 2)
    return graph


CONV_CASES = [
    Case("conv_stride_padding", _float_conv, X3, (1 / 3, 2 / 3, 1.0, 1 / 3),
         {"lif": CONV_SPIKES}, {"lif": CONV_MEMBRANES}),
    Case("conv_groups_sum_pool", _float_groups_pool, (1, 2, 3, 4, 1, 0, 0, 1), (1.0, 0.0),
         {"lif": [[1, 1], [0, 0]]}, {"lif": [[24, 28], [-4, -8]]}),
    Case("int_conv_stride_padding", _int_conv, X3, (1 / 3, 2 / 3, 1.0, 1 / 3),
         {"lif": CONV_SPIKES}, {"lif": CONV_MEMBRANES}, True),
    Case("int_conv_spike_counts_pool", _int_counts_pool, (1, 0, 2, 1), (1.0,),
         {"ms": [[1, 2], [0, 0], [3, 3], [1, 2]], "lif": [1, 1]},
         {"ms": [[1, 0], [0, 0], [0, 0], [1, 0]], "lif": [5, 8]}, True),
]

CASES = FLOAT_CASES + INT_CASES + LI_CASES + INT8_CASES + CONV_CASES

# Streams: `obs` is one input per control step (T, in), `outputs` one row per step; every
# state carries from step to step, the readouts count each step afresh. By hand:
# - float, C = 2, v = 0.5 v + x - s[t-1] (subtract, delayed), x = 0.75, 0.25, 1:
#   step 1: v = 0.75, 1.125 (spike); step 2: v = 0.5625 + 0.25 - 1 = -0.1875, 0.15625;
#   step 3: v = 1.078125 (spike), 0.5390625 -> rates 1/2, 0, 1/2 (each step alone: 1/2, 0, 1/2
#   too, but the membranes differ: only the carried ones are listed)
# - integer, the same with scale 64 (currents 48, 16, 64; d = 2048 halves toward zero):
#   v = 48, 72 (spike); 36 + 16 - 64 = -12, 10; 5 + 64 = 69 (spike), 34 + 64 - 64 = 34
# - integer recurrent, C = 1, threshold 40, d = 4096 (v = I - r thr), rec = 127 s[t-1]:
#   currents 80, 0, 0, 0 -> v = 80 (spike), 127 - 40 = 87 (spike), 87, 87: the spike of the
#   previous step sustains it (each step alone: 1, 0, 0, 0)
STREAM_CASES = [
    Case("stream_lif_carried", lambda: _float_neuron(ops.LIF(1, reset="subtract", **BETA_HALF),
                                                     2), ((0.75,), (0.25,), (1.0,)),
         ((0.5,), (0.0,), (0.5,)), {"lif": [0, 1, 0, 0, 1, 0]},
         {"lif": [0.75, 1.125, -0.1875, 0.15625, 1.078125, 0.5390625]}),
    Case("int_stream_lif_carried", lambda: _int_neuron(
        ops.IntLIF(np.array([64]), 2048, "subtract", 24), 2), ((0.75,), (0.25,), (1.0,)),
         ((0.5,), (0.0,), (0.5,)), {"lif": [0, 1, 0, 0, 1, 0]},
         {"lif": [48, 72, -12, 10, 69, 34]}, True),
    Case("int_stream_recurrent_carried", lambda: _int_neuron(
        ops.IntLIF(np.array([40]), 4096, "subtract", 24), 1, recurrent=(127, 0)),
         ((1.25,), (0.0,), (0.0,), (0.0,)), ((1.0,), (1.0,), (1.0,), (1.0,)),
         {"lif": [1, 1, 1, 1]}, {"lif": [80, 87, 87, 87]}, True),
    # the LI cases at C = 1, one input per step: the carried membranes are the held run's
    # cycles (each step alone: 0 every step); the integrator sums 0.5, 0.25, -1
    Case("stream_li_carried", lambda: _float_integrator(1), ((0.75,),) * 5,
         ((0.0,), (0.5,), (0.25,), (0.125,), (0.5625,)), {"lif": [0, 1, 0, 0, 1]}),
    Case("int_stream_li_carried", lambda: _int_integrator(1), ((0.75,),) * 5,
         ((0.0,), (3.0,), (1.5,), (0.75,), (3.25,)), {"lif": [0, 1, 0, 0, 1]},
         {"lif": [48, 72, 20, 58, 77]}, True),
    Case("stream_integrator", _float_accumulator, ((0.5,), (0.25,), (-1.0,)),
         ((0.5,), (0.75,), (-0.25,))),
]
