"""The graph IR: a thin wrapper over networkx.DiGraph (the only module that imports networkx).

Nodes are named; each holds one op (snncompile.ir.ops). Every op has at most one input, so a node's
input is its single predecessor. Graph-level attributes (cycles per control step, action mapping,
sizes, source) live in `attrs`. Passes never mutate a graph: they build a new one.
"""

from __future__ import annotations

import json

import networkx as nx

from snncompile.ir import ops
from snncompile.errors import SnnCompileError

FORMAT_VERSION = 1
STATEFUL_OPS = (ops.LIF, ops.IntLIF)  # ops whose output depends on earlier cycles


class GraphError(SnnCompileError):
    """A graph that breaks an IR rule; the message names the node."""


class Graph:
    """A dataflow graph of ops, run once per control step (C cycles up to the rate readout)."""

    def __init__(self, attrs: dict | None = None):
        self._g = nx.DiGraph()
        self.attrs = dict(attrs or {})

    def add(self, name: str, op, source: str | None = None) -> str:
        """Add node `name` computing `op` from node `source` (None for the Input)."""
        if name in self._g:
            raise GraphError(f"duplicate node name {name!r}")
        self._g.add_node(name, op=op, order=len(self._g))
        if source is not None:
            if source not in self._g:
                raise GraphError(f"node {name!r}: unknown input node {source!r}")
            self._g.add_edge(source, name)
        return name

    def op(self, name: str):
        """The op of node `name`."""
        return self._g.nodes[name]["op"]

    def source(self, name: str) -> str | None:
        """The node feeding `name` (None for an Input)."""
        preds = list(self._g.predecessors(name))
        return preds[0] if preds else None

    def consumers(self, name: str) -> list[str]:
        """Nodes reading `name`, in insertion order."""
        return sorted(self._g.successors(name), key=lambda n: self._g.nodes[n]["order"])

    def nodes(self) -> list[str]:
        """Node names in a stable topological order (ties broken by insertion order)."""
        try:
            return list(nx.lexicographical_topological_sort(
                self._g, key=lambda n: self._g.nodes[n]["order"]))
        except nx.NetworkXUnfeasible:
            raise GraphError(f"graph has a cycle through {self._cycle_names()}; only "
                             "feed-forward graphs are supported") from None

    def edges(self) -> list[tuple[str, str]]:
        """(source, destination) pairs in node order."""
        return [(self.source(n), n) for n in self.nodes() if self.source(n) is not None]

    def _cycle_names(self) -> str:
        return " -> ".join(u for u, _ in nx.find_cycle(self._g))

    def nodes_of(self, op_type) -> list[str]:
        """Names of the nodes whose op is an instance of op_type, in order."""
        return [n for n in self.nodes() if isinstance(self.op(n), op_type)]

    def input_node(self) -> str:
        """The single Input node."""
        return _single(self, ops.Input, "Input")

    def output_node(self) -> str:
        """The single Output node."""
        return _single(self, ops.Output, "Output")

    def per_cycle_nodes(self) -> list[str]:
        """Nodes run C times per control step: everything upstream of the rate readout
        (all nodes when there is none, e.g. an ANN with C = 1)."""
        readouts = [n for n in self.nodes() if _is_readout(self.op(n))]
        if not readouts:
            return self.nodes()
        upstream = set(nx.ancestors(self._g, readouts[0]))
        return [n for n in self.nodes() if n in upstream]

    def per_step_nodes(self) -> list[str]:
        """Nodes run once per control step (the readout and everything after it)."""
        cyc = set(self.per_cycle_nodes())
        return [n for n in self.nodes() if n not in cyc]

    @property
    def cycles(self) -> int:
        """Cycles per control step C (1 for an ANN)."""
        return int(self.attrs.get("cycles", 1))

    def map_ops(self, fn, attrs: dict | None = None) -> "Graph":
        """New graph with op fn(name, op) at every node, same edges; attrs replaced if given."""
        new = Graph(self.attrs if attrs is None else attrs)
        for name in self.nodes():
            new.add(name, fn(name, self.op(name)), self.source(name))
        return new

    def line(self, name: str) -> str:
        """One-line form of a node: `name = Op(args) <- source`."""
        src = self.source(name)
        return f"{name} = {ops.describe(self.op(name))}" + (f" <- {src}" if src else "")

    def text(self) -> str:
        """Stable text form: graph attributes, then one line per node."""
        head = [f"# {k}: {json.dumps(self.attrs[k], sort_keys=True)}" for k in sorted(self.attrs)]
        return "\n".join(head + [self.line(n) for n in self.nodes()])

    def __len__(self) -> int:
        return len(self._g)


def _is_readout(op) -> bool:
    return type(op).__name__.endswith("RateReadout")


def _single(graph: Graph, op_type, label: str) -> str:
    found = graph.nodes_of(op_type)
    if len(found) != 1:
        raise GraphError(f"graph must have exactly one {label} node, found {len(found)}: {found}")
    return found[0]
