"""Quantization to integer graphs: golden IntLIF trajectories, bit-exactness against plain
Python integers, no mutation, profile limits and clear failures."""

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
from snncompile.ir.fixedpoint import encode_mant_exp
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


def _python_int_reference(graph: Graph, x: list[float]) -> list[float]:
    """The integer ops' docstrings, executed with Python ints one neuron at a time."""
    def decay(v, d):
        magnitude = (abs(v) * (4096 - d)) >> 12
        return magnitude if v >= 0 else -magnitude

    def wrap(v, bits):
        return ((v + (1 << (bits - 1))) % (1 << bits)) - (1 << (bits - 1))

    names = graph.nodes()
    host, inject = graph.op(names[1]), graph.op(names[2])
    current = [float(np.float32(sum(np.float32(w) * np.float32(xi) for w, xi in
                                    zip(row, x)) + np.float32(b)))
               for row, b in zip(host.weight, host.bias)]
    layer_in = [int(np.sign(c * s) * np.floor(abs(c * s) + 0.5))
                for c, s in zip(current, inject.scale)]
    if inject.exp_bits:  # Loihi's bias encoding (its own hypothesis tests are in test_fixedpoint)
        mant, exp = encode_mant_exp(np.array(layer_in), inject.mant_bits, inject.exp_bits)
        layer_in = [m << e for m, e in zip(mant.tolist(), exp.tolist())]
    lifs = [n for n in names if isinstance(graph.op(n), ops.IntLIF)]
    state = {n: ([0] * graph.op(n).size, [0] * graph.op(n).size) for n in lifs}
    counts = [0] * graph.op(lifs[-1]).size
    for _ in range(graph.cycles):
        inputs = layer_in
        for n in lifs:
            op, (v, s) = graph.op(n), state[n]
            src = graph.op(graph.source(n))
            if isinstance(src, ops.IntDense):
                inputs = [wrap((sum(int(w) * si for w, si in zip(row, inputs)) << src.shift)
                               + int(b), src.current_bits) for row, b in zip(src.weight, src.bias)]
            limit = (1 << (op.v_bits - 1)) - 1
            new_v = [max(-limit, min(limit, decay(vi, op.decay) + ii - si * int(t)))
                     for vi, ii, si, t in zip(v, inputs, s, op.threshold)]
            new_s = [int(vi > int(t)) for vi, t in zip(new_v, op.threshold)]
            state[n], inputs = (new_v, new_s), new_s
        counts = [c + si for c, si in zip(counts, inputs)]
    head, scale = graph.op("head"), graph.op("head_scale")
    return [(sum(int(w) * c for w, c in zip(row, counts)) + int(b)) * sc
            for row, b, sc in zip(head.weight, head.bias, scale.scale)]


@pytest.mark.parametrize("target", ["loihi2", "cortex-m7"])
def test_numpy_int_is_bit_exact_to_the_integer_semantics(target):
    graph = small_snn(cycles=6)
    int_graph, _, _ = quantize(graph, get_profile(target), _calibration(graph))
    obs = _calibration(graph, 12)
    ours = numpy_ref.run(int_graph, obs).outputs
    for row, x in zip(ours, obs):
        assert row.tolist() == _python_int_reference(int_graph, x.tolist())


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
