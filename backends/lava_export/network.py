"""An integer graph as a Lava network, or a one-line refusal naming the node and the reason.

One LIF process per neuron layer, one Dense process per synaptic IntDense (a DelayDense where
the graph reads spikes over a longer delay), and the layer-1
current (the host's Quantize) as the LIF's bias, which the host writes once per control step:
Lava's bias is added to v every timestep from the first one on, exactly as the graph adds the
injected current (a spike source feeding a Dense instead would arrive a timestep late and
be shifted left by 6 bits, losing the current's low bits). The conditions under which Lava's
fixed-point processes (limits.py) compute what the graph's ops compute bit for bit are checked
here, each where it arises; whatever fails them is refused (LavaExportError).

Timing: this project's "hardware" timing gives every spike edge a one-timestep delay, as
Lava's Dense does (it sends at t what it received at t - 1), so Lava's timestep k + 1 is the
simulator's timestep k, for every layer; both run cycles + depth - 1 timesteps per control
step (the readout counts the last C), and every state starts at 0 in each control step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snncompile.backends.lava_export import limits as lv
from snncompile.errors import SnnCompileError
from snncompile.integer.targets import family
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.ir.neurons import KINDS, kind_of

# the neuron kinds (snncompile.ir.neurons) Lava's LIF process runs: those with a `lava` mapping
LAVA_KINDS = tuple(name for name, kind in KINDS.items() if kind.lava is not None)
CHIP_TARGETS = (None, *family("loihi"))  # None: a hand-built integer graph of no target


class LavaExportError(SnnCompileError):
    """A graph Lava's standard processes cannot run bit-exactly; names the node and why."""


@dataclass(frozen=True)
class Layer:
    """One LIF process: Lava's du and dv, vth (the threshold >> 6), the constant bias (the
    synapses' biases) and the Quantize node whose current the host adds to it per step."""

    name: str
    op_type: str
    size: int
    du: int
    dv: int
    vth: int
    bias_mant: np.ndarray
    bias_exp: np.ndarray
    host_input: str | None
    host_mode: str | None = None  # "bias": written once per control step; "a_in": per timestep
    # a stream's constant inputs into u (a current-based layer's synapse biases), as a_in:
    # (values already >> 6, the first timestep they arrive)
    a_in_terms: tuple = ()


@dataclass(frozen=True)
class Connection:
    """One Dense process from layer `source` to layer `target`: Lava's weights (2 W: sign mode
    MIXED drops the least significant bit of what it is given) and weight_exp (shift - 7)."""

    name: str
    source: str
    target: str
    weights: np.ndarray
    weight_exp: int
    delay: int  # timesteps from a spike to its current: 1 (Dense) or more (DelayDense)
    feed_forward: bool  # False: read over a delay edge (recurrence), not part of the depth


@dataclass(frozen=True)
class LavaNetwork:
    layers: tuple[Layer, ...]
    connections: tuple[Connection, ...]
    cycles: int
    timesteps: int  # per control step (per input of a stream)
    readouts: dict  # readout node -> the layer whose spikes it counts
    readout_from: int  # the readouts count timesteps readout_from .. timesteps - 1
    stream: bool = False  # inputs (B, T, in), every state carried from one to the next

    @property
    def neurons(self) -> int:
        return sum(layer.size for layer in self.layers)


def refuse(graph: Graph, name: str, reason: str):
    raise LavaExportError(f"cannot export to Lava: node {name!r} ({graph.line(name)}): {reason}")


def lava_network(graph: Graph) -> LavaNetwork:
    """The Lava network computing `graph` bit for bit, or LavaExportError."""
    _require_chip_graph(graph)
    depth_of: dict[str, int] = {}
    layers, connections = [], []
    for name in graph.neuron_nodes():
        synapses = _synapses(graph, name)
        layers.append(_layer(graph, name, synapses))
        connections += [_connection(graph, s, name) for s in synapses]
        depth_of[name] = 1 + max((depth_of.get(c.source, 0) for c in connections
                                  if c.target == name and c.feed_forward), default=0)
    _require_connected(graph, layers, connections)
    depth, stream = max(depth_of.values()), bool(graph.attrs.get("stream"))
    # a held input runs until its spikes reach the last layer; a stream's next input follows
    extra = 0 if stream else depth - 1
    network = LavaNetwork(tuple(layers), tuple(connections), graph.cycles, graph.cycles + extra,
                          _readouts(graph), extra, stream)
    for layer in layers:
        _check_current_range(graph, layer.name, network)
    return network


def _require_chip_graph(graph: Graph) -> None:
    target = graph.attrs.get("target")
    if target not in CHIP_TARGETS:
        raise LavaExportError(f"cannot export to Lava: the graph is compiled for {target}; "
                              "compile it with --target loihi1 or loihi2")
    for name in graph.nodes():
        op = graph.op(name)
        if not op.traits.integer and not op.traits.role:
            refuse(graph, name, "a float op: Lava's fixed-point processes run integer graphs "
                                "(compile with --target loihi1 or loihi2)")
    for name in graph.nodes_where(lambda op: isinstance(op, ops.IntLI)):
        refuse(graph, name, "a leaky integrator: snncompile's chip model runs it on the host; "
                            "the Lava export has no process for it (its LIF processes spike)")
    if not graph.neuron_nodes():
        raise LavaExportError("cannot export to Lava: the graph has no neuron layers")


def _require_connected(graph: Graph, layers: list, connections: list) -> None:
    """Lava compiles and runs the processes connected to the one it is asked to run."""
    group = {layer.name: layer.name for layer in layers}

    def root(name: str) -> str:
        while group[name] != name:
            name = group[name]
        return name

    for c in connections:
        group[root(c.source)] = root(c.target)
    apart = [layer.name for layer in layers if root(layer.name) != root(layers[0].name)]
    if apart:
        refuse(graph, apart[0], f"not connected to {layers[0].name!r}: Lava runs one "
                                "connected network of processes")


def _readouts(graph: Graph) -> dict:
    return {name: graph.source(name) for name in graph.nodes_where(
        lambda op: isinstance(op, ops.IntRateReadout))}


# ---- neuron layers ----


def _layer(graph: Graph, name: str, synapses: list[str]) -> Layer:
    op = graph.op(name)
    _check_neuron(graph, name, op)
    host, mode = _host_input(graph, name)
    cuba = isinstance(op, ops.IntCubaLIF)
    terms = _biases_as_input(graph, name, synapses) if cuba and graph.attrs.get("stream") \
        else ()
    biased = [] if terms else synapses
    mant, exp = _constant_bias(graph, name, biased, host if mode == "bias" else None)
    du, dv = kind_of(op).lava(op)
    return Layer(name, type(op).__name__, op.size, du, dv,
                 int(op.threshold[0]) >> lv.VTH_SHIFT, mant, exp, host, mode, terms)


def _check_neuron(graph: Graph, name: str, op) -> None:
    if kind_of(op).name not in LAVA_KINDS:
        refuse(graph, name, f"neuron kind {kind_of(op).name!r}: Lava's LIF process has the "
                            f"{' and '.join(LAVA_KINDS)} kinds only")
    if op.reset != "zero":
        refuse(graph, name, f"reset {op.reset!r}: Lava's LIF resets v to 0 after a spike "
                            "(compile for loihi1 with --allow-approx reset=zero; a subtract "
                            "reset needs a custom Loihi 2 microcode neuron)")
    if op.v_bits != lv.UV_BITS:
        refuse(graph, name, f"v_bits {op.v_bits}: Lava's LIF has {lv.UV_BITS}-bit u and v")
    thr = np.asarray(op.threshold)
    if (thr != thr[0]).any():
        refuse(graph, name, "thresholds differ between neurons: Lava's LIF has one vth")
    step = 1 << lv.VTH_SHIFT
    if thr[0] % step or thr[0] // step > lv.VTH_MAX:
        refuse(graph, name, f"threshold {int(thr[0])}: Lava compares v with vth << "
                            f"{lv.VTH_SHIFT}, vth in [0, {lv.VTH_MAX}]")
    if op.decay > lv.DECAY_MAX:
        refuse(graph, name, f"decay {op.decay}: Lava's dv is 12 bits (0 .. {lv.DECAY_MAX})")
    if isinstance(op, ops.IntCubaLIF) and op.decay_current < lv.DU_OFFSET:
        refuse(graph, name, "decay_current 0 (no current decay): Lava decays u by du + 1, "
                            "so its smallest current decay is 1")


def _biases_as_input(graph: Graph, name: str, synapses: list[str]) -> tuple:
    """A stream's synapse biases into a current-based layer's u: Lava's bias goes to v, so they
    enter as a_in (a RingBuffer, as the stream's input), each from the timestep its synapse's
    output first reaches the layer (the edge's delay: before it the graph reads zeros)."""
    terms = []
    for s in synapses:
        bias = graph.op(s).bias.astype(np.int64)
        if not bias.any():
            continue
        if (bias % (1 << lv.ACT_SHIFT)).any() or np.abs(bias >> lv.ACT_SHIFT).max() >= \
                1 << (lv.A_IN_BITS - 1):
            refuse(graph, s, f"its bias enters u as a_in << {lv.ACT_SHIFT} ({lv.A_IN_BITS}-bit): "
                             "compile the graph for loihi1 or loihi2 as a stream graph")
        delay = next(e.delay for e in graph.input_edges(name) if e.source == s)
        terms.append((bias >> lv.ACT_SHIFT, delay))
    return tuple(terms)


def _host_input(graph: Graph, name: str) -> tuple[str | None, str | None]:
    """(the Quantize input (the layer-1 current), how Lava takes it): a held input as the
    LIF's bias, checked to fit its registers; a stream's as synaptic input a_in per timestep
    (a RingBuffer into a_in, which Lava shifts << 6 into u, as the graph's step_bits)."""
    hosts = [e for e in graph.input_edges(name) if isinstance(graph.op(e.source), ops.Quantize)]
    if not hosts:
        return None, None
    if len(hosts) > 1:
        refuse(graph, name, "Lava's bias holds one injected current per neuron")
    q = graph.op(hosts[0].source)
    if graph.attrs.get("stream"):
        if q.step_bits != lv.ACT_SHIFT or q.bits > lv.A_IN_BITS:
            refuse(graph, hosts[0].source, f"a stream's input enters Lava as a_in << "
                                           f"{lv.ACT_SHIFT} ({lv.A_IN_BITS}-bit): compile the "
                                           "graph for loihi1 or loihi2 as a stream graph")
        return hosts[0].source, "a_in"
    if q.step_bits:
        refuse(graph, hosts[0].source, "a stepped (synaptic) input in a held graph: Lava's "
                                       "bias takes a held input")
    if isinstance(graph.op(name), ops.IntCubaLIF):
        refuse(graph, name, "the injected current enters u in the graph, and Lava's bias "
                            "enters v")
    fits = q.mant_bits <= lv.BIAS_MANT_BITS and q.exp_bits <= lv.BIAS_EXP_BITS if q.exp_bits \
        else q.bits <= lv.BIAS_MANT_BITS
    if not fits:
        refuse(graph, hosts[0].source, f"its current does not fit Lava's bias (a "
                                       f"{lv.BIAS_MANT_BITS}-bit mantissa << a "
                                       f"{lv.BIAS_EXP_BITS}-bit exponent)")
    return hosts[0].source, "bias"


def _constant_bias(graph: Graph, name: str, synapses: list[str], host: str | None):
    """The synapses' biases, added every timestep: Lava's bias for an IntLIF, which adds its
    current to v at once (u = a_in when du + 1 = 4096); an IntCubaLIF's would build up in u."""
    total = sum((graph.op(s).bias.astype(np.int64) for s in synapses),
                np.zeros(graph.op(name).size, np.int64))
    if total.any() and (host or isinstance(graph.op(name), ops.IntCubaLIF)):
        why = "the injected current takes Lava's bias" if host else \
            "the graph adds it to the current u, and Lava's bias goes to v"
        refuse(graph, name, f"its synapses have biases: {why}")
    mant, exp = fx.encode_mant_exp(total, lv.BIAS_MANT_BITS, lv.BIAS_EXP_BITS)
    if ((mant << exp) != total).any():
        refuse(graph, name, "its synapses' summed bias is not a 13-bit mantissa << 3-bit "
                            "exponent (Lava's bias)")
    return mant.astype(np.int16), exp.astype(np.int16)


# ---- synapses ----


def _synapses(graph: Graph, name: str) -> list[str]:
    """The layer's spike-fed IntDense inputs; anything else but the host current is refused."""
    found = []
    for edge in graph.input_edges(name):
        source = graph.op(edge.source)
        if isinstance(source, ops.Quantize):
            continue
        feeder = graph.inputs(edge.source)
        if not isinstance(source, ops.IntDense) or not graph.op(feeder[0]).traits.neurons:
            refuse(graph, name, f"input {edge.source!r} is neither the host's injected "
                                "current nor synapses fed by spikes")
        found.append(edge.source)
    return found


def _connection(graph: Graph, name: str, target: str) -> Connection:
    op = graph.op(name)
    into = graph.input_edges(name)[0]
    delay = _synapse_delay(graph, name, target, into.delay)
    if op.weight.min() < lv.WEIGHT_MIN or op.weight.max() > lv.WEIGHT_MAX:
        refuse(graph, name, f"weights outside Lava's 8 bits [{lv.WEIGHT_MIN}, {lv.WEIGHT_MAX}]")
    weight_exp = op.shift - lv.ACT_SHIFT - 1  # - 1: the weights are given doubled
    if op.shift < lv.ACT_SHIFT or weight_exp > lv.WEIGHT_EXP_MAX:
        top = lv.ACT_SHIFT + 1 + lv.WEIGHT_EXP_MAX
        refuse(graph, name, f"shift {op.shift}: Lava shifts synaptic input left by "
                            f"{lv.ACT_SHIFT} and by weight_exp <= {lv.WEIGHT_EXP_MAX}, so it "
                            f"takes shifts {lv.ACT_SHIFT} .. {top}")
    _check_synapse_range(graph, name)
    return Connection(name, into.source, target, 2 * op.weight.astype(np.int16), weight_exp,
                      delay, feed_forward=delay == 1 and into.delay == 0)


def _synapse_delay(graph: Graph, name: str, target: str, delay_in: int) -> int:
    """Timesteps from a spike to its current: hardware timing delays a spike edge by
    max(delay, 1), plus the synapse-to-neuron edge's delay. Lava's Dense takes exactly 1, its
    DelayDense 1 + (0 .. 63)."""
    if len(graph.consumers(name)) != 1:
        refuse(graph, name, "feeds several nodes; a Lava Dense feeds one LIF")
    delay_out = next(e.delay for e in graph.input_edges(target) if e.source == name)
    delay = max(delay_in, 1) + delay_out
    if delay - 1 > lv.DELAY_MAX:
        refuse(graph, name, f"spikes arrive {delay} timesteps late: Lava's DelayDense delays "
                            f"them by at most {lv.DELAY_MAX + 1}")
    stream_cuba = graph.attrs.get("stream") and isinstance(graph.op(target), ops.IntCubaLIF)
    if delay_out and graph.op(name).bias.any() and not stream_cuba:
        refuse(graph, name, "biased synapses read over a delay: the bias would arrive late in "
                            "the graph and at once in Lava (its LIF's bias)")
    return delay


def _spike_sum_range(weight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per output row, the least and the largest W s over spike vectors s in {0, 1}^n."""
    w = weight.astype(np.int64)
    return np.minimum(w, 0).sum(axis=1), np.maximum(w, 0).sum(axis=1)


def _check_synapse_range(graph: Graph, name: str) -> None:
    """No value of the synapse wraps in the graph (current_bits) nor overflows Lava's 16-bit
    a_out, for any spike pattern."""
    op = graph.op(name)
    lo, hi = _spike_sum_range(op.weight)
    a_out = np.maximum(-lo, hi) << (op.shift - lv.ACT_SHIFT)
    if a_out.max() > lv.A_OUT_LIMIT:
        refuse(graph, name, f"its input can reach {a_out.max()}, beyond Lava's "
                            f"{lv.A_OUT_BITS}-bit Dense output")
    half = 1 << (op.current_bits - 1)
    if ((lo << op.shift) + op.bias < -half).any() or ((hi << op.shift) + op.bias >= half).any():
        refuse(graph, name, f"its current can wrap at {op.current_bits} bits, and Lava wraps "
                            "u differently (onto (-2^23, 2^23], once)")


def _check_current_range(graph: Graph, name: str, network: LavaNetwork) -> None:
    """u never wraps, in Lava (24 bits) or in the graph (an IntCubaLIF's current_bits): the
    summed synaptic input, times how much the current can build up over the timesteps."""
    op = graph.op(name)
    peak = np.zeros(op.size, np.int64)
    for c in (c for c in network.connections if c.target == name):
        lo, hi = _spike_sum_range(graph.op(c.name).weight)
        peak += np.maximum(-lo, hi) << graph.op(c.name).shift
    layer = next(x for x in network.layers if x.name == name)
    if layer.host_mode == "a_in":  # the stream's input, at its largest
        q = graph.op(layer.host_input)
        peak += ((1 << (q.bits - 1)) - 1) << q.step_bits
    for values, _ in layer.a_in_terms:
        peak += np.abs(values) << lv.ACT_SHIFT
    limit = lv.U_LIMIT
    if isinstance(op, ops.IntCubaLIF):  # a stream's state carries: the whole geometric sum
        runs = math.inf if network.stream else network.timesteps
        build_up = min(runs, math.ceil(fx.DECAY_UNIT / op.decay_current))
        peak, limit = peak * build_up, min(limit, (1 << (op.current_bits - 1)) - 1)
    if peak.max(initial=0) > limit:
        refuse(graph, name, f"its current u can reach {peak.max()}, beyond {limit}: it would "
                            "wrap, and Lava wraps u differently (onto (-2^23, 2^23], once)")
