"""The reference interpreter: the executable definition of every op's semantics.

A loop over the graph's nodes plus a table of one small function per op type. Batched over
observations; float64 or float32. Returns outputs, a trace (spikes per LIF node and cycle,
membranes on request) and activity counters. Nodes whose value cannot change between cycles
(nothing stateful upstream, e.g. layer 1 of a held observation) are computed once per step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from snncompile.integer import fixedpoint as fx
from snncompile.ir import ops
from snncompile.ir.graph import STATEFUL_OPS, Graph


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
    """Outputs (B, out), spikes[node] (C, B, N) uint8, membranes[node] (C, B, N), activity."""

    outputs: np.ndarray
    spikes: dict = field(default_factory=dict)
    membranes: dict = field(default_factory=dict)
    activity: dict = field(default_factory=dict)


def _dense(op: ops.Dense, x, state, act: Activity, spiking_input: bool):
    if spiking_input:
        act.synaptic_events += int(x.sum()) * op.weight.shape[0]
    else:
        act.macs += x.shape[0] * op.weight.size
    return x @ state["weight_t"] + state["bias"]


def _relu(op, x, state, act, spiking_input):
    return np.maximum(x, 0)


def _identity(op, x, state, act, spiking_input):
    return x


def _lif(op: ops.LIF, x, state, act: Activity, spiking_input):
    v, prev = state["v"], state["s"]
    beta, thr = state["beta"], state["thr"]
    if op.reset_timing == "delayed":
        v = _DELAYED_RESET[op.reset](beta, v, x, prev, thr)
    else:
        v = beta * v + x
    s = (v > thr).astype(v.dtype)
    if op.reset_timing == "immediate":
        v = _IMMEDIATE_RESET[op.reset](v, s, thr)
    state["v"], state["s"] = v, s
    act.neuron_updates += v.size
    act.spikes += int(s.sum())
    return s


_DELAYED_RESET = {
    "subtract": lambda beta, v, x, r, thr: beta * v + x - r * thr,
    "zero": lambda beta, v, x, r, thr: (1 - r) * (beta * v) + x,
    "none": lambda beta, v, x, r, thr: beta * v + x,
}
_IMMEDIATE_RESET = {
    "subtract": lambda v, s, thr: v - s * thr,
    "zero": lambda v, s, thr: v * (1 - s),
    "none": lambda v, s, thr: v,
}


def _readout(op, x, state, act, spiking_input):
    return state["sum"] / state["cycles"]


def _host_dense(op: ops.HostDense, x, state, act, spiking_input):
    act.macs += x.shape[0] * op.weight.size
    return fx.dense_float32(x, op.weight, op.bias)


def _quantize(op: ops.Quantize, x, state, act, spiking_input):
    q, saturated = fx.quantize(x, op.scale, op.bits)
    act.saturations += saturated
    if op.exp_bits:
        mant, exp = fx.encode_mant_exp(q, op.mant_bits, op.exp_bits)
        q = mant << exp
    return q


def _int_dense(op: ops.IntDense, x, state, act, spiking_input):
    if spiking_input:
        act.synaptic_events += int(x.sum()) * op.weight.shape[0]
    else:
        act.macs += x.shape[0] * op.weight.size
    raw = fx.shift(x @ state["weight_t"], op.shift) + op.bias
    act.wraps += fx.wrap_count(raw, op.current_bits)
    return fx.wrap(raw, op.current_bits)


def _int_lif(op: ops.IntLIF, x, state, act, spiking_input):
    v, s, saturated = fx.lif_step(state["v"], state["s"], x, op.decay, op.threshold, op.reset,
                                  op.v_bits)
    state["v"], state["s"] = v, s
    act.neuron_updates += v.size
    act.spikes += int(s.sum())
    act.saturations += saturated
    return s


def _int_readout(op, x, state, act, spiking_input):
    return state["sum"]


def _dequantize(op: ops.Dequantize, x, state, act, spiking_input):
    return x * op.scale


EVAL = {ops.Dense: _dense, ops.ReLU: _relu, ops.LIF: _lif, ops.RateReadout: _readout,
        ops.Output: _identity, ops.HostDense: _host_dense, ops.Quantize: _quantize,
        ops.IntDense: _int_dense, ops.IntLIF: _int_lif, ops.IntRateReadout: _int_readout,
        ops.Dequantize: _dequantize}


def _init_state(op, batch: int, dtype, cycles: int) -> dict:
    if isinstance(op, ops.Dense):
        return {"weight_t": op.weight.T.astype(dtype), "bias": op.bias.astype(dtype)}
    if isinstance(op, ops.IntDense):
        return {"weight_t": op.weight.T.astype(np.int64)}
    if isinstance(op, (ops.LIF, ops.IntLIF)):
        kind = np.int64 if isinstance(op, ops.IntLIF) else dtype
        zeros = np.zeros((batch, op.size), dtype=kind)
        state = {"v": zeros, "s": zeros.copy()}
        if isinstance(op, ops.LIF):
            state.update(beta=dtype(op.beta), thr=dtype(op.threshold))
        return state
    if isinstance(op, ops.RateReadout):
        return {"sum": np.zeros((batch, op.size), dtype=dtype), "cycles": dtype(cycles)}
    if isinstance(op, ops.IntRateReadout):
        return {"sum": np.zeros((batch, op.size), dtype=np.int64)}
    return {}


class Interpreter:
    """Runs one graph; the plan (which nodes run per cycle, which once) is made once."""

    def __init__(self, graph: Graph, dtype=np.float64):
        self.graph, self.dtype = graph, np.dtype(dtype).type
        self.input = graph.input_node()
        self.output = graph.output_node()
        cycle_nodes = graph.per_cycle_nodes()
        stateful = {n for n in graph.nodes() if isinstance(graph.op(n), STATEFUL_OPS)}
        self.held = [n for n in cycle_nodes if n != self.input and n not in stateful
                     and not self._after(n, stateful)]
        self.looped = [n for n in cycle_nodes if n != self.input and n not in self.held]
        self.once = graph.per_step_nodes()
        self.readouts = [n for n in self.once
                         if isinstance(graph.op(n), (ops.RateReadout, ops.IntRateReadout))]
        self.spiking = {n for n in graph.nodes() if isinstance(graph.op(n), STATEFUL_OPS)}

    def _after(self, name: str, stateful: set) -> bool:
        src = self.graph.source(name)
        while src is not None:
            if src in stateful:
                return True
            src = self.graph.source(src)
        return False

    def run(self, obs: np.ndarray, membranes: bool = False) -> Result:
        """Outputs and trace for a batch of observations (B, obs_size)."""
        obs = np.asarray(obs, dtype=self.dtype)
        g, cycles = self.graph, self.graph.cycles
        state = {n: _init_state(g.op(n), obs.shape[0], self.dtype, cycles) for n in g.nodes()}
        result = Result(outputs=np.empty(0), activity={n: Activity() for n in g.nodes()})
        values = {self.input: obs}
        self._eval_all(self.held, values, state, result)
        record = {n: [] for n in self.looped if n in self.spiking}
        mem_record = {n: [] for n in record} if membranes else {}
        for _ in range(cycles if self.looped else 1):
            self._eval_all(self.looped, values, state, result)
            for n in record:
                record[n].append(values[n].astype(np.uint8))
                if membranes:
                    mem_record[n].append(state[n]["v"].copy())
            for r in self.readouts:
                state[r]["sum"] = state[r]["sum"] + values[g.source(r)]
        self._eval_all(self.once, values, state, result)
        result.outputs = values[self.output]
        result.spikes = {n: np.stack(v) for n, v in record.items()}
        result.membranes = {n: np.stack(v) for n, v in mem_record.items()}
        return result

    def _eval_all(self, names, values, state, result) -> None:
        for name in names:
            op, src = self.graph.op(name), self.graph.source(name)
            act = result.activity[name]
            try:
                values[name] = EVAL[type(op)](op, values[src], state[name], act,
                                              src in self.spiking)
            except Exception as err:
                raise RuntimeError(f"while executing {self.graph.line(name)}: {err}") from err
            act.evaluations += 1


def run(graph: Graph, obs: np.ndarray, dtype=np.float64, membranes: bool = False) -> Result:
    """One-shot convenience: Interpreter(graph, dtype).run(obs)."""
    return Interpreter(graph, dtype).run(obs, membranes)


def make_controller(graph: Graph, dtype=np.float64):
    """Closed-loop controller: observations (N, obs) -> actions (N, out)."""
    interpreter = Interpreter(graph, dtype)
    return lambda obs: interpreter.run(obs).outputs


def make_float32_controller(graph: Graph):
    """Closed-loop controller computing in float32 (the torch policies' precision)."""
    return make_controller(graph, np.float32)


def make_int_controller(graph: Graph):
    """Closed-loop controller for an integer graph (bit-exact fixedpoint semantics)."""
    if not any(isinstance(graph.op(n), ops.INT_OPS) for n in graph.nodes()):
        from snncompile.errors import SnnCompileError

        raise SnnCompileError("backend numpy-int needs an integer graph: compile with --target")
    return make_controller(graph, np.float64)
