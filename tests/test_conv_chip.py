"""Convolutions on the chip model (issue 30): kernels placed onto cores, each spike's fan-out
as the chip routes it, and the NIR paper's N-MNIST network on loihi2 and spinnaker2.

Oracles: torch's F.conv2d and F.avg_pool2d of one-hot inputs with all-ones kernels (which
outputs, on which cores, a spike's taps meet); hand-counted messages and synaptic ops on a
two-core chip; numpy-int (the reference backend: outputs and every layer's spikes);
spatial.synaptic_events (the windows' own count of taps) for the CNN's synaptic ops.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from snncompile import backends
from snncompile.api import compile_graph
from snncompile.backends.loihi import reach
from snncompile.backends.loihi.chip import Chip, event_sources
from snncompile.backends.loihi.sim import Simulator
from snncompile.cli import main
from snncompile.integer.placement import cores_per_layer, place
from snncompile.integer.targets import LOIHI2, SPINNAKER2
from snncompile.ir import ops, serialize, spatial
from snncompile.ir.graph import Graph
from snncompile.ir.nir_io import import_nir

CNN = Path(__file__).parent / "nir_paper" / "cnn_sinabs.nir"
# two cores of two neurons each, one core per tile, tiles side by side (then a second row)
SMALL = replace(LOIHI2, neurons_per_core=2, cores_per_tile=1, mesh_tiles_x=2)


def _torch_reach(op, pool=None, cores=((0, None),)) -> np.ndarray:
    """(inputs, cores): per input neuron, the outputs on each core its one-hot input meets
    through an all-ones kernel (after a sum pool when given), by torch."""
    shape = pool.in_shape if pool else op.in_shape
    size = int(np.prod(shape))
    eye = torch.eye(size, dtype=torch.float64).reshape(size, *shape)
    if pool:
        eye = F.avg_pool2d(eye, pool.kernel_size, pool.stride, pool.padding,
                           count_include_pad=True) * float(np.prod(pool.kernel_size))
    ones = torch.ones(op.weight.shape, dtype=torch.float64)
    out = F.conv2d(eye, ones, None, op.stride, op.padding, op.dilation, op.groups)
    out = out.reshape(size, -1).numpy()
    return np.stack([out[:, lo:hi].sum(axis=1) for lo, hi in cores], axis=1)


@pytest.mark.parametrize("in_shape,out_c,kernel,stride,padding,dilation,groups", [
    ((2, 6, 5), 4, (3, 3), (1, 1), (1, 1), (1, 1), 1),
    ((4, 7, 6), 6, (3, 2), (2, 1), (2, 0), (2, 1), 2),
])
def test_a_spikes_taps_per_core_equal_torch(in_shape, out_c, kernel, stride, padding, dilation,
                                            groups):
    op = ops.IntConv2d(in_shape, np.ones((out_c, in_shape[0] // groups, *kernel), np.int8),
                       np.zeros(out_c, np.int64), 0, 24, stride, padding, dilation, groups)
    cores = [(0, 7), (7, 40), (40, op.size)]  # slices straddling channels
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(op.input_size))
    graph.add("conv", op, "x")
    _, per_core = reach.synapses_per_core(graph, "conv", [_Slice(lo, hi) for lo, hi in cores])
    assert np.array_equal(per_core, _torch_reach(op, cores=cores))


def test_a_pool_folds_into_the_taps_after_it_as_torch_composes_them():
    pool = ops.IntSumPool2d((3, 8, 8), (2, 2), (2, 2))
    op = ops.IntConv2d((3, 4, 4), np.ones((2, 3, 3, 3), np.int8), np.zeros(2, np.int64), 0, 24,
                       padding=(1, 1))
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(pool.input_size))
    graph.add("pool", pool, "x")
    graph.add("conv", op, "pool")
    cores = [(0, 20), (20, op.size)]
    source, composed = reach.synapses_per_core(graph, "conv",
                                               [_Slice(lo, hi) for lo, hi in cores])
    assert source == "x" and np.array_equal(composed, _torch_reach(op, pool, cores))


def test_the_weighted_synapses_of_a_pooled_convolution_equal_torch():
    """What the SANA-FE bridge builds synapse by synapse: the pool composed into the kernel's
    weights, from the neurons before the pool (x @ M equals torch's pool then convolution)."""
    rng = np.random.default_rng(0)
    weight = rng.integers(-5, 6, (2, 3, 3, 3)).astype(np.int8)
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(192))
    graph.add("pool", ops.IntSumPool2d((3, 8, 8), (2, 2), (2, 2)), "x")
    graph.add("conv", ops.IntConv2d((3, 4, 4), weight, np.zeros(2, np.int64), 0, 24,
                                    padding=(1, 1)), "pool")
    source, src, dst, w = reach.weighted_pairs(graph, "conv")
    matrix = np.zeros((192, graph.op("conv").size))
    np.add.at(matrix, (src, dst), w)
    x = rng.integers(0, 2, (5, 192))
    pooled = F.avg_pool2d(torch.tensor(x, dtype=torch.float64).reshape(5, 3, 8, 8), 2, 2) * 4
    expected = F.conv2d(pooled, torch.tensor(weight, dtype=torch.float64), None, 1, 1)
    assert source == "x" and np.array_equal(x @ matrix, expected.reshape(5, -1).numpy())


class _Slice:
    def __init__(self, lo, hi):
        self.lo, self.hi = lo, hi


def _events_conv(threshold: int) -> Graph:
    """events (1 x 3 x 3) -> 2x2 ones kernel -> 4 IntLIF (2 per core: rows 0 and 1) -> head."""
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(9))
    graph.add("events", ops.Quantize(np.ones(9), 16), "x")
    graph.add("conv", ops.IntConv2d((1, 3, 3), np.ones((1, 1, 2, 2), np.int8),
                                    np.zeros(1, np.int64), 0, 24), "events")
    graph.add("lif", ops.IntLIF(np.full(4, threshold), 0, "subtract", 24), "conv")
    graph.add("rate", ops.IntRateReadout(4), "lif")
    graph.add("head", ops.IntDense(np.eye(4, dtype=np.int8), np.zeros(4, np.int64), 0, 32),
              "rate")
    graph.add("y", ops.Output(4), "head")
    return graph


@pytest.mark.parametrize("event,count,synops,received,host", [
    (4, 1, [2, 2], [1, 1], 2),  # the centre meets all four outputs: two on each core
    (0, 1, [1, 0], [1, 0], 1),  # a corner meets output 0 only
    (1, 1, [2, 0], [1, 0], 1),  # the top edge's middle meets outputs 0 and 1 (row 0)
    (4, 3, [2, 2], [1, 1], 2),  # a count of 3: one graded message per core on loihi2
])
def test_an_input_events_messages_and_synaptic_ops_equal_hand_counts(event, count, synops,
                                                                     received, host):
    graph = place(_events_conv(1 << 20), SMALL)
    x = np.zeros((1, 9))
    x[0, event] = count
    hw = Simulator(graph, SMALL).run(x).hardware
    per_core = hw["per_core"][:2]
    assert [c["synaptic_ops"] for c in per_core] == synops
    assert [c["messages_received"] for c in per_core] == received
    assert hw["total"]["host_messages"] == host + 4  # + the 4 readout counters read


@pytest.mark.parametrize("count", [-3, 3])
def test_a_negative_event_count_sends_as_many_messages_as_its_magnitude(count):
    """A count of -3 on a chip of one-bit messages: 3 messages to each core (never -3), in
    both engines alike (hand counts: the centre event meets two outputs on each core)."""
    chip = replace(SPINNAKER2, neurons_per_core=2)
    graph = place(_events_conv(1 << 20), chip)
    x = np.zeros((2, 9))
    x[:, 4] = count
    sim = Simulator(graph, chip)
    hw = sim.run(x, engine="model").hardware
    assert [c["messages_received"] for c in hw["per_core"][:2]] == [6, 6]  # 2 rows x 3
    assert [c["synaptic_ops"] for c in hw["per_core"][:2]] == [12, 12]
    assert hw["total"]["host_messages"] == 2 * (2 * 3 + 4)  # 2 cores x 3, + 4 counters read
    if sim.kernel is not None:
        _engines_agree(sim, x)


def test_repeated_spikes_send_a_count_as_that_many_messages():
    """SpiNNaker2 (software neurons): an event count of 3 is 3 packets to each core."""
    chip = replace(SPINNAKER2, neurons_per_core=2)
    graph = place(_events_conv(1 << 20), chip)
    x = np.zeros((1, 9))
    x[0, 4] = 3
    hw = Simulator(graph, chip).run(x).hardware
    assert [c["synaptic_ops"] for c in hw["per_core"][:2]] == [6, 6]
    assert [c["messages_received"] for c in hw["per_core"][:2]] == [3, 3]


def test_spikes_through_a_pool_cost_one_message_and_the_taps_they_meet():
    """lif1 (2 x 2, on two cores) -> 2x2 sum pool -> one weight -> lif2 (a third core): every
    lif1 spike is one message to lif2's core and meets its one synapse; hops from the cores'
    mesh positions."""
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(4))
    graph.add("events", ops.Quantize(np.ones(4), 16), "x")
    graph.add("conv", ops.IntConv2d((1, 2, 2), np.full((1, 1, 1, 1), 8, np.int8),
                                    np.zeros(1, np.int64), 0, 24), "events")
    graph.add("lif1", ops.IntLIF(np.full(4, 4), 0, "subtract", 24), "conv")
    graph.add("pool", ops.IntSumPool2d((1, 2, 2), (2, 2), (2, 2)), "lif1")
    graph.add("fc", ops.IntDense(np.ones((1, 1), np.int8), np.zeros(1, np.int64), 0, 24), "pool")
    graph.add("lif2", ops.IntLIF(np.full(1, 1 << 20), 0, "subtract", 24), "fc")
    graph.add("rate", ops.IntRateReadout(1), "lif2")
    graph.add("head", ops.IntDense(np.eye(1, dtype=np.int8), np.zeros(1, np.int64), 0, 32),
              "rate")
    graph.add("y", ops.Output(1), "head")
    placed = place(graph, SMALL)
    chip = Chip(placed, SMALL)
    hw = Simulator(placed, SMALL).run(np.array([[1, 0, 1, 1]])).hardware
    lif1, lif2 = chip.layer_cores["lif1"], chip.layer_cores["lif2"][0]
    fired = [1, 2]  # lif1 fires 0 | 2, 3: one spike on core 0, two on core 1
    for core, n in zip(lif1, fired):
        counts = hw["per_core"][core.index]
        assert counts["spikes"] == n and counts["messages"] == n
        assert counts["hops_ew"] == n * abs(core.x - lif2.x)
        assert counts["hops_ns"] == n * abs(core.y - lif2.y)
    assert hw["per_core"][lif2.index]["synaptic_ops"] == 3
    assert hw["per_core"][lif2.index]["messages_received"] == 3


def _streams(batch: int, steps: int, density: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(11)
    return (rng.random((batch, steps, 2 * 34 * 34)) < density).astype(np.float64)


@pytest.fixture(scope="module", params=["loihi2", "spinnaker2"])
def cnn_on_a_chip(request):
    graph = import_nir(CNN, convention="sinabs")
    int_graph, _ = compile_graph(graph, request.param, _streams(4, 40))
    return request.param, int_graph


def test_the_nir_papers_cnn_places_its_shared_kernels_per_core(cnn_on_a_chip):
    target, graph = cnn_on_a_chip
    cores = cores_per_layer(graph)
    stored = {}
    for seg in graph.attrs["placement"]["cores"]:
        stored.setdefault(seg["node"], []).append(seg["synapse_bytes"])
    if target == "loihi2":  # 8192 neurons a core: one core a layer; int8 kernels, 16 x 2 x 5 x 5
        assert cores == {"1": 1, "3": 1, "6": 1, "10": 1, "12": 1}
        assert stored["1"] == [16 * 2 * 5 * 5] and stored["3"] == [16 * 16 * 3 * 3]
    else:  # 256 neurons a PE: one 16 x 16 channel each; int16 kernels, one per PE
        assert cores == {"1": 16, "3": 16, "6": 2, "10": 1, "12": 1}
        assert stored["1"] == [2 * 5 * 5 * 2] * 16 and stored["3"] == [16 * 3 * 3 * 2] * 16
        assert stored["6"] == [4 * 16 * 3 * 3 * 2] * 2  # 4 channels of 8 x 8 per PE


def test_the_cnn_on_the_chip_equals_numpy_int_at_every_layer(cnn_on_a_chip):
    target, graph = cnn_on_a_chip
    streams = _streams(3, 12)
    chip = Simulator(graph, target).run(streams, record=("spikes",))
    oracle = backends.run("numpy-int", graph, streams, record=("spikes",))
    assert np.array_equal(chip.outputs, oracle.outputs) and oracle.outputs.sum() > 0
    for name in ("1", "3", "6", "10", "12"):
        assert np.array_equal(chip.spikes[name], oracle.spikes[name]), name


def test_the_cnns_synaptic_ops_equal_the_windows_count_of_taps(cnn_on_a_chip):
    """Per timestep, every message's taps: input events through conv 0, layer 1's spikes
    through conv 2, layer 3's through pool 4 and conv 5, layer 6's through pool 7 into 256
    dense synapses, layer 10's into 10 (a spike: one message however many it counts on
    loihi2; as many as it counts on spinnaker2)."""
    target, graph = cnn_on_a_chip
    streams = _streams(2, 6)
    result = Simulator(graph, target).run(streams, record=("spikes",))
    sent = (lambda s: s) if target == "spinnaker2" else (lambda s: (s != 0) * 1)
    op = graph.op
    expected = sum(spatial.synaptic_events(sent(streams[:, t]), op("0")) for t in range(6))
    for t in range(6):
        s = {n: sent(result.spikes[n][t]).astype(np.int64) for n in ("1", "3", "6", "10")}
        expected += spatial.synaptic_events(s["1"], op("2"))
        expected += spatial.synaptic_events(spatial.pool2d(s["3"], op("4")), op("5"))
        expected += int(s["6"].sum()) * 256 + int(s["10"].sum()) * 10
    assert result.hardware["total"]["synaptic_ops"] == expected


def test_the_cnn_in_hardware_timing_equals_numpy_int_with_a_timestep_per_hop(cnn_on_a_chip):
    """Every spike edge (a pool's input edge where a pool comes first) waits a timestep: the
    chip equals numpy-int on the graph with those delays."""
    target, graph = cnn_on_a_chip
    streams = _streams(2, 10)
    sim = Simulator(graph, target, timing="hardware")
    assert sim.graph.input_edges("4")[0].delay == 1 and sim.graph.input_edges("5")[0].delay == 0
    ours = sim.run(streams, record=("spikes",))
    oracle = backends.run("numpy-int", sim.graph, streams, record=("spikes",))
    assert np.array_equal(ours.outputs, oracle.outputs)
    assert not np.array_equal(ours.outputs, backends.run("numpy-int", graph, streams).outputs)


def test_simulate_reports_the_cnns_cores_synops_energy_and_latency(cnn_on_a_chip, tmp_path,
                                                                   capsys):
    target, graph = cnn_on_a_chip
    path = serialize.save(graph, tmp_path / f"cnn_{target}.snn")
    np.save(tmp_path / "streams.npy", _streams(2, 8))
    assert main(["simulate", str(path), "--input", str(tmp_path / "streams.npy"), "--json",
                 "--verify"]) == 0
    import json

    report = json.loads(capsys.readouterr().out)
    hw = report["hardware"]
    assert report["inferences"] == 16 and hw["cores_used"] == sum(cores_per_layer(graph).values())
    assert hw["synops_per_inference"] > 0 and report["energy_per_inference_j"] > 0
    assert report["latency_per_inference_s"] > 0 and report["verify"]["verdict"] == "PASS"


def _engines_agree(sim, inputs) -> None:
    """The C kernel and the Python model: outputs, every layer's spikes, every core's
    counters and each table's critical path."""
    kernel = sim.run(inputs, ("spikes",), engine="kernel")
    model = sim.run(inputs, ("spikes",), engine="model")
    assert np.array_equal(kernel.outputs, model.outputs, equal_nan=True)
    for name, spikes in model.spikes.items():
        assert np.array_equal(kernel.spikes[name], spikes), name
    assert kernel.hardware["per_core"] == model.hardware["per_core"]
    assert kernel.hardware["total"] == model.hardware["total"]
    assert kernel.hardware["critical_ns"] == pytest.approx(model.hardware["critical_ns"])


@pytest.fixture(scope="module")
def cnn_one_bit():
    """The CNN in Norse's reading (one-bit IF neurons, reset to zero) for loihi1: the C
    kernel's convolutions (sparse synapses, pools folded) run it."""
    with pytest.warns(Warning):
        graph = import_nir(CNN, convention="norse")
    int_graph, _ = compile_graph(graph, "loihi1", _streams(4, 30))
    return int_graph


@pytest.mark.parametrize("timing", ["aligned", "hardware"])
@pytest.mark.parametrize("event_inputs", ["host", "chip"])
def test_the_chip_kernel_runs_the_cnn_as_the_python_model(cnn_one_bit, timing, event_inputs):
    sim = Simulator(cnn_one_bit, "loihi1", timing=timing, event_inputs=event_inputs)
    assert sim.kernel is not None, sim.kernel_reason
    _engines_agree(sim, _streams(3, 8))
    if timing == "aligned":
        assert np.array_equal(sim.run(_streams(3, 8)).outputs,
                              backends.run("numpy-int", cnn_one_bit, _streams(3, 8)).outputs)


@pytest.mark.parametrize("seed", range(12))
def test_random_conv_graphs_on_the_chip_equal_numpy_int_with_both_engines(seed):
    """tests/graphs.random_conv_case compiled for loihi2 (held event inputs over 1-6 cycles,
    LIF or multi-spike layers (one-bit only at odd seeds), pools), on extreme events (up to
    1e6, +-inf, NaN): the model equals numpy-int; where the kernel runs the graph (one-bit
    layers), it equals the model in both timings."""
    from tests.graphs import extreme_events, random_conv_case

    graph, calibration = random_conv_case(seed, multi_spike=seed % 2 == 0)
    int_graph, _ = compile_graph(graph, "loihi2", calibration)
    events = extreme_events(calibration, seed)
    sim = Simulator(int_graph, "loihi2")
    assert np.array_equal(sim.run(events, engine="model").outputs,
                          backends.run("numpy-int", int_graph, events).outputs)
    if sim.kernel is None:
        assert "graded spikes" in sim.kernel_reason
        return
    _engines_agree(sim, events)
    _engines_agree(Simulator(int_graph, "loihi2", timing="hardware"), events)


def test_simulate_puts_the_input_events_on_generator_cores_when_asked(cnn_one_bit, tmp_path,
                                                                      capsys):
    """`simulate --input --event-inputs chip`: 3 more cores send the events (1,024 a core, as
    loihi1's); refused in one line for a graph without input events, and for flight."""
    import json

    path = serialize.save(cnn_one_bit, tmp_path / "cnn_l1.snn")
    np.save(tmp_path / "streams.npy", _streams(2, 4))
    argv = ["simulate", str(path), "--input", str(tmp_path / "streams.npy"), "--json"]
    assert main(argv) == 0
    host = json.loads(capsys.readouterr().out)["hardware"]
    assert main([*argv, "--event-inputs", "chip", "--timing", "hardware"]) == 0
    chip = json.loads(capsys.readouterr().out)["hardware"]
    assert (host["cores_used"], chip["cores_used"]) == (11, 14)
    assert chip["counters_per_layer"]["0_events"]["messages"] > 0
    golden = Path(__file__).parent / "golden" / "snn_c10_loihi2.v1.snn"
    assert main(["simulate", str(golden), "--input", str(tmp_path / "streams.npy"),
                 "--event-inputs", "chip"]) == 2
    assert "--event-inputs applies to a graph whose input events feed a convolution" in \
        capsys.readouterr().err
    assert main(["simulate", str(path), "--event-inputs", "chip"]) == 2
    assert "--event-inputs applies to --input runs" in capsys.readouterr().err


def test_input_events_through_a_pool_reach_the_convolution_after_it():
    """events (1 x 4 x 4) -> 2x2 sum pool -> 1x1 kernel -> 4 IntLIF (2 a core): the event at
    pixel (0, 1) is in window 0, one message to core 0 and one synaptic op there; a count of
    3 there on a chip without graded spikes is 3 messages."""
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(16))
    graph.add("events", ops.Quantize(np.ones(16), 16), "x")
    graph.add("pool", ops.IntSumPool2d((1, 4, 4), (2, 2), (2, 2)), "events")
    graph.add("conv", ops.IntConv2d((1, 2, 2), np.ones((1, 1, 1, 1), np.int8),
                                    np.zeros(1, np.int64), 0, 24), "pool")
    graph.add("lif", ops.IntLIF(np.full(4, 1 << 20), 0, "subtract", 24), "conv")
    graph.add("rate", ops.IntRateReadout(4), "lif")
    graph.add("head", ops.IntDense(np.eye(4, dtype=np.int8), np.zeros(4, np.int64), 0, 32),
              "rate")
    graph.add("y", ops.Output(4), "head")
    x = np.zeros((1, 16))
    x[0, 1] = 1
    for chip, count, messages in ((SMALL, 1, 1), (replace(SMALL, graded_spike_bits=0), 3, 3)):
        x[0, 1] = count
        hw = Simulator(place(graph, chip), chip).run(x).hardware
        assert [c["synaptic_ops"] for c in hw["per_core"][:2]] == [messages, 0]
        assert [c["messages_received"] for c in hw["per_core"][:2]] == [messages, 0]
        assert hw["total"]["host_messages"] == messages + 4  # + the 4 readout counters
        _engines_agree(Simulator(place(graph, chip), chip), x)
    assert event_sources(graph) == ["events"]


def test_two_convolutions_of_the_same_events_share_their_generators():
    """One event source read by two convolutions: its generator cores once, their host
    messages once a timestep (one per event)."""
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(4))
    graph.add("events", ops.Quantize(np.ones(4), 16), "x")
    for k in (1, 2):
        graph.add(f"conv{k}", ops.IntConv2d((1, 2, 2), np.ones((1, 1, 1, 1), np.int8),
                                            np.zeros(1, np.int64), 0, 24), "events")
    graph.add("lif", ops.IntLIF(np.full(4, 1 << 20), 0, "subtract", 24), ["conv1", "conv2"])
    graph.add("rate", ops.IntRateReadout(4), "lif")
    graph.add("head", ops.IntDense(np.eye(4, dtype=np.int8), np.zeros(4, np.int64), 0, 32),
              "rate")
    graph.add("y", ops.Output(4), "head")
    sim = Simulator(place(graph, SMALL), SMALL, event_inputs="chip")
    assert len(sim.chip.layer_cores["events"]) == 2  # 4 events, 2 a core
    hw = sim.run(np.array([[1, 0, 1, 1]])).hardware
    assert hw["total"]["host_messages"] == 3 + 4
    assert hw["total"]["messages"] == 2 * 3  # each event to conv1's and conv2's core


def test_the_detailed_timing_counts_only_the_drones_still_flying(cnn_one_bit):
    """A stream graph's closed-loop controller with `sanafe-detailed`: a parked row's
    timesteps are not timed (the same latency as the flying row alone)."""
    from snncompile.backends.loihi import make_controller

    frames = _streams(2, 3)
    both = make_controller(cnn_one_bit, "hardware", detailed_timing=True)
    both.set_active(np.array([True, False]))
    alone = make_controller(cnn_one_bit, "hardware", detailed_timing=True)
    for k in range(3):
        both(frames[:, k])
        alone(frames[:1, k])
    latency = [c.report("sanafe-detailed")["energy"]["latency_per_inference_s"]
               for c in (both, alone)]
    assert latency[0] == pytest.approx(latency[1]) and latency[0] > 0


def test_outputs_on_chip_are_refused_for_a_graph_without_a_readout_head(cnn_one_bit, tmp_path,
                                                                      capsys):
    """The CNN's output reads its last layer's spikes: `--readout chip` would change nothing,
    so it is refused in one line; --event-inputs chip is said in the summary line."""
    path = serialize.save(cnn_one_bit, tmp_path / "cnn_l1.snn")
    np.save(tmp_path / "streams.npy", _streams(2, 3))
    argv = ["simulate", str(path), "--input", str(tmp_path / "streams.npy")]
    assert main([*argv, "--readout", "chip"]) == 2
    assert "this graph has none" in capsys.readouterr().err
    assert main([*argv, "--event-inputs", "chip"]) == 0
    assert "input events from generator cores" in capsys.readouterr().out


def test_a_convolutions_kernel_rows_are_runs_over_its_output_channels_stored_once():
    """The chip kernel's sparse rows (sim_native._SparseTables): a spike inside a 3 x 3,
    stride-1 convolution of 4 output channels meets 3 rows of the outputs (channel-last: 3
    positions x 4 channels, 12 consecutive accumulators each), its weights W[:, c, ky, kx]
    in that order; every source's runs share one copy of the kernel's rows."""
    from snncompile.backends.loihi.sim_native import _SparseTables

    weight = np.arange(4 * 2 * 3 * 3, dtype=np.int8).reshape(4, 2, 3, 3) - 30
    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(2 * 6 * 6))
    graph.add("lif0", ops.IntLIF(np.full(72, 1 << 20), 0, "subtract", 24), "x")
    graph.add("conv", ops.IntConv2d((2, 6, 6), weight, np.zeros(4, np.int64), 0, 24,
                                    padding=(1, 1)), "lif0")
    tables = _SparseTables()
    tables.add(graph, "conv")
    t = tables.tables()
    runs, ptr = t["sp_run"].reshape(-1, 3), t["sp_ptr"]
    source = 1 * 36 + 2 * 6 + 3  # channel 1, row 2, column 3: inside
    mine = runs[ptr[source]:ptr[source + 1]]
    assert [(acc, length) for acc, length, _ in mine] == \
        [(((row * 6) + 2) * 4, 12) for row in (1, 2, 3)]
    for ky, (_, length, at) in zip((2, 1, 0), mine):  # output row 1 meets kernel row 2, ...
        expected = [weight[o, 1, ky, kx] for kx in (2, 1, 0) for o in range(4)]
        assert t["sp_w"][at:at + length].tolist() == expected
    assert t["sp_w"].size < weight.size * 4  # rows stored once, not once per source


def test_the_kernels_critical_path_equals_the_energy_models():
    """sim_native.critical_ns_totals (the kernel's C) against energy.critical_ns_totals
    (numpy, the reference) on random counters of 3 and of 40 cores, every staged table."""
    from snncompile.backends.loihi import sim_native
    from snncompile.integer import energy

    if isinstance(sim_native.library(), str):
        pytest.skip(f"the chip kernel is not built: {sim_native.library()}")
    tables = [t for name, t in energy.TABLES.items() if name != energy.DETAILED]
    rng = np.random.default_rng(7)
    for cores in (3, 40):
        counts = rng.integers(0, 1000, (4, 7, cores, len(energy.CHIP_COUNTERS)))
        assert sim_native.critical_ns_totals(tables, counts) == \
            pytest.approx(energy.critical_ns_totals(tables, counts), rel=1e-12)


@pytest.mark.parametrize("event_inputs", ["host", "chip"])
@pytest.mark.parametrize("encoding", [{"mant_bits": 12, "exp_bits": 3}, {"step_bits": 2}])
def test_the_kernel_injects_events_from_the_input_as_fixedpoint_does(event_inputs, encoding):
    """A Quantize of the input with Loihi's mantissa/exponent encoding (fixedpoint.inject:
    16381 -> 2048 << 3) or a step shift feeding a convolution: the kernel finds and injects
    the events in the input rows itself (a direct source); outputs, spikes, every counter
    and the host messages equal the Python model's, on values that saturate, round to zero,
    are NaN or infinite, on a chip with and one without graded spikes."""
    graph = Graph({"cycles": 2})
    graph.add("x", ops.Input(8))
    graph.add("events", ops.Quantize(np.linspace(0.5, 4, 8), 16, **encoding), "x")
    graph.add("conv", ops.IntConv2d((2, 2, 2), np.array([[[[3]], [[-2]]]] * 2, np.int8),
                                    np.zeros(2, np.int64), -4, 24), "events")
    graph.add("lif", ops.IntLIF(np.full(8, 1 << 12), 300, "subtract", 24), "conv")
    graph.add("rate", ops.IntRateReadout(8), "lif")
    graph.add("head", ops.IntDense(np.eye(8, dtype=np.int8), np.zeros(8, np.int64), 0, 32),
              "rate")
    graph.add("y", ops.Output(8), "head")
    x = np.array([[16381 / 4, 0.1, -3.0, np.nan, 0.0, np.inf, -1e9, 7.2],
                  [0.0] * 8, [2.0, -2.0, 0.3, 0.0, 1e4, -0.2, 5.0, -np.inf]])
    for chip in (SMALL, replace(SMALL, graded_spike_bits=0)):
        sim = Simulator(place(graph, chip), chip, event_inputs=event_inputs)
        assert sim.kernel is not None and sim.kernel.direct_events == ["events"], \
            sim.kernel_reason
        _engines_agree(sim, x)
        _engines_agree(Simulator(place(graph, chip), chip, timing="hardware",
                                 event_inputs=event_inputs), x)


def test_the_kernels_event_table_refuses_a_direct_source_without_its_inputs(cnn_one_bit):
    """The kernel reads a direct source's events from the input rows: a table built without
    them, or with rows of another width, is refused instead of read out of bounds."""
    from snncompile.backends.loihi import sim_native

    sim = Simulator(cnn_one_bit, "loihi1")
    assert sim.kernel.direct_events
    with pytest.raises(ValueError, match="takes its events from the inputs"):
        sim_native.run(sim.kernel, sim, [], 2)
    with pytest.raises(ValueError, match="inputs of 5 values a row"):
        sim_native.events_table(sim, sim.kernel, {}, 2, np.zeros((2, 5)))
