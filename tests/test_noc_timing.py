"""SANA-FE's detailed timing of a timestep (integer/noc_timing.py) on hand-computed cases, the
equations of its src/schedule.cpp worked by hand; tests/test_sanafe.py holds it against
SANA-FE itself."""

import pytest

from snncompile.integer.noc_timing import EAST, NORTH, Message, route_links, timestep_ns


def _message(generation, processing=20.0, src=(0, 0, 0), dst=(0, 0), dest=1, hop_ns=0.0):
    return Message(0, src, dest, dst, generation, processing, hop_ns)


def test_a_core_processes_its_messages_one_after_another():
    """Sent at 10 and 15; the destination takes 20 each: processed at 30, then 50."""
    assert timestep_ns([[_message(10.0), _message(5.0)], []], 16) == pytest.approx(50.0)


def test_a_placeholder_takes_its_time_and_sends_nothing():
    assert timestep_ns([[_message(100.0, dest=-1)], []], 16) == pytest.approx(100.0)


def test_a_full_route_blocks_its_sender():
    """One hop east (4 ns), processing 1 ns. m1 (sent 10): received 14, processed 15; it adds
    1/3 to both links of its route, the mean in flight becomes 1. m2 (sent 11) meets density
    2/3: with buffers of 0 messages it is blocked (2/3) x 1 ns (sent 11.67), received 15.67,
    processed 16.67; with room it is received at 15 and processed at 16."""
    hop = dict(dst=(1, 0), hop_ns=4.0, processing=1.0)
    queue = [[_message(10.0, **hop), _message(1.0, **hop)], []]
    assert timestep_ns(queue, 0) == pytest.approx(16.0 + 2 / 3)
    queue = [[_message(10.0, **hop), _message(1.0, **hop)], []]
    assert timestep_ns(queue, 16) == pytest.approx(16.0)


def test_a_busy_route_slows_the_next_message():
    """As above with 30 ns processing, m2 to another core of the tile: it travels
    max(4, (2/3) x 30 / 2) = 10 ns, received 21, processed 51 (m1: 44); with buffers of 0 it
    is also blocked (2/3) x 30 = 20 ns: processed 71."""
    for buffers, expected in ((16, 51.0), (0, 71.0)):
        queue = [[_message(10.0, 30.0, dst=(1, 0), hop_ns=4.0),
                  _message(1.0, 30.0, dst=(1, 0), hop_ns=4.0, dest=2)], [], []]
        assert timestep_ns(queue, buffers) == pytest.approx(expected)


def test_cores_send_in_parallel():
    """Two cores' messages to two cores: each pair alone, the longest wins (10 + 20)."""
    queues = [[_message(10.0, dest=2)], [Message(1, (0, 0, 1), 3, (0, 0), 5.0, 20.0)], [], []]
    assert timestep_ns(queues, 16) == pytest.approx(30.0)


def test_a_route_runs_x_first_through_the_links_sanafe_counts():
    """(0, 0) core slot 1 to (2, 1): its own link, the tile east of it, then north from the
    last column, entered going east, and the destination tile entered going north."""
    m = Message(0, (0, 0, 1), 1, (2, 1), 0.0)
    assert route_links(m) == [(0, 0, 5), (1, 0, EAST), (2, 0, EAST), (2, 1, NORTH)]
    assert route_links(Message(0, (3, 3, 2), 1, (3, 3), 0.0)) == [(3, 3, 6)]


def test_chip_cost_prices_a_graph_by_the_detailed_timing_when_asked():
    """api.chip_cost with table "sanafe-detailed": the same events (so the same energy) as
    the sanafe table, each timestep timed message by message (never below the slowest stage,
    which every message waits for in this model)."""
    from pathlib import Path

    import numpy as np

    from snncompile.api import chip_cost
    from snncompile.ir import serialize

    golden = Path(__file__).parent / "golden"
    graph = serialize.load(golden / "snn_c10_loihi2.v1.snn")
    with np.load(golden / "shipped_actions.npz") as data:
        obs = data["snn_c10/obs"][:5]
    simple = chip_cost(graph, obs, table="sanafe", timing="hardware")["energy"]
    queued = chip_cost(graph, obs, table="sanafe-detailed", timing="hardware")["energy"]
    assert queued["energy_per_inference_j"] == pytest.approx(simple["energy_per_inference_j"])
    assert queued["latency_per_inference_s"] >= 0.99 * simple["latency_per_inference_s"]
