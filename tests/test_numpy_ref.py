"""The numpy reference: golden LIF trajectories, and agreement with snnTorch modules."""

import numpy as np
import pytest
import snntorch
import torch
from torch import nn

from snncompile.backends import numpy_ref
from snncompile.flight.compare import spike_agreement
from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.lower import lower_sequential
from tests.graphs import small_snn

# One neuron, beta 0.5, threshold 1, input 0.75 held for 6 cycles (all values exact in binary).
GOLDEN = {
    ("subtract", "delayed"): ([0, 1, 0, 0, 1, 0],
                              [0.75, 1.125, 0.3125, 0.90625, 1.203125, 0.3515625]),
    ("zero", "delayed"): ([0, 1, 0, 1, 0, 1], [0.75, 1.125, 0.75, 1.125, 0.75, 1.125]),
    ("none", "delayed"): ([0, 1, 1, 1, 1, 1],
                          [0.75, 1.125, 1.3125, 1.40625, 1.453125, 1.4765625]),
    ("subtract", "immediate"): ([0, 1, 0, 1, 0, 1],
                                [0.75, 0.125, 0.8125, 0.15625, 0.828125, 0.1640625]),
    ("zero", "immediate"): ([0, 1, 0, 1, 0, 1], [0.75, 0.0, 0.75, 0.0, 0.75, 0.0]),
}


def one_neuron(reset: str, timing: str) -> Graph:
    graph = Graph({"cycles": 6})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("lif", ops.LIF(1, 0.5, 1.0, reset, timing), "fc")
    graph.add("rate", ops.RateReadout(1), "lif")
    graph.add("y", ops.Output(1), "rate")
    return graph


@pytest.mark.parametrize("reset,timing", list(GOLDEN))
def test_golden_lif_trajectories(reset, timing):
    spikes, membrane = GOLDEN[(reset, timing)]
    result = numpy_ref.run(one_neuron(reset, timing), np.array([[0.75]]), membranes=True)
    assert result.spikes["lif"][:, 0, 0].tolist() == spikes
    assert result.membranes["lif"][:, 0, 0].tolist() == membrane
    assert result.outputs[0, 0] == sum(spikes) / 6


def _snntorch_run(model: nn.Sequential, x: torch.Tensor, cycles: int):
    """The paper's loop over a Sequential; spikes and membranes of each Leaky, and the output."""
    lifs = [m for m in model if isinstance(m, snntorch.Leaky)]
    mems = {id(m): m.reset_mem() for m in lifs}
    spikes, membranes, total = [[] for _ in lifs], [[] for _ in lifs], 0
    last = max(i for i, m in enumerate(model) if isinstance(m, snntorch.Leaky))
    with torch.no_grad():
        for _ in range(cycles):
            h = x
            for i, m in enumerate(model[:last + 1]):
                if isinstance(m, snntorch.Leaky):
                    h, mems[id(m)] = m(h, mems[id(m)])
                    spikes[lifs.index(m)].append(h.numpy().copy())
                    membranes[lifs.index(m)].append(mems[id(m)].numpy().copy())
                else:
                    h = m(h)
            total = total + h
        out = model[last + 1:](total / cycles)
    return [np.stack(s) for s in spikes], [np.stack(m) for m in membranes], out.numpy()


@pytest.mark.parametrize("reset", ["subtract", "zero", "none"])
def test_reference_matches_snntorch_on_random_networks(reset):
    torch.manual_seed(1)
    model = nn.Sequential(nn.Linear(20, 64), snntorch.Leaky(beta=0.9, reset_mechanism=reset),
                          nn.Linear(64, 64), snntorch.Leaky(beta=0.999, reset_mechanism=reset),
                          nn.Linear(64, 4))
    for p in model.parameters():
        nn.init.normal_(p, 0.0, 0.5)
    x = torch.randn(2000, 20)
    graph = lower_sequential(model, obs_size=20, cycles=10)
    ref = numpy_ref.run(graph, x.numpy(), membranes=True)
    spikes, _, out = _snntorch_run(model, x, 10)
    lif_nodes = graph.neuron_nodes()
    report = spike_agreement([ref.spikes[n] for n in lif_nodes],
                             [ref.membranes[n] for n in lif_nodes], spikes, 1.0)
    assert 0.1 < np.mean([s.mean() for s in spikes]) < 0.9
    # float32 torch vs float64 reference: flips may happen, only at the threshold
    assert report["first_flips_near_threshold"] == report["observations_with_flips"]
    assert report["flipped_neuron_cycles"] <= 1e-3 * report["neuron_cycles"]
    agree = np.ones(len(x), bool)
    for n, s in zip(lif_nodes, spikes):
        agree &= (ref.spikes[n] == s).all(axis=(0, 2))
    np.testing.assert_allclose(ref.outputs[agree], out[agree], atol=1e-5)


def test_float32_mode_and_activity_counters():
    graph = small_snn(cycles=5)
    obs = np.random.default_rng(3).standard_normal((50, 6))
    r64 = numpy_ref.run(graph, obs)
    r32 = numpy_ref.run(graph, obs, dtype=np.float32)
    assert r32.outputs.dtype == np.float32 and np.abs(r64.outputs - r32.outputs).max() < 0.05
    act = r64.activity
    assert act["fc1"].evaluations == 1 and act["fc1"].macs == 50 * 6 * 8  # held: computed once
    assert act["lif1"].neuron_updates == 5 * 50 * 8
    assert act["lif1"].spikes == int(r64.spikes["lif1"].sum())
    assert act["fc2"].synaptic_events == act["lif1"].spikes * 8  # one weight row per spike
    assert act["head"].evaluations == 1
