"""The NIR paper's N-MNIST network (tests/nir_paper/cnn_sinabs.nir, exported by Sinabs) read
as Sinabs reads it, against Sinabs' own run of the file (issue 30).

Oracle: sinabs 3.1.3's from_nir (IAFSqueeze with MultiSpike: floor(v / threshold) spikes a
step, MembraneSubtract, min_v_mem = -threshold), run on the same seeded N-MNIST-shaped event
streams: 20 streams of 300 timesteps (the paper's bins: its cnn_numbers.npy holds 300 x 10
digits; that file is not in the NIR repository's snapshot, so its activity files cannot be
compared here). The multi-spike neuron's hand-computed trajectories (float and integer) are
below; the one-bit consumers refuse the kind by node.
"""

from pathlib import Path

import numpy as np
import pytest

from snncompile import backends
from snncompile.errors import SnnCompileError
from snncompile.ir import ops, serialize
from snncompile.ir.graph import Graph
from snncompile.ir.neurons import IntMultiSpikeLIF, MultiSpikeLIF
from snncompile.ir.nir_io import export_nir, import_nir

CNN = Path(__file__).parent / "nir_paper" / "cnn_sinabs.nir"
SPIKING = ("1", "3", "6", "10", "12")  # the IF layers, in order
STREAMS, STEPS = 20, 300


def _streams(batch: int = STREAMS, steps: int = STEPS, density: float = 0.05) -> np.ndarray:
    """Seeded event frames (batch, steps, 2 x 34 x 34): N-MNIST's two polarity channels."""
    rng = np.random.default_rng(11)
    return (rng.random((batch, steps, 2 * 34 * 34)) < density).astype(np.float64)


def _sinabs_run(path: Path, streams: np.ndarray, double: bool = True) -> dict:
    """Sinabs' own run of a NIR file: each IF layer's spikes and membranes (T, B, neurons).
    double: the model in float64, each IF layer's spike counts (float32 in MultiSpike: small
    integers, exact there) handed on as float64; else sinabs as it ships, in float32."""
    import nir
    import torch
    from sinabs import from_nir

    batch, steps = streams.shape[:2]
    model = from_nir(nir.read(path), batch_size=batch)
    dtype = torch.float64 if double else torch.float32
    model = model.to(dtype)
    layers = dict(model.named_children())
    spikes = {}

    def keep(name):
        def hook(module, inputs, out):
            spikes[name] = out.detach()
            return out.to(dtype)
        return hook

    for name in SPIKING:
        layers[name].record_states = True
        layers[name].register_forward_hook(keep(name))
    x = torch.tensor(streams.reshape(batch * steps, 2, 34, 34), dtype=dtype)
    with torch.no_grad():
        model(x)

    def per_step(t) -> np.ndarray:  # Squeeze layers: (B T, ...) batch-major
        return t.reshape(batch, steps, -1).numpy().transpose(1, 0, 2).astype(np.float64)

    return {"spikes": {n: per_step(spikes[n]) for n in SPIKING},
            "membranes": {n: per_step(layers[n].recordings["v_mem"]) for n in SPIKING}}


@pytest.fixture(scope="module")
def both_runs():
    pytest.importorskip("sinabs", reason="needs the sinabs package (make test installs "
                                         "sinabs==3.1.3 --no-deps with pbr)")
    streams = _streams()
    graph = import_nir(CNN, convention="sinabs")
    ours = backends.run("numpy", graph, streams, record=("spikes", "membranes"))
    return graph, streams, ours, _sinabs_run(CNN, streams)


def test_the_nir_papers_cnn_is_the_network_sinabs_runs(both_runs):
    """Sinabs in float64 against the numpy reference: the spike counts of every IF layer
    (output classes included) equal at every timestep, and every membrane within 1e-5."""
    graph, _, ours, theirs = both_runs
    assert {type(graph.op(n)) for n in SPIKING} == {MultiSpikeLIF}
    assert graph.op("1").v_min == -1.0 and graph.op("1").threshold == 1.0
    for name in SPIKING:
        assert np.array_equal(ours.spikes[name], theirs["spikes"][name]), name
        assert np.abs(ours.membranes[name] - theirs["membranes"][name]).max() <= 1e-5, name
        assert (theirs["membranes"][name] >= -1.0).all()  # min_v_mem = -threshold
    # outputs per class and timestep are the last layer's spike counts
    assert np.array_equal(ours.outputs.transpose(1, 0, 2), theirs["spikes"]["12"])
    assert ours.spikes["10"].max() > 1 and ours.spikes["12"].sum() > 1000  # it multi-spikes


def _first_disagreement(ours, theirs, stream: int):
    """(timestep, layer, neuron) of the stream's first differing spike count, or None."""
    for t in range(STEPS):
        for name in SPIKING:
            differ = np.flatnonzero(ours.spikes[name][t, stream] != theirs["spikes"][name][t,
                                                                                        stream])
            if differ.size:
                return t, name, int(differ[0])
    return None


def test_sinabs_in_float32_differs_only_after_a_near_threshold_membrane(both_runs):
    """Sinabs as it ships (float32): a stream's spikes equal ours until a membrane within
    float32 rounding of a threshold multiple fires on one side only (then the stream's later
    spikes follow from a different state)."""
    _, streams, ours, _ = both_runs
    theirs = _sinabs_run(CNN, streams, double=False)
    equal = 0
    for stream in range(STREAMS):
        first = _first_disagreement(ours, theirs, stream)
        if first is None:
            equal += 1
            continue
        t, name, neuron = first
        integrated = ours.membranes[name][t, stream, neuron] + ours.spikes[name][t, stream,
                                                                                neuron]
        assert abs(integrated - np.round(integrated)) < 1e-5, (stream, first, integrated)
    assert equal >= STREAMS - 5, equal


def test_sinabs_runs_our_export_of_it_as_the_file(both_runs, tmp_path):
    graph, streams, ours, _ = both_runs
    back = export_nir(graph, tmp_path / "back.nir")
    again = _sinabs_run(back, streams[:4, :60])
    assert np.array_equal(again["spikes"]["12"], ours.spikes["12"][:60, :4])
    assert import_nir(back).op("1").v_min == -1.0  # our metadata: exact
    loaded = serialize.load(serialize.save(graph, tmp_path / "cnn.snn"))
    assert np.array_equal(backends.run("numpy", loaded, streams[:2, :20]).outputs,
                          ours.outputs[:2, :20])


def test_snntorchs_importer_does_not_run_the_file():
    """The Done-when's snnTorch comparison applies where its importer reads the file:
    snnTorch 1.0's import_from_nir has no SumPool2d in its node map (and builds an IF as a
    Leaky with beta 0.9), and the module it returns fails on the first Conv2d."""
    pytest.importorskip("snntorch")
    import nir
    import torch
    from snntorch.import_nir import import_from_nir

    with pytest.raises(TypeError, match="conv2d"):
        import_from_nir(nir.read(CNN))(torch.zeros(1, 2, 34, 34))


# ---- the neuron, by hand ----


def _float_graph(neuron, cycles: int) -> Graph:
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("n", neuron, "fc")
    graph.add("rate", ops.RateReadout(1), "n")
    graph.add("y", ops.Output(1), "rate")
    return graph


def _int_graph(neuron, cycles: int) -> Graph:
    """x -> HostDense (w = 1) -> Quantize (x 64) -> neuron -> counts -> identity head / C."""
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.HostDense(np.ones((1, 1), np.float32), np.zeros(1, np.float32)), "x")
    graph.add("q", ops.Quantize(np.array([64.0]), 24), "fc")
    graph.add("n", neuron, "q")
    graph.add("rate", ops.IntRateReadout(1), "n")
    graph.add("head", ops.IntDense(np.ones((1, 1), np.int8), np.zeros(1, np.int64), 0, 32),
              "rate")
    graph.add("scale", ops.Dequantize(np.array([1.0 / cycles])), "head")
    graph.add("y", ops.Output(1), "scale")
    return graph


FLOAT_CASES = [  # (beta, v_min, input, spikes per cycle, membranes per cycle)
    # an IF: 2.5 a cycle fires 2, 3, 2, 3 (the rate is the input), 0.5 left over in between
    (1.0, -1.0, 2.5, [2, 3, 2, 3], [0.5, 0.0, 0.5, 0.0]),
    # leaky: 1.5 + beta v; one spike a cycle, the remainder climbing to 1 - 2^-k
    (0.5, None, 1.5, [1, 1, 1, 1], [0.5, 0.75, 0.875, 0.9375]),
    # inhibited: -0.75 - 0.375 = -1.125 is held at v_min = -1 (sinabs: relu(v + 1) - 1)
    (0.5, -1.0, -0.75, [0, 0, 0, 0], [-0.75, -1.0, -1.0, -1.0]),
]
INT_CASES = [  # (decay, v_min, input, spikes, membranes): currents 64 x input, threshold 64
    (0, -64, 2.5, [2, 3, 2, 3], [32, 0, 32, 0]),
    # decay 2048 (beta 0.5): -48, -24 - 48 = -72 held at -64, -32 - 48 = -80 held
    (2048, -64, -0.75, [0, 0, 0, 0], [-48, -64, -64, -64]),
]


@pytest.mark.parametrize("backend", ["numpy", "numpy-f32", "numpy-f32-seq", "c"])
@pytest.mark.parametrize("beta,v_min,x,spikes,membranes", FLOAT_CASES)
def test_the_multi_spike_neuron_fires_its_hand_computed_counts(backend, beta, v_min, x, spikes,
                                                               membranes):
    graph = _float_graph(MultiSpikeLIF(1, beta, 1.0, v_min), 4)
    result = backends.run(backend, graph, np.array([[x]]), record=("spikes", "membranes"))
    assert result.spikes["n"][:, 0, 0].tolist() == spikes
    assert result.membranes["n"][:, 0, 0].tolist() == membranes
    assert result.outputs[0, 0] == sum(spikes) / 4


@pytest.mark.parametrize("backend", ["numpy-int", "c"])
@pytest.mark.parametrize("decay,v_min,x,spikes,membranes", INT_CASES)
def test_the_integer_multi_spike_neuron_fires_its_hand_computed_counts(backend, decay, v_min, x,
                                                                       spikes, membranes):
    """numpy-int and the emitted C (its trace: the counts and membranes of every cycle)."""
    graph = _int_graph(IntMultiSpikeLIF(np.array([64]), np.array([v_min]), decay, 24), 4)
    result = backends.run(backend, graph, np.array([[x]]), record=("spikes", "membranes"))
    assert result.spikes["n"][:, 0, 0].tolist() == spikes
    assert result.membranes["n"][:, 0, 0].tolist() == membranes
    assert result.outputs[0, 0] == sum(spikes) / 4


def test_graded_spikes_on_loihi2_repeated_ones_on_spinnaker2_and_loihi1_refusing_them():
    """Loihi 2's graded spikes carry a neuron's count in one message: the chip model fires
    the hand-computed counts with one message per firing. SpiNNaker2's software sends a count
    of k as k packets (10 here). A chip whose spikes carry one bit (loihi1) refuses the kind
    naming the node, and so does compiling for it."""
    from snncompile.api import compile_graph
    from snncompile.backends.loihi.sim import Simulator
    from snncompile.integer.placement import place
    from snncompile.integer.targets import get_profile

    graph = _int_graph(IntMultiSpikeLIF(np.array([64]), np.array([-64]), 0, 24), 4)
    result = Simulator(place(graph, get_profile("loihi2")), "loihi2").run(
        np.array([[2.5]]), ("spikes", "membranes"))
    assert result.spikes["n"][:, 0, 0].tolist() == [2, 3, 2, 3]
    assert result.membranes["n"][:, 0, 0].tolist() == [32, 0, 32, 0]
    assert result.hardware["total"]["spikes"] == 4 and result.activity["n"].spikes == 10
    with pytest.raises(SnnCompileError, match="n = IntMultiSpikeLIF.*loihi1's spike messages "
                                              "carry one bit"):
        Simulator(graph, "loihi1")
    float_graph = _float_graph(MultiSpikeLIF(1, 1.0, 1.0, -1.0), 4)
    with pytest.raises(SnnCompileError, match="node 'n': loihi1 has no 'multispike-lif' "
                                              "neurons"):
        compile_graph(float_graph, "loihi1", np.array([[2.5], [1.0]]))
    on_spinnaker, _ = compile_graph(float_graph, "spinnaker2", np.array([[2.5], [1.0]]))
    repeated = Simulator(on_spinnaker, "spinnaker2").run(np.array([[2.5]]), ("spikes",))
    assert repeated.spikes["n"][:, 0, 0].tolist() == [2, 3, 2, 3]
    assert repeated.hardware["total"]["spikes"] == 10  # one spike event per spike of a count
    assert np.array_equal(repeated.outputs,
                          backends.run("numpy-int", on_spinnaker, np.array([[2.5]])).outputs)


@pytest.mark.parametrize("field,value,message", [
    ("v_min", 1.0, "v_min 1.0 must be None or a finite value below the threshold"),
    ("v_min", float("-inf"), "v_min -inf must be None"),
    ("threshold", 0.0, "threshold 0.0 must be positive"),
])
def test_bad_multi_spike_fields_are_refused_by_name(field, value, message):
    fields = {"size": 2, "beta": 1.0, "threshold": 1.0, "v_min": -1.0, field: value}
    with pytest.raises(Exception, match=message):
        MultiSpikeLIF(**fields)


def test_the_cnn_as_sinabs_reads_it_runs_in_the_float_c_as_in_its_fixed_order_reference():
    """The float C of the multi-spike CNN (counts in its spike lists, event-driven
    convolutions) against numpy-f32-seq, bit for bit, 2 streams of 10 steps."""
    graph = import_nir(CNN, convention="sinabs")
    streams = _streams(2, 10)
    ours = backends.run("c", graph, streams).outputs
    assert np.array_equal(ours, backends.run("numpy-f32-seq", graph, streams).outputs)
    assert ours.max() > 1  # counts


def test_a_nan_or_infinite_input_gives_the_same_counts_in_c_and_its_reference():
    """NaN stays in the membrane (sinabs' relu keeps it; so does np.maximum); an infinite
    current fires the bound, 2^24 spikes (float32's exact integers), in both."""
    graph = _float_graph(MultiSpikeLIF(1, 1.0, 1.0, -1.0), 3)
    stream = np.array([[[np.nan], [2.5], [2.5]], [[np.inf], [1.0], [-np.inf]]])
    ours = backends.run("c", graph, stream).outputs
    reference = backends.run("numpy-f32-seq", graph, stream).outputs
    assert np.array_equal(ours, reference, equal_nan=True)
    assert (reference[0] == 0).all()  # a NaN membrane never fires again
    assert reference[1, 0, 0] == 2.0 ** 24  # every cycle of the infinite step: the bound


def test_an_integer_floor_below_the_membranes_width_is_clamped_to_it():
    """v_min = -100 thresholds on a 32-bit membrane: its integer floor would not fit int32;
    the quantizer clamps it at -2^31 (no floor within the saturated range) and the C agrees."""
    from snncompile.api import compile_graph

    graph = _float_graph(MultiSpikeLIF(1, 0.9, 0.05, -100.0), 4)
    obs = np.array([[0.3], [-50.0], [2.0]])
    int_graph, _ = compile_graph(graph, "cortex-m7", obs)
    neuron = next(int_graph.op(n) for n in int_graph.neuron_nodes())
    assert neuron.v_min.min() >= -(1 << 31)
    assert np.array_equal(backends.run("c", int_graph, obs).outputs,
                          backends.run("numpy-int", int_graph, obs).outputs)
