"""Target profiles as data (issue 23): families, the energy tables that price each profile, one
cost record. Oracles: the tables' own `describes` (the chip each was published for) and the
published figures quoted in integer/targets.py and integer/energy.py."""

import pytest

from snncompile.integer import energy, targets
from snncompile.integer.energy import EventCost


def test_families_list_their_profiles_in_order():
    assert targets.family("loihi") == ("loihi1", "loihi2")
    assert targets.family("cortex-m") == ("cortex-m7", "cortex-m7-float")
    assert targets.family("spinnaker") == ("spinnaker2",)
    assert targets.family("xylo") == ()
    assert targets.mesh_chips() == ("loihi1", "loihi2", "spinnaker2")  # the chip model's


@pytest.mark.parametrize("name", targets.mesh_chips())
def test_a_chip_is_priced_first_by_the_table_published_for_it(name):
    tables = targets.get_profile(name).energy_tables
    assert set(tables) <= set(energy.TABLES) and len(set(tables)) == len(tables)
    assert name in energy.get_table(tables[0]).describes
    # Intel publishes no Loihi 2 per-event table: its own is the labelled estimate; the
    # SpiNNaker2 figures were measured on a 28 nm prototype, an estimate for the chip
    assert energy.get_table(tables[0]).estimate_for(name) == (name in ("loihi2", "spinnaker2"))


def test_the_mcu_cycle_is_the_same_cost_record_as_a_chip_event():
    cycle = targets.CORTEX_M7.energy["cpu_cycle"]
    assert isinstance(cycle, EventCost) and cycle.estimate and "480 MHz" in cycle.source
    assert cycle.time_ns == pytest.approx(1e9 / 480e6)  # one cycle at the H743's 480 MHz
    assert energy.get_table("davies2018").costs["synaptic_ops"] == EventCost(23.6, 3.5)


def test_spinnaker2_is_priced_per_event_and_one_timer_tick_per_timestep():
    """Hand-computed: 1000 synaptic ops x 450 pJ + 100 neuron updates x 2.19 nJ = 669 nJ; ten
    timesteps of one 1 ms tick each (keras-spiking's SpiNNaker2 figures, sPyNNaker's tick)."""
    table = energy.get_table(targets.SPINNAKER2.energy_tables[0])
    total = {"synaptic_ops": 1000, "neuron_updates_active": 60, "neuron_updates_idle": 40,
             "messages": 7, "hops_ew": 3}  # messages and hops are not priced: no figure
    cost = energy.inference_cost(total, 0.0, 10, table, control_period_s=0.01)
    assert cost["energy_per_inference_j"] == pytest.approx(669e-9)
    assert cost["latency_per_inference_s"] == pytest.approx(10e-3)
    assert cost["control_period_fraction"] == pytest.approx(1.0)


def test_the_shipped_policy_compiles_places_and_is_priced_on_spinnaker2():
    """The new family needs no consumer of its own: quantize, place, the design rules, the chip
    model and the energy report all read its profile. The price is counters x its table."""
    from pathlib import Path

    import numpy as np

    from snncompile.api import compile_graph
    from snncompile.backends import numpy_ref
    from snncompile.backends.loihi import LoihiController
    from snncompile.flight.evaluate import calibration_observations
    from snncompile.lower import lower_sb3_zip

    shipped = Path(__file__).parent.parent / "examples" / "policies" / "snn_c10.zip"
    graph = lower_sb3_zip(shipped)
    obs = calibration_observations(numpy_ref.make_controller(graph), 3)
    int_graph, _ = compile_graph(graph, "spinnaker2", obs)
    cores = int_graph.attrs["placement"]["cores"]
    assert [c["node"] for c in cores] == ["lif1", "lif2", "lif3"]  # 64 neurons <= 256 per PE
    assert {c["tile"] for c in cores} == {0}  # one QPE of four PEs
    assert [c["synapse_bytes"] for c in cores] == [0, 64 * 64 * 2, 64 * 64 * 2]  # 16-bit rows
    from snncompile import backends

    # its 16-bit weights run in the emitted C too (int32 rows, int16 readout rows), bit for bit
    assert np.array_equal(backends.run("c", int_graph, obs[:64]).outputs,
                          backends.run("numpy-int", int_graph, obs[:64]).outputs)
    controller = LoihiController(int_graph)
    controller(obs[:64])
    report = controller.report()
    chip = report["energy"]
    assert chip["table"] == "spinnaker2-keras-spiking" and chip["estimate"]
    updates = report["counters_per_inference"]["neuron_updates_active"] + \
        report["counters_per_inference"]["neuron_updates_idle"]
    assert updates == 3 * 64 * int_graph.cycles  # software neurons: every one, every tick
    assert chip["energy_per_inference_j"] == pytest.approx(
        report["synops_per_inference"] * 450e-12 + updates * 2.19e-9)
    assert chip["latency_per_inference_s"] == pytest.approx(int_graph.cycles * 1e-3)


def test_a_chip_refuses_a_neuron_kind_it_does_not_run():
    from dataclasses import replace

    import numpy as np

    from snncompile.integer.quantize import QuantizationError, quantize
    from snncompile.ir import ops
    from snncompile.ir.graph import Graph

    graph = Graph({"cycles": 4})
    graph.add("x", ops.Input(2))
    graph.add("fc", ops.Dense(np.ones((3, 2)), np.zeros(3)), "x")
    graph.add("lif", ops.LIF(3, 0.9, 1.0), "fc")
    graph.add("rate", ops.RateReadout(3), "lif")
    graph.add("y", ops.Output(3), "rate")
    cuba_only = replace(targets.LOIHI1, neuron_kinds=("cuba-lif",))
    assert targets.LOIHI2.runs("lif") and not cuba_only.runs("lif")
    with pytest.raises(QuantizationError, match="node 'lif': loihi1 has no 'lif' neurons"):
        quantize(graph, cuba_only, np.ones((8, 2)))


def test_an_unknown_target_gets_the_nearest_name():
    with pytest.raises(targets.SnnCompileError, match=r"unknown target 'SPINNAKER2' \(did you "
                                                      r"mean spinnaker2\?\); known targets: "):
        targets.get_profile("SPINNAKER2")
    with pytest.raises(targets.SnnCompileError, match=r"^unknown target 'xylo'; known"):
        targets.get_profile("xylo")


def test_a_profile_takes_no_chips_values_by_default():
    """The hardware fields of TargetProfile have no defaults (none of them silently Loihi 1's):
    a profile states every one, and one that forgets a field fails to construct."""
    from dataclasses import MISSING, fields

    required = {f.name for f in fields(targets.TargetProfile)
                if f.default is MISSING and f.default_factory is MISSING}
    assert {"family", "weight_bits", "current_bits", "v_bits", "input_shift", "threshold_shift",
            "neurons_per_core", "synapse_memory_bits", "cores_per_chip", "cores_per_tile",
            "mesh_tiles_x", "core_per_layer", "first_layer_on", "reset_modes"} <= required
    with pytest.raises(TypeError, match="missing .* required"):
        targets.TargetProfile(name="new-chip", integer=True, family="loihi")
