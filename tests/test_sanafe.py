"""The chip model against SANA-FE itself (Boyle et al., IEEE TCAD 2025; pip package sanafe), a
simulator calibrated on Loihi silicon: the shipped SNN C = 10 compiled for loihi2, built in
SANA-FE from its placement (backends/loihi/sanafe_bridge.py), on the same in-flight
observations. SANA-FE delivers a spike one timestep after it is sent, so it is compared with
hardware timing over C timesteps (truncate). The oracle is SANA-FE's own simulation."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from snncompile.backends.loihi.sim import Simulator
from snncompile.integer.placement import place
from snncompile.integer.targets import get_profile
from snncompile.ir import serialize

pytest.importorskip("sanafe", reason="the SANA-FE cross-check needs the package sanafe")

GOLDEN = Path(__file__).parent / "golden"
SPIKE_TOLERANCE = 0.005  # per layer, relative: SANA-FE's soma is float and resets at once


@pytest.fixture(scope="module")
def shipped():
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip, injected_currents

    graph = place(serialize.load(GOLDEN / "snn_c10_loihi2.v1.snn"), get_profile("loihi2"))
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs = data["snn_c10/obs"][:200]
    theirs = SanafeChip(graph).run(injected_currents(graph, obs))
    return graph, obs, theirs


def test_spikes_per_layer_agree_with_sanafe(shipped):
    graph, obs, theirs = shipped
    ours = Simulator(graph, "loihi2", timing="hardware", window="truncate").run(
        obs, ("spikes",))
    for layer in graph.neuron_nodes():
        sanafe_mean = np.mean([counts[layer] for counts in theirs["spikes"]])
        our_mean = ours.spikes[layer].sum() / len(obs)
        assert sanafe_mean > 50  # every layer is busy: the comparison means something
        assert our_mean == pytest.approx(sanafe_mean, rel=SPIKE_TOLERANCE), layer


def test_the_bridge_refuses_what_it_cannot_build():
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip
    from snncompile.errors import SnnCompileError
    from tests.conformance.cases import INT_CASES

    cuba = next(c for c in INT_CASES if c.name == "int_cuba_lif").build()
    with pytest.raises(SnnCompileError, match=r"kinds with a SANA-FE soma \(lif\) only"):
        SanafeChip(cuba)


def test_energy_and_latency_agree_with_sanafe_in_hardware_timing(shipped):
    """`simulate --timing hardware --window truncate --energy-table sanafe`'s chip energy and
    latency per inference against SANA-FE's (its simple timing model) on the same observations:
    measured 828.5 vs 829.0 nJ and 52.15 vs 52.19 us (AMD EPYC Zen 3; issue 20 asks 2 % / 5 %).
    Latency follows SANA-FE's simple timing model with the sanafe table (energy.py)."""
    from snncompile.backends.loihi import LoihiController

    graph, obs, theirs = shipped
    controller = LoihiController(graph, timing="hardware", window="truncate")
    controller(obs)
    ours = controller.report("sanafe")["energy"]
    sanafe_energy, sanafe_latency = np.mean(theirs["energy_j"]), np.mean(theirs["sim_time_s"])
    figures = (f"energy {ours['energy_per_inference_j'] * 1e9:.1f} vs {sanafe_energy * 1e9:.1f} "
               f"nJ, latency {ours['latency_per_inference_s'] * 1e6:.2f} vs "
               f"{sanafe_latency * 1e6:.2f} us")
    assert ours["energy_per_inference_j"] == pytest.approx(sanafe_energy, rel=0.02), figures
    assert ours["latency_per_inference_s"] == pytest.approx(sanafe_latency, rel=0.05), figures


@pytest.fixture(scope="module")
def spread():
    """The shipped graph placed 16 neurons a core on a mesh 2 tiles wide: 12 cores on 3 tiles
    (hops east-west and north-south), built into SANA-FE at the same mesh positions."""
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip, injected_currents

    profile = replace(get_profile("loihi2"), neurons_per_core=16, mesh_tiles_x=2)
    graph = place(serialize.load(GOLDEN / "snn_c10_loihi2.v1.snn"), profile)
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs = data["snn_c10/obs"][:100]
    chip = SanafeChip(graph)
    injected = injected_currents(graph, obs)
    return (graph, profile, obs, chip.run(injected),
            chip.run(injected, timing_model="detailed"))


def test_a_network_over_three_tiles_agrees_with_sanafe(spread):
    """Spikes per layer, messages and hops within 0.5 %, energy within 2 %, latency within 5 %
    of SANA-FE's simple timing: measured 936.5 vs 936.9 nJ, 23.92 vs 23.92 us, hops 560.1 /
    505.4 vs 560.4 / 505.6 (AMD EPYC Zen 3). SANA-FE's detailed timing adds an estimate of
    the network's blocking (25.0 us, +4.6 %); held to 10 %."""
    from snncompile.backends.loihi import LoihiController

    graph, profile, obs, simple, detailed = spread
    controller = LoihiController(graph, timing="hardware", window="truncate", target=profile,
                                 detailed_timing=True)
    controller(obs)
    report = controller.report("sanafe")
    assert report["tiles_used"] == 3 and report["cores_used"] == 12
    counters = report["counters_per_inference"]
    assert counters["hops_ew"] > 100 and counters["hops_ns"] > 100
    for layer in graph.neuron_nodes():
        sanafe_mean = np.mean([counts[layer] for counts in simple["spikes"]])
        assert report["counters_per_layer"][layer]["spikes"] == pytest.approx(
            sanafe_mean, rel=SPIKE_TOLERANCE), layer
    for key in ("messages", "hops_ew", "hops_ns"):
        sanafe_mean = np.mean([counts[key] for counts in simple["messages"]])
        assert counters[key] == pytest.approx(sanafe_mean, rel=SPIKE_TOLERANCE), key
    ours = report["energy"]
    assert ours["energy_per_inference_j"] == pytest.approx(np.mean(simple["energy_j"]),
                                                           rel=0.02)
    assert ours["sync_per_timestep_s"] == pytest.approx(1.0e-6)  # SANA-FE: 2-3 tiles, 1.0 us
    latency = ours["latency_per_inference_s"]
    assert latency == pytest.approx(np.mean(simple["sim_time_s"]), rel=0.05)
    assert latency == pytest.approx(np.mean(detailed["sim_time_s"]), rel=0.10)
    queued = controller.report("sanafe-detailed")["energy"]["latency_per_inference_s"]
    assert queued == pytest.approx(np.mean(detailed["sim_time_s"]), rel=0.02)


def test_the_detailed_timing_agrees_with_sanafes_on_a_45_core_mlp():
    """A 20-300-300-300-4 MLP (seeded weights), 20 neurons a core: 45 cores on 12 tiles of
    SANA-FE's 8 x 4 Loihi mesh. SANA-FE's detailed timing (its messages queued on the network)
    is 12 % above the slowest core's stage here; the `sanafe-detailed` table lands 3.1 % to
    5.3 % below it: measured 109.4 us against 112.95 to 115.51 us over six SANA-FE builds
    (SANA-FE's detailed model varies by 2.3 % between builds of the same network), on 10
    observations (AMD EPYC, 2 cores). Held to 5 % plus the spread two builds show."""
    from snncompile.backends.loihi import LoihiController
    from snncompile.backends.loihi.bench import synthetic_mlp
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip, injected_currents
    from snncompile.integer.quantize import quantize

    profile = replace(get_profile("loihi2"), neurons_per_core=20)
    obs = np.random.default_rng(1).normal(0, 1, (10, 20))
    graph = place(quantize(synthetic_mlp(-0.05, width=300, layers=3), profile, obs)[0], profile)
    # SANA-FE's detailed timing differs between builds of the same network (112.95 to
    # 115.51 us over six builds here, its own run-to-run spread): two builds, their mean,
    # and the tolerance widened by the spread they show
    runs = [np.mean(SanafeChip(graph, profile).run(injected_currents(graph, obs),
                                                   timing_model="detailed")["sim_time_s"])
            for _ in range(2)]
    controller = LoihiController(graph, timing="hardware", window="truncate", target=profile,
                                 detailed_timing=True)
    controller(obs)
    report = controller.report("sanafe-detailed")
    assert report["cores_used"] == 45 and report["tiles_used"] == 12
    sanafe, spread = np.mean(runs), (max(runs) - min(runs)) / min(runs)
    queued = report["energy"]["latency_per_inference_s"]
    stages = controller.report("sanafe")["energy"]["latency_per_inference_s"]
    assert queued == pytest.approx(sanafe, rel=0.05 + spread), (queued, runs)
    assert stages < 0.92 * min(runs)  # what the queueing adds: the simple model misses it


def test_outputs_kept_on_chip_agree_with_sanafe():
    """The readout head as 4 compartments on chip (`--readout chip`), in SANA-FE as a
    non-spiking, non-leaking group on the same core: measured 888.9 vs 889.3 nJ, 52.95 vs
    52.98 us on 100 observations (AMD EPYC Zen 3); the host-read figure is lower by the
    outputs' messages, synaptic ops and updates."""
    from snncompile.backends.loihi import LoihiController
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip, injected_currents

    graph = place(serialize.load(GOLDEN / "snn_c10_loihi2.v1.snn"), get_profile("loihi2"))
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs = data["snn_c10/obs"][:100]
    theirs = SanafeChip(graph, outputs_on_chip=True).run(injected_currents(graph, obs))
    figures = {}
    for readout in ("chip", "host"):
        controller = LoihiController(graph, timing="hardware", window="truncate",
                                     readout=readout)
        controller(obs)
        figures[readout] = controller.report("sanafe")["energy"]
    ours = figures["chip"]
    assert ours["energy_per_inference_j"] == pytest.approx(np.mean(theirs["energy_j"]),
                                                           rel=0.02)
    assert ours["latency_per_inference_s"] == pytest.approx(np.mean(theirs["sim_time_s"]),
                                                            rel=0.05)
    assert figures["host"]["energy_per_inference_j"] < 0.95 * ours["energy_per_inference_j"]


@pytest.fixture(scope="module")
def cnn_in_both():
    """The NIR paper's N-MNIST network in Norse's one-bit reading (IF neurons, reset to zero)
    compiled for loihi1 (1,024 neurons a core: 11 cores, 3 more of input-event generators),
    built into SANA-FE with its synapses one by one and input neurons on the same cores; 2
    seeded 12-step 5 %-dense event streams, each starting empty."""
    from snncompile.api import compile_graph
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip
    from snncompile.ir.nir_io import import_nir

    rng = np.random.default_rng(5)
    calibration = (rng.random((4, 30, 2312)) < 0.05).astype(float)
    with pytest.warns(Warning):
        graph = import_nir(Path(__file__).parent / "nir_paper" / "cnn_sinabs.nir",
                           convention="norse")
    graph, _ = compile_graph(graph, "loihi1", calibration)
    streams = (rng.random((2, 12, 2312)) < 0.05).astype(float)
    streams[:, 0] = 0
    chip = SanafeChip(graph)
    return graph, streams, chip.run_events(streams), chip.run_events(streams, "detailed")


def test_the_cnn_on_the_chip_model_agrees_with_sanafe(cnn_in_both):
    """Every layer's spikes, the messages and hops equal SANA-FE's (integer weights x 2^6, no
    leak: its float soma is exact here), the chip energy within 0.5 % (measured +0.008 % on 3
    x 30 steps), latency within 5 % in both timing models (measured -1.5 % on 3 x 30 steps:
    SANA-FE's generators fire each frame a timestep ahead, so a frame's messages fall in the
    timestep before; AMD EPYC, 2 cores)."""
    from snncompile.api import result_cost

    graph, streams, simple, detailed = cnn_in_both
    sim = Simulator(graph, "loihi1", timing="hardware", detailed_timing=True,
                    event_inputs="chip")
    ours = sim.run(streams, ("spikes",))
    assert len(sim.chip.cores) == 14 and sim.chip.tiles == 4
    for layer in graph.neuron_nodes():
        assert ours.spikes[layer].sum() == sum(c[layer] for c in simple["spikes"]), layer
    for key in ("messages", "hops_ew", "hops_ns"):
        assert ours.hardware["total"][key] == sum(m[key] for m in simple["messages"]), key
    steps = streams.shape[1]
    for table, theirs in (("sanafe", simple), ("sanafe-detailed", detailed)):
        cost = result_cost(graph, ours, table)["energy"]
        assert cost["energy_per_inference_j"] * steps == pytest.approx(
            np.mean(theirs["energy_j"]), rel=0.005)
        assert cost["latency_per_inference_s"] * steps == pytest.approx(
            np.mean(theirs["sim_time_s"]), rel=0.05), table


def test_the_bridge_refuses_event_streams_it_cannot_feed(cnn_in_both):
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip
    from snncompile.errors import SnnCompileError

    graph, streams, _, _ = cnn_in_both
    chip = SanafeChip.__new__(SanafeChip)
    chip.events, chip.mapped = ["0_events"], {"0_events": [None] * 2312}
    with pytest.raises(SnnCompileError, match="starting with an empty frame"):
        chip.run_events(np.ones((1, 3, 2312)))
    with pytest.raises(SnnCompileError, match="one-bit events"):
        chip.run_events(streams * 2)
    with pytest.raises(SnnCompileError, match="streams of 20 inputs, node '0_events' takes "
                                              "2312"):
        chip.run_events(np.zeros((1, 3, 20)))


def test_bench_sims_sanafe_rows_in_a_small_form():
    """bench sim's SANA-FE part (backends/loihi/bench_sanafe.py) on 5 observations of the
    shipped graph: the keys of examples/bench_sim.json's rows, rates that agree with the
    counts and times, the same synaptic events both runs."""
    import json

    from snncompile.backends.loihi import bench_sanafe

    graph = place(serialize.load(GOLDEN / "snn_c10_loihi2.v1.snn"), get_profile("loihi2"))
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs = data["snn_c10/obs"][:5]
    row = bench_sanafe.shipped(graph, obs, repeats=1)
    shipped_file = json.loads((Path(__file__).parent.parent / "examples" / "bench_sim.json")
                              .read_text())
    assert set(row) == set(shipped_file["sanafe"]["networks"][0])
    assert row["engine"] == "c" and row["synaptic_events"] > 1000
    assert row["ours_synops_per_s"] == pytest.approx(row["synaptic_events"] / row["ours_s"])
    assert row["sanafe_synops_per_s"] == pytest.approx(row["synaptic_events"] / row["sanafe_s"])
    assert row["speedup_vs_sanafe"] == pytest.approx(row["sanafe_s"] / row["ours_s"])
