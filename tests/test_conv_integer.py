"""Integer convolution and pooling (issue 30): IntConv2d and IntSumPool2d by hand and against
torch, and the NIR paper's N-MNIST network compiled for an integer target.

Oracles: hand-computed windows (padding, stride, groups, a negative shift's floor, the
current's wrap), torch's F.conv2d on small integers (exact in float64), and the float graph
(the integer graph flies the float one within its quantization).
"""

from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from snncompile import backends
from snncompile.api import compile_graph
from snncompile.backends.c import mcu
from snncompile.cli import main
from snncompile.errors import SnnCompileError
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops, serialize, spatial
from snncompile.ir.graph import Graph
from snncompile.ir.neurons import IntMultiSpikeLIF, MultiSpikeLIF
from snncompile.ir.nir_io import import_nir

CNN = Path(__file__).parent / "nir_paper" / "cnn_sinabs.nir"
X3 = np.array([[1, 0, 2], [0, 1, 0], [3, 0, 1]])


def _conv(in_shape, weight, bias, shift, bits, **geometry) -> ops.IntConv2d:
    return ops.IntConv2d(in_shape, np.asarray(weight, np.int8), np.asarray(bias, np.int64),
                         shift, bits, **geometry)


@pytest.mark.parametrize("op,x,expected,wrapped", [
    # windows [[1,0],[0,1]], [[0,2],[1,0]], [[0,1],[3,0]], [[1,0],[0,1]] of the 2x2 kernel
    # 1 2 / 3 4: 5, 7, 11, 5; shifted left once, + 5: 15, 19, 27, 15; 5 bits wrap 19 and 27
    (_conv((1, 3, 3), [[[[1, 2], [3, 4]]]], [5], 1, 5), X3, [15, 19 - 32, 27 - 32, 15], 2),
    # padding 1, stride 2: windows [[0,0],[0,1]], [[0,0],[0,2]], [[0,0],[0,3]], [[1,0],[0,1]]
    (_conv((1, 3, 3), [[[[1, 2], [3, 4]]]], [0], 0, 16, stride=(2, 2), padding=(1, 1)), X3,
     [4, 8, 12, 5], 0),
    # two groups, 1x1 kernels 2 and -3, shift -1 floors: -3 / 2 -> -2
    (_conv((2, 2, 2), [[[[2]]], [[[-3]]]], [0, 0], -1, 16, groups=2),
     np.array([[[1, 2], [3, 4]], [[1, 0], [0, 1]]]), [1, 2, 3, 4, -2, 0, 0, -2], 0),
])
def test_integer_convolution_by_hand(op, x, expected, wrapped):
    y, wraps = fx.int_conv2d(x.reshape(1, -1), op)
    assert y[0].tolist() == expected and wraps == wrapped


def test_integer_sum_pool_by_hand():
    op = ops.IntSumPool2d((1, 4, 4), (2, 2), (2, 2))
    counts = np.arange(16).reshape(1, -1)
    assert spatial.pool2d(counts, op)[0].tolist() == [10, 18, 42, 50]
    assert spatial.pool2d(counts, op).dtype == np.int64


@pytest.mark.parametrize("cin,cout,kernel,stride,padding,dilation,groups", [
    (2, 4, (5, 5), (2, 2), (1, 1), (1, 1), 1),
    (4, 6, (3, 2), (2, 1), (2, 0), (2, 1), 2),
])
def test_integer_convolution_equals_torch_on_integers(cin, cout, kernel, stride, padding,
                                                      dilation, groups):
    rng = np.random.default_rng(5)
    weight = rng.integers(-127, 128, (cout, cin // groups, *kernel))
    bias = rng.integers(-1000, 1000, cout)
    x = rng.integers(0, 4, (3, cin, 12, 11))  # spike counts
    op = _conv((cin, 12, 11), weight, bias, 2, 32, stride=stride, padding=padding,
               dilation=dilation, groups=groups)
    ours, _ = fx.int_conv2d(x.reshape(3, -1), op)
    theirs = F.conv2d(torch.tensor(x, dtype=torch.float64), torch.tensor(weight * 4.0),
                      torch.tensor(bias, dtype=torch.float64), stride, padding, dilation, groups)
    assert np.array_equal(ours, theirs.numpy().reshape(3, -1).astype(np.int64))


def _streams(batch: int, steps: int, density: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(11)
    return (rng.random((batch, steps, 2 * 34 * 34)) < density).astype(np.float64)


@pytest.fixture(scope="module")
def cnn_for_the_mcu():
    graph = import_nir(CNN, convention="sinabs")
    int_graph, report = compile_graph(graph, "cortex-m7", _streams(4, 40))
    return graph, int_graph, report


def test_the_nir_papers_cnn_compiles_for_the_mcu_per_channel(cnn_for_the_mcu):
    graph, int_graph, report = cnn_for_the_mcu
    kinds = {type(int_graph.op(n)).__name__ for n in int_graph.nodes()}
    assert {"IntConv2d", "IntSumPool2d", "IntMultiSpikeLIF"} <= kinds and "Flatten" not in kinds
    first = int_graph.op("1")
    assert isinstance(first, IntMultiSpikeLIF)
    assert np.array_equal(first.v_min, -first.threshold)  # the floor at -threshold, per neuron
    # per-channel scales: the 16 channels of layer 0 keep 16 thresholds, each over 256 neurons
    assert len(np.unique(first.threshold)) > 1
    assert all(len(np.unique(first.threshold[c * 256:(c + 1) * 256])) == 1 for c in range(16))
    # every layer's kernels or weights in the MCU's memory report (int8: as the C stores them)
    stored = {seg["node"]: seg["synapse_bytes"] for seg in report["placement"]["cores"]}
    assert stored == {"1": 800, "3": 2304, "6": 1152, "10": 32768, "12": 2560}
    layers = {layer["node"]: layer for layer in report["layers"]}
    assert layers["0"]["kind"] == "convolution" and layers["0"]["weight_range_use"] == 1.0
    assert layers["0_events"]["kind"] == "input events"  # N-MNIST frames: event counts


def test_the_integer_cnn_spikes_as_the_float_one_within_its_quantization(cnn_for_the_mcu):
    graph, int_graph, _ = cnn_for_the_mcu
    streams = _streams(8, 100)
    ours = backends.run("numpy-int", int_graph, streams, record=("spikes",))
    float_run = backends.run("numpy", graph, streams, record=("spikes",))
    for name in ("1", "3", "6", "10", "12"):
        total, reference = ours.spikes[name].sum(), float_run.spikes[name].sum()
        assert abs(total - reference) <= 0.05 * reference, name
    # the class read from the summed output counts
    assert (ours.outputs.sum(axis=1).argmax(1) == float_run.outputs.sum(axis=1).argmax(1)).mean() \
        >= 0.75


def test_the_integer_cnn_in_c_is_bit_exact_with_numpy_int(cnn_for_the_mcu):
    """The emitted C on the host: event-driven convolutions (every input event scatters its
    kernel taps), window sums, multi-spike neurons with their counts, int64 sums."""
    _, int_graph, _ = cnn_for_the_mcu
    streams = _streams(3, 30)
    ours = backends.run("c", int_graph, streams)  # each stream's 30 steps, the state carried
    oracle = backends.run("numpy-int", int_graph, streams)
    assert np.array_equal(ours.outputs, oracle.outputs) and oracle.outputs.sum() > 0
    # every layer's counts and membranes (the C traces one control step: a stream's first)
    first = _streams(6, 1, density=0.3)[:, 0]
    ours = backends.run("c", int_graph, first, record=("spikes", "membranes"))
    oracle = backends.run("numpy-int", int_graph, first, record=("spikes", "membranes"))
    for name in ("1", "3", "6", "10", "12"):
        assert np.array_equal(ours.spikes[name], oracle.spikes[name]), name
        assert np.array_equal(ours.membranes[name], oracle.membranes[name]), name
    assert oracle.spikes["3"].max() > 1  # counts, not one-bit spikes


def test_a_chip_without_the_cnns_neurons_refuses_it_by_node(cnn_for_the_mcu, tmp_path):
    graph, int_graph, _ = cnn_for_the_mcu
    with pytest.raises(SnnCompileError, match="node '1': loihi1 has no 'multispike-lif' "
                                              "neurons"):
        compile_graph(graph, "loihi1", _streams(2, 10))
    loaded = serialize.load(serialize.save(int_graph, tmp_path / "cnn_m7.snn"))
    assert np.array_equal(backends.run("numpy-int", loaded, _streams(2, 5)).outputs,
                          backends.run("numpy-int", int_graph, _streams(2, 5)).outputs)


def _average_pooled() -> Graph:
    """events (1 x 4 x 4) -> Conv2d 2x2 -> multi-spike IF -> AvgPool2d 2x2 -> Dense -> IF."""
    graph = Graph({"cycles": 1, "stream": True})
    graph.add("x", ops.Input(16))
    graph.add("conv", ops.Conv2d((1, 4, 4), np.full((2, 1, 2, 2), 0.5), np.zeros(2),
                                 padding=(1, 1)), "x")
    graph.add("if1", MultiSpikeLIF(50, 1.0, 1.0, -1.0), "conv")
    graph.add("pool", ops.SumPool2d((2, 5, 5), (2, 2), (2, 2), average=True), "if1")
    graph.add("flat", ops.Flatten(8), "pool")
    graph.add("fc", ops.Dense(np.ones((3, 8)), np.zeros(3)), "flat")
    graph.add("if2", MultiSpikeLIF(3, 1.0, 1.0, -1.0), "fc")
    graph.add("y", ops.Output(3), "if2")
    return graph


def test_a_conv_of_real_valued_inputs_or_an_average_pool_is_refused_by_node():
    graph = import_nir(CNN, convention="sinabs")
    with pytest.raises(SnnCompileError, match="node '0': .*event counts"):
        compile_graph(graph, "cortex-m7", _streams(2, 10) * 0.5)
    events = (np.random.default_rng(1).random((2, 6, 16)) < 0.5).astype(float)
    assert backends.run("numpy", _average_pooled(), events).outputs.sum() > 0
    with pytest.raises(SnnCompileError, match="node 'pool': an average pool divides"):
        compile_graph(_average_pooled(), "cortex-m7", events)


@pytest.mark.skipif(bool(mcu.missing_tools()), reason=f"the Cortex-M7 check needs {mcu.PACKAGES}")
def test_the_integer_cnn_runs_bit_exact_on_the_emulated_cortex_m7(cnn_for_the_mcu, tmp_path):
    """`snncompile mcu` on the emitted CNN: its self-test (one 8-step event stream, the state
    carried) equal to numpy-int under QEMU; instructions per timestep, the worst case (every
    neuron firing, every input an event), flash and RAM against the STM32H743's."""
    _, int_graph, _ = cnn_for_the_mcu
    np.save(tmp_path / "frames.npy", _streams(1, 8)[0])  # the self-test: one event stream
    serialize.save(int_graph, tmp_path / "cnn_m7.snn")
    assert main(["emit-c", str(tmp_path / "cnn_m7.snn"), "-o", str(tmp_path / "c"),
                 "--selftest-obs", str(tmp_path / "frames.npy")]) == 0
    result = mcu.report(tmp_path / "c", control_hz=10.0)
    assert result["selftest_mismatches"] == 0 and result["verdict"] == "PASS"
    assert len(result["instructions_each_step"]) == 8
    assert result["instructions_worst_case"] > result["instructions_max"] > 0
    assert result["worst_case"].startswith("every neuron spiking")
    assert 0 < result["flash_bytes"] < mcu.FLASH_BYTES and 0 < result["ram_bytes"] < mcu.RAM_BYTES


def test_emit_c_takes_the_self_tests_stream_and_refuses_other_shapes(cnn_for_the_mcu, tmp_path,
                                                                     capsys):
    """--selftest-obs: a stream graph's self-test is one stream (T, inputs); rows of several
    streams are refused in one line, nothing written."""
    _, int_graph, _ = cnn_for_the_mcu
    path = serialize.save(int_graph, tmp_path / "cnn_m7.snn")
    np.save(tmp_path / "frames.npy", _streams(1, 3)[0])
    np.save(tmp_path / "two.npy", _streams(2, 3))
    assert main(["emit-c", str(path), "-o", str(tmp_path / "c"), "--selftest-obs",
                 str(tmp_path / "frames.npy")]) == 0
    source = (tmp_path / "c" / "snn_policy.c").read_text()
    assert "static const float selftest_obs[3][2312]" in source
    assert main(["emit-c", str(path), "-o", str(tmp_path / "bad"), "--selftest-obs",
                 str(tmp_path / "two.npy")]) == 2
    assert "the self-test is one stream (T, 2312)" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
