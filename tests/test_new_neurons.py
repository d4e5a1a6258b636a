"""CubaLIF (snnTorch Synaptic) and the recurrent LIF (snnTorch RLeaky) end to end: against
snnTorch over 100 cycles, NIR round trips (ours and snnTorch's export), integer twins."""

import numpy as np
import pytest
import snntorch
import torch
from torch import nn

from snncompile.backends import numpy_ref
from snncompile.errors import SnnCompileError
from snncompile.integer.placement import place
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import CORTEX_M7, LOIHI2
from snncompile.ir import ops
from snncompile.ir.nir_io import NirAssumptionWarning, export_nir, import_nir
from snncompile.lower import lower_sequential

CYCLES = 100


def synaptic_net(reset="subtract"):
    torch.manual_seed(3)
    model = nn.Sequential(nn.Linear(6, 16), snntorch.Synaptic(alpha=0.8, beta=0.9,
                                                              reset_mechanism=reset),
                          nn.Linear(16, 16), snntorch.Synaptic(alpha=0.6, beta=0.95,
                                                               reset_mechanism=reset),
                          nn.Linear(16, 3))
    return _init(model)


def rleaky_net(reset="subtract"):
    torch.manual_seed(4)
    model = nn.Sequential(nn.Linear(6, 16), snntorch.Leaky(beta=0.9, reset_mechanism=reset),
                          nn.Linear(16, 16), snntorch.RLeaky(beta=0.9, linear_features=16,
                                                             reset_mechanism=reset),
                          nn.Linear(16, 3))
    return _init(model)


def _init(model):
    for p in model.parameters():
        nn.init.normal_(p, 0.0, 0.4)
    return model.double()


def _step(module, h, state):
    if isinstance(module, snntorch.Synaptic):
        spk, syn, mem = module(h, *state)
        return spk, (syn, mem), mem
    if isinstance(module, snntorch.RLeaky):
        spk, mem = module(h, *state)
        return spk, (spk, mem), mem
    spk, mem = module(h, state[0])
    return spk, (mem,), mem


def _initial(module):
    if isinstance(module, snntorch.Synaptic):
        return module.init_synaptic()
    if isinstance(module, snntorch.RLeaky):
        return module.init_rleaky()
    return (module.init_leaky(),)


@torch.no_grad()
def snntorch_run(model, x: np.ndarray, cycles: int):
    """The paper's loop: x held for `cycles` steps, last spiking layer rate-decoded."""
    spiking = [i for i, m in enumerate(model) if isinstance(m, snntorch.SpikingNeuron)]
    states = {i: _initial(model[i]) for i in spiking}
    spikes, mems, total = {i: [] for i in spiking}, {i: [] for i in spiking}, 0
    for _ in range(cycles):
        h = torch.as_tensor(x)
        for i, m in enumerate(model[:spiking[-1] + 1]):
            if i in spiking:
                h, states[i], mem = _step(m, h, states[i])
                h = h.to(mem.dtype)  # snnTorch's spike function returns float32
                if isinstance(m, snntorch.RLeaky):
                    states[i] = (h, mem)
                spikes[i].append(h.numpy().copy())
                mems[i].append(mem.numpy().copy())
            else:
                h = m(h)
        total = total + h
    out = model[spiking[-1] + 1:](total / cycles).numpy()
    return [np.stack(spikes[i]) for i in spiking], [np.stack(mems[i]) for i in spiking], out


@pytest.mark.parametrize("build,reset", [(synaptic_net, "subtract"), (synaptic_net, "none"),
                                         (rleaky_net, "subtract"), (rleaky_net, "none")])
def test_matches_snntorch_over_100_cycles(build, reset):
    model = build(reset)
    x = np.random.default_rng(0).normal(0, 1.5, (64, 6))
    graph = lower_sequential(model, obs_size=6, cycles=CYCLES)
    ours = numpy_ref.run(graph, x, membranes=True)
    spikes, mems, out = snntorch_run(model, x, CYCLES)
    layers = graph.neuron_nodes()
    assert 0.05 < np.mean([s.mean() for s in spikes]) < 0.95
    for node, s, m in zip(layers, spikes, mems):
        assert np.array_equal(ours.spikes[node], s.astype(np.uint8)), node
        np.testing.assert_allclose(ours.membranes[node], m, atol=1e-6)
    np.testing.assert_allclose(ours.outputs, out, atol=1e-6)


def test_lowered_ops_and_recurrent_structure():
    cuba = lower_sequential(synaptic_net(), obs_size=6, cycles=4)
    assert isinstance(cuba.op("lif1"), ops.CubaLIF) and cuba.op("lif1").alpha == pytest.approx(0.8)
    rec = lower_sequential(rleaky_net(), obs_size=6, cycles=4)
    assert rec.inputs("lif3") == ["fc2", "rec3"]
    assert [(e.source, e.delay) for e in rec.input_edges("rec3")] == [("lif3", 1)]
    assert rec.strongly_connected() == [["rec3", "lif3"]]
    assert "lif3 = LIF(n=16" in rec.text() and "<- lif3 (delay 1)" in rec.text()


@pytest.mark.parametrize("build,kind", [(synaptic_net, "Synaptic"), (rleaky_net, "RLeaky")])
def test_zero_reset_after_the_input_is_refused_with_the_reason(build, kind):
    with pytest.raises(SnnCompileError, match=f"{kind}\\): reset_mechanism='zero' is not "
                                              "supported"):
        lower_sequential(build("zero"), obs_size=6, cycles=4)


@pytest.mark.parametrize("build", [synaptic_net, rleaky_net])
def test_nir_round_trip_is_bitwise(tmp_path, build):
    graph = lower_sequential(build(), obs_size=6, cycles=8)
    back = import_nir(export_nir(graph, tmp_path / "g.nir"))
    assert back.text() == graph.text()
    assert all(ops.ops_equal(graph.op(n), back.op(n)) for n in graph.nodes())
    x = np.random.default_rng(1).normal(0, 1.5, (50, 6))
    assert np.array_equal(numpy_ref.run(graph, x).outputs, numpy_ref.run(back, x).outputs)


def _exportable(model):
    """The same network as snnTorch's exporter wants it: float32, init_hidden modules (they
    return spikes only) with per-neuron parameters."""
    layers, size = [], None
    for m in model.float():
        if isinstance(m, nn.Linear):
            layers.append(m)
            size = m.out_features
            continue
        per_neuron = {k: torch.full((size,), float(getattr(m, k)))
                      for k in ("alpha", "beta", "threshold") if hasattr(m, k)}
        kind = type(m)
        extra = {"linear_features": size} if kind is snntorch.RLeaky else {}
        clone = kind(**per_neuron, reset_mechanism=m.reset_mechanism, init_hidden=True, **extra)
        if kind is snntorch.RLeaky:
            clone.recurrent.load_state_dict(m.recurrent.state_dict())
        layers.append(clone)
    return nn.Sequential(*layers)


@pytest.mark.parametrize("build", [synaptic_net, rleaky_net])
def test_snntorch_nir_export_imports_and_flies_the_same(tmp_path, build):
    pytest.importorskip("nirtorch", reason="snnTorch's NIR exporter needs the nirtorch package")
    import nir
    from snntorch.export_nir import export_to_nir

    model = _exportable(build())
    nir.write(tmp_path / "snntorch.nir", export_to_nir(model, torch.randn(1, 6),
                                                      ignore_dims=[0]))
    with pytest.warns(NirAssumptionWarning, match="one-step delays closing recurrent loops"):
        graph = import_nir(tmp_path / "snntorch.nir", cycles=20, reset="subtract",
                           convention="snntorch")
    x = np.random.default_rng(2).normal(0, 1.5, (40, 6))
    _, _, out = snntorch_run(build(), x, 20)
    np.testing.assert_allclose(numpy_ref.run(graph, x).outputs, out, atol=1e-5)


@pytest.mark.parametrize("build", [synaptic_net, rleaky_net])
@pytest.mark.parametrize("profile", [LOIHI2, CORTEX_M7])
def test_integer_twin_tracks_float_and_places(build, profile):
    graph = lower_sequential(build(), obs_size=6, cycles=10)
    x = np.random.default_rng(5).normal(0, 1.5, (400, 6))
    int_graph, layers, _ = quantize(graph, profile, x)
    kinds = {type(int_graph.op(n)).__name__ for n in int_graph.neuron_nodes()}
    assert kinds == ({"IntCubaLIF"} if build is synaptic_net else {"IntLIF"})
    error = np.abs(numpy_ref.run(int_graph, x).outputs - numpy_ref.run(graph, x).outputs)
    assert error.mean() < 0.05
    placed = place(int_graph, profile)
    assert {seg["node"] for seg in placed.attrs["placement"]["cores"]} == \
        set(int_graph.neuron_nodes())
