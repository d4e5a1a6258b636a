"""Loihi-style multi-core simulation of a placed integer graph, counting every event.

Per control step: the host (or Loihi 2's embedded x86) computes the layer-1 current and writes
it to the first layer's cores as a bias (host messages); then C timesteps: each core updates its
compartments (snncompile.ir.fixedpoint semantics), each spike becomes one message per
destination core (routed over the mesh by backends.loihi.chip), each delivered spike adds its
weight row to the destination core's synaptic input (synaptic ops = delivered spikes x the
core's neurons), and a barrier ends the timestep. The host then reads the last layer's spike
counters (host messages) and computes the head.

A convolution (or synapses after a pool, which folds into them) fans out per neuron
(backends/loihi/reach.py): a spike is one message to each core its taps reach and one synaptic
op per tap met there, booked when sent in both timings. A convolution of input events takes
them as spikes: from the host to the cores they reach, or (event_inputs="chip") from spike
generators on cores of their own; a held input's events are sent again every timestep.

Timing modes:
- "aligned": within a timestep the layers run in the reference's order, so a spike reaches the
  next layer in the same timestep and actions are bit-identical to numpy-int;
- "hardware": a message takes one timestep, as on Loihi: every spike edge gets (at least) a
  one-timestep delay. window="extend" runs C + depth - 1 timesteps and the readout counts the
  last C (same cycle count, extra latency); window="truncate" runs C timesteps and the deeper
  layers see fewer cycles of input.
The arithmetic of a core is vectorized over the batch and the core's neurons (delivered spikes
times weight rows, as an integer matrix product of the spike vector): bit-exact, while every
event is counted from the delivered spikes.
"""

from __future__ import annotations

import os

import numpy as np

from snncompile.backends.loihi import reach, sim_native
from snncompile.backends.loihi.chip import Chip, event_source, readout_heads
from snncompile.backends.loihi.detailed import DetailedTiming
from snncompile.backends.result import Activity, Result, check_inputs, check_record
from snncompile.errors import SnnCompileError
from snncompile.integer import energy
from snncompile.integer.energy import CHIP_COUNTERS, COUNTERS
from snncompile.integer.targets import in_words, mesh_chips
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops, spatial
from snncompile.ir.executor import DelayLines, Executor, Run
from snncompile.ir.graph import Graph
from snncompile.ir.neurons import KINDS, kind_of

TIMINGS = ("aligned", "hardware")
WINDOWS = ("extend", "truncate")
READOUTS = ("host", "chip")


def _with_hardware_delays(graph: Graph) -> Graph:
    """Every edge from a neuron layer into on-chip synapses waits at least one timestep."""
    timed = Graph(graph.attrs)
    for name in graph.nodes():
        timed.add(name, graph.op(name))
    for e in graph.edges():
        timed.connect(e.source, e.target, max(e.delay, 1) if _on_chip_spike_edge(graph, e)
                      else e.delay)
    return timed


def _on_chip_spike_edge(graph: Graph, edge) -> bool:
    """Spikes of a neuron layer travelling to synapses (or a pool before them) that feed a
    neuron layer."""
    return graph.op(edge.source).traits.neurons and _feeds_neurons(graph, edge.target)


def _feeds_neurons(graph: Graph, name: str) -> bool:
    """Whether `name` feeds a neuron layer: directly, or, as a pool, through the synapses it
    folds into."""
    if isinstance(graph.op(name), ops.IntSumPool2d):
        return any(_feeds_neurons(graph, c) for c in graph.consumers(name))
    return any(graph.op(c).traits.neurons for c in graph.consumers(name))


def host_read_layers(graph: Graph) -> list[str]:
    """The neuron layers whose spikes the host reads at every timestep (a graph without rate
    readouts): those feeding the output or a host op (e.g. the synapses of a leaky
    integrator)."""
    return [n for n in graph.neuron_nodes()
            if any(not _feeds_neurons(graph, c) for c in graph.consumers(n))]


def _depth(graph: Graph) -> int:
    """Neuron layers on the longest feed-forward path (delay-0 edges)."""
    depth = {}
    for name in graph.nodes():
        here = int(graph.op(name).traits.neurons)
        depth[name] = here + max((depth[e.source] for e in graph.input_edges(name)
                                  if not e.delay and e.source in depth), default=0)
    return max(depth.values(), default=0)


def _host_dense(op, xs, state):
    return fx.dense_float32(xs[0], op.weight, op.bias)


def _quantize(op, xs, state):
    return fx.inject(xs[0], op.scale, op.bits, op.mant_bits, op.exp_bits, op.step_bits)[0]


def _head(op, xs, state):
    return fx.int_dense(xs[0], state["weight_t"], op.bias, op.shift, op.current_bits)[0]


def _integrator(op: ops.IntLI, xs, state):
    """A leaky integrator on the host, fed by the spikes the chip sends it every timestep."""
    state["v"] = fx.li_step(state["v"], fx.sum_inputs(xs), op.decay, op.v_bits)[0]
    return state["v"]


HOST_OPS = {ops.Input: lambda op, xs, state: xs[0], ops.HostDense: _host_dense,
            ops.Quantize: _quantize, ops.IntDense: _head,
            ops.IntRateReadout: lambda op, xs, state: state["sum"], ops.IntLI: _integrator,
            ops.Dequantize: lambda op, xs, state: fx.dequantize(xs[0], op.scale),
            # window sums of input events, held: what the convolution after them sees
            ops.IntSumPool2d: lambda op, xs, state: spatial.pool2d(xs[0], op),
            ops.Output: lambda op, xs, state: xs[0]}


class Simulator(Executor):
    """One placed integer graph on a chip; run() flies a batch of observations through it.
    The Python model is the shared executor (snncompile.ir.executor) with the chip's hooks:
    host ops or on-chip cores per node, a timestep's counters and trace at its end, readouts
    counting from `readout_from`."""

    def __init__(self, graph: Graph, profile, timing: str = "aligned", window: str = "extend",
                 readout: str = "host", detailed_timing: bool = False,
                 event_inputs: str = "host"):
        """`readout`: "host" reads the last layer's spike counters and computes the head
        there; "chip" keeps the head's outputs on chip as compartments (counted: the messages
        to them, their synaptic ops and updates) and the host reads those. The actions are the
        same bits either way: both sum the head's weights over the spikes, wrapped alike.
        `detailed_timing`: also time every timestep message by message (SANA-FE's detailed
        model, backends/loihi/detailed.py; the energy table "sanafe-detailed"), in the Python
        model. `event_inputs`: a convolution's input events come from the "host" straight to
        the cores they reach, or from spike generators on cores of their own ("chip", as
        SANA-FE's Loihi preset has them)."""
        if timing not in TIMINGS or window not in WINDOWS or readout not in READOUTS:
            raise SnnCompileError(f"timing must be one of {TIMINGS}, window one of {WINDOWS} "
                                  f"and readout one of {READOUTS}, got {timing!r}, {window!r}, "
                                  f"{readout!r}")
        if isinstance(profile, str):
            from snncompile.integer.targets import get_profile

            profile = get_profile(profile)
        _require_chip_graph(graph, profile)
        own = graph.attrs.get("target")
        if own is not None and own != profile.name:
            raise SnnCompileError(f"graph compiled for {own}, simulated as {profile.name}: "
                                  f"compile it for {profile.name}")
        if event_inputs not in ("host", "chip"):
            raise SnnCompileError(f"event_inputs must be host or chip, got {event_inputs!r}")
        if readout == "chip" and not readout_heads(graph):
            raise SnnCompileError("readout chip keeps a readout head's outputs on chip; this "
                                  "graph has none (its output reads a layer's spikes)")
        self.chip = Chip(graph, profile, outputs_on_chip=readout == "chip",
                         inputs_on_chip=event_inputs == "chip")
        self.events_from = event_inputs
        self.readout = readout
        self.cycles = graph.cycles
        self.graph = _with_hardware_delays(graph) if timing == "hardware" else graph
        extra = _depth(graph) - 1 if timing == "hardware" and window == "extend" else 0
        self.timesteps = self.cycles + extra
        self.readout_from = extra  # the readout counts timesteps readout_from .. timesteps - 1
        super().__init__(self.graph)  # the plan and input edges of the graph as simulated
        # the cycle group's synapses into compartments and the compartments; an output reading
        # a layer's spikes every timestep (a network without a rate readout), or synapses into
        # a leaky integrator (IntLI: no compartment of the chip's kinds), are the host's
        self.on_chip = {n for n in self.plan.cycle if type(self.graph.op(n)) in CHIP_OPS and
                        (self.graph.op(n).traits.neurons or _feeds_neurons(self.graph, n))}
        # a convolution of input events (through any pools): they enter the chip as spikes
        convs = self.graph.nodes_where(lambda op: isinstance(op, ops.IntConv2d))
        self.event_source_of = {n: s for n in convs if (s := event_source(self.graph, n))}
        self.event_convs = [n for n in self.plan.held if n in self.event_source_of]  # held
        self.on_chip.update(self.event_convs)
        self.first_reader = {}  # each event source's first convolution: books its generators
        for conv, source in self.event_source_of.items():
            self.first_reader.setdefault(source, conv)
        self.timing, self.window = timing, window
        # Loihi does a spike's synaptic work in the timestep it is sent (SANA-FE models it so):
        # in hardware timing a spike sent in the last timestep still costs its synaptic ops
        self.count_at_send = timing == "hardware"
        self.weight_t = {n: self.graph.op(n).weight.T.astype(np.int64) for n in
                         self.graph.nodes_where(lambda op: isinstance(op, ops.IntDense))}
        self.pooled = {n for n in self.weight_t if reach.needs_reach(self.graph, n)}
        # the messages a count of k sends: one graded message, or |k| one-bit ones (a chip
        # without graded spikes: repeated spikes, or an input event's count from the host). A
        # negative count (an input of negative events) is |k| spikes through its synapses'
        # weights negated: an assumption, no chip's spike generator publishes one
        self.graded = bool(profile.graded_spike_bits)  # a count is one message, else |k|
        self.sent = (lambda s: (s != 0) * 1) if self.graded else np.abs
        self.routes_by = {}
        for layer, routes in self.chip.routes.items():
            for r in routes:
                self.routes_by.setdefault((r.source, layer), []).append(r)
        self.detailed = detailed_timing
        self.kernel, self.kernel_reason = (None, "the detailed timing runs in the Python model") \
            if detailed_timing else _choose_kernel(self)

    def run(self, obs: np.ndarray, record=("spikes",), engine: str = "auto") -> Result:
        """Outputs, trace, per-node activity and per-core hardware counters for a batch.
        engine "auto": the C kernel runs the cycles when available and the graph fits it
        (`kernel_reason` says why not), the Python model otherwise; "kernel" or "model" insist
        on one (the kernel records per-layer activity only, the model per node)."""
        record = check_record(record)
        obs = self._checked(obs)
        if engine not in ENGINES:
            raise SnnCompileError(f"engine must be one of {ENGINES}, got {engine!r}")
        if engine == "kernel" and self.kernel is None:
            raise SnnCompileError(f"the chip kernel cannot run this graph: {self.kernel_reason}")
        if engine != "model" and self.kernel is not None:
            return self._run_native(obs, record)
        if obs.ndim == 3:
            return self.run_stream(obs, record)
        step = _Step(self, obs, stream=False)
        step.host_messages(self.plan.held)
        self.execute(step, self.timesteps)
        return step.result(record)

    def run_stream(self, stream: np.ndarray, record=("spikes",)) -> Result:
        """Outputs (B, T, out) for input streams (B, T, in), every compartment, synaptic
        current and spike in flight carried from one input to the next. Each input runs the
        graph's C timesteps whatever the window: in hardware timing a spike reaches each
        deeper layer a timestep later, so the outputs lag by up to depth - 1 timesteps, as on
        the chip, and every timestep counts."""
        stream = self._checked(stream)
        step = _Step(self, stream[:, 0], stream=True)
        outputs = []
        output = self.graph.output_node()
        self.execute_stream(step, stream.transpose(1, 0, 2), self.cycles,
                            lambda k, run: outputs.append(run.values[output]))
        result = step.result(record)
        result.outputs = np.stack(outputs, axis=1)
        result.hardware["steps"] = stream.shape[1]
        return result

    # ---- the executor's hooks ----
    def evaluate(self, name: str, step) -> np.ndarray:
        return self._on_chip(name, step) if name in self.on_chip else self._host(name, step)

    def start_step(self, k: int, step) -> None:
        step.host_messages(self.plan.held)

    def end_cycle(self, t: int, step) -> None:
        for conv in self.event_convs:  # held: the host sends its events again every timestep
            _book_input_events(self, conv, step)
        step.end_timestep()

    def counts_readout(self, t: int, step) -> bool:
        return step.stream or t >= self.readout_from

    def _checked(self, obs) -> np.ndarray:
        """Observations as a (B, n) float64 array, or a named error. NaN and +-inf are
        allowed: the host's injection gives them one defined current (fixedpoint.inject)."""
        return np.asarray(check_inputs(self.graph, obs, "observations"), dtype=np.float64)

    def _run_native(self, inputs: np.ndarray, record: tuple = ()) -> Result:
        """The kernel over (B, in) observations (one step of self.timesteps) or (B, T, in)
        streams (T steps of C timesteps, state carried); the host's ops run here, step by
        step, before (the held group) and after (the step group) the kernel's timesteps."""
        stream, kernel, input_node = inputs.ndim == 3, self.kernel, self.graph.input_node()
        steps = inputs.transpose(1, 0, 2) if stream else inputs[None]
        step = _Step(self, steps[0], stream)
        held = {n: [] for n in kernel.held_nodes}
        dense = {n: [] for n in kernel.event_sources if n not in kernel.direct_events}
        on_host = [n for n in self.plan.held  # (the kernel's: event convolutions, sources)
                   if n not in self.event_convs and n not in kernel.direct_events]
        step.values[input_node] = steps[-1]
        if any(n != input_node for n in on_host):  # the held group, step by step
            for x in steps:
                step.values[input_node] = x
                self.evaluate_all(on_host, step)
                for n, per_step in (*held.items(), *dense.items()):
                    per_step.append(step.values[n])
        step.host_messages(self.plan.held, steps=len(steps))
        events = sim_native.events_table(
            self, kernel, sim_native.given_events(kernel, {n: np.stack(v, axis=1)
                                                            for n, v in dense.items()}),
            len(inputs) * len(steps), inputs)
        counts, traces, event_host = sim_native.run(
            kernel, self, [np.stack(v, axis=1) for v in held.values()], inputs.shape[0],
            record, fold=step.fold_timesteps, stream=stream, events=events)
        step.host += event_host
        outputs = [self._after_kernel(step, counts[:, k]) for k in range(len(steps))]
        step.per_core_activity(self.chip)
        result = step.result(())
        result.outputs = np.stack(outputs, axis=1) if stream else outputs[0]
        # the kernel counts per core: per-node activity is kept for the neuron layers only
        result.activity = {n: a for n, a in result.activity.items() if n in self.chip.layer_cores}
        result.spikes, result.membranes = traces.get("spikes", {}), traces.get("membranes", {})
        if stream:
            result.hardware["steps"] = len(steps)
        return result

    def _after_kernel(self, step, counts: np.ndarray) -> np.ndarray:
        """One step's outputs from its readout counts (B, ro_total): the step group on the
        host, or, with no readout, the output layer's spikes of the step's last timestep."""
        if not self.plan.readouts:
            return counts[:, :self.graph.op(self.graph.output_node()).size]
        offset = 0
        for r in self.plan.readouts:
            size = self.graph.op(r).size
            step.values[r] = counts[:, offset:offset + size]
            offset += size
        self.evaluate_all([n for n in self.plan.step if n not in self.plan.readouts], step)
        return step.values[self.graph.output_node()]

    def _host(self, name: str, step) -> np.ndarray:
        op = self.graph.op(name)
        return HOST_OPS[type(op)](op, self.inputs(name, step), step.state[name])

    def _on_chip(self, name: str, step) -> np.ndarray:
        op = self.graph.op(name)
        chip_op = CHIP_OPS.get(type(op))
        if chip_op is None:
            raise SnnCompileError(f"{self.graph.line(name)}: has no on-chip form")
        return chip_op(self, name, op, self.inputs(name, step), step)


def _synapses(sim: Simulator, name: str, op: ops.IntDense, xs, step) -> np.ndarray:
    """Delivered spikes x weight rows, per destination core; counts synaptic ops there."""
    spikes = xs[0]
    target = next(n for n in sim.graph.consumers(name) if sim.graph.op(n).traits.neurons)
    out = np.zeros((spikes.shape[0], op.size), dtype=np.int64)
    # messages per drone; pooled spikes were counted when sent (_book_reach)
    delivered = np.zeros(len(spikes), np.int64) if name in sim.pooled else \
        sim.sent(spikes).sum(axis=1)
    weight_t = step.state[name]["weight_t"]
    for core in sim.chip.layer_cores[target]:
        sl = slice(core.lo, core.hi)
        out[:, sl], wrapped = fx.int_dense(spikes, weight_t[:, sl], op.bias[sl], op.shift,
                                           op.current_bits)
        if not sim.count_at_send:
            step.count(core.index, synaptic_ops=delivered * (core.hi - core.lo),
                       messages_received=delivered)
        step.activity[name].wraps += wrapped
    if not sim.count_at_send:
        step.activity[name].synaptic_events += int(delivered.sum()) * op.size
    return out


def _count_sent_synops(sim: Simulator, layer: str, sent: np.ndarray, step) -> None:
    """The synaptic ops (and received messages) of the `sent` spikes of `layer` (per drone),
    booked in the timestep they are sent: on every core of every neuron layer its synapses
    feed."""
    g = sim.graph
    for syn in (n for n in g.consumers(layer) if type(g.op(n)) is ops.IntDense):
        targets = [n for n in g.consumers(syn) if g.op(n).traits.neurons]
        for core in (c for target in targets for c in sim.chip.layer_cores[target]):
            step.count(core.index, synaptic_ops=sent * (core.hi - core.lo),
                       messages_received=sent)
        if targets:
            step.activity[syn].synaptic_events += int(sent.sum()) * g.op(syn).size


def _neurons(sim: Simulator, name: str, op, xs, step) -> np.ndarray:
    """Compartment updates core by core; spikes become messages along the routes."""
    current, state, kind = fx.sum_inputs(xs), step.state[name], kind_of(op)
    s_new = np.zeros_like(state["s"])
    for core in sim.chip.layer_cores[name]:
        sl = slice(core.lo, core.hi)
        busy = current[:, sl] != 0  # a compartment with input or any state left to decay
        for var in (v for v in op.traits.state if v != "s"):
            busy |= state[var][:, sl] != 0
        s_new[:, sl], saturated, wrapped = kind.int_step(op, state, current, sl)
        step.activity[name].saturations += saturated
        step.activity[name].wraps += wrapped
        # one message per neuron that fired (a graded spike carries its count), per drone
        spikes, active = sim.sent(s_new[:, sl]).sum(axis=1), busy.sum(axis=1)
        step.count(core.index, neuron_updates_active=active,
                   neuron_updates_idle=(core.hi - core.lo) - active, spikes=spikes)
        if step.detailed:
            step.detailed.record(core, busy, sim.sent(s_new[:, sl]))
        for route in step.routes_of(name, core.index):
            step.count(core.index, messages=spikes * len(route.destinations),
                       messages_in_tile=spikes * route.in_tile, hops_ew=spikes * route.hops_ew,
                       hops_ns=spikes * route.hops_ns)
    state["s"] = s_new
    act = step.activity[name]
    act.neuron_updates += s_new.size
    act.spikes += int(s_new.sum())
    sent = sim.sent(s_new)
    if sim.count_at_send:
        _count_sent_synops(sim, name, sent.sum(axis=1), step)
    for fan_out in sim.chip.reaches.get(name, ()):
        _book_reach(fan_out, sent, step)
    return s_new


def _book_reach(fan_out: reach.Reach, sent: np.ndarray, step) -> None:
    """The events of the messages `sent` (B, source neurons) along a convolution's (or a
    pooled) fan-out, in the timestep they are sent: messages and hops on the source cores,
    received messages and one synaptic op per tap met on the destination cores. Input events
    without cores of their own are host messages to each core they reach."""
    sent = sent.astype(np.int64)
    cores = list(fan_out.cores)
    synops = sent @ fan_out.synapses
    step.now[:, cores, _SYNOPS] += synops
    step.now[:, cores, _RECEIVED] += sent @ fan_out.reached
    step.activity[fan_out.node].synaptic_events += int(synops.sum())
    if not fan_out.source_cores:
        step.host += int((sent @ fan_out.messages).sum())
        return
    src = list(fan_out.source_cores)
    for counter, per_neuron in ((_MESSAGES, fan_out.messages), (_IN_TILE, fan_out.in_tile),
                                (_HOPS_EW, fan_out.hops_ew), (_HOPS_NS, fan_out.hops_ns)):
        step.now[:, src, counter] += np.add.reduceat(sent * per_neuron, fan_out.source_starts,
                                                     axis=1)


def _convolution(sim: Simulator, name: str, op: ops.IntConv2d, xs, step) -> np.ndarray:
    """The convolution's currents (fixedpoint.int_conv2d); the events of spikes reaching it
    were booked when sent, those of the host's input events are booked here."""
    out, wrapped = fx.int_conv2d(xs[0], op)
    step.activity[name].wraps += wrapped
    if name not in sim.event_convs:  # (held ones: booked every timestep, end_cycle)
        _book_input_events(sim, name, step)
    return out


def _book_input_events(sim: Simulator, conv: str, step, events=None) -> None:
    """The input events reaching a convolution, through any pools (none if it is fed by
    neurons: their spikes were booked when sent): from the host, or from their generators'
    cores (one host message per event to its generator, booked with the first convolution
    reading them). A count of k is one graded message where the chip has graded spikes, else
    k messages."""
    source = sim.event_source_of.get(conv)
    if source is None:
        return
    sent = sim.sent(step.values[source] if events is None else events)
    for fan_out in sim.chip.reaches.get(source, ()):
        if fan_out.node == conv:
            _book_reach(fan_out, sent, step)
    if sim.first_reader.get(source) != conv:
        return
    for core in sim.chip.layer_cores.get(source, ()):  # generators: messages, no updates
        sl = slice(core.lo, core.hi)
        step.host += int(sent[:, sl].sum())
        if step.detailed:
            step.detailed.record(core, np.zeros(sent[:, sl].shape, bool), sent[:, sl],
                                 costless=True)


def _window_sums(sim: Simulator, name: str, op: ops.IntSumPool2d, xs, step) -> np.ndarray:
    """A pool folded into the synapses it feeds: the sums they see, no events of its own."""
    return spatial.pool2d(xs[0], op)


_SYNOPS, _RECEIVED, _MESSAGES, _IN_TILE, _HOPS_EW, _HOPS_NS = (CHIP_COUNTERS.index(k) for k in (
    "synaptic_ops", "messages_received", "messages", "messages_in_tile", "hops_ew", "hops_ns"))
CHIP_OPS = {ops.IntDense: _synapses, ops.IntConv2d: _convolution,
            ops.IntSumPool2d: _window_sums, **{kind.int_op: _neurons for kind in KINDS.values()}}


ENGINES = ("auto", "kernel", "model")


def _choose_kernel(sim: Simulator):
    """(packed tables, None) for the C kernel, or (None, why the Python model runs)."""
    wanted = os.environ.get("SNNCOMPILE_CHIP_KERNEL", "c")
    if wanted == "python":
        return None, "SNNCOMPILE_CHIP_KERNEL=python"
    lib = sim_native.library()
    if isinstance(lib, str):
        return None, lib
    packed = sim_native.pack(sim)
    return (None, packed) if isinstance(packed, str) else (packed, None)


CHIPS = in_words(mesh_chips())  # the mesh chips' profiles, as the messages name them


def _require_chip_graph(graph: Graph, profile=None) -> None:
    """A graph the chip (`profile`; None: one with one-bit spikes, as Lava's processes) runs,
    or a named error."""
    floats = graph.nodes_where(lambda op: not op.traits.integer and op.traits.role == "")
    if floats:
        raise SnnCompileError(f"the chip backend runs integer graphs (compile a spiking graph "
                              f"with --target {CHIPS}); node {floats[0]!r} is a float op")
    foreign = graph.nodes_where(lambda op: type(op) not in HOST_OPS and type(op) not in CHIP_OPS)
    if foreign:
        raise SnnCompileError(f"{graph.line(foreign[0])}: no form on the chip or its host (the "
                              f"chip backend runs spiking integer graphs for {CHIPS})")
    counted = graph.nodes_where(lambda op: op.traits.neurons and kind_of(op).spike_counts)
    if counted and not getattr(profile, "carries_spike_counts", False):
        chip = profile.name if profile is not None else "this chip"
        raise SnnCompileError(f"{graph.line(counted[0])}: neuron kind "
                              f"{kind_of(graph.op(counted[0])).name!r} fires spike counts; "
                              f"{chip}'s spike messages carry one bit (no graded spikes)")


def _book_output_compartments(sim: Simulator, counts: np.ndarray) -> None:
    """The receive side of on-chip outputs, in `counts` (B, T, cores, counters): per spike of
    the layer a head reads, one message in and a synaptic op per output (booked when sent in
    hardware timing, when delivered in aligned); each output compartment updates once input
    has reached it (its potential is then non-zero: SANA-FE's LoihiLifModel updates a
    compartment with input or a non-zero potential) and idles before."""
    k = {name: CHIP_COUNTERS.index(name) for name in CHIP_COUNTERS}
    for core, layer in sim.chip.output_cores.values():
        size = core.hi - core.lo
        sent = sum(counts[:, :, c.index, k["spikes"]] for c in sim.chip.layer_cores[layer])
        counts[:, :, core.index, k["synaptic_ops"]] += size * sent
        counts[:, :, core.index, k["messages_received"]] += sent
        arrived = np.cumsum(sent, axis=1) > 0
        if sim.timing == "hardware":  # a message takes one timestep
            arrived = np.concatenate([np.zeros_like(arrived[:, :1]), arrived[:, :-1]], axis=1)
        counts[:, :, core.index, k["neuron_updates_active"]] += size * arrived
        counts[:, :, core.index, k["neuron_updates_idle"]] += size * ~arrived


class _Step(Run):
    """The mutable state of one run: values, op states, delay lines (executor.Run), counters."""

    def __init__(self, sim: Simulator, obs: np.ndarray, stream: bool):
        """`stream`: one control step per input, C timesteps each, every one counted (a held
        inference runs sim.timesteps, counting from sim.readout_from)."""
        self.sim, batch = sim, obs.shape[0]
        self.stream = stream
        self.timesteps = sim.cycles if stream else sim.timesteps  # per control step
        g = sim.graph
        state = {n: {v: np.zeros((batch, g.op(n).size), np.int64)
                     for v in g.op(n).traits.state} for n in g.nodes()}
        for n, weight_t in sim.weight_t.items():
            state[n]["weight_t"] = weight_t
        super().__init__({g.input_node(): obs}, state, DelayLines(
            sim.plan.keep, lambda source: np.zeros((batch, g.op(source).size), np.int64)))
        self.activity = {n: Activity() for n in g.nodes()}
        # this timestep's events per drone and core; kept per timestep and folded into the
        # totals and each energy table's critical path by result()
        self.now = np.zeros((batch, len(sim.chip.cores), len(CHIP_COUNTERS)), np.int64)
        self.timestep_counts: list[np.ndarray] = []
        self.totals = np.zeros((len(sim.chip.cores), len(CHIP_COUNTERS)), np.int64)
        self.critical_ns = dict.fromkeys(energy.TABLES, 0.0)
        self.trace = {n: ([], []) for n in sim.plan.cycle if g.op(n).traits.neurons}
        self.batch, self.host = batch, 0
        self.detailed = DetailedTiming(sim) if sim.detailed else None
        self.detailed_ns: list[np.ndarray] = []  # per timestep, each drone's (not yet folded)

    def routes_of(self, layer: str, core: int) -> list:
        return self.sim.routes_by.get((core, layer), [])

    def count(self, core: int, **counts) -> None:
        """Adds events to `core` in this timestep: a number per drone (or one for all)."""
        for key, value in counts.items():
            self.now[:, core, CHIP_COUNTERS.index(key)] += value

    def fold_timesteps(self, counts: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Per-core totals and each table's critical path from the events of every drone,
        timestep and core (B, T, cores, counters), the output compartments' booked first;
        `rows` (B,) bool: only those drones count (the others' events are dropped)."""
        _book_output_compartments(self.sim, counts)
        if rows is not None:
            counts = counts * rows[:, None, None, None]
        self.totals += counts.reshape(-1, *counts.shape[-2:]).sum(axis=0)
        staged = [t for name, t in energy.TABLES.items() if name != energy.DETAILED]
        for table, total in zip(staged, sim_native.critical_ns_totals(staged, counts)):
            self.critical_ns[table.name] += total
        if self.detailed_ns:  # timed message by message as the timesteps ran
            per_drone = np.stack(self.detailed_ns, axis=1)
            self.critical_ns[energy.DETAILED] += float(
                (per_drone if rows is None else per_drone * rows[:, None]).sum())
            self.detailed_ns = []

    @property
    def per_core(self) -> list[dict]:
        return [dict(zip(COUNTERS, row.tolist() + [0])) for row in self.totals]

    def host_messages(self, held: tuple, steps: int = 1) -> None:
        """`steps` control steps' host traffic per drone: bias writes of the injected layer-1
        current (a stream's synaptic input: every timestep), reads of the readouts' counters
        (or, with no readout, of the output layer's spikes at every timestep)."""
        sim, g = self.sim, self.sim.graph
        injected = [n for n in held if any(g.op(c).traits.neurons for c in g.consumers(n))
                    and n not in sim.event_convs]  # events: booked as they are sent
        read = sim.chip.output_cores or sim.plan.readouts
        reads = sum(g.op(r).size for r in read) if read else \
            sum(g.op(n).size for n in host_read_layers(g)) * self.timesteps
        # a bias is written once per step; synaptic input (step_bits) is sent every timestep
        writes = sum(g.op(n).size * (self.timesteps if getattr(g.op(n), "step_bits", 0) else 1)
                     for n in injected)
        self.host += self.batch * (writes + reads) * steps

    def per_core_activity(self, chip: Chip) -> None:
        """Per-layer spikes and neuron updates from the kernel's per-core counters."""
        for core, counts in zip(chip.cores, self.per_core):
            act = self.activity[core.node]
            act.spikes += counts["spikes"]
            act.neuron_updates += counts["neuron_updates_active"] + counts["neuron_updates_idle"]

    def end_timestep(self) -> None:
        """The timestep's barrier, its counters kept, the trace of its spikes and membranes."""
        self.now[:, :, CHIP_COUNTERS.index("barrier_syncs")] += 1
        if self.detailed:
            self.detailed_ns.append(self.detailed.end_timestep())
        self.timestep_counts.append(self.now.copy())
        self.now[:] = 0
        for n, (spikes, membranes) in self.trace.items():
            spikes.append(self.values[n].astype(np.uint8))
            membranes.append(self.state[n]["v"].copy())

    def result(self, record) -> Result:
        g = self.sim.graph
        if self.timestep_counts:  # the Python model's timesteps
            self.fold_timesteps(np.stack(self.timestep_counts, axis=1))
            self.timestep_counts = []
        out = Result(outputs=self.values.get(g.output_node()), activity=self.activity)
        if "spikes" in record:
            out.spikes = {n: np.stack(s) for n, (s, _) in self.trace.items()}
        if "membranes" in record:
            out.membranes = {n: np.stack(m) for n, (_, m) in self.trace.items()}
        per_core = self.per_core
        total = dict(zip(COUNTERS, self.totals.sum(axis=0).tolist() + [self.host]))
        out.hardware = {"per_core": per_core, "total": total, "batch": self.batch,
                        "timesteps": self.timesteps, "timing": self.sim.timing,
                        "window": self.sim.window, "readout": self.sim.readout,
                        "detailed_timing": self.sim.detailed,
                        "event_inputs": self.sim.events_from,
                        "critical_ns": dict(self.critical_ns)}
        return out
