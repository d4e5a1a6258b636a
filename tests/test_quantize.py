"""Quantization to integer graphs: golden IntLIF trajectories, bit-exactness against plain
Python integers, no mutation, profile limits and clear failures."""

import struct
from dataclasses import replace

import numpy as np
import pytest

from snncompile.backends import numpy_ref
from snncompile.errors import SnnCompileError
from snncompile.integer.design_rules import DesignRuleError, check_design_rules
from snncompile.integer.placement import place
from snncompile.integer.quantize import QuantizationError, quantize
from snncompile.integer.targets import CORTEX_M7, LOIHI1, LOIHI2, get_profile
from snncompile.ir import ops, serialize
from snncompile.ir.graph import Graph
from tests.graphs import small_snn


def one_int_neuron(reset: str) -> Graph:
    graph = Graph({"cycles": 6})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.HostDense(np.ones((1, 1), np.float32), np.zeros(1, np.float32)), "x")
    graph.add("q", ops.Quantize(np.array([64.0]), 24), "fc")
    graph.add("lif", ops.IntLIF(np.array([64]), 2048, reset, 24), "q")  # beta 0.5
    graph.add("rate", ops.IntRateReadout(1), "lif")
    graph.add("head", ops.IntDense(np.ones((1, 1), np.int8), np.zeros(1, np.int64), 0, 32), "rate")
    graph.add("scale", ops.Dequantize(np.array([1 / 6])), "head")
    graph.add("y", ops.Output(1), "scale")
    return graph


@pytest.mark.parametrize("reset,x,spikes,membrane", [
    ("subtract", 0.75, [0, 1, 0, 0, 1, 0], [48, 72, 20, 58, 77, 22]),
    ("zero", 0.75, [0, 1, 0, 1, 0, 1], [48, 72, 48, 72, 48, 72]),
    ("subtract", -0.75, [0] * 6, [-48, -72, -84, -90, -93, -94]),  # truncation toward zero
])
def test_golden_int_lif_trajectories(reset, x, spikes, membrane):
    result = numpy_ref.run(one_int_neuron(reset), np.array([[x]]), membranes=True)
    assert result.spikes["lif"][:, 0, 0].tolist() == spikes
    assert result.membranes["lif"][:, 0, 0].tolist() == membrane
    assert result.outputs[0, 0] == pytest.approx(sum(spikes) / 6)


def _calibration(graph, n=400):
    return np.random.default_rng(5).standard_normal((n, graph.op("obs").size))


def _float32(value: float) -> float:
    """value rounded to the nearest float32 (ties to even), back as a Python float. One IEEE
    float32 + or x is the float64 result of its float32 operands rounded once to float32
    (float64 carries more than 2 x 24 + 2 bits, so the double rounding is exact)."""
    return struct.unpack("f", struct.pack("f", value))[0]


def _host_dense_reference(weight, bias, x: list[float]) -> list[float]:
    """ops.HostDense: y = b + sum_j W[:, j] x[j] in float32, added in index order j = 0, 1, ...
    starting from b, each product rounded to float32 before its add (no FMA)."""
    x32 = [_float32(xj) for xj in x]
    out = []
    for row, b in zip(weight.tolist(), bias.tolist()):
        acc = _float32(b)
        for w, xj in zip(row, x32):
            acc = _float32(acc + _float32(_float32(w) * xj))
        out.append(acc)
    return out


def _round_half_away(value: float) -> int:
    """The nearest integer, halves away from zero (exact: a float's fraction is exact)."""
    whole = int(abs(value))
    magnitude = whole + (abs(value) - whole >= 0.5)
    return magnitude if value >= 0 else -magnitude


def _loihi_bias(q: int, mant_bits: int, exp_bits: int) -> int:
    """Quantize with exp_bits > 0: q as mant << exp, a signed mant_bits mantissa
    (|mant| <= 2^(mant_bits - 1) - 1) at the smallest exponent in [0, 2^exp_bits) whose range
    holds |q| (the top one if none does), mant = round_half_away(q / 2^exp), clamped. (The
    smallest exponent, as fixedpoint.encode_mant_exp's docstring says; ops.Quantize's "nearest
    mant << exp" is not always that: 16381 gives 2048 << 3, while 4095 << 2 is nearer.)"""
    limit, top = (1 << (mant_bits - 1)) - 1, (1 << exp_bits) - 1
    exp = next((e for e in range(top + 1) if abs(q) <= limit << e), top)
    magnitude = (abs(q) + (1 << exp >> 1)) >> exp  # halves away from zero, in integers
    mant = min(limit, magnitude) if q >= 0 else -min(limit, magnitude)
    return mant << exp


def _python_int_reference(graph: Graph, x: list[float]) -> tuple[list[float], dict]:
    """The ops' docstrings (ops.py), executed with Python floats and ints one neuron at a time;
    nothing from snncompile.ir.fixedpoint. Returns the actions and each IntLIF's membranes
    (cycle by cycle). Graphs of small_snn's shape (one spiking input per IntLIF, the head
    reading the last layer's counts)."""
    def decay(v, d):
        magnitude = (abs(v) * (4096 - d)) >> 12
        return magnitude if v >= 0 else -magnitude

    def wrap(v, bits):
        return ((v + (1 << (bits - 1))) % (1 << bits)) - (1 << (bits - 1))

    def saturate(v, bits):
        limit = (1 << (bits - 1)) - 1
        return max(-limit, min(limit, v))

    def int_dense(op, inputs):
        out = []
        for row, b in zip(op.weight.tolist(), op.bias.tolist()):
            total = sum(w * xi for w, xi in zip(row, inputs))
            shifted = total * (1 << op.shift) if op.shift >= 0 else total // (1 << -op.shift)
            out.append(wrap(shifted + b, op.current_bits))
        return out

    names = graph.nodes()
    host, inject = graph.op(names[1]), graph.op(names[2])
    assert isinstance(host, ops.HostDense) and isinstance(inject, ops.Quantize)
    current = _host_dense_reference(host.weight, host.bias, x)
    layer_in = [saturate(_round_half_away(c * s), inject.bits)
                for c, s in zip(current, inject.scale.tolist())]
    if inject.exp_bits:  # Loihi's bias encoding
        layer_in = [_loihi_bias(q, inject.mant_bits, inject.exp_bits) for q in layer_in]
    lifs = [n for n in names if isinstance(graph.op(n), ops.IntLIF)]
    state = {n: ([0] * graph.op(n).size, [0] * graph.op(n).size) for n in lifs}
    counts = [0] * graph.op(lifs[-1]).size
    membranes = {n: [] for n in lifs}
    for _ in range(graph.cycles):
        inputs = layer_in
        for n in lifs:
            op, (v, r) = graph.op(n), state[n]  # r: the spikes of the previous cycle
            src = graph.op(graph.source(n))
            if isinstance(src, ops.IntDense):
                inputs = int_dense(src, inputs)
            thresholds = op.threshold.tolist()
            if op.reset == "subtract":
                new_v = [saturate(decay(vi, op.decay) + ii - ri * t, op.v_bits)
                         for vi, ii, ri, t in zip(v, inputs, r, thresholds)]
            else:  # "zero"
                new_v = [saturate(decay((1 - ri) * vi, op.decay) + ii, op.v_bits)
                         for vi, ii, ri in zip(v, inputs, r)]
            new_s = [int(vi > t) for vi, t in zip(new_v, thresholds)]
            state[n], inputs = (new_v, new_s), new_s
            membranes[n].append(new_v)
        counts = [c + si for c, si in zip(counts, inputs)]
    head, scale = graph.op("head"), graph.op("head_scale")
    actions = [y * sc for y, sc in zip(int_dense(head, counts), scale.scale.tolist())]
    return actions, membranes


@pytest.mark.parametrize("reset", ["subtract", "zero"])
@pytest.mark.parametrize("target", ["loihi2", "cortex-m7"])
def test_numpy_int_is_bit_exact_to_the_integer_semantics(target, reset):
    graph = small_snn(cycles=6, reset=reset)
    int_graph, _, _ = quantize(graph, get_profile(target), _calibration(graph))
    assert {int_graph.op(n).reset for n in ("lif1", "lif2")} == {reset}
    assert bool(int_graph.op("fc1_inject").exp_bits) == (target == "loihi2")
    obs = _calibration(graph, 12)
    ours = numpy_ref.run(int_graph, obs, membranes=True)
    assert 0 < ours.spikes["lif2"].mean() < 1  # the counts vary: the head is exercised
    for b, x in enumerate(obs):
        actions, membranes = _python_int_reference(int_graph, x.tolist())
        assert ours.outputs[b].tolist() == actions, b
        for layer, trace in membranes.items():  # every integer step, not only the spikes
            assert ours.membranes[layer][:, b].tolist() == trace, (b, layer)


def test_host_dense_adds_in_the_stated_order_without_fma():
    """Rows where the order matters: 1 + 2^24 rounds to 2^24 before - 2^24 (0; the bias added
    last gives 1), and (1 + 2^-12)^2 rounds to 1 + 2^-11 before - 1 (2^-11; an FMA or float64
    gives 2^-11 + 2^-24). Oracle: _host_dense_reference, checked against those numbers."""
    weight = np.array([[2.0 ** 24, -2.0 ** 24, 0.0], [0.0, 0.0, 1 + 2.0 ** -12]], np.float32)
    bias = np.array([1.0, -1.0], np.float32)
    x = [1.0, 1.0, 1 + 2.0 ** -12]
    assert _host_dense_reference(weight, bias, x) == [0.0, 2.0 ** -11]
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(3))
    graph.add("fc", ops.HostDense(weight, bias), "x")
    graph.add("y", ops.Output(2), "fc")
    assert numpy_ref.run(graph, np.array([x])).outputs[0].tolist() == [0.0, 2.0 ** -11]


def test_quantize_never_mutates_its_input():
    graph = small_snn()
    before = {n: {k: v.copy() for k, v in ops.array_fields(graph.op(n)).items()}
              for n in graph.nodes()}
    text, attrs = graph.text(), dict(graph.attrs)
    quantize(graph, LOIHI2, _calibration(graph))
    assert graph.text() == text and graph.attrs == attrs
    for n in graph.nodes():
        for k, v in ops.array_fields(graph.op(n)).items():
            assert np.array_equal(v, before[n][k])


def test_integer_graph_tracks_the_float_graph_and_round_trips(tmp_path):
    graph = small_snn(cycles=8)
    obs = _calibration(graph)
    for profile in (LOIHI2, CORTEX_M7):
        int_graph, layers, notes = quantize(graph, profile, obs)
        error = np.abs(numpy_ref.run(int_graph, obs).outputs - numpy_ref.run(graph, obs).outputs)
        assert error.mean() < 0.05 and not notes
        assert {layer.node for layer in layers} >= {"fc1", "lif1", "fc2", "head"}
        back = serialize.load(serialize.save(int_graph, tmp_path / f"{profile.name}.snn"))
        assert back.op("fc2").weight.dtype == np.int8
        assert np.array_equal(numpy_ref.run(back, obs).outputs,
                              numpy_ref.run(int_graph, obs).outputs)


def test_loihi1_subtract_reset_needs_an_explicit_approximation():
    graph = small_snn()
    with pytest.raises(QuantizationError, match="loihi1 has no 'subtract' reset.*--allow-approx "
                                                "reset=zero"):
        quantize(graph, LOIHI1, _calibration(graph))
    int_graph, _, notes = quantize(graph, LOIHI1, _calibration(graph), {"reset": "zero"})
    assert int_graph.op("lif1").reset == "zero" and len(notes) == 2


def test_zero_range_layer_and_out_of_range_threshold_fail_clearly():
    graph = small_snn()
    zero = graph.map_ops(lambda n, op: ops.Dense(op.weight * 0, op.bias) if n == "fc2" else op)
    with pytest.raises(QuantizationError, match="node 'fc2': .*weights are all zero"):
        quantize(zero, LOIHI2, _calibration(graph))
    huge = graph.map_ops(lambda n, op: ops.LIF(op.size, op.beta, 1e12) if n == "lif2" else op)
    with pytest.raises(QuantizationError, match="node 'lif2': threshold 1000000000000.0"):
        quantize(huge, LOIHI2, _calibration(graph))


@pytest.mark.parametrize("limits,message", [
    (dict(neurons_per_core=4, cores_per_chip=3), "node 'lif1': the graph needs 4 cores, tight "
                                                 "has 3"),
    (dict(input_axons_per_core=6), "node 'lif2': fan-in 8 axons \\(from 'fc2'\\) exceeds 6 "
                                   "input axons per core of tight"),
    (dict(synapse_memory_bits=8 * 4), "node 'lif2': one neuron's 8 bytes of synapses exceed the "
                                      "4-byte synapse memory of a tight core"),
    (dict(output_axons_per_core=1, neurons_per_core=4), "node 'lif1': fan-out to 8 cores exceeds "
                                                        "1 output axons per core of tight"),
    (dict(threshold_mant_bits=3), "node 'lif1': threshold .* does not fit the 3-bit mantissa"),
])
def test_every_profile_limit_is_enforced_with_a_named_error(limits, message):
    graph = small_snn()
    int_graph, _, _ = quantize(graph, LOIHI2, _calibration(graph))
    tight = replace(LOIHI2, name="tight", **limits)
    with pytest.raises(SnnCompileError, match=message):
        check_design_rules(place(int_graph, tight), tight)


def test_design_rules_pass_for_the_real_targets_and_read_the_placement():
    graph = small_snn()
    for profile in (LOIHI2, CORTEX_M7):
        int_graph, _, _ = quantize(graph, profile, _calibration(graph))
        assert check_design_rules(place(int_graph, profile), profile) == {"lif1": 1, "lif2": 1}
        with pytest.raises(DesignRuleError, match="run place"):
            check_design_rules(int_graph, profile)


def test_relu_graphs_have_no_integer_form():
    from snncompile.ir.graph import Graph as G

    graph = G({"cycles": 1})
    graph.add("obs", ops.Input(2))
    graph.add("fc1", ops.Dense(np.ones((2, 2)), np.zeros(2)), "obs")
    graph.add("relu1", ops.ReLU(2), "fc1")
    graph.add("action", ops.Output(2), "relu1")
    with pytest.raises(QuantizationError, match="'relu1' \\(ReLU\\) has no integer form"):
        quantize(graph, LOIHI2, np.zeros((4, 2)))


def _inclusive_snn(compare: str, reset: str = "zero") -> Graph:
    """x -> fc (w = 1) -> LIF (beta 1/2, threshold 1, compare, reset) -> rate -> y, C = 4."""
    graph = Graph({"cycles": 4})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("lif", ops.LIF(1, 0.5, 1.0, reset, compare=compare), "fc")
    graph.add("rate", ops.RateReadout(1), "lif")
    graph.add("y", ops.Output(1), "rate")
    return graph


def test_a_neuron_firing_at_its_threshold_quantizes_to_one_below_it_where_encodable():
    """v >= T is v > T - 1 in integers: on cortex-m7, reset to zero, the spikes equal the float
    graph's where a membrane sits exactly on the threshold (x = 1: v = 1 at the first cycle,
    then 0 + 1 again: every cycle); Loihi's thresholds are multiples of 64, so T - 1 is refused
    by name, and so is >= with the subtract reset (a spike would subtract T - 1)."""
    obs = np.array([[1.0], [0.5], [2.0]])
    float_run = numpy_ref.run(_inclusive_snn(">="), obs)
    integer, _, notes = quantize(_inclusive_snn(">="), CORTEX_M7, obs)
    strict, _, _ = quantize(_inclusive_snn(">"), CORTEX_M7, obs)
    assert int(integer.op("lif").threshold[0]) == int(strict.op("lif").threshold[0]) - 1
    assert any("v > threshold - 1" in note for note in notes)
    ours = numpy_ref.run(integer, obs)
    assert np.array_equal(ours.spikes["lif"], float_run.spikes["lif"])
    assert float_run.spikes["lif"][:, 0, 0].tolist() == [1, 1, 1, 1]
    with pytest.raises(QuantizationError, match="node 'lif': fires at v >= threshold; loihi2"):
        quantize(_inclusive_snn(">="), LOIHI2, obs)
    with pytest.raises(QuantizationError, match="node 'lif': fires at v >= threshold and "
                                                "subtracts it"):
        quantize(_inclusive_snn(">=", "subtract"), CORTEX_M7, obs)


def test_a_network_of_integrators_alone_is_refused_as_such_on_the_mcu():
    """No spiking layer: not an ANN for the int8 path; the integrator needs spikes."""
    graph = Graph({"cycles": 1, "stream": True})
    graph.add("x", ops.Input(2))
    graph.add("fc", ops.Dense(np.eye(2), np.zeros(2)), "x")
    graph.add("li", ops.LI(2, 0.5), "fc")
    graph.add("y", ops.Output(2), "li")
    with pytest.raises(QuantizationError, match="leaky integrator \\(LI\\) fed by one Dense of "
                                                "a spiking layer"):
        quantize(graph, CORTEX_M7, np.ones((4, 2)))


def test_a_biased_dense_into_an_integrator_keeps_its_bias_at_the_integrators_scale():
    """x -> fc -> LIF -> fc_li (0.3 I, bias 0.5) -> LI(0.8), a stream: with its spikes and a
    constant drive of 0.5 a step, the integrator settles near (0.5 + 0.3 rate) / 0.2; the
    integer graph (IntDense adds its bias after the shift) tracks the float one within its
    decay's rounding, on both families. By hand: the LIF (v = 0.5 v + 0.75, subtract) spikes
    every third step, so the integrator's mean is (0.5 + 0.3 / 3) / (1 - 0.8) = 3."""
    graph = Graph({"cycles": 1, "stream": True})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("lif", ops.LIF(1, 0.5, 1.0), "fc")
    graph.add("fc_li", ops.Dense(np.full((1, 1), 0.3), np.full(1, 0.5)), "lif")
    graph.add("li", ops.LI(1, 0.8), "fc_li")
    graph.add("y", ops.Output(1), "li")
    x = np.full((1, 200, 1), 0.75)
    float_out = numpy_ref.run(graph, x).outputs[0, -50:, 0]
    assert abs(float_out.mean() - 3.0) < 0.01
    for profile in (CORTEX_M7, LOIHI2):
        integer, _, _ = quantize(graph, profile, x[0], stream_steps=200)
        ours = numpy_ref.run(integer, x).outputs[0, -50:, 0]
        assert np.abs(ours - float_out).max() < 0.01, profile.name
