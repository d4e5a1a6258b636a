"""The graph IR: a thin wrapper over networkx.MultiDiGraph (the only module that imports
networkx besides the passes that use its algorithms).

Nodes are named; each holds one op (snncompile.ir.ops) and an ordered list of inputs. An input
edge carries its port (position in that list) and a delay in cycles: delay 0 reads the source's
value of the same cycle, delay d >= 1 the value of d cycles earlier (zeros before the first
cycle of a control step). Recurrence is a cycle of edges broken by a delay edge. Graph-level
attributes (cycles per control step, action mapping, sizes, source, placement) live in `attrs`.
Passes never mutate a graph: they build a new one.
"""

from __future__ import annotations

import json
from typing import NamedTuple

import networkx as nx

from snncompile.errors import SnnCompileError
from snncompile.ir import ops

FORMAT_VERSION = 2  # 2: nodes with lists of inputs, edges with delays; 1: one source per node


class GraphError(SnnCompileError):
    """A graph that breaks an IR rule; the message names the node."""


class Edge(NamedTuple):
    """One input of a node: `target` reads `source` on input `port`, `delay` cycles late."""

    source: str
    target: str
    port: int
    delay: int


def _as_input(item) -> tuple[str, int]:
    return (item, 0) if isinstance(item, str) else (str(item[0]), int(item[1]))


class Graph:
    """A dataflow graph of ops, run once per control step (C cycles up to the rate readout)."""

    def __init__(self, attrs: dict | None = None):
        self._g = nx.MultiDiGraph()
        self.attrs = dict(attrs or {})
        self._order = None  # cached topological order; add() and connect() reset it

    def add(self, name: str, op, inputs=None) -> str:
        """Add node `name` computing `op`; inputs: None, a node name, or a list of names or
        (name, delay) pairs, in port order."""
        if name in self._g:
            raise GraphError(f"duplicate node name {name!r}")
        items = [] if inputs is None else [inputs] if isinstance(inputs, str) else list(inputs)
        pending = [_as_input(item) for item in items]
        for source, _ in pending:
            if source not in self._g:
                raise GraphError(f"node {name!r}: unknown input node {source!r}")
        self._g.add_node(name, op=op, order=len(self._g))
        self._order = None
        for source, delay in pending:
            self.connect(source, name, delay)
        return name

    def connect(self, source: str, target: str, delay: int = 0) -> None:
        """Append `source` as the next input of `target` (both must exist), `delay` cycles late;
        the way to close a recurrent loop."""
        for name in (source, target):
            if name not in self._g:
                raise GraphError(f"edge {source!r} -> {target!r}: unknown node {name!r}")
        port = len(self.inputs(target))
        self._g.add_edge(source, target, key=port, delay=int(delay))
        self._order = None

    def op(self, name: str):
        """The op of node `name`."""
        return self._g.nodes[name]["op"]

    def input_edges(self, name: str) -> list[Edge]:
        """The inputs of `name` as Edges, in port order."""
        found = [Edge(u, name, k, d["delay"]) for u, _, k, d in
                 self._g.in_edges(name, keys=True, data=True)]
        return sorted(found, key=lambda e: e.port)

    def inputs(self, name: str) -> list[str]:
        """Names of the nodes feeding `name`, in port order."""
        return [e.source for e in self.input_edges(name)]

    def source(self, name: str) -> str | None:
        """The single node feeding `name` (None for an Input); GraphError if it has several."""
        found = self.inputs(name)
        if len(found) > 1:
            raise GraphError(f"{self.line(name)}: has {len(found)} inputs, not one")
        return found[0] if found else None

    def consumers(self, name: str) -> list[str]:
        """Nodes reading `name` (by any edge), in insertion order, each once."""
        return sorted(set(self._g.successors(name)), key=lambda n: self._g.nodes[n]["order"])

    def nodes(self) -> list[str]:
        """Node names in a stable topological order of the delay-0 edges (ties broken by
        insertion order)."""
        if self._order is not None:
            return list(self._order)
        try:
            self._order = tuple(nx.lexicographical_topological_sort(
                self._same_cycle_view(), key=lambda n: self._g.nodes[n]["order"]))
            return list(self._order)
        except nx.NetworkXUnfeasible:
            raise GraphError(f"graph has a cycle with no delay edge: {self._cycle_names()}; "
                             "break the loop with a delay edge (connect(..., delay=1))") from None

    def _same_cycle_view(self):
        return nx.subgraph_view(self._g, filter_edge=lambda u, v, k: self._g[u][v][k]["delay"] == 0)

    def _cycle_names(self) -> str:
        loop = [u for u, *_ in nx.find_cycle(self._same_cycle_view())]
        return " -> ".join(loop + loop[:1])

    def edges(self) -> list[Edge]:
        """Every edge, by target in node order, then port."""
        return [e for n in self.nodes() for e in self.input_edges(n)]

    def strongly_connected(self) -> list[list[str]]:
        """Groups of nodes on a common loop (recurrence), each in node order."""
        order = {n: i for i, n in enumerate(self.nodes())}
        groups = [sorted(c, key=order.get) for c in nx.strongly_connected_components(self._g)]
        return [g for g in groups if len(g) > 1 or self._g.has_edge(g[0], g[0])]

    def nodes_where(self, predicate) -> list[str]:
        """Names of the nodes whose op satisfies predicate(op), in order."""
        return [n for n in self.nodes() if predicate(self.op(n))]

    def neuron_nodes(self) -> list[str]:
        """Layers of neurons (ops with the `neurons` trait), in order."""
        return self.nodes_where(lambda op: op.traits.neurons)

    def input_node(self) -> str:
        """The single node with the input role."""
        return _single(self, "input")

    def output_node(self) -> str:
        """The single node with the output role."""
        return _single(self, "output")

    @property
    def cycles(self) -> int:
        """Cycles per control step C (1 for an ANN)."""
        return int(self.attrs.get("cycles", 1))

    def map_ops(self, fn, attrs: dict | None = None) -> "Graph":
        """New graph with op fn(name, op) at every node, same edges; attrs replaced if given."""
        new = Graph(self.attrs if attrs is None else attrs)
        for name in self._insertion_order():
            new._g.add_node(name, op=fn(name, self.op(name)), order=len(new._g))
        for u, v, k, d in self._g.edges(keys=True, data=True):
            new._g.add_edge(u, v, key=k, delay=d["delay"])
        return new

    def _insertion_order(self) -> list[str]:
        return sorted(self._g.nodes, key=lambda n: self._g.nodes[n]["order"])

    def line(self, name: str) -> str:
        """One-line form of a node: `name = Op(args) <- inputs` (delayed inputs marked)."""
        srcs = [e.source + (f" (delay {e.delay})" if e.delay else "")
                for e in self.input_edges(name)]
        return f"{name} = {ops.describe(self.op(name))}" + (f" <- {', '.join(srcs)}"
                                                           if srcs else "")

    def text(self) -> str:
        """Stable text form: graph attributes, one line per node, then the placement."""
        head = [f"# {k}: {json.dumps(self.attrs[k], sort_keys=True)}" for k in sorted(self.attrs)
                if k != "placement"]
        return "\n".join(head + [self.line(n) for n in self.nodes()] + placement_lines(self))

    def __len__(self) -> int:
        return len(self._g)

    def __contains__(self, name: str) -> bool:
        return name in self._g


def placement_lines(graph: Graph) -> list[str]:
    """The placement kept in the graph (see integer.placement), one line per core."""
    placement = graph.attrs.get("placement")
    if not placement:
        return []
    cores = len({seg["core"] for seg in placement["cores"]})
    lines = [f"# placement on {placement['target']}: {len(placement['cores'])} layer slice(s) "
             f"on {cores} core(s)"]
    if "mesh_cost" in placement:
        tried = ", ".join(f"{k} {v}" for k, v in placement["mesh_cost"].items())
        lines.append(f"# mesh mapping {placement['mapping']} (static hop cost per timestep if "
                     f"every neuron spiked: {tried})")
    for core in placement["cores"]:
        lo, hi = core["neurons"]
        where = f"  tile {core['tile']} ({core['x']}, {core['y']})" if "tile" in core else ""
        lines.append(f"core {core['core']:>3}: {core['node']}[{lo}:{hi}]  "
                     f"in-axons {core['input_axons']}, out-axons {core['output_axons']}, "
                     f"synapses {core['synapse_bytes']} B{where}")
    return lines


def _single(graph: Graph, role: str) -> str:
    found = graph.nodes_where(lambda op: op.traits.role == role)
    if len(found) != 1:
        raise GraphError(f"graph must have exactly one {role} node, found {len(found)}: {found}")
    return found[0]
