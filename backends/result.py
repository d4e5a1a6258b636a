"""What every backend's run(graph, obs, record=...) returns: outputs, a trace, counters.

Counter names follow NeuroBench where one exists: synaptic_events is NeuroBench's effective
accumulate count for spike-fed layers (spikes x fan-out), macs its multiply-accumulates for
value-fed layers (counted once per step for held layers: the observation does not change)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snncompile.ir.inputs import check_inputs, input_warnings  # noqa: F401 (the backends' API)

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


def check_record(record) -> tuple[str, ...]:
    """The record request as a tuple; ValueError naming an unknown item."""
    record = tuple(record or ())
    unknown = [r for r in record if r not in RECORDABLE]
    if unknown:
        raise ValueError(f"cannot record {unknown}; recordable: {RECORDABLE}")
    return record
