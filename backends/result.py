"""What every backend's run(graph, obs, record=...) returns: outputs, a trace, counters.

Counter names follow NeuroBench where one exists: synaptic_events is NeuroBench's effective
accumulate count for spike-fed layers (spikes x fan-out), macs its multiply-accumulates for
value-fed layers (counted once per step for held layers: the observation does not change)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

RECORDABLE = ("spikes", "membranes")


@dataclass
class Activity:
    """What one node did during a run (totals over the batch and all cycles)."""

    evaluations: int = 0  # times the node ran (per observation: cycles or 1)
    neuron_updates: int = 0
    spikes: int = 0
    synaptic_events: int = 0  # spike-driven weight reads (Dense fed by spikes)
    macs: int = 0  # multiply-accumulates of a Dense fed by real values
    saturations: int = 0  # integer values clamped (membranes, quantized inputs)
    wraps: int = 0  # integer currents that wrapped around


@dataclass
class Result:
    """Outputs (B, out), spikes[node] (C, B, N) uint8, membranes[node] (C, B, N), activity;
    hardware: a chip backend's per-core counters and timing (empty for the reference)."""

    outputs: np.ndarray
    spikes: dict = field(default_factory=dict)
    membranes: dict = field(default_factory=dict)
    activity: dict = field(default_factory=dict)
    hardware: dict = field(default_factory=dict)


def check_inputs(graph, inputs, source: str = "input") -> np.ndarray:
    """The inputs of a run as an array: (B, in) observations, one control step each on fresh
    state, or (B, T, in) streams, state carried over the T steps; SnnCompileError naming
    `source`, the shape and the input node otherwise."""
    from snncompile.errors import SnnCompileError

    x = np.asarray(inputs)
    name = graph.input_node()
    size = graph.op(name).size
    if x.ndim not in (2, 3) or x.shape[-1] != size or 0 in x.shape:
        raise SnnCompileError(f"{source} of shape {x.shape}: the graph's input node {name!r} "
                              f"takes {size} values: give (B, {size}) observations or "
                              f"(B, T, {size}) streams")
    if x.dtype.kind not in "fiub":  # NaN and +-inf are inputs too (fixedpoint.inject)
        raise SnnCompileError(f"{source} of shape {x.shape}: holds {x.dtype} values, not "
                              "numbers")
    return x


def input_warnings(graph, x: np.ndarray) -> list[str]:
    """What a user may not have meant: 2-D rows into a graph that reads streams (each row
    then runs alone on fresh state), and non-finite values (computed, not refused: the
    integer graphs inject them as fixedpoint.inject defines, the float ones propagate them)."""
    found = []
    if graph.attrs.get("stream") and x.ndim == 2:
        found.append(f"the graph reads streams, and {x.shape} runs {x.shape[0]} independent "
                     f"inputs on fresh state; one stream of them is (1, {x.shape[0]}, "
                     f"{x.shape[1]})")
    bad = int(np.size(x) - np.count_nonzero(np.isfinite(x))) if x.dtype.kind == "f" else 0
    if bad:
        found.append(f"the inputs hold {bad} NaN or infinite values: they are computed as "
                     "given (integer graphs inject them as fixedpoint.inject defines)")
    return found


def check_record(record) -> tuple[str, ...]:
    """The record request as a tuple; ValueError naming an unknown item."""
    record = tuple(record or ())
    unknown = [r for r in record if r not in RECORDABLE]
    if unknown:
        raise ValueError(f"cannot record {unknown}; recordable: {RECORDABLE}")
    return record
