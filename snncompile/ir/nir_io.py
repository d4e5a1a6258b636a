"""NIR export and import (nir.write / nir.read), lossless for snncompile's own graphs.

NIR's LIF is continuous-time (tau dv/dt = v_leak - v + r I) with reset to v_reset and no field
for dt, reset mode, reset timing, cycles or the rate readout. Export writes parameters in
snnTorch's convention (dt = 1e-4, tau = dt / (1 - beta), r = 1 / (1 - beta), per-neuron
arrays) so plain NIR readers accept the file, and carries the exact semantics as a JSON string
in each node's and the graph's metadata. Import prefers that metadata; a file without it (e.g.
from snnTorch) is read in snnTorch's import convention and a warning names every assumption.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from snncompile.ir import ops
from snncompile.errors import SnnCompileError
from snncompile.ir.graph import Graph
from snncompile.ir.lint import verify

NIR_DT = 1e-4  # snnTorch's export time step
META_KEY = "snncompile"


class NirAssumptionWarning(UserWarning):
    """Semantics that a NIR file did not state and the importer had to assume."""


def _meta(op, name: str) -> dict:
    return {"metadata": {META_KEY: json.dumps({"name": name, "op": type(op).__name__,
                                                **ops.scalar_fields(op)})}}


def _lif_to_nir(op: ops.LIF, name: str):
    import nir

    n = op.size
    if op.beta >= 1.0:
        return nir.IF(r=np.ones(n), v_threshold=np.full(n, op.threshold), **_meta(op, name))
    tau, r = NIR_DT / (1.0 - op.beta), 1.0 / (1.0 - op.beta)
    return nir.LIF(tau=np.full(n, tau), r=np.full(n, r), v_leak=np.zeros(n),
                   v_threshold=np.full(n, op.threshold), v_reset=np.zeros(n), **_meta(op, name))


def _to_nir(op, name: str):
    import nir

    if isinstance(op, ops.Input):
        return nir.Input(input_type={"input": np.array([op.size])}, **_meta(op, name))
    if isinstance(op, ops.Output):
        return nir.Output(output_type={"output": np.array([op.size])}, **_meta(op, name))
    if isinstance(op, ops.Dense):
        return nir.Affine(weight=op.weight, bias=op.bias, **_meta(op, name))
    if isinstance(op, ops.LIF):
        return _lif_to_nir(op, name)
    if isinstance(op, ops.RateReadout):  # plain readers see an identity scale of the spikes
        return nir.Scale(scale=np.ones(op.size), **_meta(op, name))
    raise SnnCompileError(f"node {name!r} ({type(op).__name__}) has no NIR primitive; "
                          "NIR export supports Input, Dense, LIF, RateReadout, Output")


def export_nir(graph: Graph, path: str | Path) -> Path:
    """Write graph as a NIR file (HDF5) readable by plain NIR readers; returns the path."""
    import nir

    verify(graph)
    nodes = {name: _to_nir(graph.op(name), name) for name in graph.nodes()}
    meta = {META_KEY: json.dumps({"attrs": graph.attrs, "dt": NIR_DT}, sort_keys=True)}
    nir_graph = nir.NIRGraph(nodes=nodes, edges=graph.edges(), metadata=meta)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    nir.write(tmp, nir_graph)
    tmp.replace(path)
    return path


def _node_meta(node) -> dict | None:
    raw = (node.metadata or {}).get(META_KEY)
    return json.loads(raw) if raw is not None else None


def _chain(nir_graph, path: Path) -> list[str]:
    """Node names from the single input to the output; only chains are supported."""
    successors: dict[str, list[str]] = {}
    for src, dst in nir_graph.edges:
        successors.setdefault(src, []).append(dst)
    import nir

    starts = [n for n, node in nir_graph.nodes.items() if isinstance(node, nir.Input)]
    if len(starts) != 1:
        raise SnnCompileError(f"{path}: need exactly one NIR Input node, found {starts}")
    order = [starts[0]]
    while successors.get(order[-1]):
        nxt = successors[order[-1]]
        if len(nxt) != 1 or nxt[0] in order:
            raise SnnCompileError(f"{path}: node {order[-1]!r} fans out or loops ({nxt}); "
                                  "only chains of nodes are supported")
        order.append(nxt[0])
    return order


class _Importer:
    """Turns NIR nodes into IR ops, remembering which semantics it had to assume."""

    def __init__(self, path: Path, dt: float, reset: str, reset_timing: str):
        self.path, self.dt, self.reset, self.reset_timing = path, dt, reset, reset_timing
        self.assumed: set[str] = set()

    def op(self, name: str, node, in_size: int):
        import nir

        meta = _node_meta(node)
        if isinstance(node, (nir.LIF, nir.IF)):
            return self._lif(name, node, meta)
        if meta is not None and meta["op"] == "RateReadout":
            return ops.RateReadout(int(meta["size"]))
        converters = {nir.Input: lambda: ops.Input(int(np.prod(node.input_type["input"]))),
                      nir.Output: lambda: ops.Output(in_size),
                      nir.Affine: lambda: ops.Dense(np.asarray(node.weight),
                                                    np.asarray(node.bias)),
                      nir.Linear: lambda: ops.Dense(np.asarray(node.weight), np.zeros(
                          node.weight.shape[0], dtype=np.asarray(node.weight).dtype))}
        convert = converters.get(type(node))
        if convert is None:
            raise SnnCompileError(f"{self.path}: node {name!r} ({type(node).__name__}) is not "
                                  "supported; supported: Input, Affine, Linear, LIF, IF, Output")
        return convert()

    def _lif(self, name: str, node, meta: dict | None) -> ops.LIF:
        if meta is not None:
            return ops.LIF(int(meta["size"]), float(meta["beta"]), float(meta["threshold"]),
                           meta["reset"], meta["reset_timing"])
        threshold = _uniform(self.path, name, "v_threshold", node.v_threshold)
        beta = 1.0
        if hasattr(node, "tau"):  # snnTorch convention: tau = dt / (1 - beta), r = 1/(1 - beta)
            beta = 1.0 - self.dt / _uniform(self.path, name, "tau", node.tau)
        self.assumed.add(f"reset={self.reset!r}, reset_timing={self.reset_timing!r}")
        return ops.LIF(int(np.size(node.v_threshold)), beta, threshold, self.reset,
                       self.reset_timing)


def _uniform(path: Path, name: str, field: str, values) -> float:
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if not np.all(values == values[0]):
        raise SnnCompileError(f"{path}: node {name!r}: per-neuron {field} values differ; "
                              "only one value per layer is supported")
    return float(values[0])


def import_nir(path: str | Path, cycles: int | None = None, reset: str = "zero",
               reset_timing: str = "delayed") -> Graph:
    """Read a NIR file into a verified graph.

    Files written by export_nir come back exactly. Otherwise snnTorch's import convention is
    assumed (dt = 1e-4, reset to zero, delayed reset, a rate readout after the last LIF, C = 1
    unless `cycles` is given) and a NirAssumptionWarning lists what was assumed."""
    import nir

    path = Path(path)
    if not path.is_file():
        raise SnnCompileError(f"{path}: no such NIR file")
    try:
        nir_graph = nir.read(path)
    except Exception as err:  # h5py and nir raise many types on bad files
        raise SnnCompileError(f"{path}: not a readable NIR file ({type(err).__name__}: {err})") \
            from None
    graph_meta = json.loads((nir_graph.metadata or {}).get(META_KEY, "null") or "null")
    importer = _Importer(path, graph_meta["dt"] if graph_meta else NIR_DT, reset, reset_timing)
    graph = _build(nir_graph, path, importer, graph_meta, cycles)
    if importer.assumed or graph_meta is None:
        warnings.warn(f"{path}: no snncompile metadata; assumed dt={importer.dt}, "
                      f"{', '.join(sorted(importer.assumed)) or 'no LIF'}, a rate readout after "
                      f"the last LIF and cycles={graph.cycles}", NirAssumptionWarning,
                      stacklevel=2)
    return verify(graph)


def _build(nir_graph, path: Path, importer: _Importer, graph_meta, cycles) -> Graph:
    names = _chain(nir_graph, path)
    lowered, size = [], 0
    for name in names:
        node = nir_graph.nodes[name]
        op = importer.op(name, node, size)
        meta = _node_meta(node)
        lowered.append((meta["name"] if meta else name, op))
        size = ops.op_size(op)
    if graph_meta is None:
        lowered = _with_readout(lowered)
        attrs = {"cycles": int(cycles or 1), "source": {"kind": "nir", "file": path.name}}
    else:
        attrs = dict(graph_meta["attrs"])
        if cycles is not None:
            attrs["cycles"] = int(cycles)
    graph = Graph(attrs)
    prev = None
    for name, op in lowered:
        prev = graph.add(name, op, prev)
    return graph


def _with_readout(lowered: list) -> list:
    lifs = [i for i, (_, op) in enumerate(lowered) if isinstance(op, ops.LIF)]
    if not lifs:
        return lowered
    last = lifs[-1]
    return lowered[:last + 1] + [("rate", ops.RateReadout(ops.op_size(lowered[last][1])))] + \
        lowered[last + 1:]
