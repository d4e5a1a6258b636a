"""The Loihi-style simulator: bit-exact with numpy-int (shipped policy, random graphs), hand
counts of events and hops, the energy model as a dot product, hardware timing, mapping errors."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from snncompile.backends import numpy_ref
from snncompile.backends.loihi import inference_report, sim_native
from snncompile.backends.loihi.sim import Simulator
from snncompile.errors import SnnCompileError
from snncompile.integer import energy
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import LOIHI1, LOIHI2
from snncompile.ir import ops, serialize
from snncompile.lower.builders import policy_attrs, spiking_mlp
from tests.conformance.cases import _int_wrap
from tests.graphs import random_snn

GOLDEN = Path(__file__).parent / "golden"


@pytest.mark.parametrize("target", ["loihi1", "loihi2"])
def test_aligned_timing_is_bit_identical_to_numpy_int_on_the_shipped_policy(target):
    graph = serialize.load(GOLDEN / f"snn_c10_{target}.v1.snn")
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs, expected = data["snn_c10/obs"], data[f"snn_c10/{target}"]
    ours = Simulator(graph, LOIHI1 if target == "loihi1" else LOIHI2).run(obs)
    assert ours.outputs.tobytes() == expected.tobytes()


def _first_divergence(ref, ours) -> str:
    for node, spikes in ref.spikes.items():
        diff = np.argwhere(spikes != ours.spikes[node])
        if diff.size:
            t, b, n = diff[0]
            return f"first divergence: {node}, timestep {t}, observation {b}, neuron {n}"
    return "outputs differ with identical spikes"


@pytest.mark.parametrize("seed", range(6))
def test_differential_against_numpy_int_on_random_integer_graphs(seed):
    float_graph = random_snn(seed, cuba=seed % 2 == 1, recurrent=seed % 3 == 0)
    obs = np.random.default_rng(100 + seed).normal(0, 1.5, (200, 5))
    profile = replace(LOIHI2, neurons_per_core=4)  # every layer split over several cores
    int_graph = quantize(float_graph, profile, obs)[0]
    ref = numpy_ref.run(int_graph, obs, membranes=True)
    ours = Simulator(int_graph, profile).run(obs, record=("spikes", "membranes"))
    assert len(Simulator(int_graph, profile).chip.cores) == 6
    assert ours.outputs.tobytes() == ref.outputs.tobytes(), _first_divergence(ref, ours)
    for node in ref.membranes:
        assert np.array_equal(ours.membranes[node], ref.membranes[node]), node


TWO_CORES = replace(LOIHI2, name="loihi2", cores_per_tile=1, mesh_tiles_x=2)


def test_counters_and_hops_equal_hand_counts_on_two_cores():
    """lif1 (core 0, tile (0,0)) spikes at t = 0 and 2; each spike is one message to lif
    (core 1, tile (1,0)): one east-west hop, one synaptic op (one neuron there)."""
    result = Simulator(_int_wrap(), TWO_CORES).run(np.array([[1.0]]))
    core0, core1 = result.hardware["per_core"]
    assert core0["spikes"] == 2 and core0["messages"] == 2 and core0["hops_ew"] == 2
    assert core0["hops_ns"] == 0 and core0["messages_in_tile"] == 0
    assert core1["synaptic_ops"] == 2 and core1["spikes"] == 0
    assert core0["neuron_updates_active"] == 4  # the injected current never stops
    assert core1["neuron_updates_active"] == 4  # -56 from t = 0 on: never idle again
    assert core0["barrier_syncs"] == core1["barrier_syncs"] == 4
    assert result.hardware["total"]["host_messages"] == 2  # one bias write, one count read


def _counts_from_spike_trains(graph, chip, spikes: dict, batch: int, timesteps: int) -> list:
    """Each core's counters derived from spike trains (C, B, N) of the layers: its spikes; a
    synaptic op per delivered spike (source spikes at t - delay, t < C) per neuron of the core;
    one message per spike per destination core (every core of every layer it feeds), with the
    tile hops |dx| and |dy| between the cores; every neuron updated every timestep."""
    counts = []
    for core in chip.cores:
        neurons = core.hi - core.lo
        fired = int(spikes[core.node][:, :, core.lo:core.hi].sum())
        delivered = 0
        for synapses in graph.input_edges(core.node):
            if isinstance(graph.op(synapses.source), ops.IntDense):
                (edge,) = graph.input_edges(synapses.source)
                delivered += int(spikes[edge.source][:timesteps - edge.delay].sum())
        destinations = [d for s in graph.consumers(core.node) for layer in graph.consumers(s)
                        if graph.op(layer).traits.neurons for d in chip.layer_cores[layer]]
        counts.append({"spikes": fired, "synaptic_ops": delivered * neurons,
                       "neuron_updates": neurons * timesteps * batch,
                       "messages": fired * len(destinations),
                       "messages_in_tile": fired * sum(d.tile == core.tile for d in destinations),
                       "hops_ew": fired * sum(abs(d.x - core.x) for d in destinations),
                       "hops_ns": fired * sum(abs(d.y - core.y) for d in destinations),
                       "barrier_syncs": timesteps * batch})
    return counts


@pytest.mark.parametrize("kernel", ["c", "python"])
@pytest.mark.parametrize("cuba, recurrent", [(False, False), (True, False), (False, True)])
def test_per_core_counters_equal_counts_from_the_reference_spike_trains(monkeypatch, cuba,
                                                                        recurrent, kernel):
    """Oracle: the reference interpreter's spike trains (numpy-int, not the chip model),
    turned into counts by _counts_from_spike_trains; 6 cores on a 2 x 2 mesh of 2-core tiles."""
    if kernel == "c" and isinstance(sim_native.library(), str):
        pytest.skip(f"chip kernel unavailable: {sim_native.library()} (needs gcc)")
    monkeypatch.setenv("SNNCOMPILE_CHIP_KERNEL", kernel)
    obs = np.random.default_rng(7).normal(0, 1.5, (30, 5))
    profile = replace(LOIHI2, neurons_per_core=4, cores_per_tile=2, mesh_tiles_x=2)
    int_graph = quantize(random_snn(1, cuba, recurrent), profile, obs)[0]
    sim = Simulator(int_graph, profile)
    assert (sim.kernel is None) == (kernel == "python"), sim.kernel_reason
    result = sim.run(obs, record=())
    spikes = numpy_ref.run(int_graph, obs).spikes
    assert all(0.1 < trains.mean() < 0.9 for trains in spikes.values())  # the layers spike
    expected = _counts_from_spike_trains(int_graph, sim.chip, spikes, 30, int_graph.cycles)
    assert len(expected) == 6 and sum(c["hops_ew"] for c in expected) > 0
    assert sum(c["hops_ns"] for c in expected) > 0 and sum(c["messages_in_tile"]
                                                           for c in expected) > 0
    for core, (ours, theirs) in enumerate(zip(result.hardware["per_core"], expected)):
        updates = ours["neuron_updates_active"] + ours["neuron_updates_idle"]
        # the counters the oracle derives, compared as one dict (a failure shows them all)
        assert {**ours, "neuron_updates": updates} == {**ours, **theirs}, f"core {core}"
    total = result.hardware["total"]
    assert total["host_messages"] == 30 * 12 + 30 * 10  # lif1's current in, lif2's counts out

    report = inference_report(sim, total, result.hardware["per_core"],
                              result.hardware["critical_ns"], 30, 0.01)
    per_inference = {"spikes": sum(int(t.sum()) for t in spikes.values()) / 30,
                     "synops": sum(c["synaptic_ops"] for c in expected) / 30,
                     "neuron_updates": (12 + 10) * int_graph.cycles,
                     "hops": sum(c["hops_ew"] + c["hops_ns"] for c in expected) / 30}
    for key, value in per_inference.items():
        assert report[f"{key}_per_inference"] == pytest.approx(value, rel=1e-12), key


def _timestep(**per_core: dict) -> np.ndarray:
    """One timestep's events, (cores, CHIP_COUNTERS), from counter dicts by core name."""
    return np.array([[counts.get(k, 0) for k in energy.CHIP_COUNTERS]
                     for counts in per_core.values()])


def test_energy_is_the_dot_product_of_counts_and_table():
    counts = {"synaptic_ops": 10, "neuron_updates_active": 3, "neuron_updates_idle": 2,
              "messages_in_tile": 4, "hops_ew": 5, "hops_ns": 1, "barrier_syncs": 2}
    cost = energy.inference_cost(counts, 300.0, 2, energy.DAVIES2018, 0.01, tiles=1)
    by_hand = (10 * 23.6 + 3 * 81 + 2 * 52 + 4 * 1.7 + 5 * 3.0 + 1 * 4.0) * 1e-12
    assert cost["energy_per_inference_j"] == pytest.approx(by_hand)
    assert cost["latency_per_inference_s"] == pytest.approx((300.0 + 2 * 113.0) * 1e-9)
    assert cost["shortcut_energy_j"] == pytest.approx(10 * 23.6e-12)


def test_the_critical_path_of_a_timestep_follows_each_tables_timing_model():
    """By hand, Davies 2018: a core does its events in series, the slowest core sets the
    timestep. SANA-FE's simple model (src/schedule.cpp): the slowest of any core's neuron stage
    (updates 9.7 / 6.0 ns, spikes 30 ns, messages out 5.1 ns) and message stage (16 ns per
    received message, 3.8 ns per synaptic op); hops are transit."""
    step = _timestep(a={"neuron_updates_active": 10, "spikes": 4, "messages": 8, "hops_ew": 50,
                        "messages_in_tile": 8},
                     b={"synaptic_ops": 40, "messages_received": 4, "neuron_updates_idle": 10})
    davies = max(10 * 8.4 + 8 * 2.1 + 50 * 4.1, 40 * 3.5 + 10 * 5.3)
    assert energy.timestep_critical_ns(energy.DAVIES2018, step) == pytest.approx(davies)
    sanafe = max(10 * 9.7 + 4 * 30 + 8 * 5.1, 10 * 6.0, 4 * 16 + 40 * 3.8)
    assert energy.timestep_critical_ns(energy.SANAFE, step) == pytest.approx(sanafe)
    two_timesteps = np.stack([step, step[::-1]])  # the same cores, in the other order
    assert energy.timestep_critical_ns(energy.SANAFE, two_timesteps).tolist() == \
        pytest.approx([sanafe, sanafe])


def test_sync_per_timestep_by_tiles_used():
    """Davies 2018 Table 2: 113 ns (1 tile) to 465 ns (32), linear between (assumed);
    SANA-FE's loihi.yaml latency_sync {1: 0.6, 2: 1.0, 4: 1.4, 29: 1.8} us, looked up as its
    LookupTable does (src/utils.hpp: the largest key not above the tiles used)."""
    assert energy.sync_ns(energy.DAVIES2018, 1) == 113.0
    assert energy.sync_ns(energy.DAVIES2018, 32) == energy.sync_ns(energy.DAVIES2018, 40) == 465.0
    assert energy.sync_ns(energy.DAVIES2018, 16.5) == pytest.approx((113.0 + 465.0) / 2)
    sanafe = [energy.sync_ns(energy.SANAFE, t) for t in (1, 2, 3, 4, 12, 28, 29, 32)]
    assert sanafe == [600.0, 1000.0, 1000.0, 1400.0, 1400.0, 1400.0, 1800.0, 1800.0]


def test_report_per_inference_divides_by_inferences():
    sim = Simulator(_int_wrap(), TWO_CORES)
    result = sim.run(np.ones((3, 1)))
    report = inference_report(sim, result.hardware["total"], result.hardware["per_core"],
                              result.hardware["critical_ns"], 3,
                              0.01, "loihi2-estimate")
    assert report["synops_per_inference"] == 2 and report["spikes_per_inference"] == 2
    assert report["hops_per_inference"] == 2 and report["cores_used"] == 2
    assert report["energy"]["table"] == "loihi2-estimate" and report["energy"]["estimate"]
    host = report["energy"]["host"]
    assert report["energy_per_inference_j"] == pytest.approx(
        report["energy"]["energy_per_inference_j"] + host["energy_j"])
    with pytest.raises(SnnCompileError, match="unknown energy table 'sanafe9'"):
        inference_report(sim, result.hardware["total"], result.hardware["per_core"],
                         result.hardware["critical_ns"], 3, 0.01, "sanafe9")


def test_hardware_timing_delays_each_layer_hop_by_one_timestep():
    sim = Simulator(_int_wrap(), TWO_CORES, timing="hardware")
    assert sim.timesteps == 5  # C + depth - 1
    result = sim.run(np.array([[1.0]]), record=("spikes", "membranes"))
    assert result.spikes["lif1"][:, 0, 0].tolist() == [1, 0, 1, 0, 1]
    assert result.membranes["lif"][:, 0, 0].tolist() == [0, -56, -56, -112, -112]
    truncated = Simulator(_int_wrap(), TWO_CORES, timing="hardware", window="truncate")
    assert truncated.timesteps == 4


def test_float_graphs_and_over_large_networks_get_named_errors():
    with pytest.raises(SnnCompileError, match="runs integer graphs"):
        Simulator(random_snn(0, False, False), LOIHI2)
    rng = np.random.default_rng(0)
    layers = [(rng.normal(0, 0.3, (140_000, 5)), np.zeros(140_000))]
    big = spiking_mlp(layers, (rng.normal(0, 0.01, (2, 140_000)), np.zeros(2)),
                      dict(beta=0.9, threshold=1.0, reset="zero", reset_timing="delayed"),
                      policy_attrs(2, 5, 2, {"kind": "snn", "network": "actor", "file": "b"}),
                      "action")
    int_graph = quantize(big, LOIHI1, rng.normal(0, 1, (50, 5)))[0]
    with pytest.raises(SnnCompileError, match="node 'lif1': the graph needs 137 cores, loihi1 "
                                              "has 128"):
        Simulator(int_graph, LOIHI1)


@pytest.mark.parametrize("timing", ["aligned", "hardware"])
@pytest.mark.parametrize("seed", range(4))
def test_the_c_kernel_equals_the_python_chip_model(monkeypatch, seed, timing):
    """Same outputs and every per-core counter, kernel vs the readable model."""
    from snncompile.backends.loihi import sim_native

    if isinstance(sim_native.library(), str):
        pytest.skip(f"chip kernel unavailable: {sim_native.library()} (needs gcc)")
    float_graph = random_snn(seed, cuba=seed % 2 == 1, recurrent=seed < 2)
    obs = np.random.default_rng(seed).normal(0, 1.5, (70, 5))
    profile = replace(LOIHI2, neurons_per_core=3, cores_per_tile=2, mesh_tiles_x=2)
    int_graph = quantize(float_graph, profile, obs)[0]
    fast = Simulator(int_graph, profile, timing)
    assert fast.kernel is not None, fast.kernel_reason
    monkeypatch.setenv("SNNCOMPILE_CHIP_KERNEL", "python")
    model = Simulator(int_graph, profile, timing)
    assert model.kernel is None
    a, b = fast.run(obs, record=()), model.run(obs, record=())
    assert a.outputs.tobytes() == b.outputs.tobytes()
    assert a.hardware["per_core"] == b.hardware["per_core"]
    assert a.hardware["total"] == b.hardware["total"] and a.hardware["total"]["hops_ew"] > 0


class _SpikeCountingNumpyInt:
    """numpy-int controller (the reference interpreter, not the chip model) that adds up the
    spike trains it records; `simulate --verify` runs it in lockstep on the flying drones."""

    def __init__(self, graph):
        self.interpreter, self.inferences = numpy_ref.Interpreter(graph, np.float64), 0
        self.spikes = dict.fromkeys(graph.neuron_nodes(), 0)
        self.per_timestep = []  # per call: {layer: spikes per (timestep, drone)}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        result = self.interpreter.run(obs, ("spikes",))
        self.inferences += obs.shape[0]
        for layer, trains in result.spikes.items():
            self.spikes[layer] += int(trains.sum())
        self.per_timestep.append({layer: trains.sum(axis=2)
                                  for layer, trains in result.spikes.items()})
        return result.outputs


def test_simulate_verifies_against_numpy_int_and_reports_per_inference(monkeypatch, capsys):
    """Oracle for the counters: the spike trains of numpy-int on the drone-steps the chip flew
    (the --verify reference: bit-identical actions): spikes; spikes of lif1 and lif2 x the 64
    neurons each feeds give synaptic ops (lif3 feeds the host's readout); one message per spike,
    in the one tile all 3 cores share (no hops); 3 x 64 neurons x 10 timesteps; 64 current
    writes and 64 count reads per step."""
    from snncompile import backends
    from snncompile.cli import main

    counting = []
    factory = backends.controller_factory

    def make_counting(graph):
        counting.append(_SpikeCountingNumpyInt(graph))
        return counting[-1]

    monkeypatch.setattr(backends, "controller_factory",
                        lambda name: make_counting if name == "numpy-int" else factory(name))
    path = GOLDEN / "snn_c10_loihi2.v1.snn"
    assert main(["simulate", str(path), "--episodes", "3", "--verify", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["verify"]["verdict"] == "PASS" and report["verify"]["steps"] > 100
    assert report["cores_used"] == 3 and report["flight"]["episodes"] == 3
    assert report["hardware"]["energy"]["estimate"] is True  # Loihi 2 figures are estimates

    (reference,) = counting
    n, spikes = reference.inferences, reference.spikes
    assert report["hardware"]["inferences"] == n == report["verify"]["steps"]
    assert report["spikes_per_inference"] == pytest.approx(sum(spikes.values()) / n, rel=1e-12)
    feeding_the_chip = spikes["lif1"] + spikes["lif2"]
    assert report["synops_per_inference"] == pytest.approx(64 * feeding_the_chip / n, rel=1e-12)
    assert report["neuron_updates_per_inference"] == 3 * 64 * 10
    assert report["hops_per_inference"] == 0
    counters = report["hardware"]["counters_per_inference"]
    assert counters["messages"] == counters["messages_in_tile"] == \
        pytest.approx(feeding_the_chip / n, rel=1e-12)
    assert counters["host_messages"] == 64 + 64 and counters["barrier_syncs"] == 3 * 10

    # energy and latency by hand from those counts and Davies 2018 Table 2 (pJ, ns), the host
    # link's 320 pJ / 10 ns a word; the neuron updates' active/idle split is the chip's own
    layers = report["hardware"]["counters_per_layer"]
    active = {layer: layers[layer]["neuron_updates_active"] for layer in ("lif1", "lif2", "lif3")}
    assert sum(active.values()) + counters["neuron_updates_idle"] == pytest.approx(1920)
    energy_pj = 23.6 * 64 * feeding_the_chip / n + 81.0 * sum(active.values()) \
        + 52.0 * (1920 - sum(active.values())) + 1.7 * feeding_the_chip / n + 320.0 * 128
    assert report["energy_per_inference_j"] == pytest.approx(energy_pj * 1e-12, rel=1e-9)
    # latency: each timestep's slowest core (one core per layer, its events in series: synaptic
    # ops in, 64 neuron updates, a message per spike sent), plus the 113 ns barrier of 1 tile
    # every neuron of lif2 / lif3 updates (biases), as the sums assume; lif1 has a rare idle
    # update (about 0.003 per inference, 3.1 ns less), within the tolerance below
    assert active["lif2"] == active["lif3"] == 640 and active["lif1"] > 639.9
    critical_ns = 0.0
    for call in reference.per_timestep:
        lif1, lif2, lif3 = (call[layer] for layer in ("lif1", "lif2", "lif3"))
        cores = np.stack([64 * 8.4 + 2.1 * lif1, 3.5 * 64 * lif1 + 64 * 8.4 + 2.1 * lif2,
                          3.5 * 64 * lif2 + 64 * 8.4 + 0 * lif3])
        critical_ns += cores.max(axis=0).sum()
    latency_ns = critical_ns / n + 10 * 113.0 + 10.0 * 128
    assert report["latency_per_inference_s"] == pytest.approx(latency_ns * 1e-9, rel=1e-6)


def test_chip_options_and_float_graphs_are_one_line_errors(tmp_path, capsys):
    from snncompile.cli import main
    from snncompile.lower import lower_sb3_zip

    shipped = GOLDEN.parent.parent / "examples" / "policies" / "snn_c10.zip"
    float_graph = serialize.save(lower_sb3_zip(shipped), tmp_path / "f.snn")
    assert main(["eval", str(float_graph), "--timing", "hardware", "--episodes", "1"]) == 2
    assert main(["simulate", str(float_graph), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "snncompile: error: --timing applies to --backend chip only"
    assert err[1] == "snncompile: error: the chip backend runs integer graphs (compile a " \
        "spiking graph with --target loihi1, loihi2 or spinnaker2); node 'fc1' is a float op"
    assert len(err) == 2


def test_any_energy_table_prices_a_loihi2_graph_labelled_as_an_estimate(capsys):
    """A table prices events: SANA-FE's Loihi 1 table on a loihi2 graph is allowed, and each
    report says whether its figures are an estimate for this chip."""
    from snncompile.cli import main

    l2 = str(GOLDEN / "snn_c10_loihi2.v1.snn")
    assert main(["simulate", l2, "--episodes", "1", "--energy-table", "sanafe", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)["hardware"]
    assert report["energy"]["table"] == "sanafe" and report["energy"]["estimate"] is True
    assert report["energy"]["describes"] == ["loihi1"]
    assert set(report["energy_by_table"]) == {"sanafe", "davies2018", "loihi2-estimate"}
    assert all(cost["estimate"] for cost in report["energy_by_table"].values())


def test_graphs_of_other_targets_and_meaningless_options_are_refused(capsys):
    from snncompile.cli import main

    m7 = str(GOLDEN / "snn_c10_cortex-m7.v1.snn")
    l2 = str(GOLDEN / "snn_c10_loihi2.v1.snn")
    assert main(["simulate", m7, "--episodes", "1"]) == 2
    assert main(["simulate", l2, "--episodes", "1", "--window", "truncate"]) == 2
    assert main(["simulate", l2, "--episodes", "1", "--timing", "hardware", "--verify"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "graph compiled for cortex-m7, not a neuromorphic chip" in err[0]
    assert err[1].endswith("--window applies to --timing hardware")
    assert "hardware timing delays every layer hop" in err[2]
    with pytest.raises(SnnCompileError, match="graph compiled for loihi2, simulated as loihi1"):
        Simulator(serialize.load(l2), LOIHI1)
    with pytest.raises(SnnCompileError, match=r"observations of shape \(20,\): the graph's "
                                              r"input node 'obs' takes 20 values"):
        Simulator(serialize.load(l2), "loihi2").run(np.zeros(20))


def test_comm_aware_mapping_lowers_hops_and_auto_keeps_the_cheaper():
    from snncompile.integer.placement import place

    graph = serialize.load(GOLDEN / "snn_c10_loihi2.v1.snn")
    profile = replace(LOIHI2, neurons_per_core=4)  # 48 cores over 12 tiles
    obs = np.load(GOLDEN / "shipped_actions.npz")["snn_c10/obs"][:50]
    hops = {}
    for mapping in ("greedy", "comm-aware"):
        placed = place(graph, profile, mapping)
        cores = placed.attrs["placement"]["cores"]
        assert sorted(c["core"] for c in cores) == list(range(48))
        assert max(sum(c["tile"] == t for c in cores) for t in range(12)) <= 4
        total = Simulator(placed, profile).run(obs, record=()).hardware["total"]
        hops[mapping] = total["hops_ew"] + total["hops_ns"]
    assert hops["comm-aware"] < 0.8 * hops["greedy"]
    auto = place(graph, profile).attrs["placement"]
    assert auto["mapping"] == "comm-aware"
    assert auto["mesh_cost"]["comm-aware"] < auto["mesh_cost"]["greedy"]


@pytest.mark.parametrize("timing", ["aligned", "hardware"])
@pytest.mark.parametrize("engine", ["kernel", "model"])
def test_outputs_on_chip_are_one_more_core_counted_from_the_spikes_it_receives(timing, engine):
    """`readout="chip"`: the same action bits; by hand from the last layer's spike trains
    (recorded by the same run): per spike one message to the output core and 4 synaptic ops
    there; the 4 compartments update from the timestep after the first spike reaches them
    (hardware: a message takes one timestep) and idle before; the host reads 4 outputs instead
    of 64 spike counters."""
    if engine == "kernel" and isinstance(sim_native.library(), str):
        pytest.skip(f"chip kernel unavailable: {sim_native.library()} (needs gcc)")
    graph = serialize.load(GOLDEN / "snn_c10_loihi2.v1.snn")
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs = data["snn_c10/obs"][:40]
    host = Simulator(graph, "loihi2", timing=timing).run(obs, (), engine=engine)
    sim = Simulator(graph, "loihi2", timing=timing, readout="chip")
    chip = sim.run(obs, ("spikes",), engine=engine)
    assert chip.outputs.view(np.uint64).tolist() == host.outputs.view(np.uint64).tolist()
    out_core = sim.chip.cores[-1]
    assert out_core.node == "head" and (out_core.lo, out_core.hi) == (0, 4)
    assert out_core.tile == sim.chip.layer_cores["lif3"][0].tile  # the tile has a free core
    sent = chip.spikes["lif3"].sum(axis=2)  # (timesteps, drones)
    reached = np.cumsum(sent, axis=0) > 0
    if timing == "hardware":
        reached = np.vstack([np.zeros_like(reached[:1]), reached[:-1]])
    ours, theirs = chip.hardware["per_core"][-1], host.hardware["per_core"]
    assert ours["synaptic_ops"] == 4 * sent.sum() and ours["messages_received"] == sent.sum()
    assert ours["neuron_updates_active"] == 4 * reached.sum()
    assert ours["neuron_updates_idle"] == 4 * (~reached).sum()
    lif3_core = chip.hardware["per_core"][2]
    assert lif3_core["messages"] == theirs[2]["messages"] + sent.sum()
    assert chip.hardware["total"]["host_messages"] == 40 * (64 + 4)


@pytest.mark.parametrize("target", ["loihi1", "loihi2", "spinnaker2"])
def test_the_chip_backend_runs_every_mesh_profile_as_numpy_int(target):
    """`chip` (the mesh-chip model, whatever the chip family; `loihi` its old name) runs a
    seeded spiking MLP compiled for each mesh profile, equal to numpy-int in aligned timing,
    and is what the backend lists and verify's default name."""
    from snncompile import backends
    from snncompile.api import VERIFY_BACKENDS, compile_graph
    from snncompile.integer.targets import mesh_chips
    from tests.graphs import small_snn

    assert target in mesh_chips() and "chip" in backends.BACKENDS and "chip" in VERIFY_BACKENDS
    obs = np.random.default_rng(3).normal(0, 1, (40, 6))
    graph = small_snn(seed=2, reset="zero")  # the reset every mesh profile runs
    int_graph, _ = compile_graph(graph, target, obs)
    expected = backends.run("numpy-int", int_graph, obs).outputs
    for name in ("chip", "loihi"):
        assert np.array_equal(backends.run(name, int_graph, obs).outputs, expected), name
    assert backends.run("chip", int_graph, obs).hardware["per_core"]  # the chip's own counts

