"""The latency of one timestep with the network's queueing: SANA-FE's detailed timing model.

SANA-FE (Boyle et al., IEEE TCAD 2025; src/schedule.cpp, schedule_messages_timestep_detailed)
times a timestep message by message, between its "simple" model (the slowest core's stage,
integer/energy.py) and a cycle-accurate one. What it does, re-implemented here from its
description in that file:
- every core sends its messages in order (its neurons in order; each neuron that fires sends
  one message per destination core); a message leaves `generation_ns` after the core's
  previous one (the neuron updates since then, the spike, the axon lookup); a core ending with
  updates and no message sends a placeholder that only takes time;
- the earliest message of any core goes next (a priority queue on send time);
- the network holds a density per link (each message in flight adds 1 / (hops + 2) to every
  link of its dimension-order route, the source core's link and the destination tile's input
  included) and the mean processing time of the messages in flight;
- a message whose route holds more than (hops + 1) x the link buffer's messages blocks its core
  for the excess times that mean; it travels max(its hop time, density along its route x mean
  / (hops + 1)), then waits for its destination core, which processes messages one at a time
  (`processing_ns`: the axon in and one synaptic op per synapse it meets);
- messages leave the network when received; the timestep lasts until the last message is
  processed (or sent), plus the sync.
Floating ties in send time are broken by core order (SANA-FE's std::priority_queue leaves them
unspecified), so figures agree closely, not bit for bit.
"""

from __future__ import annotations

import heapq
from collections import defaultdict
from dataclasses import dataclass

EAST, WEST, NORTH, SOUTH = range(4)  # route links; a core's own link is 4 + its slot in the tile


@dataclass
class Message:
    """One spike message (or, with dest -1, a placeholder of neuron processing) of a timestep:
    source core and its tile (x, y, slot), destination core and tile, and its times (ns)."""

    core: int
    src: tuple
    dest: int
    dst: tuple
    generation_ns: float
    processing_ns: float = 0.0
    hop_ns: float = 0.0
    sent: float = 0.0
    received: float = 0.0

    @property
    def hops(self) -> int:
        return abs(self.src[0] - self.dst[0]) + abs(self.src[1] - self.dst[1])


def route_links(m: Message) -> list[tuple]:
    """The links of a message's dimension-order route (x first), as SANA-FE counts them: the
    source core's link, each tile left going east or west, each tile on the way north or south
    (by the direction it was entered), and the destination tile's input."""
    (sx, sy, slot), (dx, dy) = m.src, m.dst
    own = 4 + slot
    step_x, step_y = (1 if sx < dx else -1), (1 if sy < dy else -1)
    links, previous = [], own
    for x in range(sx, dx, step_x):
        direction = EAST if step_x > 0 else WEST
        links.append((x, sy, own if x == sx else direction))
        previous = direction
    for y in range(sy, dy, step_y):
        links.append((dx, y, own if sx == dx and y == sy else previous))
        previous = NORTH if step_y > 0 else SOUTH
    links.append((dx, dy, own if (sx, sy) == (dx, dy) else previous))
    return links


class _Network:
    """The messages in flight: link densities, their mean processing time, per destination."""

    def __init__(self, cores: int):
        self.density = defaultdict(float)
        self.in_flight: list = []  # a heap of (received, order, message, its links)
        self.mean_ns, self.count = 0.0, 0
        self.free_at = [0.0] * cores  # when each core has processed what it received

    def track(self, m: Message, links: list, entering: bool) -> None:
        share = (1.0 if entering else -1.0) / (m.hops + 2)
        for link in links:
            self.density[link] += share
        if entering:
            self.mean_ns += (m.processing_ns - self.mean_ns) / (self.count + 1)
            self.count += 1
            return
        self.mean_ns = self.mean_ns + (self.mean_ns - m.processing_ns) / (self.count - 1) \
            if self.count > 1 else 0.0
        self.count -= 1

    def arrive_until(self, t: float) -> None:
        """Messages received by time t leave the network (earliest first: SANA-FE goes
        through them by destination core, which changes the mean's rounding only)."""
        while self.in_flight and self.in_flight[0][0] <= t:
            _, _, m, links = heapq.heappop(self.in_flight)
            self.track(m, links, entering=False)

    def send(self, m: Message, buffer_messages: int, order: int) -> float:
        """Routes m (sent at m.sent): its blocking, travel and wait; returns when processed."""
        links = route_links(m)
        along = sum(self.density[link] for link in links)
        capacity = (m.hops + 1) * buffer_messages
        if along > capacity:
            m.sent += (along - capacity) * self.mean_ns
        travel = max(m.hop_ns, along * self.mean_ns / (m.hops + 1))
        earliest = m.sent + travel
        m.received = max(self.free_at[m.dest], earliest)
        self.free_at[m.dest] = max(self.free_at[m.dest], earliest) + m.processing_ns
        heapq.heappush(self.in_flight, (m.received, order, m, links))
        self.track(m, links, entering=True)
        return self.free_at[m.dest]


def timestep_ns(queues: list[list[Message]], buffer_messages: int) -> float:
    """The timestep's time until its last message is processed, sync excluded: `queues` holds
    each core's messages in sending order (placeholders with dest -1)."""
    network = _Network(len(queues))
    pending = [list(reversed(q)) for q in queues]  # pop() takes the next message
    heap = []
    for core, q in enumerate(pending):
        if q:
            m = q.pop()
            m.sent = m.generation_ns
            heapq.heappush(heap, (m.sent, core, m))
    last, order = 0.0, 0
    while heap:
        _, core, m = heapq.heappop(heap)
        last = max(last, m.sent)
        network.arrive_until(m.sent)
        if m.dest >= 0:
            order += 1
            last = max(last, network.send(m, buffer_messages, order))
        if pending[core]:
            following = pending[core].pop()
            following.sent = m.sent + following.generation_ns
            last = max(last, following.sent)
            heapq.heappush(heap, (following.sent, core, following))
    return last
