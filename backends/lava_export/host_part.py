"""The host's part of a policy exported to Lava, so that the export folder alone turns
observations into actions: before the timesteps the layer-1 current (HostDense in float32, then
Quantize into the first layer's bias), after them the readout head (the spike counts of the
rate's window, IntDense, Dequantize), exactly as the chip backend's host computes them.

The folder carries it as code and data:
- host_ops.py: the functions of snncompile.ir.fixedpoint that the chip backend's host runs,
  copied from their source when the export is written (so their semantics live in one place,
  fixedpoint.py, and the export computes what the simulator computes);
- host.json: the host's ops in the schedule's order, each with its parameters and arrays
  (arrays/host.<node>.<field>.npy).
The export's policy.py reads both and runs the chip's part with run_lava.py.
"""

from __future__ import annotations

import inspect

import numpy as np

from snncompile.backends.lava_export import limits as lv
from snncompile.backends.lava_export.network import LavaExportError, LavaNetwork
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.ir.schedule import schedule

HOST_FUNCTIONS = (fx.shift, fx.round_to_int, fx.saturating_round, fx.quantize,
                  fx.encode_mant_exp, fx.inject, fx.wrap, fx.wrap_count, fx.int_dense,
                  fx.dense_float32, fx.dequantize)
_HEADER = ('"""The host\'s arithmetic of this export: functions of snncompile.ir.fixedpoint, '
           'copied\nfrom snncompile {version} when the export was written (policy.py runs '
           'them)."""\n\nfrom __future__ import annotations\n\nimport numpy as np\n\n\n')


def host_ops_source() -> str:
    """host_ops.py: the fixedpoint functions the host part calls, verbatim."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        own = version("snncompile")
    except PackageNotFoundError:
        own = "(a source checkout)"
    return _HEADER.format(version=own) + "\n\n".join(inspect.getsource(f)
                                                     for f in HOST_FUNCTIONS)


def _fields(name: str, op) -> tuple[dict, dict]:
    """(the op's JSON entry, its arrays by file name)."""
    if isinstance(op, ops.HostDense):
        return {}, {"weight": np.asarray(op.weight, np.float32),
                    "bias": np.asarray(op.bias, np.float32)}
    if isinstance(op, ops.Quantize):
        return {"bits": op.bits, "mant_bits": op.mant_bits, "exp_bits": op.exp_bits,
                "step_bits": op.step_bits}, {"scale": np.asarray(op.scale, np.float64)}
    if isinstance(op, ops.IntDense):
        return {"shift": op.shift, "current_bits": op.current_bits}, \
            {"weight": np.asarray(op.weight, np.int64), "bias": np.asarray(op.bias, np.int64)}
    if isinstance(op, ops.Dequantize):
        return {}, {"scale": np.asarray(op.scale, np.float64)}
    return {}, {}


HOST_KINDS = (ops.Input, ops.HostDense, ops.Quantize, ops.IntRateReadout, ops.IntDense,
              ops.Dequantize, ops.Output)


def host_program(graph: Graph, network: LavaNetwork) -> tuple[dict, dict]:
    """(host.json's content, {array file name: array}) of a held graph's host part."""
    plan = schedule(graph)
    chip = set(plan.cycle)
    program, arrays = {"before": [], "after": [], "readout_from": network.readout_from,
                       "bias_mant_bits": lv.BIAS_MANT_BITS,
                       "bias_exp_bits": lv.BIAS_EXP_BITS}, {}
    for phase, names in (("before", plan.held), ("after", (*plan.readouts, *plan.step))):
        for name in names:
            if name in chip:
                continue
            op = graph.op(name)
            if type(op) not in HOST_KINDS:
                raise LavaExportError(f"cannot export to Lava: node {name!r} "
                                      f"({graph.line(name)}): the export's host part has no "
                                      f"code for a {type(op).__name__}")
            entry, data = _fields(name, op)
            entry.update(node=name, op=type(op).__name__, inputs=list(graph.inputs(name)))
            for field, array in data.items():
                entry[field] = f"arrays/host.{name}.{field}.npy"
                arrays[entry[field]] = array
            program[phase].append(entry)
    program["input"] = graph.input_node()
    program["outputs"] = [n for n in graph.nodes() if isinstance(graph.op(n), ops.Output)]
    return program, arrays
