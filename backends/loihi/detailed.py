"""The chip model's timesteps timed by SANA-FE's detailed model (integer/noc_timing.py): each
core's messages of a timestep built from its neurons in order, priced by the sanafe table.

A core visits its neurons in order: each costs a soma access, an update when it has input or
state, and the spike when it fires (the table's neuron stage); a neuron that fires sends one
message per destination core (its routes: every core of a layer it feeds; a convolution's,
the cores its taps reach), each after the axon lookup. The first message carries the core's
neuron time since its previous message; a core that ends on updates sends a placeholder.
A message's processing at its destination is the axon in plus one synaptic op per synapse it
meets there (a Dense: every neuron of that core; a convolution: its taps there).
"""

from __future__ import annotations

import numpy as np

from snncompile.integer.energy import SANAFE
from snncompile.integer.noc_timing import Message, timestep_ns

LINK_BUFFER_MESSAGES = 16  # SANA-FE arch/loihi.yaml: link_buffer_size
COST = {k: c.time_ns for k, c in SANAFE.costs.items()}


class DetailedTiming:
    """Per-core neuron events of the timesteps a Simulator runs, and their detailed latency."""

    def __init__(self, sim):
        self.sim, self.chip = sim, sim.chip
        slots: dict = {}
        self.slot = {}
        for core in self.chip.cores:  # a core's place within its tile, in the chip's order
            self.slot[core.index] = slots.setdefault((core.x, core.y), 0)
            slots[(core.x, core.y)] += 1
        self.events: list = []

    def record(self, core, busy: np.ndarray, sent: np.ndarray, costless: bool = False) -> None:
        """One core's neurons this timestep: (B, n) updated flags and the messages each sends
        to every destination (Simulator.sent: 1 for a spike or a graded count, k for a count
        of k as repeated spikes); `costless`: spike generators (input events), whose neurons
        take no time, their messages do."""
        self.events.append((core, busy, sent, costless))

    def end_timestep(self) -> np.ndarray:
        """Each drone's detailed latency (ns, sync excluded) of the timestep just run."""
        events, self.events = self.events, []
        batch = events[0][1].shape[0] if events else 0
        return np.array([timestep_ns(self._queues(events, b), LINK_BUFFER_MESSAGES)
                         for b in range(batch)])

    def _queues(self, events: list, b: int) -> list[list[Message]]:
        queues = [[] for _ in self.chip.cores]
        for core, busy, sent, costless in events:
            costs = np.where(busy[b], COST["neuron_updates_active"], COST["neuron_updates_idle"])
            costs = np.zeros(len(costs)) if costless else costs + (sent[b] != 0) * COST["spikes"]
            since, start = 0.0, 0
            for i in np.flatnonzero(sent[b]):
                since += float(costs[start:i + 1].sum())
                start = i + 1
                for dest, synapses in self._destinations(core, core.lo + int(i)) * int(sent[b][i]):
                    queues[core.index].append(self._message(core, dest, since + COST["messages"],
                                                            synapses))
                    since = 0.0
            since += float(costs[start:].sum())
            if since:
                queues[core.index].append(Message(core.index, self._place(core), -1, (0, 0),
                                                  since))
        return queues

    def _place(self, core) -> tuple:
        return core.x, core.y, self.slot[core.index]

    def _message(self, core, dest, generation_ns: float, synapses: int) -> Message:
        hops_ns = abs(core.x - dest.x) * COST["hops_ew"] + abs(core.y - dest.y) * COST["hops_ns"]
        return Message(core.index, self._place(core), dest.index, (dest.x, dest.y),
                       generation_ns, COST["messages_received"] + synapses * COST["synaptic_ops"],
                       hops_ns)

    def _destinations(self, core, neuron: int) -> list:
        """(destination core, synapses met there) of one spike of `neuron` (a layer index)."""
        cores = self.chip.cores
        out = [(cores[d], cores[d].hi - cores[d].lo)
               for route in self.sim.routes_by.get((core.index, core.node), [])
               for d in route.destinations]
        for fan_out in self.chip.reaches.get(core.node, ()):
            row = fan_out.synapses[neuron]
            out += [(cores[d], int(n)) for d, n in zip(fan_out.cores, row) if n]
        return out
