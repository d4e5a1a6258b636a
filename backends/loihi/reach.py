"""Where one spike lands when a layer's routes are not "every core of the next layer": the
synapses of a convolution, and of any synapses fed through window sums.

A convolution's input neuron reaches only the outputs whose windows hold it, so its spike is
one message to each core holding such an output, and on that core one synaptic op per
kernel tap it meets there. A SumPool2d before synapses is not a layer of compartments: it
folds into the synapses after it (a spike of a pooled neuron meets the taps of its window's
sum), as sPyNNaker's local-only convolution divides a spike's coordinates by the pool stride
before applying the kernel (neural_modelling/src/neuron/local_only/local_only_conv_impl.c).
Every tap counts as a synaptic op, a zero weight included: the synapse is stored and read.

A Reach holds, per source neuron, the synapses it meets on each destination core, and the
messages, in-tile deliveries and tile hops its spike costs; per timestep, the counts are a
matrix product of the spikes sent with these tables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snncompile.ir import ops
from snncompile.ir.spatial import windows


@dataclass(frozen=True)
class Reach:
    """One synapse node's fan-out from `source` (a neuron layer, or the host op whose events
    it takes) onto the cores of `target`: `synapses` (source neurons, destination cores)
    counts the taps one spike meets on each core; `messages`, `in_tile`, `hops_ew` and
    `hops_ns` are per source neuron (zero for a host source: its events are host messages);
    `reached` is 1 where a spike sends the core a message; `source_starts` are the first
    neuron of each source core (empty for the host)."""

    source: str
    node: str
    target: str
    cores: tuple
    synapses: np.ndarray
    reached: np.ndarray
    messages: np.ndarray
    in_tile: np.ndarray
    hops_ew: np.ndarray
    hops_ns: np.ndarray
    source_cores: tuple
    source_starts: np.ndarray


def tap_pairs(op, with_weights: bool = False) -> tuple:
    """(input index, output index) of every tap of a convolution or pool window inside the
    input (padding's taps meet no neuron), on flat channel-major vectors; `with_weights`: and
    each tap's kernel weight (a convolution's)."""
    size = int(np.prod(op.in_shape))
    index = np.arange(1, size + 1, dtype=np.int64)[None]  # 0 marks padding
    kernel = op.weight.shape[2:] if hasattr(op, "weight") else op.kernel_size
    taps = windows(index, op.in_shape, kernel, op.stride, op.padding,
                   getattr(op, "dilation", (1, 1)))[0]  # (C_in, rows, cols, k_r, k_c)
    out_c, rows, cols = op.out_shape
    positions = np.arange(rows * cols, dtype=np.int64).reshape(rows, cols)
    if hasattr(op, "weight"):
        groups, per_in = op.groups, op.in_shape[0] // op.groups
        per_out = out_c // groups
        pairs = [(taps[(o // per_out) * per_in:(o // per_out + 1) * per_in],
                  o * rows * cols + positions[None, :, :, None, None],
                  op.weight[o][:, None, None].astype(np.int64)) for o in range(out_c)]
    else:  # a pool: each channel its own window
        pairs = [(taps[c:c + 1], c * rows * cols + positions[None, :, :, None, None],
                  np.ones(1, np.int64)) for c in range(out_c)]
    src = np.concatenate([t.ravel() for t, _, _ in pairs])
    dst = np.concatenate([np.broadcast_to(d, t.shape).ravel() for t, d, _ in pairs])
    inside = src > 0
    if not with_weights:
        return src[inside] - 1, dst[inside]
    weight = np.concatenate([np.broadcast_to(w, t.shape).ravel() for t, _, w in pairs])
    return src[inside] - 1, dst[inside], weight[inside]


def weighted_pairs(graph, node: str) -> tuple:
    """(source, source index, target index, weight) of every synapse of `node` (an IntConv2d,
    or an IntDense after pools) from the neurons before any pools: a pool's window sum
    composed into the weights after it (summed where windows overlap)."""
    op = graph.op(node)
    if isinstance(op, ops.IntConv2d):
        src, dst, weight = tap_pairs(op, with_weights=True)
    else:
        dst, src = np.indices(op.weight.shape).reshape(2, -1)
        weight = op.weight.astype(np.int64).ravel()
    source = graph.inputs(node)[0]
    while isinstance(graph.op(source), ops.IntSumPool2d):
        before, pooled = tap_pairs(graph.op(source))
        order = np.argsort(pooled, kind="stable")  # each pooled value's window, grouped
        starts = np.searchsorted(pooled[order], src)
        counts = np.searchsorted(pooled[order], src, side="right") - starts
        # every synapse once per neuron of its input's window: starts[k] .. + counts[k]
        within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        picks = order[np.repeat(starts, counts) + within]
        src, dst, weight = before[picks], np.repeat(dst, counts), np.repeat(weight, counts)
        source = graph.inputs(source)[0]
    width = int(dst.max(initial=0)) + 1
    unique, where = np.unique(src * width + dst, return_inverse=True)  # one synapse a pair
    summed = np.bincount(where, weights=weight).astype(np.int64)  # weights summed
    return source, unique // width, unique % width, summed


def synapses_per_core(graph, node: str, target_cores: list) -> tuple[str, np.ndarray]:
    """(the source before any pools, (its neurons, target cores)): the synapses one spike of
    each source neuron meets per core, one per (source neuron, target) pair of
    weighted_pairs (a pool's overlapping windows folded into one synapse, as SANA-FE's
    bridge builds them)."""
    source, src, dst, _ = weighted_pairs(graph, node)
    core_of = np.empty(graph.op(node).size, np.int64)
    for k, core in enumerate(target_cores):
        core_of[core.lo:core.hi] = k
    out = np.zeros((graph.op(source).size, len(target_cores)), np.int64)
    np.add.at(out, (src, core_of[dst]), 1)
    return source, out


def pool_fed(graph, node: str) -> bool:
    return isinstance(graph.op(graph.inputs(node)[0]), ops.IntSumPool2d)


def needs_reach(graph, node: str) -> bool:
    """Synapses whose spikes a Reach describes: a convolution, or synapses after a pool."""
    op = graph.op(node)
    return isinstance(op, ops.IntConv2d) or (isinstance(op, ops.IntDense) and pool_fed(graph, node))


def build(graph, chip) -> dict[str, list[Reach]]:
    """Per source (neuron layer or host op), the Reach of every on-chip synapse node that
    needs one (needs_reach) and feeds a neuron layer of the chip."""
    found: dict[str, list[Reach]] = {}
    for node in graph.nodes_where(lambda op: isinstance(op, (ops.IntConv2d, ops.IntDense))):
        targets = [n for n in graph.consumers(node) if n in chip.layer_cores]
        if not targets or not needs_reach(graph, node):
            continue
        cores = chip.layer_cores[targets[0]]
        source, per_core = synapses_per_core(graph, node, cores)
        found.setdefault(source, []).append(_reach(source, node, targets[0], cores, per_core,
                                                   chip.layer_cores.get(source, [])))
    return found


def _reach(source, node, target, cores, per_core, source_cores) -> Reach:
    reached = per_core > 0
    n = per_core.shape[0]
    if source_cores:
        where = np.empty(n, np.int64)
        for k, core in enumerate(source_cores):
            where[core.lo:core.hi] = k
        xs = np.array([c.x for c in source_cores])[where]
        ys = np.array([c.y for c in source_cores])[where]
        tiles = np.array([c.tile for c in source_cores])[where]
        dx = np.abs(xs[:, None] - np.array([c.x for c in cores])[None])
        dy = np.abs(ys[:, None] - np.array([c.y for c in cores])[None])
        same = tiles[:, None] == np.array([c.tile for c in cores])[None]
        per_neuron = [(reached * m).sum(axis=1) for m in (1, same, dx, dy)]
        starts = np.array([c.lo for c in source_cores], np.int64)
    else:
        per_neuron = [reached.sum(axis=1)] + [np.zeros(n, np.int64)] * 3
        starts = np.zeros(0, np.int64)
    return Reach(source, node, target, tuple(c.index for c in cores), per_core,
                 reached.astype(np.int64), *[np.asarray(v, np.int64) for v in per_neuron],
                 tuple(c.index for c in source_cores), starts)
