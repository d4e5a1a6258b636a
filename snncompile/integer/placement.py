"""place(graph, profile) -> a new graph whose attrs["placement"] maps neurons onto cores.

Neuromorphic targets (profile.core_per_layer): each layer of neurons gets cores of its own,
split into equal slices so that every core stays within the profile's limits:
- neurons per core;
- synapse memory: a neuron's synapses (the weight columns of its spike-fed inputs) live on its
  core, fan-in x weight_bits per neuron; a convolution's kernels are shared, each output
  channel's stored once on every core holding some of its outputs (what the profile says of
  its chip: sPyNNaker's local-only convolution on SpiNNaker2, an assumption on Loihi 2);
- input axons: every core of a layer receives all of its presynaptic neurons (fan-in), which
  splitting cannot reduce: a layer whose fan-in exceeds the limit is refused; a pool before
  synapses folds into them, so the neurons before the pool are their axons;
- output axons: a neuron sends one axon to each core of each layer it feeds (fan-out in cores;
  a readout counts as one destination), so slices shrink until neurons x fan-out fits.
The layer-1 current computed on the host arrives as an injected bias, not through axons.
MCU targets: one CPU runs every layer; all synapses share its weight memory.
Errors name the node and the limit (PlacementError).
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.integer import mcu_layout
from snncompile.integer.targets import TargetProfile
from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.ir.lint import verify
from snncompile.ir.neurons import kind_of

MAX_ROUNDS = 64  # fixed-point rounds for layers that feed themselves (recurrence)
MESH_MAPPINGS = ("greedy", "comm-aware", "auto")


class PlacementError(SnnCompileError):
    """A layer that cannot be placed within the profile's per-core limits."""


def _fail(name: str, message: str):
    raise PlacementError(f"node {name!r}: {message}")


def _synaptic_inputs(graph: Graph, neuron: str) -> list[str]:
    """The neuron layer's input synapses fed by spikes (their columns live on its cores): a
    Dense of spikes or of their window sums, and every IntConv2d (its inputs are counts)."""
    def spike_fed(dense: str) -> bool:
        return isinstance(graph.op(dense), ops.IntConv2d) or any(
            graph.op(s).traits.emits == "spikes" or isinstance(graph.op(s), ops.IntSumPool2d)
            for s in graph.inputs(dense))

    return [d for d in graph.inputs(neuron) if spike_fed(d)]


def spike_source(graph: Graph, synapses: str) -> tuple[str, int]:
    """The node whose spikes (or events) reach `synapses` through any window sums, and the
    edge delays summed along the way: a pool folds into the synapses after it, so its input
    neurons are their axons."""
    edge = graph.input_edges(synapses)[0]
    source, delay = edge.source, edge.delay
    while isinstance(graph.op(source), ops.IntSumPool2d):
        edge = graph.input_edges(source)[0]
        source, delay = edge.source, delay + edge.delay
    return source, delay


def _fan_in(graph: Graph, neuron: str) -> int:
    return sum(graph.op(spike_source(graph, d)[0]).size for d in _synaptic_inputs(graph, neuron))


def _destinations(graph: Graph, neuron: str) -> list[str]:
    """Neuron layers fed by this layer's spikes through synapses (and any pools before them),
    and readouts (host)."""
    found = []
    for consumer in graph.consumers(neuron):
        op = graph.op(consumer)
        if op.traits.readout:
            found.append(consumer)
        elif isinstance(op, ops.IntSumPool2d):
            found += _destinations(graph, consumer)
        else:
            found += [n for n in graph.consumers(consumer) if graph.op(n).traits.neurons]
    return found


def _fan_out_cores(graph: Graph, neuron: str, cores: dict) -> int:
    return sum(cores.get(d, 1) for d in _destinations(graph, neuron))


def _kernel_bits(op: ops.IntConv2d, lo: int, hi: int, p: TargetProfile) -> int:
    """A convolution's synapses on a core holding its outputs [lo, hi): the kernels of the
    output channels those span, each stored once (shared by the channel's positions)."""
    positions = op.size // op.weight.shape[0]
    channels = (hi - 1) // positions - lo // positions + 1
    return channels * int(np.prod(op.weight.shape[1:])) * p.weight_bits


def _synapse_bits(graph: Graph, neuron: str, lo: int, hi: int, p: TargetProfile) -> int:
    """The bits of synapse memory neurons [lo, hi) of the layer take on their core: a
    Dense's weight column per neuron, a convolution's shared kernels."""
    bits = 0
    for d in _synaptic_inputs(graph, neuron):
        op = graph.op(d)
        bits += _kernel_bits(op, lo, hi, p) if isinstance(op, ops.IntConv2d) else \
            (hi - lo) * op.input_size * p.weight_bits
    return bits


def _by_memory(graph: Graph, neuron: str, p: TargetProfile) -> int:
    """Most neurons of the layer whose synapses fit one core's memory wherever the slice
    starts (a convolution's slice may straddle one more channel), 0 if not one."""
    def fits(n: int) -> bool:
        return all(_synapse_bits(graph, neuron, lo, lo + n, p) <= p.synapse_memory_bits
                   for lo in _slice_starts(graph, neuron, n))

    lo, hi = 0, min(p.neurons_per_core, graph.op(neuron).size)
    while lo < hi:  # the memory taken grows with the slice: the largest n that fits
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if fits(mid) else (lo, mid - 1)
    return lo


def _slice_starts(graph: Graph, neuron: str, n: int) -> range:
    """Where a slice of n neurons may start: every channel offset matters to a convolution
    (its kernels per channel spanned); a Dense's memory is the same anywhere."""
    convs = [graph.op(d) for d in _synaptic_inputs(graph, neuron)
             if isinstance(graph.op(d), ops.IntConv2d)]
    positions = min((op.size // op.weight.shape[0] for op in convs), default=1)
    return range(0, max(1, positions) if convs else 1)


def _per_core(graph: Graph, neuron: str, fan_out: int, p: TargetProfile) -> int:
    """Most neurons of this layer one core can hold."""
    by_memory = _by_memory(graph, neuron, p)
    by_axons = p.output_axons_per_core // max(fan_out, 1)
    if by_memory < 1:
        synapse_bits = _synapse_bits(graph, neuron, 0, 1, p)
        _fail(neuron, f"one neuron's {synapse_bits // 8} bytes of synapses exceed the "
                      f"{p.synapse_memory_bits // 8}-byte synapse memory of a {p.name} core")
    if by_axons < 1:
        _fail(neuron, f"fan-out to {fan_out} cores exceeds {p.output_axons_per_core} output "
                      f"axons per core of {p.name}")
    return min(p.neurons_per_core, by_memory, by_axons)


def _core_counts(graph: Graph, p: TargetProfile) -> dict[str, int]:
    layers = graph.neuron_nodes()
    cores = {n: 1 for n in layers}
    for _ in range(MAX_ROUNDS):  # consumers' counts feed producers' fan-out: iterate to a fix
        new = {n: math.ceil(graph.op(n).size / _per_core(graph, n, _fan_out_cores(graph, n, cores),
                                                          p)) for n in layers}
        if new == cores:
            return cores
        cores = new
    _fail(layers[-1], f"no stable placement after {MAX_ROUNDS} rounds")


def _mcu_synapse_bytes(graph: Graph, neuron: str) -> int:
    """The layer's synapses as the MCU's C stores them (integer/mcu_layout.py); float layers
    as float32 rows."""
    total = 0
    for dense in _synaptic_inputs(graph, neuron):
        op = graph.op(dense)
        if isinstance(op, ops.IntConv2d):  # one kernel per output channel, shared
            total += op.weight.nbytes
        elif isinstance(op, ops.IntDense):  # counts are rows of int8 weights, as values are
            source = graph.op(graph.inputs(dense)[0])
            one_bit = source.traits.neurons and not kind_of(source).spike_counts
            total += mcu_layout.stored_weight_bytes(op, one_bit)
        else:
            total += op.weight.size * 4
    return total


def _segments(graph: Graph, neuron: str, count: int, first_core: int, cores: dict, p) -> list:
    size = graph.op(neuron).size
    width = math.ceil(size / count)
    fan_in, fan_out = _fan_in(graph, neuron), _fan_out_cores(graph, neuron, cores)
    out = []
    for k, lo in enumerate(range(0, size, width)):
        hi = min(lo + width, size)
        stored = _synapse_bits(graph, neuron, lo, hi, p) // 8 if p.core_per_layer \
            else _mcu_synapse_bytes(graph, neuron)
        out.append({"core": first_core + k, "node": neuron, "neurons": [lo, hi],
                    "input_axons": fan_in, "output_axons": (hi - lo) * fan_out,
                    "synapse_bytes": stored})
    return out


def _check_fan_in(graph: Graph, p: TargetProfile) -> None:
    for neuron in graph.neuron_nodes():
        fan_in = _fan_in(graph, neuron)
        if fan_in > p.input_axons_per_core:
            sources = ", ".join(repr(d) for d in _synaptic_inputs(graph, neuron))
            _fail(neuron, f"fan-in {fan_in} axons (from {sources}) exceeds "
                          f"{p.input_axons_per_core} input axons per core of {p.name}")


def _neuromorphic(graph: Graph, p: TargetProfile) -> list:
    _check_fan_in(graph, p)
    cores = _core_counts(graph, p)
    total = sum(cores.values())
    if total > p.cores_per_chip:
        biggest = max(cores, key=cores.get)
        _fail(biggest, f"the graph needs {total} cores, {p.name} has {p.cores_per_chip} "
                       f"({biggest!r} alone needs {cores[biggest]})")
    segments, next_core = [], 0
    for neuron in graph.neuron_nodes():
        segments += _segments(graph, neuron, cores[neuron], next_core, cores, p)
        next_core += cores[neuron]
    return segments


def _stored_bytes(op) -> int:
    """A weight array outside the neuron layers as the MCU's C stores it."""
    return mcu_layout.int8_dense_bytes(op) if isinstance(op, ops.Int8Dense) else op.weight.nbytes


def _single_cpu(graph: Graph, p: TargetProfile) -> list:
    """Every layer on core 0; every weight array (layer 1 and head included) in its memory."""
    segments = [seg for n in graph.neuron_nodes() for seg in _segments(graph, n, 1, 0, {}, p)]
    weighted = graph.nodes_where(lambda op: hasattr(op, "weight"))
    synaptic = {d for n in graph.neuron_nodes() for d in _synaptic_inputs(graph, n)}
    stored = {seg["node"]: seg["synapse_bytes"] for seg in segments}
    stored.update({n: _stored_bytes(graph.op(n)) for n in weighted if n not in synaptic})
    total = sum(stored.values())
    if weighted and total * 8 > p.synapse_memory_bits:
        biggest = max(stored, key=stored.get)
        _fail(biggest, f"{total:,} bytes of weights ({stored[biggest]:,} of them here) exceed the "
                       f"{p.synapse_memory_bits // 8:,} bytes of weight memory of {p.name}")
    return segments


def _traffic(graph: Graph, segments: list) -> nx.Graph:
    """Cores joined by the messages they exchange if every neuron spiked once per timestep
    (each neuron sends one message to every core of every layer it feeds)."""
    traffic = nx.Graph()
    traffic.add_nodes_from(range(len(segments)))
    by_layer: dict[str, list[int]] = {}
    for k, seg in enumerate(segments):
        by_layer.setdefault(seg["node"], []).append(k)
    for k, seg in enumerate(segments):
        for dest in _destinations(graph, seg["node"]):
            for j in by_layer.get(dest, []):
                if j != k:
                    weight = traffic.get_edge_data(k, j, {"weight": 0})["weight"]
                    traffic.add_edge(k, j, weight=weight + seg["neurons"][1] - seg["neurons"][0])
    return traffic


def _bisect(traffic: nx.Graph, cores: list, tiles: list, per_tile: int, out: dict) -> None:
    """Recursive co-bisection: split the mesh region in two along its longer side, split the
    cores in two (Kernighan-Lin, fewest messages across) in proportion, recurse."""
    if len(tiles) == 1 or len(cores) <= per_tile:
        for k, core in enumerate(cores):
            out[core] = tiles[min(k // per_tile, len(tiles) - 1)]
        return
    xs, ys = {t[0] for t in tiles}, {t[1] for t in tiles}
    axis = 0 if len(xs) >= len(ys) else 1
    ordered = sorted(tiles, key=lambda t: (t[axis], t[1 - axis]))
    half = len(ordered) // 2
    share = round(len(cores) * half / len(ordered))  # cores in proportion to tiles, and fitting
    first_cores = max(len(cores) - (len(ordered) - half) * per_tile, min(share, half * per_tile))
    part_a, _ = nx.algorithms.community.kernighan_lin_bisection(
        traffic.subgraph(cores), weight="weight", seed=0)
    a = sorted(part_a, key=cores.index)
    rest = [c for c in cores if c not in set(a)]
    moved = (a + rest)[:first_cores], (a + rest)[first_cores:]
    _bisect(traffic, moved[0], ordered[:half], per_tile, out)
    _bisect(traffic, moved[1], ordered[half:], per_tile, out)


def _mesh(n_tiles: int, p: TargetProfile) -> list[tuple[int, int]]:
    rows = -(-n_tiles // p.mesh_tiles_x)
    return [(j % p.mesh_tiles_x, j // p.mesh_tiles_x) for j in range(rows * p.mesh_tiles_x)]


def map_to_mesh(graph: Graph, segments: list, p: TargetProfile, mapping: str) -> list:
    """Each core's tile and mesh position. greedy: cores fill tiles in order, tiles in rows;
    comm-aware: recursive co-bisection of cores (by traffic) and mesh (by position), so that
    cores that talk most share tiles or sit close."""
    if mapping not in MESH_MAPPINGS:
        raise PlacementError(f"unknown mesh mapping {mapping!r}; known: {MESH_MAPPINGS}")
    n_tiles = -(-len(segments) // p.cores_per_tile)
    mesh = _mesh(n_tiles, p)
    if mapping == "greedy":
        spots = {k: mesh[k // p.cores_per_tile] for k in range(len(segments))}
    else:
        spots: dict[int, tuple[int, int]] = {}
        _bisect(_traffic(graph, segments), list(range(len(segments))), mesh[:max(n_tiles, 1)],
                p.cores_per_tile, spots)
    index = {spot: i for i, spot in enumerate(mesh)}
    return [dict(seg, tile=index[spots[k]], x=spots[k][0], y=spots[k][1])
            for k, seg in enumerate(segments)]


def mesh_cost(graph: Graph, segments: list) -> int:
    """Static hop cost of a mapping: tile hops per timestep if every neuron spiked once."""
    traffic = _traffic(graph, segments)  # undirected: an edge holds both directions' messages
    return int(sum(d["weight"] * (abs(segments[a]["x"] - segments[b]["x"])
                                  + abs(segments[a]["y"] - segments[b]["y"]))
                   for a, b, d in traffic.edges(data=True)))


def _mapped(graph: Graph, segments: list, p: TargetProfile, mapping: str) -> tuple[list, dict]:
    """(segments with tiles, static hop cost per mapping tried); "auto" keeps the cheaper."""
    if mapping != "auto":
        mapped = map_to_mesh(graph, segments, p, mapping)
        return mapped, {mapping: mesh_cost(graph, mapped)}
    tried = {m: map_to_mesh(graph, segments, p, m) for m in ("greedy", "comm-aware")}
    costs = {m: mesh_cost(graph, s) for m, s in tried.items()}
    return tried[min(costs, key=costs.get)], costs


def place(graph: Graph, profile: TargetProfile, mapping: str = "auto") -> Graph:
    """The graph with its placement on `profile` in attrs["placement"] (a new graph); on
    neuromorphic targets each core also gets its tile on the mesh: `mapping` greedy,
    comm-aware, or auto (both tried, the lower static hop cost kept; both costs recorded)."""
    verify(graph)
    placement = {"target": profile.name}
    if profile.core_per_layer:
        segments, costs = _mapped(graph, _neuromorphic(graph, profile), profile, mapping)
        chosen = min(costs, key=costs.get)
        placement.update(mapping=chosen, mesh_cost=costs)
    else:
        segments = _single_cpu(graph, profile)
    placement["cores"] = segments
    return verify(graph.map_ops(lambda name, op: op, dict(graph.attrs, placement=placement)))


def cores_per_layer(graph: Graph) -> dict[str, int]:
    """Cores used by each neuron layer, read from the graph's placement."""
    placement = graph.attrs.get("placement")
    if not placement:
        raise PlacementError("graph has no placement: run place(graph, profile) first")
    counts: dict[str, int] = {}
    for seg in placement["cores"]:
        counts[seg["node"]] = counts.get(seg["node"], 0) + 1
    return counts
