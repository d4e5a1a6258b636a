"""emit_c(graph) -> C99 sources of one policy: a header and a source file, byte-stable.

The network is `static const` arrays; all state is static (no malloc, no VLA, no recursion).
The step follows the graph's schedule: the held group once (the layer-1 current of the held
observation), the cycle group C times (event-driven: the weight row of every spiking neuron is
added, the compartments update and list their spikes), the step group once (spike counts times
the head's weights). Integer semantics come from runtime/snn_fixedpoint.h, which mirrors
snncompile/ir/fixedpoint.py function for function. Numbers are written exactly (hexadecimal
floats, integers in the narrowest C type that holds them). Each op type has one emitter; an op
without one is a named error.

API (prefix `snn_policy` by default): `_reset()` (every state to zero), `_advance(obs,
action)` (one control step on the state the previous call left: a stream's next input),
`_step(obs, action)` (reset, then advance: one held-input
inference), `_stream(steps, obs, action)`, `_step_batch(n, obs, action)`, `_selftest()`
(embedded observations against the reference's actions; returns the number of mismatching
actions), and with -DSNN_COUNTERS `_counters(out)`: spikes, synops.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.integer import mcu_layout
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.ir.neurons import KINDS, kind_of
from snncompile.ir.op_base import per_neuron
from snncompile.ir.schedule import schedule

RUNTIME_HEADER = "snn_fixedpoint.h"
# the runtime's row sums by weight type: (a delivered spike's row, a readout count x row)
ROW_FUNCTIONS = {"int8_t": ("snn_add_spike_row", "snn_add_count_row"),
                 "int16_t": ("snn_add_spike_row16", "snn_add_count_row16")}
RESETS = {"subtract": 0, "zero": 1}


def _check_accumulator(graph: Graph, node: str, op, max_count: int) -> None:
    """The int32 accumulator of a row-summed layer: every input at its largest count (1 for
    spikes, C for a readout's counts) times |w| must stay below 2^31."""
    bound = int(np.abs(op.weight.astype(np.int64)).sum(axis=1).max(initial=0)) * max_count
    if bound >= 1 << 31:
        raise SnnCompileError(f"{graph.line(node)}: the C emitter sums this layer in int32, "
                              f"and its weights can reach {bound} (>= 2^31)")


def _c_name(node: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in node)


def _wrap32(values: np.ndarray) -> np.ndarray:
    """Values modulo 2^32 as int32 (a 32-bit current's arithmetic is modulo 2^32)."""
    return ((np.asarray(values, np.int64) + (1 << 31)) % (1 << 32) - (1 << 31)).astype(np.int64)


def _index_type(size: int) -> str:
    """C type of a spike list's neuron indices."""
    return "int16_t" if size < (1 << 15) else "int32_t"


def _int_type(values: np.ndarray) -> str:
    lo, hi = (int(values.min()), int(values.max())) if values.size else (0, 0)
    for bits in (8, 16, 32):
        if -(1 << (bits - 1)) <= lo and hi < (1 << (bits - 1)):
            return f"int{bits}_t"
    return "int64_t"


NON_FINITE = {"inf": "INFINITY", "-inf": "-INFINITY", "nan": "NAN"}  # <math.h>, C99


def _float_literal(value: float, single: bool) -> str:
    """The exact C literal: a hexadecimal float, or INFINITY / NAN (a NaN's payload and sign
    are not kept: every NaN observation gives the same result, fixedpoint.inject's)."""
    text = float(value).hex()
    if text in ("nan", "-nan"):
        return NON_FINITE["nan"]
    return NON_FINITE.get(text, text + ("f" if single else ""))


def _items(ctype: str, flat: np.ndarray) -> list[str]:
    if ctype == "float":
        return [_float_literal(v, True) for v in flat.astype(np.float32)]
    if ctype == "double":
        return [_float_literal(v, False) for v in flat.astype(np.float64)]
    return [str(int(v)) for v in flat]


def _rows(items: list[str], per_line: int, indent: str) -> str:
    return f",\n{indent}".join(", ".join(items[k:k + per_line])
                                for k in range(0, len(items), per_line))


def _array(ctype: str, name: str, values: np.ndarray, per_line: int = 8) -> str:
    """`static const ctype name[...] = {...};` of a 1-D or 2-D array, exactly."""
    values = np.asarray(values)
    dims = "".join(f"[{d}]" for d in values.shape)
    if values.ndim == 1:
        body = _rows(_items(ctype, values), per_line, "    ")
        return f"static const {ctype} {name}{dims} = {{\n    {body}\n}};\n"
    rows = [f"{{{_rows(_items(ctype, row), per_line, '     ')}}}" for row in values]
    return f"static const {ctype} {name}{dims} = {{\n    " + ",\n    ".join(rows) + "\n};\n"


@dataclass
class _Unit:
    """The text of the emitted source, section by section."""

    functions: list = field(default_factory=list)  # neuron kinds' C definitions, once each
    data: list = field(default_factory=list)
    state: list = field(default_factory=list)
    reset: list = field(default_factory=list)  # every state: a stream's start
    restart: list = field(default_factory=list)  # the readouts' counts: every control step
    held: list = field(default_factory=list)
    cycle: list = field(default_factory=list)
    end_cycle: list = field(default_factory=list)
    step: list = field(default_factory=list)


class _Emitter:
    """One pass over the schedule; one method per op type (the dispatch table below)."""

    def __init__(self, graph: Graph, prefix: str, dense_spikes: bool = False):
        self.g, self.plan, self.prefix = graph, schedule(graph), prefix
        self.dense_spikes = dense_spikes  # the paper-style port: every layer dense, every cycle
        self.types: dict[str, str] = {}  # C element type of each node's value array
        self.unit = _Unit()
        self.keep = self.plan.keep  # the delay lines: each delayed source's longest delay
        self.alias: dict[str, str] = {}  # a node whose value array is another's (Flatten)

    def value(self, node: str) -> str:
        return f"v_{_c_name(self.alias.get(node, node))}"

    def size(self, node: str) -> int:
        return self.g.op(node).size

    def declare(self, node: str, ctype: str) -> None:
        """The node's value array, padded to a multiple of 8 (the 32-bit kernels' block); the
        padding stays zero."""
        self.types[node] = ctype
        width = mcu_layout.padded(self.size(node))
        self.unit.state.append(f"static {ctype} {self.value(node)}[{width}];\n")

    def _ctype(self, node: str) -> str:
        return self.types[node]

    # ---- held group ----
    def host_dense(self, node: str, op: ops.HostDense, group: list) -> None:
        n, src = _c_name(node), self.value(self.g.source(node))
        self.unit.data += [_array("float", f"w_{n}", op.weight), _array("float", f"b_{n}", op.bias)]
        self.declare(node, "float")
        loop = (f"    for (int i = 0; i < {op.size}; i++)\n"
                f"        {self.value(node)}[i] = snn_dense_float32(x_{n}, w_{n}[i], b_{n}[i],"
                f" {op.input_size});\n")
        if self.types.get(self.g.source(node)) != "double":  # the observation: float already
            return group.append(loop.replace(f"x_{n},", f"{src},"))
        # dequantized values (double) rounded to float first, as fixedpoint.dense_float32 does
        group.append(f"    {{\n        float x_{n}[{op.input_size}];\n"
                     f"        for (int j = 0; j < {op.input_size}; j++) "
                     f"x_{n}[j] = (float){src}[j];\n{_indent(loop)}    }}\n")

    def quantize(self, node: str, op: ops.Quantize, group: list) -> None:
        n, src = _c_name(node), self.value(self.g.source(node))
        if _single_precision_injection(op):
            return self._quantize_pow2f(node, op, group)
        self.unit.data.append(_array("double", f"scale_{n}", op.scale))
        # the injected current fits 32 bits when its saturation, encoding and step do
        fits = op.bits + op.step_bits <= 32 and \
            (not op.exp_bits or op.mant_bits + (1 << op.exp_bits) <= 32)
        self.declare(node, "int32_t" if fits else "int64_t")
        call = f"snn_inject({src}[i], scale_{n}[i], {op.bits}, {op.mant_bits}, {op.exp_bits})"
        if op.step_bits:  # a multiply, not a shift: q may be negative
            call = f"({call} * {1 << op.step_bits})"
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                     f"        {self.value(node)}[i] = ({'int32_t' if fits else 'int64_t'})"
                     f"{call};\n")

    def _quantize_pow2f(self, node: str, op: ops.Quantize, group: list) -> None:
        """Power-of-two scales, no exponent encoding: the injection in float alone (equal to
        the double one, see snn_inject_pow2f), so an FPU without double needs no soft float."""
        n, src = _c_name(node), self.value(self.g.source(node))
        self.unit.data.append(_array("float", f"scale_{n}", op.scale))
        self.declare(node, "int32_t")
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                     f"        {self.value(node)}[i] = snn_inject_pow2f({src}[i], scale_{n}[i], "
                     f"{op.bits});\n")

    # ---- cycle group ----
    def spikes_of(self, node: str, delay: int) -> tuple[str, str]:
        """(list, count) expressions of a neuron layer's spikes `delay` cycles ago."""
        n = _c_name(node)
        if not delay:
            return f"list_{n}", f"count_{n}"
        keep = self.keep[node]  # the ring's next write is head: `delay` cycles ago is behind it
        slot = f"((head_{n} + {keep - delay}) % {keep})"
        return f"hist_{n}[{slot}]", f"(filled_{n} >= {delay} ? hist_count_{n}[{slot}] : 0)"

    def int_dense(self, node: str, op: ops.IntDense, group: list) -> None:
        edge = self.g.input_edges(node)[0]
        if self._carries_counts(edge.source):
            return self._count_dense(node, op, edge, group)
        if not self.g.op(edge.source).traits.emits == "spikes" and \
                not self.g.op(edge.source).traits.readout:
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter takes IntDense fed by "
                                  "spikes or spike counts")
        n = _c_name(node)
        wtype = _int_type(op.weight)
        if wtype not in ROW_FUNCTIONS:
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter takes 8- or 16-bit "
                                  "weights")
        # wrapped to current_bits: a 32-bit current fits int32_t (the usual case)
        self.declare(node, "int32_t" if op.current_bits <= 32 else "int64_t")
        if mcu_layout.uses_int32_rows(op, not self.g.op(edge.source).traits.readout):
            return self._spike_dense32(node, op, edge, group)
        _check_accumulator(self.g, node, op, self.g.cycles if
                           self.g.op(edge.source).traits.readout else 1)
        self.unit.data += [_array(_int_type(op.bias), f"b_{n}", op.bias),
                           _array(wtype, f"wt_{n}", op.weight.T)]
        if self.g.op(edge.source).traits.readout:
            return self._counts_dense(node, op, edge.source, group)
        spikes, count = self.spikes_of(edge.source, edge.delay)
        group.append(
            f"    {{\n        int32_t acc[{op.size}] = {{0}};\n"
            f"        const int n_spikes = {count};\n"
            f"        for (int q = 0; q < n_spikes; q++)\n"
            f"            {ROW_FUNCTIONS[wtype][0]}(acc, wt_{n}[{spikes}[q]], {op.size});\n"
            f"        SNN_COUNT(snn_synops, (uint64_t)n_spikes * {op.size});\n"
            f"        for (int i = 0; i < {op.size}; i++)\n"
            f"            {self.value(node)}[i] = ({self._ctype(node)})snn_dense_out(acc[i], "
            f"{op.shift}, b_{n}[i], {op.current_bits});\n    }}\n")

    # ---- spike counts, their window sums, event counts: int8 weights, int64 sums ----
    def _counted(self, node: str) -> bool:
        """A neuron layer firing spike counts (its list_ has a count per entry, mult_)."""
        op = self.g.op(node)
        return op.traits.neurons and kind_of(op).spike_counts

    def _carries_counts(self, node: str) -> bool:
        """Integer counts with no bound of C per neuron and step: a counted layer, a window
        sum, a readout of a counted layer."""
        op = self.g.op(node)
        return self._counted(node) or isinstance(op, ops.IntSumPool2d) or \
            (isinstance(op, ops.IntRateReadout) and self._counted(self.g.source(node)))

    def _events(self, source: str, delay: int, body: str) -> str:
        """C running `body` once per nonzero input j (its value `count`): a neuron layer's
        spike list (with its counts), else a scan of the value array."""
        if delay:
            raise SnnCompileError(f"{self.g.line(source)}: the C emitter delays one-bit spikes "
                                  "only, not counts or values into a convolution")
        n = _c_name(source)
        if self.g.op(source).traits.neurons:
            count = f"mult_{n}[q]" if self._counted(source) else "1"
            return (f"        for (int q = 0; q < count_{n}; q++) {{\n"
                    f"            const int j = list_{n}[q];\n"
                    f"            const int64_t count = {count};\n{body}        }}\n")
        return (f"        for (int j = 0; j < {self.size(source)}; j++) {{\n"
                f"            const int64_t count = {self.value(source)}[j];\n"
                f"            if (!SNN_NONZERO(count)) continue;\n{body}        }}\n")

    def _int64_out(self, node: str, op, bias: str) -> str:
        """value[i] = wrap(shift(acc[i]) + bias, current_bits): fixedpoint exactly."""
        return (f"        for (int i = 0; i < {op.size}; i++)\n"
                f"            {self.value(node)}[i] = ({self._ctype(node)})snn_dense_out("
                f"acc_{_c_name(node)}[i], {op.shift}, {bias}, {op.current_bits});\n")

    def _count_dense(self, node: str, op: ops.IntDense, edge, group: list) -> None:
        n = _c_name(node)
        if _int_type(op.weight) != "int8_t":
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter takes 8-bit weights "
                                  "for a layer fed by spike counts")
        self.declare(node, "int32_t" if op.current_bits <= 32 else "int64_t")
        self.unit.data += [_array(_int_type(op.bias), f"b_{n}", op.bias),
                           _array("int8_t", f"wt_{n}", op.weight.T)]
        self.unit.state.append(f"static int64_t acc_{n}[{op.size}];\n")
        body = (f"            snn_add_count_row64(acc_{n}, wt_{n}[j], count, {op.size});\n"
                f"            SNN_COUNT(snn_synops, (uint64_t)count * {op.size});\n"
                if self.g.op(edge.source).traits.neurons else
                f"            snn_add_count_row64(acc_{n}, wt_{n}[j], count, {op.size});\n")
        group.append(f"    {{\n        memset(acc_{n}, 0, sizeof acc_{n});\n"
                     + self._events(edge.source, edge.delay, body)
                     + self._int64_out(node, op, f"b_{n}[i]") + "    }\n")

    def int_conv2d(self, node: str, op: ops.IntConv2d, group: list) -> None:
        """Event-driven: every input event adds its count times the kernel taps that reach
        an output (snn_conv_scatter), in int64; then the bias per channel and the wrap."""
        edge = self.g.input_edges(node)[0]
        n, per_out = _c_name(node), op.weight.shape[0] // op.groups
        if _int_type(op.weight) != "int8_t":
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter takes 8-bit kernels")
        self.declare(node, "int32_t" if op.current_bits <= 32 else "int64_t")
        self.unit.data += [_array(_int_type(op.bias), f"b_{n}", op.bias),
                           _array("int8_t", f"kernel_{n}", op.weight.reshape(-1), 16),
                           _conv_shape(n, op)]
        self.unit.state.append(f"static int64_t acc_{n}[{op.size}];\n")
        rows, cols = op.in_shape[1:]
        body = (f"            const int taps = snn_conv_scatter(acc_{n}, kernel_{n}, &shape_{n}, "
                f"j / {rows * cols}, (j / {cols}) % {rows}, j % {cols}, count);\n"
                f"            SNN_COUNT(snn_synops, (uint64_t)count * taps * {per_out});\n"
                f"            (void)taps; /* read by the counters only */\n")
        group.append(f"    {{\n        memset(acc_{n}, 0, sizeof acc_{n});\n"
                     + self._events(edge.source, edge.delay, body)
                     + self._int64_out(node, op, f"b_{n}[i / {op.positions}]") + "    }\n")

    def int_sum_pool2d(self, node: str, op: ops.IntSumPool2d, group: list) -> None:
        """Window sums of a neuron layer's spikes or counts, int64: each spike in the list
        adds its count to the outputs whose windows hold it."""
        edge = self.g.input_edges(node)[0]
        if not self.g.op(edge.source).traits.neurons:
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter pools a neuron layer's "
                                  "spikes only")
        self.declare(node, "int64_t")
        (rows, cols), (_, out_rows, out_cols) = op.in_shape[1:], op.out_shape
        (kr, kc), (sr, sc), (pr, pc) = op.kernel_size, op.stride, op.padding
        body = (f"            const int c = j / {rows * cols}, y = (j / {cols}) % {rows}, "
                f"x = j % {cols};\n"
                f"            for (int u = 0; u < {kr}; u++) {{\n"
                f"                const int r = y + {pr} - u;\n"
                f"                if (r < 0 || r % {sr} || r / {sr} >= {out_rows}) continue;\n"
                f"                for (int v = 0; v < {kc}; v++) {{\n"
                f"                    const int k = x + {pc} - v;\n"
                f"                    if (k < 0 || k % {sc} || k / {sc} >= {out_cols}) "
                f"continue;\n"
                f"                    {self.value(node)}[(c * {out_rows} + r / {sr}) * {out_cols}"
                f" + k / {sc}] += count;\n"
                f"                }}\n            }}\n")
        group.append(f"    {{\n        memset({self.value(node)}, 0, sizeof "
                     f"{self.value(node)});\n" + self._events(edge.source, edge.delay, body)
                     + "    }\n")

    def _spike_dense32(self, node: str, op, edge, group: list) -> None:
        """32-bit currents (the MCU targets): bias, then the shifted row of every spiking input
        added modulo 2^32 (rows padded to the value array's multiple of 8)."""
        n, width = _c_name(node), mcu_layout.padded(op.size)
        rows = np.zeros((op.input_size, width), dtype=np.int64)
        rows[:, :op.size] = _wrap32(op.weight.T.astype(np.int64) << op.shift)
        bias = np.zeros(width, dtype=np.int64)
        bias[:op.size] = _wrap32(op.bias)
        self.unit.data += [_array("int32_t", f"b_{n}", bias),
                           _array("int32_t", f"wt_{n}", rows)]
        spikes, count = self.spikes_of(edge.source, edge.delay)
        group.append(
            f"    {{\n        const int n_spikes = {count};\n"
            f"        snn_spike_current32({self.value(node)}, b_{n}, &wt_{n}[0][0], {width // 8}, "
            f"{spikes}, n_spikes);\n"
            f"        SNN_COUNT(snn_synops, (uint64_t)n_spikes * {op.size});\n    }}\n")

    def _counts_dense(self, node: str, op, source: str, group: list) -> None:
        n, counts = _c_name(node), self.value(source)
        add = ROW_FUNCTIONS[_int_type(op.weight)][1]
        group.append(
            f"    {{\n        int32_t acc[{op.size}] = {{0}};\n"
            f"        for (int j = 0; j < {op.input_size}; j++)\n"
            f"            if ({counts}[j]) {add}(acc, wt_{n}[j], (int32_t){counts}[j],"
            f" {op.size});\n"
            f"        for (int i = 0; i < {op.size}; i++)\n"
            f"            {self.value(node)}[i] = ({self._ctype(node)})snn_dense_out(acc[i], "
            f"{op.shift}, b_{n}[i], {op.current_bits});\n    }}\n")

    def _input_terms(self, node: str, cast: str = "") -> str:
        """A neuron layer's current I[t] as a C expression of `i`: its inputs in port order,
        a delayed one read from its value history (zero before the stream's first cycles)."""
        terms = []
        for e in self.g.input_edges(node):
            if not e.delay:
                terms.append(f"{cast}{self.value(e.source)}[i]")
                continue
            if type(self.g.op(e.source)) not in (ops.IntDense, ops.Dense):
                raise SnnCompileError(f"{self.g.line(node)}: the C emitter delays spikes into "
                                      "synapses and the outputs of Dense layers; the delayed "
                                      f"input {e.source!r} is neither")
            v, keep = f"vhist_{_c_name(e.source)}", self.keep[e.source]
            self._value_history(e.source)
            terms.append(f"(vfilled_{_c_name(e.source)} >= {e.delay} ? {cast}{v}"
                         f"[(vhead_{_c_name(e.source)} + {keep - e.delay}) % {keep}][i] : 0)")
        return " + ".join(terms)

    def _value_history(self, node: str) -> None:
        """The last `keep` cycles of a node's value array (a delayed value edge), once."""
        n, keep, size = _c_name(node), self.keep[node], self.g.op(node).size
        if f"static int vhead_{n}" in "".join(self.unit.state):
            return
        op = self.g.op(node)  # its value array's type (declared when its own emitter runs)
        ctype = "float" if not op.traits.integer else \
            "int32_t" if getattr(op, "current_bits", 64) <= 32 else "int64_t"
        self.unit.state += [f"static {ctype} vhist_{n}[{keep}][{size}];\n",
                            f"static int vhead_{n}, vfilled_{n};\n"]
        self.unit.reset.append(f"    vhead_{n} = 0;\n    vfilled_{n} = 0;\n")
        self.unit.end_cycle.append(
            f"    memcpy(vhist_{n}[vhead_{n}], {self.value(node)}, sizeof vhist_{n}[0]);\n"
            f"    vhead_{n} = (vhead_{n} + 1) % {keep};\n"
            f"    if (vfilled_{n} < {keep}) vfilled_{n}++;\n")

    def neurons(self, node: str, op, group: list) -> None:
        n, size = _c_name(node), op.size
        if max(ops.state_widths(op).values()) > 32 or np.abs(op.threshold).max() >= (1 << 31):
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter keeps states in 32 bits; "
                                  "this layer needs wider ones")
        if self._fits_lif32(node, op):
            return self._lif32(node, op, group)
        self.unit.data.append(_array(_int_type(op.threshold), f"thr_{n}", op.threshold))
        for name, values in ops.array_fields(op).items():  # further per-neuron constants
            if name != "threshold":
                self.unit.data.append(_array(_int_type(values), f"{name}_{n}", values))
        index = _index_type(size)
        counted = self._counted(node)
        spike_type = "int32_t" if counted else "uint8_t"
        # the list padded like the 32-bit kernels' (a 1-entry list read by a loop over the
        # spikes trips gcc's -Warray-bounds)
        self.unit.state += [f"static int32_t mem_{n}[{size}];\n",
                            f"static {spike_type} spk_{n}[{size}];\n",
                            f"static {index} list_{n}[{mcu_layout.padded(size)}];\n",
                            f"static int count_{n};\n",
                            self._trace_arrays(n, size, spike_type=spike_type)]
        if counted:
            self.unit.state.append(f"static int32_t mult_{n}[{mcu_layout.padded(size)}];\n")
            if node in self.keep:
                raise SnnCompileError(f"{self.g.line(node)}: the C emitter delays one-bit "
                                      "spikes only, not spike counts")
            return self._counted_neurons(node, op, group)
        self.unit.reset += [f"    memset(mem_{n}, 0, sizeof mem_{n});\n",
                            f"    memset(spk_{n}, 0, sizeof spk_{n});\n", f"    count_{n} = 0;\n"]
        inputs = self._input_terms(node, "(int64_t)")
        step = self._neuron_call(node, op)
        group.append(f"    count_{n} = 0;\n    for (int i = 0; i < {size}; i++) {{\n"
                     f"        const int64_t current = {inputs};\n"
                     f"        const int s = {step};\n"
                     f"        spk_{n}[i] = (uint8_t)s;\n"
                     f"        list_{n}[count_{n}] = ({index})i;\n"
                     f"        count_{n} += s;\n"
                     f"#ifdef SNN_TRACE\n        {self.prefix}_trace_mem_{n}[t][i] = mem_{n}[i];\n"
                     f"        {self.prefix}_trace_spk_{n}[t][i] = (uint8_t)s;\n#endif\n    }}\n"
                     f"    SNN_COUNT(snn_spikes, (uint64_t)count_{n});\n")
        if node in self.keep:
            self._history(node)

    def _counted_neurons(self, node: str, op, group: list) -> None:
        """A kind whose step returns a spike count: the list holds the neurons that fired,
        mult_ their counts."""
        n, index = _c_name(node), _index_type(op.size)
        self.unit.reset += [f"    memset(mem_{n}, 0, sizeof mem_{n});\n",
                            f"    memset(spk_{n}, 0, sizeof spk_{n});\n", f"    count_{n} = 0;\n"]
        group.append(f"    count_{n} = 0;\n    for (int i = 0; i < {op.size}; i++) {{\n"
                     f"        const int64_t current = {self._input_terms(node, '(int64_t)')};\n"
                     f"        const int32_t s = {self._neuron_call(node, op)};\n"
                     f"        spk_{n}[i] = s;\n"
                     f"        list_{n}[count_{n}] = ({index})i;\n"
                     f"        mult_{n}[count_{n}] = s;\n"
                     f"        count_{n} += s != 0;\n"
                     f"        SNN_COUNT(snn_spikes, (uint64_t)s);\n"
                     f"#ifdef SNN_TRACE\n        {self.prefix}_trace_mem_{n}[t][i] = mem_{n}[i];\n"
                     f"        {self.prefix}_trace_spk_{n}[t][i] = s;\n#endif\n    }}\n")

    def _fits_lif32(self, node: str, op) -> bool:
        """The 32-bit LIF kernel: a plain LIF with a 32-bit membrane fed by one 32-bit current,
        thresholds in [0, 2^31)."""
        inputs = self.g.inputs(node)
        delayed = any(e.delay for e in self.g.input_edges(node))
        return (kind_of(op).c_int.layer_kernel == "lif32" and op.v_bits == 32 and len(inputs) == 1
                and not delayed
                and self._ctype(inputs[0]) == "int32_t"
                and 0 <= int(op.threshold.min()) and int(op.threshold.max()) < (1 << 31))

    def _lif32(self, node: str, op, group: list) -> None:
        """snn_lif32_layer: the state is the pending part of the next update (see the runtime
        header), the spikes a list; traced builds copy the membranes out."""
        n, size, width = _c_name(node), op.size, mcu_layout.padded(op.size)
        neg_thr = np.full(width, -(1 << 31), dtype=np.int64)  # padding never spikes
        neg_thr[:size] = -op.threshold.astype(np.int64)
        self.unit.data.append(_array("int32_t", f"neg_thr_{n}", neg_thr))
        index = _index_type(size)
        self.unit.state += [f"static int32_t pending_{n}[{width}];\n",
                            f"static {index} list_{n}[{width}];\n", f"static int count_{n};\n",
                            f"#ifdef SNN_TRACE\nstatic int32_t trace_v_{n}[{width}];\n#endif\n",
                            self._trace_arrays(n, size)]
        self.unit.reset += [f"    memset(pending_{n}, 0, sizeof pending_{n});\n",
                            f"    count_{n} = 0;\n"]
        keep_y = op.decay <= 2048  # the decay's two SMLAL forms (runtime header)
        factor = -(op.decay << 20) if keep_y else (4096 - op.decay) << 20
        factor_text = "INT32_MIN" if factor == -(1 << 31) else str(factor)
        call = (f"snn_lif32_layer(pending_{n}, {self.value(self.g.inputs(node)[0])}, neg_thr_{n}, "
                f"{width // 8}, {factor_text}, {int(keep_y)}, {RESETS[op.reset]}, list_{n}")
        p = self.prefix
        group.append(f"#ifdef SNN_TRACE\n    count_{n} = {call}, trace_v_{n});\n"
                     f"    for (int i = 0; i < {size}; i++) {{\n"
                     f"        {p}_trace_mem_{n}[t][i] = trace_v_{n}[i];\n"
                     f"        {p}_trace_spk_{n}[t][i] = 0;\n    }}\n"
                     f"    for (int q = 0; q < count_{n}; q++) "
                     f"{p}_trace_spk_{n}[t][list_{n}[q]] = 1;\n"
                     f"#else\n    count_{n} = {call}, 0);\n#endif\n"
                     f"    SNN_COUNT(snn_spikes, (uint64_t)count_{n});\n")
        if node in self.keep:
            self._history(node)

    def _trace_arrays(self, n: str, size: int, ctype: str = "int64_t",
                      spike_type: str = "uint8_t") -> str:
        c, p = self.g.cycles, self.prefix
        return (f"#ifdef SNN_TRACE\n{ctype} {p}_trace_mem_{n}[{c}][{size}];\n"
                f"{spike_type} {p}_trace_spk_{n}[{c}][{size}];\n#endif\n")

    def _neuron_call(self, node: str, op) -> str:
        """The kind's integer C step; its extra state arrays are int32."""
        n, step = _c_name(node), self._c_step(kind_of(op).c_int)
        for var in step.state:
            self.unit.state.append(f"static int32_t {var}_{n}[{op.size}];\n")
            self.unit.reset.append(f"    memset({var}_{n}, 0, sizeof {var}_{n});\n")
        fields = {k: v for k, v in ops.scalar_fields(op).items() if not isinstance(v, str)}
        return step.call.format(n=n, reset=RESETS[op.reset], **fields)

    def _c_step(self, step):
        """A kind's C step, its definition written into the unit once."""
        if step.definition and step.definition not in self.unit.functions:
            self.unit.functions.append(step.definition)
        return step

    def _history(self, node: str) -> None:
        """A delayed layer's spike lists of its last `keep` cycles, each row padded as the
        list is (a 1-entry row read by a loop over the spikes trips gcc's -Warray-bounds)."""
        n, keep, size = _c_name(node), self.keep[node], self.g.op(node).size
        index = _index_type(size)
        self.unit.state += [f"static {index} hist_{n}[{keep}][{mcu_layout.padded(size)}];\n",
                            f"static int hist_count_{n}[{keep}];\n",
                            f"static int head_{n}, filled_{n}; /* cycles kept: at most {keep} */\n"]
        self.unit.reset.append(f"    head_{n} = 0;\n    filled_{n} = 0;\n")
        self.unit.end_cycle.append(
            f"    memcpy(hist_{n}[head_{n}], list_{n}, sizeof hist_{n}[0]);\n"
            f"    hist_count_{n}[head_{n}] = count_{n};\n"
            f"    head_{n} = (head_{n} + 1) % {keep};\n"
            f"    if (filled_{n} < {keep}) filled_{n}++;\n")

    def integrator(self, node: str, op, group: list) -> None:
        """LI / IntLI: the value array is the membrane (carried, zeroed by _reset), v = beta v
        + I in float32 or fixedpoint.li_step in integers."""
        integer = op.traits.integer
        if integer and op.v_bits > 32:
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter keeps states in 32 bits; "
                                  "this integrator needs wider ones")
        self.declare(node, "int32_t" if integer else "float")
        value = self.value(node)
        self.unit.reset.append(f"    memset({value}, 0, sizeof {value});\n")
        call = f"snn_li_step32({value}[i], {self._input_terms(node, '(int64_t)')}, {op.decay}, " \
            f"{op.v_bits})" if integer else f"snn_li_float({value}[i], " \
            f"{self._input_terms(node)}, {_float_literal(op.beta, True)})"
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n        {value}[i] = {call};\n")

    # ---- float ops (float32, fixed order, no FMA: numpy-f32-seq) ----
    def dense(self, node: str, op: ops.Dense, group: list) -> None:
        source = self.g.input_edges(node)[0]
        n, src = _c_name(node), self.value(source.source)
        self.declare(node, "float")
        self.unit.data.append(_array("float", f"b_{n}", op.bias))
        if source.delay and (self.dense_spikes or
                             self.g.op(source.source).traits.emits != "spikes"):
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter reads delayed inputs "
                                  "only as spike lists (event-driven, not --dense)")
        if self.g.op(source.source).traits.emits != "spikes" or self.dense_spikes:
            self.unit.data.append(_array("float", f"w_{n}", op.weight))
            group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                         f"        {self.value(node)}[i] = snn_dense_float32({src}, w_{n}[i], "
                         f"b_{n}[i], {op.input_size});\n")
            return
        self.unit.data.append(_array("float", f"wt_{n}", op.weight.T))
        spikes, count = self.spikes_of(source.source, source.delay)
        group.append(
            f"    {{\n        const int n_spikes = {count};\n"
            f"        memcpy({self.value(node)}, b_{n}, sizeof b_{n});\n"
            f"        for (int q = 0; q < n_spikes; q++)\n"
            f"            {self._float_row(source.source, spikes)}({self.value(node)}, "
            f"wt_{n}[{spikes}[q]], {self._float_count(source.source)}{op.size});\n"
            f"        SNN_COUNT(snn_synops, (uint64_t)n_spikes * {op.size});\n    }}\n")

    def float_conv2d(self, node: str, op: ops.Conv2d, group: list) -> None:
        """fixedpoint.conv2d_float32: the bias, then every nonzero input (a spike: 1.0f)
        scattering value x kernel over the taps it reaches, in input order."""
        edge = self.g.input_edges(node)[0]
        if edge.delay:
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter takes a Conv2d without "
                                  "a delayed input")
        n, value = _c_name(node), self.value(node)
        self.declare(node, "float")
        self.unit.data += [_array("float", f"b_{n}", op.bias),
                           _array("float", f"kernel_{n}", op.weight.reshape(-1)),
                           _conv_shape(n, op)]
        rows, cols = op.in_shape[1:]
        source, per_out = edge.source, op.weight.shape[0] // op.groups
        scatter = (f"snn_conv_scatter_float({value}, kernel_{n}, &shape_{n}, j / {rows * cols}, "
                   f"(j / {cols}) % {rows}, j % {cols}, ")
        if self.g.op(source).traits.emits == "spikes":  # its spike list
            s = _c_name(source)
            events = (f"    for (int q = 0; q < count_{s}; q++) {{\n"
                      f"        const int j = list_{s}[q];\n"
                      f"        const int taps = {scatter}"
                      f"{'mult_' + s + '[q]' if self._counted(source) else '1.0f'});\n"
                      f"        SNN_COUNT(snn_synops, (uint64_t)taps * {per_out});\n"
                      f"        (void)taps;\n    }}\n")
        else:
            events = (f"    for (int j = 0; j < {op.input_size}; j++)\n"
                      f"        if ({self.value(source)}[j] != 0.0f) "
                      f"(void){scatter}{self.value(source)}[j]);\n")
        group.append(f"    for (int i = 0; i < {op.size}; i++) {value}[i] = "
                     f"b_{n}[i / {op.positions}];\n" + events)

    def float_pool2d(self, node: str, op: ops.SumPool2d, group: list) -> None:
        """fixedpoint.pool2d_float32: per output, the nonzero inputs of its window added in
        (row, column) order from 0.0f; average: divided by the window's size."""
        src, value = self.value(self.g.source(node)), self.value(node)
        self.declare(node, "float")
        (rows, cols), (c, out_rows, out_cols) = op.in_shape[1:], op.out_shape
        (kr, kc), (sr, sc), (pr, pc) = op.kernel_size, op.stride, op.padding
        mean = f" / {float(kr * kc)!r}f" if op.average else ""
        group.append(
            f"    for (int c = 0; c < {c}; c++)\n"
            f"        for (int i = 0; i < {out_rows}; i++)\n"
            f"            for (int j = 0; j < {out_cols}; j++) {{\n"
            f"                float acc = 0.0f;\n"
            f"                for (int u = 0; u < {kr}; u++)\n"
            f"                    for (int v = 0; v < {kc}; v++) {{\n"
            f"                        const int y = {sr} * i + u - {pr}, x = {sc} * j + v - {pc};\n"
            f"                        if (y < 0 || y >= {rows} || x < 0 || x >= {cols}) "
            f"continue;\n"
            f"                        const float in = {src}[(c * {rows} + y) * {cols} + x];\n"
            f"                        if (in != 0.0f) acc = acc + in;\n"
            f"                    }}\n"
            f"                {value}[(c * {out_rows} + i) * {out_cols} + j] = acc{mean};\n"
            f"            }}\n")

    def flatten(self, node: str, op: ops.Flatten, group: list) -> None:
        """Nothing to compute: its value array is its input's."""
        source = self.g.source(node)
        self.alias[node] = self.alias.get(source, source)
        self.types[node] = self.types[source]

    def _float_row(self, source: str, spikes: str) -> str:
        """The runtime's row add for a spike-list entry: one-bit, or times its count."""
        return "snn_add_float_count_row" if self._counted(source) else "snn_add_float_row"

    def _float_count(self, source: str) -> str:
        return f"mult_{_c_name(source)}[q], " if self._counted(source) else ""

    def relu(self, node: str, op: ops.ReLU, group: list) -> None:
        src = self.value(self.g.source(node))
        self.declare(node, "float")
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                     f"        {self.value(node)}[i] = {src}[i] > 0.0f ? {src}[i] : 0.0f;\n")

    def float_neurons(self, node: str, op, group: list) -> None:
        n, size = _c_name(node), op.size
        index = _index_type(size)
        extra = self._c_step(kind_of(op).c_float).state  # the kind's further float arrays
        spike_type = "int32_t" if self._counted(node) else "uint8_t"
        self.unit.state += [f"static float mem_{n}[{size}];\n",
                            f"static {spike_type} spk_{n}[{size}];\n",
                            f"static {index} list_{n}[{mcu_layout.padded(size)}];\n",
                            f"static int count_{n};\n",
                            *[f"static float {var}_{n}[{size}];\n" for var in extra],
                            self._trace_arrays(n, size, "float", spike_type)]
        self.unit.reset += [f"    memset(mem_{n}, 0, sizeof mem_{n});\n",
                            f"    memset(spk_{n}, 0, sizeof spk_{n});\n", f"    count_{n} = 0;\n",
                            f"    memset({self.value(node)}, 0, sizeof {self.value(node)});\n",
                            *[f"    memset({var}_{n}, 0, sizeof {var}_{n});\n" for var in extra]]
        inputs = self._input_terms(node)
        if self._counted(node):
            return self._float_counted_neurons(node, op, inputs, group)
        group.append(f"    count_{n} = 0;\n    for (int i = 0; i < {size}; i++) {{\n"
                     f"        const float current = {inputs};\n"
                     f"        const int s = {self._float_neuron_call(n, op)};\n"
                     f"        spk_{n}[i] = (uint8_t)s;\n"
                     f"        {self.value(node)}[i] = (float)s;\n"
                     f"        list_{n}[count_{n}] = ({index})i;\n        count_{n} += s;\n"
                     f"#ifdef SNN_TRACE\n        {self.prefix}_trace_mem_{n}[t][i] = mem_{n}[i];\n"
                     f"        {self.prefix}_trace_spk_{n}[t][i] = (uint8_t)s;\n#endif\n    }}\n"
                     f"    SNN_COUNT(snn_spikes, (uint64_t)count_{n});\n")
        self.declare(node, "float")
        if node in self.keep:
            self._history(node)

    def _float_counted_neurons(self, node: str, op, inputs: str, group: list) -> None:
        """A float kind whose step returns a spike count: spk_ and the value array hold the
        counts, the list the neurons that fired and mult_ their counts (as floats)."""
        n, index = _c_name(node), _index_type(op.size)
        if node in self.keep:
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter delays one-bit spikes "
                                  "only, not spike counts")
        self.unit.state.append(f"static float mult_{n}[{mcu_layout.padded(op.size)}];\n")
        group.append(f"    count_{n} = 0;\n    for (int i = 0; i < {op.size}; i++) {{\n"
                     f"        const float current = {inputs};\n"
                     f"        const float s = {self._float_neuron_call(n, op)};\n"
                     f"        spk_{n}[i] = (int32_t)s;\n"
                     f"        {self.value(node)}[i] = s;\n"
                     f"        list_{n}[count_{n}] = ({index})i;\n"
                     f"        mult_{n}[count_{n}] = s;\n        count_{n} += s != 0.0f;\n"
                     f"        SNN_COUNT(snn_spikes, (uint64_t)s);\n"
                     f"#ifdef SNN_TRACE\n        {self.prefix}_trace_mem_{n}[t][i] = mem_{n}[i];\n"
                     f"        {self.prefix}_trace_spk_{n}[t][i] = (int32_t)s;\n#endif\n    }}\n")
        self.declare(node, "float")

    def _float_neuron_call(self, n: str, op) -> str:
        """The kind's float C step: its numeric fields as exact float32 literals (a whole
        number such as beta = 1 is a float field too); a field with one value per neuron
        (a learned beta) as a constant array read at neuron i."""
        fields = {k: _float_literal(float("-inf") if v is None else float(v), True)  # no bound
                  for k, v in ops.scalar_fields(op).items()
                  if k != "size" and not isinstance(v, str)}
        for name in per_neuron(op):
            self.unit.data.append(_array("float", f"{name}_{n}", getattr(op, name)))
            fields[name] = f"{name}_{n}[i]"
        timing = 0 if op.reset_timing == "delayed" else 1
        return kind_of(op).c_float.call.format(n=n, reset=FLOAT_RESETS[op.reset],
                                               reset_timing=timing,
                                               inclusive=int(op.compare == ">="), **fields)

    def float_readout(self, node: str, op: ops.RateReadout, group: list) -> None:
        source = self.g.source(node)
        src, n = _c_name(self.alias.get(source, source)), _c_name(node)
        self.declare(node, "float")
        self.unit.state.append(f"static float sum_{n}[{op.size}];\n")
        self.unit.restart.append(f"    memset(sum_{n}, 0, sizeof sum_{n});\n")
        self.unit.end_cycle.append(f"    for (int i = 0; i < {op.size}; i++) sum_{n}[i] = "
                                   f"sum_{n}[i] + (float)spk_{src}[i];\n")
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                     f"        {self.value(node)}[i] = sum_{n}[i] / {float(self.g.cycles)!r}f;\n")

    # ---- step group ----
    def readout(self, node: str, op: ops.IntRateReadout, group: list) -> None:
        src = _c_name(self.g.source(node))
        self.declare(node, "int64_t")
        self.unit.restart.append(f"    memset({self.value(node)}, 0, sizeof {self.value(node)});\n")
        add = f"mult_{src}[q]" if self._counted(self.g.source(node)) else "1"
        self.unit.end_cycle.append(f"    for (int q = 0; q < count_{src}; q++) "
                                   f"{self.value(node)}[list_{src}[q]] += {add};\n")

    def dequantize(self, node: str, op: ops.Dequantize, group: list) -> None:
        n = _c_name(node)
        self.unit.data.append(_array("double", f"scale_{n}", op.scale))
        self.declare(node, "double")
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                     f"        {self.value(node)}[i] = (double){self.value(self.g.source(node))}"
                     f"[i] * scale_{n}[i];\n")

    # ---- int8 ANN ops (held: once per control step; runtime: CMSIS-NN-style kernels) ----
    def int8_quantize(self, node: str, op: ops.Int8Quantize, group: list) -> None:
        n, src = _c_name(node), self.value(self.g.source(node))
        self.unit.data += [_array("float", f"scale_{n}", op.scale),
                           _array("int32_t", f"zp_{n}", op.zero_point)]
        self.declare(node, "int8_t")
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                     f"        {self.value(node)}[i] = snn_quantize_int8({src}[i], scale_{n}[i], "
                     f"zp_{n}[i]);\n")

    def int8_dense(self, node: str, op: ops.Int8Dense, group: list) -> None:
        source = self.g.source(node)
        if self.types.get(source) != "int8_t":
            raise SnnCompileError(f"{self.g.line(node)}: the C emitter takes Int8Dense fed by "
                                  "int8 values (Int8Quantize or Int8Dense)")
        n = _c_name(node)
        self.unit.data += [_array("int8_t", f"w_{n}", op.weight, 16),
                           _array("int32_t", f"b_{n}", fx.folded_bias(op.weight, op.bias,
                                                                       op.input_zero_point)),
                           _array("int32_t", f"mult_{n}", op.multiplier),
                           _array("int32_t", f"shift_{n}", op.shift)]
        self.declare(node, "int8_t")
        group.append(f"    snn_int8_dense({self.value(source)}, &w_{n}[0][0], b_{n}, mult_{n}, "
                     f"shift_{n}, {op.input_size}, {op.size}, {op.output_zero_point}, "
                     f"{op.activation_min}, {op.activation_max}, {self.value(node)});\n")

    def int8_dequantize(self, node: str, op: ops.Int8Dequantize, group: list) -> None:
        n, src = _c_name(node), self.value(self.g.source(node))
        self.unit.data += [_array("double", f"scale_{n}", op.scale),
                           _array("int32_t", f"zp_{n}", op.zero_point)]
        self.declare(node, "double")
        group.append(f"    for (int i = 0; i < {op.size}; i++)\n"
                     f"        {self.value(node)}[i] = snn_dequantize_int8({src}[i], zp_{n}[i], "
                     f"scale_{n}[i]);\n")

    def output(self, node: str, op: ops.Output, group: list) -> None:
        """action <- the output's source; a neuron layer's value is its spikes (a network
        with no readout outputs the spikes of its last cycle, as the executor does)."""
        source = self.g.source(node)
        if self.g.op(source).traits.neurons:  # its spike list (every kind and kernel keeps one)
            n = _c_name(source)
            spike = f"(double)mult_{n}[q]" if self._counted(source) else "1.0"
            group.append(f"    for (int i = 0; i < {op.size}; i++) action[i] = 0.0;\n"
                         f"    for (int q = 0; q < count_{n}; q++) action[list_{n}[q]] = "
                         f"{spike};\n")
            return
        group.append(f"    for (int i = 0; i < {op.size}; i++) action[i] = "
                     f"{self.value(source)}[i];\n")


def _conv_shape(n: str, op: ops.IntConv2d) -> str:
    """The snn_conv_shape of a convolution (runtime header), a constant."""
    per_in, per_out = op.in_shape[0] // op.groups, op.weight.shape[0] // op.groups
    kr, kc = op.weight.shape[2:]
    values = (per_in, per_out, kr, kc, *op.stride, *op.padding, *op.dilation, *op.out_shape[1:])
    return f"static const snn_conv_shape shape_{n} = {{{', '.join(map(str, values))}}};\n"


def _single_precision_injection(op: ops.Quantize) -> bool:
    """Scales that are powers of two in float's normal range, 32 bits at most, no encoding."""
    mantissa, exponent = np.frexp(np.asarray(op.scale, np.float64))
    return (not op.exp_bits and not op.step_bits and op.bits <= 32
            and bool(np.all(mantissa == 0.5))
            and bool(np.all((exponent - 1 >= -126) & (exponent - 1 <= 127))))


FLOAT_RESETS = {"subtract": 0, "zero": 1, "none": 2}
EMITTERS = {ops.Dense: _Emitter.dense, ops.ReLU: _Emitter.relu,
            ops.RateReadout: _Emitter.float_readout,
            ops.HostDense: _Emitter.host_dense, ops.Quantize: _Emitter.quantize,
            ops.IntDense: _Emitter.int_dense, ops.IntRateReadout: _Emitter.readout,
            ops.IntConv2d: _Emitter.int_conv2d, ops.IntSumPool2d: _Emitter.int_sum_pool2d,
            ops.Conv2d: _Emitter.float_conv2d, ops.SumPool2d: _Emitter.float_pool2d,
            ops.Flatten: _Emitter.flatten,
            ops.LI: _Emitter.integrator, ops.IntLI: _Emitter.integrator,
            **{kind.float_op: _Emitter.float_neurons for kind in KINDS.values()},
            **{kind.int_op: _Emitter.neurons for kind in KINDS.values()},
            ops.Dequantize: _Emitter.dequantize, ops.Int8Quantize: _Emitter.int8_quantize,
            ops.Int8Dense: _Emitter.int8_dense, ops.Int8Dequantize: _Emitter.int8_dequantize,
            ops.Output: _Emitter.output}


def _check_supported(graph: Graph) -> None:
    for name in graph.nodes():
        op = graph.op(name)
        if op.traits.role != "input" and type(op) not in EMITTERS:
            known = ", ".join(cls.__name__ for cls in EMITTERS)
            raise SnnCompileError(f"{graph.line(name)}: the C emitter has no {type(op).__name__}"
                                  f" (it emits {known}); compile for an integer target")


def _emit_groups(em: _Emitter) -> None:
    """The plan the executor runs (snncompile.ir.executor), walked once: each group's nodes
    become that group's code; the cycle group's code runs C times in the emitted loop."""
    for group_name, names in em.plan.groups():
        group = getattr(em.unit, group_name)
        for name in names:
            EMITTERS[type(em.g.op(name))](em, name, em.g.op(name), group)


def emit_c(graph: Graph, obs: np.ndarray, expected: np.ndarray, prefix: str = "snn_policy",
           dense_spikes: bool = False) -> dict[str, str]:
    """{file name: text} for the header and the source, with a self-test of `obs` (float32)
    against `expected` (the reference's actions, float64): one control step each on fresh
    state, or, for a graph whose inputs are a stream (attrs "stream"), one stream of them, the
    state carried. dense_spikes: float spike-fed layers as dense loops over every input, every
    cycle (the naive port, for comparison)."""
    _check_supported(graph)
    em = _Emitter(graph, prefix, dense_spikes)
    em.unit.state.append(f"static const float *{em.value(graph.input_node())};\n")
    em.types[graph.input_node()] = "float"
    _emit_groups(em)
    n_obs, n_act = graph.op(graph.input_node()).size, graph.op(graph.output_node()).size
    stream = bool(graph.attrs.get("stream"))
    header = _header(prefix, n_obs, n_act, graph.cycles, _io_comment(graph), stream)
    source = _source(em, prefix, np.asarray(obs, np.float32), np.asarray(expected, np.float64),
                     stream)
    return {f"{prefix}.h": header, f"{prefix}.c": source}


def _io_comment(graph: Graph) -> str:
    """What goes in and comes out, with units where the graph records them (policies trained
    by snncompile carry the task's layout; other graphs say that none is recorded)."""
    a = graph.attrs
    n_obs, n_act = graph.op(graph.input_node()).size, graph.op(graph.output_node()).size
    period = a.get("control_period_s")
    lines = ["One {prefix}_step is one control step"
             + (f" (every {period * 1e3:g} ms)" if period else "")
             + f": the observation held for {graph.cycles} cycle(s).",
             f"Inputs: obs[{n_obs}], float32:"]
    lines += [f"  {item}" for item in a.get("obs_layout", ["(no layout recorded in the graph)"])]
    lines.append(f"Outputs: action[{n_act}], double"
                 + (", each the mean over the cycles (rate-decoded)" if graph.cycles > 1 else "")
                 + ":")
    lines += [f"  {item}" for item in a.get("action_layout", [
        a.get("action_map", "(no mapping recorded in the graph)")])]
    return "".join(f" * {line}\n" for line in lines)


def _header(prefix: str, n_obs: int, n_act: int, cycles: int, io: str, stream: bool) -> str:
    guard = prefix.upper() + "_H"
    return (f"/* Generated by snncompile emit-c: do not edit.\n *\n"
            f"{io.replace('{prefix}', prefix)} */\n"
            f"#ifndef {guard}\n#define {guard}\n\n"
            f"#include <stdint.h>\n\n#define SNN_N_OBS {n_obs}\n#define SNN_N_ACT {n_act}\n"
            f"#define SNN_CYCLES {cycles}\n"
            f"#define SNN_SELFTEST_STREAM {int(stream)} /* 1: the self-test is one stream */\n\n"
            f"void {prefix}_reset(void);            /* every state to zero: a stream starts */\n"
            f"/* one control step on the state the last call left (a stream's next input) */\n"
            f"void {prefix}_advance(const float obs[SNN_N_OBS], double action[SNN_N_ACT]);\n"
            f"/* one control step on fresh state: reset, then advance */\n"
            f"void {prefix}_step(const float obs[SNN_N_OBS], double action[SNN_N_ACT]);\n"
            f"/* reset, then `steps` advances: obs[steps][N_OBS] -> action[steps][N_ACT] */\n"
            f"void {prefix}_stream(int steps, const float *obs, double *action);\n"
            f"void {prefix}_step_batch(int n, const float *obs, double *action);\n"
            + (_row_state_api(prefix) if stream else "") +
            f"int {prefix}_selftest(void);           /* mismatching actions: 0 is a pass */\n"
            f"int {prefix}_selftest_count(void);\n"
            f"const float *{prefix}_selftest_input(int k);\n"
            f"#ifdef SNN_COUNTERS\nvoid {prefix}_counters(uint64_t out[2]); /* spikes, synops */\n"
            f"#endif\n\n#endif\n")


def _source(em: _Emitter, prefix: str, obs: np.ndarray, expected: np.ndarray,
            stream: bool) -> str:
    u, obs_name = em.unit, em.value(em.g.input_node())
    parts = [f"/* Generated by snncompile emit-c: do not edit. */\n#include \"{prefix}.h\"\n"
             f"#include \"{RUNTIME_HEADER}\"\n#include <string.h>\n\n",
             "#ifdef SNN_COUNTERS\nstatic uint64_t snn_spikes, snn_synops;\n"
             "#define SNN_COUNT(counter, n) ((counter) += (n))\n#else\n"
             "#define SNN_COUNT(counter, n) ((void)0)\n#endif\n\n",
             *u.functions, *u.data, "\n", *u.state, "\n",
             f"void {prefix}_reset(void) {{\n", *u.reset, "}\n\n",
             f"void {prefix}_advance(const float obs[SNN_N_OBS], double action[SNN_N_ACT]) "
             "{\n", f"    {obs_name} = obs;\n", *u.held, *u.restart,
             "    for (int t = 0; t < SNN_CYCLES; t++) {\n",
             *[_indent(block) for block in u.cycle + u.end_cycle],
             "    }\n", *u.step, "}\n\n",
             f"void {prefix}_step(const float obs[SNN_N_OBS], double action[SNN_N_ACT]) {{\n",
             f"    {prefix}_reset();\n    {prefix}_advance(obs, action);\n}}\n\n",
             f"void {prefix}_stream(int steps, const float *obs, double *action) {{\n"
             f"    {prefix}_reset();\n    for (int k = 0; k < steps; k++)\n"
             f"        {prefix}_advance(obs + k * SNN_N_OBS, action + k * SNN_N_ACT);\n}}\n\n",
             f"void {prefix}_step_batch(int n, const float *obs, double *action) {{\n"
             f"    for (int k = 0; k < n; k++)\n"
             f"        {prefix}_step(obs + k * SNN_N_OBS, action + k * SNN_N_ACT);\n}}\n\n",
             _selftest(prefix, obs, expected, stream)]
    if stream:
        parts.append(_row_state(prefix, state_variables(u.state)))
    parts.append(f"#ifdef SNN_COUNTERS\nvoid {prefix}_counters(uint64_t out[2]) {{\n"
                 "    out[0] = snn_spikes;\n    out[1] = snn_synops;\n}\n#endif\n")
    return "".join(parts)


def _row_state_api(prefix: str) -> str:
    return (f"/* many streams at once (one episode per row): every state copied out and back */\n"
            f"int {prefix}_state_bytes(void);\n"
            f"void {prefix}_save(unsigned char *state);\n"
            f"void {prefix}_load(const unsigned char *state);\n"
            f"/* per row k: load states[k], advance on obs[k], save: rows' states in turn */\n"
            f"void {prefix}_advance_rows(int n, unsigned char *states, const float *obs, "
            "double *action);\n")


_DECLARATION = re.compile(r"^static (?!const )[A-Za-z_][\w ]*? (\**\w+(?:\[\w+\])*"
                          r"(?:, \**\w+(?:\[\w+\])*)*);")


def state_variables(state_lines: list) -> list:
    """Names of the mutable statics the unit declares outside #ifdef blocks (the traces and
    counters, host-only, stay out): a superset of the state (scratch lists copy harmlessly)."""
    names, depth = [], 0
    for line in "".join(state_lines).splitlines():
        depth += line.startswith("#if") - line.startswith("#endif")
        if depth or not line.startswith("static ") or line.startswith("static const "):
            continue
        match = _DECLARATION.match(line)
        if not match:  # a state the row copies would miss: never emit that silently
            raise SnnCompileError(f"emit-c: cannot copy the state declared as {line.strip()!r}")
        names += [re.sub(r"[\[*].*|\*", "", d).strip("* ") for d in match.group(1).split(", ")]
    return names


def _row_state(prefix: str, names: list) -> str:
    size = " + ".join(f"(int)sizeof {n}" for n in names) or "0"
    copy_out = "".join(f"    memcpy(state, &{n}, sizeof {n}); state += sizeof {n};\n"
                       for n in names)
    copy_in = "".join(f"    memcpy(&{n}, state, sizeof {n}); state += sizeof {n};\n"
                      for n in names)
    return (f"int {prefix}_state_bytes(void) {{\n    return {size};\n}}\n\n"
            f"void {prefix}_save(unsigned char *state) {{\n{copy_out}}}\n\n"
            f"void {prefix}_load(const unsigned char *state) {{\n{copy_in}}}\n\n"
            f"void {prefix}_advance_rows(int n, unsigned char *states, const float *obs, "
            "double *action) {\n"
            f"    int bytes = {prefix}_state_bytes();\n"
            "    for (int k = 0; k < n; k++) {\n"
            f"        {prefix}_load(states + (long)k * bytes);\n"
            f"        {prefix}_advance(obs + k * SNN_N_OBS, action + k * SNN_N_ACT);\n"
            f"        {prefix}_save(states + (long)k * bytes);\n    }}\n}}\n\n")


def _indent(block: str) -> str:
    lines = block.rstrip("\n").split("\n")
    return "".join("    " + line + "\n" if line else "\n" for line in lines)


def _selftest(prefix: str, obs: np.ndarray, expected: np.ndarray, stream: bool) -> str:
    n = obs.shape[0]
    if n == 0:
        return (f"int {prefix}_selftest(void) {{\n    return 0; /* no embedded cases */\n}}\n\n"
                f"int {prefix}_selftest_count(void) {{\n    return 0;\n}}\n\n"
                f"const float *{prefix}_selftest_input(int k) {{\n    (void)k;\n"
                "    return 0;\n}\n\n")
    accessors = (f"int {prefix}_selftest_count(void) {{\n    return {n};\n}}\n\n"
                 f"const float *{prefix}_selftest_input(int k) {{\n"
                 "    return selftest_obs[k];\n}\n\n")
    return (_array("float", "selftest_obs", obs) + _array("double", "selftest_actions", expected)
            + f"\nint {prefix}_selftest(void) {{\n    int mismatches = 0;\n"
            + (f"    {prefix}_reset();\n" if stream else "")
            + f"    for (int k = 0; k < {n}; k++) {{\n        double action[SNN_N_ACT];\n"
            f"        {prefix}_{'advance' if stream else 'step'}(selftest_obs[k], action);\n"
            "        for (int i = 0; i < SNN_N_ACT; i++)\n"
            "            mismatches += memcmp(&action[i], &selftest_actions[k][i], "
            "sizeof(double)) != 0;\n    }\n    return mismatches;\n}\n\n" + accessors)
