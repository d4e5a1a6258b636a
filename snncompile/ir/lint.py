"""verify(graph): the IR's rules, checked after lowering, loading and every pass.

Each op validates its own fields when it is built (ops.OpError); verify checks what needs the
graph: one input and one output node, input counts and sizes, spikes where spikes are consumed,
loops broken by delay edges, and a valid schedule. Errors name the node in its one-line form,
e.g. "lif2 = LIF(n=64, ...) <- fc2: ...".
"""

from __future__ import annotations

from snncompile.ir.graph import Graph, GraphError
from snncompile.ir.schedule import schedule

_INPUT_COUNTS = {"none": (0, 0), "one": (1, 1), "many": (1, None)}


def verify(graph: Graph) -> Graph:
    """Raise GraphError on the first broken rule; return the graph unchanged otherwise."""
    order = graph.nodes()  # raises on a loop without a delay edge, naming its nodes
    graph.input_node()
    graph.output_node()
    if graph.cycles < 1:
        raise GraphError(f"cycles per control step must be >= 1, got {graph.cycles}")
    for name in order:
        _check_inputs(graph, name)
    _check_delays(graph)
    schedule(graph)
    _check_graph_sizes(graph)
    return graph


def _fail(graph: Graph, name: str, message: str):
    raise GraphError(f"{graph.line(name)}: {message}")


def _check_inputs(graph: Graph, name: str) -> None:
    op, edges = graph.op(name), graph.input_edges(name)
    low, high = _INPUT_COUNTS[op.traits.inputs]
    if len(edges) < low or (high is not None and len(edges) > high):
        wanted = {"none": "no inputs", "one": "exactly one input", "many": "at least one input"}
        _fail(graph, name, f"{type(op).__name__} takes {wanted[op.traits.inputs]}, "
                           f"got {len(edges)}")
    for edge in edges:
        source = graph.op(edge.source)
        if source.size != op.input_size:
            _fail(graph, name, f"input {edge.source!r} has size {source.size}, the op takes "
                               f"{op.input_size}" + _shape_hint(op))
        if op.traits.consumes == "spikes" and source.traits.emits != "spikes":
            _fail(graph, name, f"input {edge.source!r} ({type(source).__name__}) emits values; "
                               "this op consumes spikes")


def _shape_hint(op) -> str:
    weight = getattr(op, "weight", None)
    return f" (weight shape {weight.shape})" if weight is not None else ""


def _check_delays(graph: Graph) -> None:
    for edge in graph.edges():
        if edge.delay < 0:
            _fail(graph, edge.target, f"negative delay {edge.delay} on the edge from "
                                      f"{edge.source!r}")


def _check_graph_sizes(graph: Graph) -> None:
    for key, node in (("obs_size", graph.input_node()), ("output_size", graph.output_node())):
        expected = graph.attrs.get(key)
        if expected is not None and graph.op(node).size != int(expected):
            _fail(graph, node, f"size {graph.op(node).size} but the graph's {key} is {expected}")
