"""Convolution and pooling (issue 30, first part: the float ops, the numpy reference, NIR and
the lowering of torch / snnTorch Sequentials).

Oracles: torch's F.conv2d and F.avg_pool2d for the ops' arithmetic (stride, padding, dilation,
groups), and Norse 1.1.0 running the NIR paper's N-MNIST network (tests/nir_paper/
cnn_sinabs.nir, exported by Sinabs) itself: imported with --convention norse, the numpy
backend's spikes equal Norse's at every timestep, in the first spiking layer and at the output;
and snnTorch's Leaky stepped by hand through a Sequential with Conv2d and AvgPool2d.
"""

from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from snncompile import backends
from snncompile.cli import main
from snncompile.errors import SnnCompileError
from snncompile.ir import ops, serialize, spatial
from snncompile.ir.nir_io import export_nir, import_nir

CNN = Path(__file__).parent / "nir_paper" / "cnn_sinabs.nir"


@pytest.mark.parametrize("cin,cout,kernel,stride,padding,dilation,groups,rows,cols", [
    (2, 16, (5, 5), (2, 2), (1, 1), (1, 1), 1, 34, 34),  # the N-MNIST network's first layer
    (16, 8, (3, 3), (1, 1), (1, 1), (1, 1), 1, 8, 8),
    (4, 6, (3, 2), (2, 1), (2, 0), (2, 1), 2, 11, 9),
    (3, 3, (1, 3), (1, 2), (0, 1), (1, 1), 3, 7, 8),  # depthwise
])
def test_conv2d_computes_torchs_cross_correlation(cin, cout, kernel, stride, padding, dilation,
                                                  groups, rows, cols):
    rng = np.random.default_rng(0)
    weight, bias = rng.normal(size=(cout, cin // groups, *kernel)), rng.normal(size=cout)
    op = ops.Conv2d((cin, rows, cols), weight, bias, stride, padding, dilation, groups)
    x = rng.normal(size=(5, cin * rows * cols))
    theirs = F.conv2d(torch.tensor(x).reshape(5, cin, rows, cols), torch.tensor(weight),
                      torch.tensor(bias), stride, padding, dilation, groups)
    assert op.out_shape == tuple(theirs.shape[1:])
    np.testing.assert_allclose(spatial.conv2d(x, op), theirs.reshape(5, -1).numpy(),
                               rtol=0, atol=1e-12)
    spikes = (rng.random(x.shape) < 0.2).astype(np.float64)
    by_hand = F.conv2d(torch.tensor(spikes).reshape(5, cin, rows, cols), torch.ones_like(
        torch.tensor(weight)), None, stride, padding, dilation, groups)  # inputs per window
    assert spatial.synaptic_events(spikes, op) == int(by_hand.sum())


@pytest.mark.parametrize("average", [False, True])
def test_pooling_sums_or_averages_each_window_as_torch(average):
    rng = np.random.default_rng(1)
    op = ops.SumPool2d((3, 9, 8), (2, 3), (2, 2), (1, 1), average)
    x = rng.normal(size=(4, 3 * 9 * 8))
    mean = F.avg_pool2d(torch.tensor(x).reshape(4, 3, 9, 8), (2, 3), (2, 2), (1, 1),
                        count_include_pad=True)
    expected = mean if average else mean * 6
    assert op.out_shape == tuple(mean.shape[1:])
    np.testing.assert_allclose(spatial.pool2d(x, op), expected.reshape(4, -1).numpy(),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("build,message", [
    (lambda: ops.Conv2d((3, 8, 8), np.ones((4, 2, 3, 3)), np.zeros(4)), "groups 1 does not"),
    (lambda: ops.Conv2d((2, 4, 4), np.ones((4, 2, 5, 5)), np.zeros(4)), "leaves no output"),
    (lambda: ops.Conv2d((2, 8, 8), np.ones((4, 2, 3, 3)), np.zeros(3)), "bias shape"),
    (lambda: ops.Conv2d((2, 8), np.ones((4, 2, 3, 3)), np.zeros(4)), "in_shape must be"),
    (lambda: ops.SumPool2d((2, 8, 8), (2, 2), (0, 2)), "stride must be at least 1"),
])
def test_bad_geometry_is_refused_naming_the_field(build, message):
    with pytest.raises(ops.OpError, match=message):
        build()


def _streams(batch: int = 3, steps: int = 25, density: float = 0.15) -> np.ndarray:
    """Seeded event frames (batch, steps, 2 x 34 x 34): the polarity channels of N-MNIST."""
    rng = np.random.default_rng(7)
    return (rng.random((batch, steps, 2 * 34 * 34)) < density).astype(np.float64)


def _norse_run(path: Path, streams: np.ndarray) -> dict:
    """Norse's own run of a NIR file (from_nir, its dt 1e-3), one stream at a time (its
    Flatten flattens from the batch dimension): outputs and the first IF layer's spikes."""
    import nir
    import norse.torch

    module = norse.torch.from_nir(nir.read(path), dt=1e-3)
    batch, steps = streams.shape[:2]
    outputs, first = np.zeros((batch, steps, 10)), np.zeros((steps, batch, 16 * 16 * 16))
    with torch.no_grad():
        for b in range(batch):
            state = None
            for t in range(steps):
                x = torch.as_tensor(streams[b, t].reshape(1, 2, 34, 34), dtype=torch.float32)
                out, state = module(x, state)
                outputs[b, t], first[t, b] = out.reshape(-1), state.cache["1"].reshape(-1)
    return {"outputs": outputs, "first": first}


def test_the_nir_papers_cnn_equals_norses_own_run_of_the_file(tmp_path):
    pytest.importorskip("norse", reason="needs the norse package (make test installs "
                                        "norse==1.1.0 --no-deps)")
    streams = _streams()
    graph = import_nir(CNN, convention="norse")
    assert [type(graph.op(n)).__name__ for n in ("0", "4", "8")] == ["Conv2d", "SumPool2d",
                                                                     "Flatten"]
    ours = backends.run("numpy", graph, streams, record=("spikes",))
    theirs = _norse_run(CNN, streams)
    assert np.array_equal(ours.spikes["1"], theirs["first"])
    assert np.array_equal(ours.outputs, theirs["outputs"])
    assert ours.spikes["1"].sum() > 10_000 and ours.outputs.sum() > 0  # it spikes
    # our NIR export of it: plain readers (Norse) run it as the file
    export_nir(graph, tmp_path / "back.nir")
    assert np.array_equal(_norse_run(tmp_path / "back.nir", streams)["outputs"],
                          theirs["outputs"])


def test_the_cnn_round_trips_through_nir_and_graph_files(tmp_path):
    graph = import_nir(CNN, convention="norse")
    streams = _streams(2, 6)
    expected = backends.run("numpy", graph, streams).outputs
    again = import_nir(export_nir(graph, tmp_path / "cnn.nir"))
    loaded = serialize.load(serialize.save(graph, tmp_path / "cnn.snn"))
    for other in (again, loaded):
        assert other.nodes() == graph.nodes()
        assert np.array_equal(other.op("0").weight, graph.op("0").weight)
        assert other.op("0").in_shape == (2, 34, 34) and other.op("4").kernel_size == (2, 2)
        assert np.array_equal(backends.run("numpy", other, streams).outputs, expected)
    import nir

    plain = nir.read(tmp_path / "cnn.nir")
    assert list(plain.nodes["input"].input_type["input"]) == [2, 34, 34]
    assert plain.nodes["1"].v_threshold.shape == (16, 16, 16)


def test_nirs_own_convention_folds_the_if_gain_into_the_convolution():
    """Under NIR's ODE an IF integrates r dt I: dt = 1e-4 folds 1e-4 into each Conv2d."""
    graph = import_nir(CNN)
    norse = import_nir(CNN, convention="norse")  # Norse's IAF: v += I
    # the file's r is float32, so is the folded gain
    np.testing.assert_allclose(graph.op("0").weight, 1e-4 * norse.op("0").weight, rtol=1e-6)


def test_the_float_cnn_in_c_is_bit_exact_with_the_fixed_order_reference():
    """The float C (event scatter, float32, no FMA) against numpy-f32-seq, whose fixed order
    it defines (fixedpoint.conv2d_float32, pool2d_float32), and near numpy-f32 (BLAS)."""
    graph = import_nir(CNN, convention="norse")
    streams = _streams(2, 8)
    ours = backends.run("c", graph, streams).outputs
    assert np.array_equal(ours, backends.run("numpy-f32-seq", graph, streams).outputs)
    assert ours.sum() > 0
    first = _streams(3, 1)[:, 0]  # the traces of one step: every layer's spikes, membranes
    c = backends.run("c", graph, first, record=("spikes", "membranes"))
    seq = backends.run("numpy-f32-seq", graph, first, record=("spikes", "membranes"))
    for name in ("1", "3", "6", "10", "12"):
        assert np.array_equal(c.spikes[name], seq.spikes[name]), name
        assert np.array_equal(c.membranes[name], seq.membranes[name]), name
    blas = backends.run("numpy-f32", graph, first, record=("membranes",)).membranes["1"]
    np.testing.assert_allclose(seq.membranes["1"], blas, atol=1e-5)


@pytest.mark.parametrize("seed", range(0, 20, 3))
def test_random_float_conv_graphs_in_c_equal_the_fixed_order_reference(seed):
    from tests.graphs import extreme_events, random_conv_case

    graph, calibration = random_conv_case(seed)
    events = extreme_events(calibration, seed)  # up to 1e6 events, +-inf, NaN
    assert np.array_equal(backends.run("c", graph, events).outputs,
                          backends.run("numpy-f32-seq", graph, events).outputs, equal_nan=True)


def test_the_cnn_in_norses_reading_compiles_and_simulates_on_loihi1(tmp_path, capsys):
    """One-bit IF neurons with a reset to zero: Loihi 1's own compartments run the CNN."""
    graph = import_nir(CNN, convention="norse")
    path = serialize.save(graph, tmp_path / "cnn.snn")
    np.save(tmp_path / "calib.npy", _streams(4, 3))
    assert main(["compile", str(path), "--target", "loihi1", "--calibration",
                 str(tmp_path / "calib.npy"), "-o", str(tmp_path / "l1.snn")]) == 0
    assert main(["simulate", str(tmp_path / "l1.snn"), "--input", str(tmp_path / "calib.npy"),
                 "--verify"]) == 0
    assert "PASS: 4 of 4 streams bit-identical to numpy-int" in capsys.readouterr().out


def _snntorch_conv_net():
    import snntorch

    torch.manual_seed(3)
    net = torch.nn.Sequential(
        torch.nn.Conv2d(2, 6, 3, stride=2, padding=1), snntorch.Leaky(beta=0.9),
        torch.nn.AvgPool2d(2), torch.nn.Conv2d(6, 4, 3, padding=1, groups=2),
        snntorch.Leaky(beta=0.8), torch.nn.Flatten(), torch.nn.Linear(4 * 4 * 4, 5),
        snntorch.Leaky(beta=0.95))
    with torch.no_grad():  # weights that make every layer spike
        for module in net:
            if isinstance(module, (torch.nn.Conv2d, torch.nn.Linear)):
                torch.nn.init.normal_(module.weight, 0.0, 0.6)
    return net


def _snntorch_rates(net, x: np.ndarray, cycles: int, dtype=torch.float32) -> np.ndarray:
    """The oracle: the Sequential's modules stepped by hand for C cycles of the held input,
    each Leaky with its own membrane, the last layer's spike rate. In float64 the net is
    .double() and each Leaky's spikes (float32 in snnTorch: 0 or 1, exact) go on as float64."""
    import snntorch

    mems, total = {}, 0.0
    with torch.no_grad():
        for _ in range(cycles):
            h = torch.as_tensor(x, dtype=dtype).reshape(len(x), 2, 16, 16)
            for i, module in enumerate(net):
                if isinstance(module, snntorch.Leaky):
                    h, mems[i] = module(h, mems.get(i, module.reset_mem()))
                    h = h.to(dtype)
                else:
                    h = module(h)
            total = total + h
    return (total / cycles).numpy()


def test_an_snntorch_conv_net_lowers_to_the_network_snntorch_runs():
    """Two Conv2d (stride, padding, groups), Leaky, AvgPool2d, Flatten, Linear: the lowered
    graph's rates equal snnTorch's within 1e-6 at every output in float64 (numpy against the
    net in double), and in float32 (numpy-f32 against snnTorch as it runs) on > 99 % of them (a
    spike flips only where a membrane sits within float32 rounding of the threshold)."""
    from snncompile.lower.torch_seq import lower_sequential

    net, cycles = _snntorch_conv_net(), 8
    rng = np.random.default_rng(2)
    x = rng.random((40, 2 * 16 * 16)) * 2
    graph = lower_sequential(net, 2 * 16 * 16, cycles, input_shape=(2, 16, 16))
    assert graph.op("conv0").out_shape == (6, 8, 8) and graph.op("pool2").out_shape == (6, 4, 4)
    theirs = _snntorch_rates(net.double(), x, cycles, torch.float64)
    assert 0.05 < theirs.mean() < 0.95
    assert np.abs(backends.run("numpy", graph, x).outputs - theirs).max() <= 1e-6
    ours = backends.run("numpy-f32", graph, x).outputs
    theirs = _snntorch_rates(net.float(), x, cycles)
    assert np.mean(np.abs(ours - theirs) < 1e-6) > 0.99


def test_lowering_refuses_what_it_cannot_compute_by_module():
    from snncompile.lower.torch_seq import lower_sequential

    cases = [(torch.nn.Sequential(torch.nn.MaxPool2d(2)), (1, 4, 4), "no spike-preserving"),
             (torch.nn.Sequential(torch.nn.Conv2d(1, 2, 3)), None, "needs image-shaped input"),
             (torch.nn.Sequential(torch.nn.AvgPool2d(2, ceil_mode=True)), (1, 5, 5),
              "ceil_mode"),
             (torch.nn.Sequential(torch.nn.Conv2d(1, 2, 3, padding="same")), (1, 6, 6),
              "padding 'same'")]
    for model, shape, message in cases:
        size = int(np.prod(shape)) if shape else 16
        with pytest.raises(SnnCompileError, match=message):
            lower_sequential(model, size, input_shape=shape)
    with pytest.raises(SnnCompileError, match="holds 12 values, not obs_size 10"):
        lower_sequential(torch.nn.Sequential(torch.nn.Flatten()), 10, input_shape=(3, 2, 2))


def test_a_flatten_of_the_input_or_before_a_readout_runs_in_the_float_c():
    """Flatten moves nothing: the C reads its input's array (the observation, a neuron
    layer's values) wherever it is consumed."""
    from snncompile.ir.graph import Graph

    graph = Graph({"cycles": 3})
    graph.add("x", ops.Input(4))
    graph.add("flat", ops.Flatten(4), "x")
    graph.add("fc", ops.Dense(np.array([[1.0, -0.5, 0.25, 2.0]] * 3), np.zeros(3)), "flat")
    graph.add("lif", ops.LIF(3, 0.9, 0.5), "fc")
    graph.add("flat2", ops.Flatten(3), "lif")
    graph.add("rate", ops.RateReadout(3), "flat2")
    graph.add("y", ops.Output(3), "rate")
    obs = np.random.default_rng(4).normal(0, 1, (6, 4))
    ours = backends.run("c", graph, obs).outputs
    assert np.array_equal(ours, backends.run("numpy-f32-seq", graph, obs).outputs)
    assert ours.sum() > 0


@pytest.mark.parametrize("channels,length,out,kernel,stride,padding,dilation", [
    (4, 13, 6, 3, 2, 1, 2),
    (2, 9, 3, 5, 1, "same", 1),
])
def test_nirs_conv1d_imports_as_torchs_conv1d_computes(tmp_path, channels, length, out, kernel,
                                                      stride, padding, dilation):
    """NIR's Conv1d becomes a Conv2d over one-row images: F.conv1d's outputs (float64), and
    it survives export and import."""
    import nir

    rng = np.random.default_rng(3)
    weight = rng.normal(size=(out, channels, kernel)).astype(np.float32)
    bias = rng.normal(size=out).astype(np.float32)
    pad = (kernel - 1) // 2 if padding == "same" else padding
    out_len = (length + 2 * pad - dilation * (kernel - 1) - 1) // stride + 1
    nodes = {"input": nir.Input(input_type={"input": np.array([channels, length])}),
             "conv": nir.Conv1d(input_shape=length, weight=weight, stride=stride,
                                padding=padding, dilation=dilation, groups=1, bias=bias),
             "output": nir.Output(output_type={"output": np.array([out, out_len])})}
    nir.write(tmp_path / "c1.nir", nir.NIRGraph(nodes=nodes, edges=[("input", "conv"),
                                                                    ("conv", "output")]))
    with pytest.warns(UserWarning, match="Conv1d computed as a Conv2d over one-row images"):
        graph = import_nir(tmp_path / "c1.nir")
    assert graph.op("conv").in_shape == (channels, 1, length)
    x = rng.normal(size=(5, channels * length))
    theirs = F.conv1d(torch.tensor(x.reshape(5, channels, length)),
                      torch.tensor(weight, dtype=torch.float64),
                      torch.tensor(bias, dtype=torch.float64), stride, pad, dilation)
    ours = backends.run("numpy", graph, x).outputs
    np.testing.assert_allclose(ours, theirs.numpy().reshape(5, -1), rtol=0, atol=1e-12)
    # its 1 x k kernel is one NIR 1.0.8 cannot type as a Conv2d: refused in one line, the
    # graph file keeps it
    with pytest.raises(SnnCompileError, match="node 'conv': nir .* types this Conv2d's output"):
        export_nir(graph, tmp_path / "back.nir")
    assert not (tmp_path / "back.nir").exists()
    loaded = serialize.load(serialize.save(graph, tmp_path / "c1.snn"))
    assert np.array_equal(backends.run("numpy", loaded, x).outputs, ours)


def test_an_snntorch_conv1d_net_lowers_to_the_network_snntorch_runs():
    """nn.Conv1d (stride, padding, dilation) -> Leaky -> Flatten -> Linear -> Leaky over a
    3 x 20 signal: rates equal snnTorch's (the net in float64) at every output."""
    import snntorch

    from snncompile.lower.torch_seq import lower_sequential

    torch.manual_seed(5)
    net = torch.nn.Sequential(torch.nn.Conv1d(3, 4, 3, stride=2, padding=1, dilation=2),
                              snntorch.Leaky(beta=0.9), torch.nn.Flatten(),
                              torch.nn.Linear(4 * 9, 3), snntorch.Leaky(beta=0.8))
    with torch.no_grad():
        for module in (net[0], net[3]):
            torch.nn.init.normal_(module.weight, 0.0, 0.8)
    graph = lower_sequential(net, 60, 6, input_shape=(3, 20))
    assert graph.op("conv0").out_shape == (4, 1, 9)
    x = np.random.default_rng(1).random((16, 60)) * 2
    net = net.double()
    mems, total = {}, 0.0
    with torch.no_grad():
        for _ in range(6):
            h = torch.as_tensor(x).reshape(16, 3, 20)
            for i, module in enumerate(net):
                if isinstance(module, snntorch.Leaky):
                    h, mems[i] = module(h, mems.get(i, module.reset_mem()))
                    h = h.double()
                else:
                    h = module(h)
            total = total + h
    theirs = (total / 6).numpy()
    assert 0.05 < theirs.mean() < 0.95
    assert np.abs(backends.run("numpy", graph, x).outputs - theirs).max() <= 1e-6
