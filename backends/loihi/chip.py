"""The chip a placed integer graph runs on: cores, tiles on a 2-D mesh, axon routing tables.

Built once from the graph's placement (snncompile.integer.placement), which gives each core its
tile and mesh position (greedy or communication-aware mapping). A spike of a
neuron on core s is one message to every core of every layer it feeds (its output axons); the
message travels |dx| east-west and |dy| north-south tile hops (dimension-order routing), or stays
in its tile. Routes are precomputed per (source core, synapse node) at build time, so the
per-timestep work is table lookups.

With the outputs on chip (`outputs_on_chip`), each readout head (the IntDense after a rate
readout) is one more core of compartments that integrate the last layer's spikes, as a
deployment that keeps its outputs on chip (and SANA-FE) has them: the last layer's spikes are
messages to it, on the last layer's tile when that tile has a free core, else on the first
free spot of the mesh.

A convolution's input neuron reaches only some cores of the next layer, and a pool folds into
the synapses after it: their fan-out is per neuron (backends.loihi.reach, `reaches`). Input
events reach the cores of the first convolution from the host, or, with `inputs_on_chip`, from
cores of spike generators of their own.
"""

from __future__ import annotations

from dataclasses import dataclass

from snncompile.backends.loihi import reach
from snncompile.errors import SnnCompileError
from snncompile.integer.placement import place, spike_source
from snncompile.integer.targets import TargetProfile, in_words, mesh_chips
from snncompile.ir import ops
from snncompile.ir.graph import Graph


@dataclass(frozen=True)
class Core:
    """One neuromorphic core: a slice [lo, hi) of one neuron layer, at a mesh position."""

    index: int
    node: str
    lo: int
    hi: int
    tile: int
    x: int
    y: int


@dataclass(frozen=True)
class Route:
    """Where the spikes of one source core go for one synapse node: its destination cores and,
    summed over them, the messages per spike, hops per spike and in-tile deliveries per spike."""

    source: int
    synapses: str
    destinations: tuple[int, ...]
    hops_ew: int
    hops_ns: int
    in_tile: int


class Chip:
    """Cores of a placed graph and the routing tables between them."""

    def __init__(self, graph: Graph, profile: TargetProfile, outputs_on_chip: bool = False,
                 inputs_on_chip: bool = False):
        placement = graph.attrs.get("placement") or {}
        if placement.get("target") != profile.name:
            graph = place(graph, profile)
        if not profile.mesh:
            raise SnnCompileError(f"target {profile.name} is not a neuromorphic chip; the "
                                  f"chip backend takes {in_words(mesh_chips())} graphs")
        self.profile = profile
        self.cores = [self._core(seg, profile) for seg in graph.attrs["placement"]["cores"]]
        self.layer_cores = {}
        for core in self.cores:
            self.layer_cores.setdefault(core.node, []).append(core)
        self.routes = self._routes(graph)
        self.output_cores = {}  # readout head -> (its core, the neuron layer it integrates)
        if outputs_on_chip:
            for head, layer in readout_heads(graph).items():
                self._add_output_core(head, layer, graph.op(head).size)
        if inputs_on_chip:
            for source in event_sources(graph):
                self._add_input_cores(source, graph.op(source).size)
        self.tiles = len({c.tile for c in self.cores})
        self.reaches = reach.build(graph, self)  # convolutions and pooled synapses, by source

    def _add_output_core(self, head: str, layer: str, size: int) -> None:
        tile, x, y = self._free_spot(self.layer_cores[layer][-1])
        core = Core(len(self.cores), head, 0, size, tile, x, y)
        self.cores.append(core)
        self.output_cores[head] = (core, layer)
        self.routes.setdefault(layer, []).extend(
            self._route(src, head, [core]) for src in self.layer_cores[layer])

    def _add_input_cores(self, source: str, size: int) -> None:
        """Spike generators for the input events (`source`), neurons_per_core a core, on the
        first free spots after the cores placed (as SANA-FE's Loihi preset has input neurons
        on cores): their messages and hops are counted as a layer's, their updates cost
        nothing."""
        width = self.profile.neurons_per_core
        for lo in range(0, size, width):
            tile, x, y = self._free_spot(self.cores[-1])
            core = Core(len(self.cores), source, lo, min(lo + width, size), tile, x, y)
            self.cores.append(core)
            self.layer_cores.setdefault(source, []).append(core)

    def _free_spot(self, near: Core) -> tuple[int, int, int]:
        """(tile, x, y) for one more core: `near`'s tile if it has room, else the first mesh
        position (row by row) whose tile has room or is unused."""
        per_tile = self.profile.cores_per_tile
        used = {}
        for c in self.cores:
            used.setdefault((c.x, c.y), [c.tile, 0])[1] += 1
        if used[(near.x, near.y)][1] < per_tile:
            return near.tile, near.x, near.y
        width = self.profile.mesh_tiles_x
        for k in range(len(self.cores) + 1):
            spot = (k % width, k // width)
            tile, count = used.get(spot, [max(t for t, _ in used.values()) + 1, 0])
            if count < per_tile:
                return tile, spot[0], spot[1]
        raise SnnCompileError("no free core on the mesh for the output compartments")

    @staticmethod
    def _core(seg: dict, p: TargetProfile) -> Core:
        if "tile" in seg:  # the placement's mesh mapping
            return Core(seg["core"], seg["node"], seg["neurons"][0], seg["neurons"][1],
                        seg["tile"], seg["x"], seg["y"])
        tile = seg["core"] // p.cores_per_tile  # placements of version-2 files before mapping
        return Core(seg["core"], seg["node"], seg["neurons"][0], seg["neurons"][1], tile,
                    tile % p.mesh_tiles_x, tile // p.mesh_tiles_x)

    def _routes(self, graph: Graph) -> dict[str, list[Route]]:
        """Per neuron layer, the routes of each of its cores, for every on-chip synapse node
        it feeds (a Dense whose consumer is a neuron layer)."""
        routes: dict[str, list[Route]] = {}
        for layer in self.layer_cores:
            for synapses in graph.consumers(layer):
                targets = [n for n in graph.consumers(synapses) if graph.op(n).traits.neurons]
                if not targets or reach.needs_reach(graph, synapses):
                    continue  # the readout (host messages), or a convolution (self.reaches)
                dest = [c for t in targets for c in self.layer_cores[t]]
                routes.setdefault(layer, []).extend(
                    self._route(src, synapses, dest) for src in self.layer_cores[layer])
        return routes

    @staticmethod
    def _route(src: Core, synapses: str, dest: list[Core]) -> Route:
        return Route(src.index, synapses, tuple(d.index for d in dest),
                     sum(abs(d.x - src.x) for d in dest), sum(abs(d.y - src.y) for d in dest),
                     sum(d.tile == src.tile for d in dest))

    def summary(self) -> dict:
        """Cores and tiles used, and each core's position and slice."""
        return {"target": self.profile.name, "cores_used": len(self.cores),
                "tiles_used": self.tiles,
                "cores": [{"core": c.index, "node": c.node, "neurons": [c.lo, c.hi],
                           "tile": c.tile, "x": c.x, "y": c.y} for c in self.cores]}


def event_source(graph: Graph, conv: str) -> str | None:
    """The host node whose values (input events: the quantized event counts) reach the
    convolution `conv`, through any pools; None if neurons feed it."""
    source, _ = spike_source(graph, conv)
    return None if graph.op(source).traits.neurons else source


def event_sources(graph: Graph) -> list[str]:
    """The host nodes whose values enter the chip as spikes (input events into a
    convolution), each once."""
    convs = graph.nodes_where(lambda op: isinstance(op, ops.IntConv2d))
    return list(dict.fromkeys(s for s in (event_source(graph, c) for c in convs) if s))


def readout_heads(graph: Graph) -> dict[str, str]:
    """Each readout head (an IntDense fed by an IntRateReadout) and the neuron layer whose
    spikes it reads."""
    heads = {}
    for readout in graph.nodes_where(lambda op: isinstance(op, ops.IntRateReadout)):
        for head in graph.consumers(readout):
            if isinstance(graph.op(head), ops.IntDense):
                heads[head] = graph.source(readout)
    return heads
