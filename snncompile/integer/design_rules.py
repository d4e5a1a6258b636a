"""Design-rule checks of an integer graph against a target profile.

On neuromorphic targets each layer of neurons is placed on ceil(n / neurons_per_core) cores of
its own (the Loihi simulator's mapping refines this later); on an MCU all layers share the one
CPU and its memory. Errors name the node and the limit it breaks."""

from __future__ import annotations

import math

import numpy as np

from snncompile.ir import ops
from snncompile.errors import SnnCompileError
from snncompile.ir.graph import Graph
from snncompile.integer.targets import TargetProfile


class DesignRuleError(SnnCompileError):
    """A hardware limit the graph exceeds."""


def _fail(name: str, message: str):
    raise DesignRuleError(f"node {name!r}: {message}")


def _check_synapses(name: str, op: ops.IntDense, cores: int, p: TargetProfile) -> None:
    fan_in = op.weight.shape[1]
    if fan_in > p.input_axons_per_core:
        _fail(name, f"fan-in {fan_in} exceeds {p.input_axons_per_core} input axons per core "
                    f"of {p.name}")
    bits = op.weight.size * p.weight_bits
    if bits > p.synapse_memory_bits * cores:
        _fail(name, f"{bits // 8} bytes of weights exceed the synapse memory of {cores} core(s) "
                    f"({p.synapse_memory_bits // 8} bytes each) of {p.name}")
    limit = (1 << (p.weight_bits - 1)) - 1
    if np.abs(op.weight.astype(np.int64)).max() > limit:
        _fail(name, f"weights exceed the {p.weight_bits}-bit range of {p.name}")


def _check_neurons(name: str, op: ops.IntLIF, p: TargetProfile) -> int:
    if op.v_bits > p.v_bits:
        _fail(name, f"{op.v_bits}-bit membranes exceed the {p.v_bits} bits of {p.name}")
    if op.reset not in p.reset_modes:
        _fail(name, f"reset {op.reset!r} not available on {p.name} ({list(p.reset_modes)})")
    mant = op.threshold >> p.threshold_shift
    if (mant >= (1 << p.threshold_mant_bits)).any() or \
            (op.threshold % (1 << p.threshold_shift)).any():
        _fail(name, f"threshold {int(op.threshold.max())} does not fit the "
                    f"{p.threshold_mant_bits}-bit mantissa << {p.threshold_shift} of {p.name}")
    return math.ceil(op.size / p.neurons_per_core)


def _check_shared_memory(graph: Graph, p: TargetProfile) -> None:
    dense = [n for n in graph.nodes() if isinstance(graph.op(n), ops.IntDense)]
    bits = sum(graph.op(n).weight.size * p.weight_bits for n in dense)
    if dense and bits > p.synapse_memory_bits:
        _fail(dense[-1], f"{bits // 8} bytes of weights exceed the {p.synapse_memory_bits // 8} "
                         f"bytes of weight memory of {p.name}")


def check_design_rules(graph: Graph, profile: TargetProfile) -> dict:
    """Raise DesignRuleError on the first violated limit; returns cores used per layer."""
    cores, total = {}, 0
    for name in graph.nodes():
        op = graph.op(name)
        if isinstance(op, ops.IntLIF):
            cores[name] = _check_neurons(name, op, profile)
            total += cores[name]
    for name in graph.nodes():
        op = graph.op(name)
        consumer = graph.consumers(name)
        if isinstance(op, ops.IntDense) and consumer and consumer[0] in cores:
            _check_synapses(name, op, cores[consumer[0]] if profile.core_per_layer
                            else profile.cores_per_chip, profile)
    if not profile.core_per_layer:
        _check_shared_memory(graph, profile)
        return {name: 1 for name in cores}
    if total > profile.cores_per_chip:
        name = max(cores, key=cores.get)
        _fail(name, f"the graph needs {total} cores, {profile.name} has {profile.cores_per_chip} "
                    f"(neurons per core: {profile.neurons_per_core})")
    return cores
