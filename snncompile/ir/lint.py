"""verify(graph): the IR's rules, checked after lowering, loading and every pass.

Errors name the node in its one-line form, e.g. "lif2 = LIF(n=64, ...) <- fc2: ...".
"""

from __future__ import annotations

import math

from snncompile.ir import ops
from snncompile.ir.graph import STATEFUL_OPS, Graph, GraphError


def verify(graph: Graph) -> Graph:
    """Raise GraphError on the first broken rule; return the graph unchanged otherwise."""
    order = graph.nodes()  # raises on cycles (there is no delay op, so any cycle is zero-delay)
    graph.input_node()
    graph.output_node()
    if graph.cycles < 1:
        raise GraphError(f"cycles per control step must be >= 1, got {graph.cycles}")
    sizes: dict[str, int] = {}
    for name in order:
        sizes[name] = _check_node(graph, name, sizes)
    _check_stateful_placement(graph)
    _check_graph_sizes(graph, sizes)
    return graph


def _fail(graph: Graph, name: str, message: str):
    raise GraphError(f"{graph.line(name)}: {message}")


def _check_node(graph: Graph, name: str, sizes: dict) -> int:
    op, src = graph.op(name), graph.source(name)
    if isinstance(op, ops.Input) != (src is None):
        _fail(graph, name, "an Input has no source and every other node has exactly one")
    if src is None:
        return ops.op_size(op)
    in_size = sizes[src]
    check = _CHECKS.get(type(op).__name__, _check_elementwise)
    check(graph, name, op, in_size)
    return ops.op_size(op)


def _check_dense(graph, name, op, in_size):
    w, b = op.weight, op.bias
    if w.ndim != 2 or w.shape[1] != in_size:
        _fail(graph, name, f"weight shape {w.shape} does not take {in_size} inputs")
    if b.shape != (w.shape[0],):
        _fail(graph, name, f"bias shape {b.shape} does not match {w.shape[0]} outputs")


def _check_elementwise(graph, name, op, in_size):
    if ops.op_size(op) != in_size:
        _fail(graph, name, f"size {ops.op_size(op)} differs from its input's {in_size}")


def _check_lif(graph, name, op, in_size):
    _check_elementwise(graph, name, op, in_size)
    if not 0.0 <= op.beta <= 1.0 or not math.isfinite(op.beta):
        _fail(graph, name, f"beta {op.beta} outside [0, 1]")
    if not op.threshold > 0 or not math.isfinite(op.threshold):
        _fail(graph, name, f"threshold {op.threshold} must be positive and finite")


def _check_int_lif(graph, name, op, in_size):
    _check_elementwise(graph, name, op, in_size)
    if not 0 <= op.decay <= 4096:
        _fail(graph, name, f"decay {op.decay} outside the 12-bit range [0, 4096]")
    if (op.threshold <= 0).any():
        _fail(graph, name, "thresholds must be positive integers")


_CHECKS = {"Dense": _check_dense, "HostDense": _check_dense, "IntDense": _check_dense,
           "LIF": _check_lif, "IntLIF": _check_int_lif}


def _check_stateful_placement(graph: Graph) -> None:
    """Spiking state lives in the cycle loop: no LIF after the readout, and a readout if any."""
    per_step = set(graph.per_step_nodes())
    for name in graph.nodes():
        if isinstance(graph.op(name), STATEFUL_OPS) and name in per_step:
            _fail(graph, name, "a stateful node must come before the RateReadout")


def _check_graph_sizes(graph: Graph, sizes: dict) -> None:
    for key, node in (("obs_size", graph.input_node()), ("output_size", graph.output_node())):
        expected = graph.attrs.get(key)
        if expected is not None and sizes[node] != int(expected):
            _fail(graph, node, f"size {sizes[node]} but the graph's {key} is {expected}")
