"""Target profiles as data (issue 23): families, the energy tables that price each profile, one
cost record. Oracles: the tables' own `describes` (the chip each was published for) and the
published figures quoted in integer/targets.py and integer/energy.py."""

import pytest

from snncompile.integer import energy, targets
from snncompile.integer.energy import EventCost


def test_families_list_their_profiles_in_order():
    assert targets.family("loihi") == ("loihi1", "loihi2")
    assert targets.family("cortex-m") == ("cortex-m7", "cortex-m7-float")
    assert targets.family("xylo") == ()


@pytest.mark.parametrize("name", targets.family("loihi"))
def test_a_chip_is_priced_first_by_the_table_published_for_it(name):
    tables = targets.get_profile(name).energy_tables
    assert set(tables) <= set(energy.TABLES) and len(set(tables)) == len(tables)
    assert name in energy.get_table(tables[0]).describes
    # Intel publishes no Loihi 2 per-event table: its own is the labelled estimate
    assert energy.get_table(tables[0]).estimate_for(name) == (name == "loihi2")


def test_the_mcu_cycle_is_the_same_cost_record_as_a_chip_event():
    cycle = targets.CORTEX_M7.energy["cpu_cycle"]
    assert isinstance(cycle, EventCost) and cycle.estimate and "480 MHz" in cycle.source
    assert cycle.time_ns == pytest.approx(1e9 / 480e6)  # one cycle at the H743's 480 MHz
    assert energy.get_table("davies2018").costs["synaptic_ops"] == EventCost(23.6, 3.5)
