"""The chip model against SANA-FE itself (Boyle et al., IEEE TCAD 2025; pip package sanafe), a
simulator calibrated on Loihi silicon: the shipped SNN C = 10 compiled for loihi2, built in
SANA-FE from its placement (backends/loihi/sanafe_bridge.py), on the same in-flight
observations. SANA-FE delivers a spike one timestep after it is sent, so it is compared with
hardware timing over C timesteps (truncate). The oracle is SANA-FE's own simulation."""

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
    with pytest.raises(SnnCompileError, match="builds IntLIF layers only"):
        SanafeChip(cuba)


def test_energy_and_latency_agree_with_sanafe_in_hardware_timing(shipped):
    """`simulate --timing hardware --window truncate --energy-table sanafe`'s chip energy and
    latency per inference against SANA-FE's (its simple timing model) on the same observations:
    measured 828.5 vs 829.0 nJ and 52.8 vs 52.2 us on this machine (issue 20 asks 2 % / 5 %)."""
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
