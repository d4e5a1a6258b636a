"""A placed loihi graph built in SANA-FE (Boyle et al., IEEE TCAD 2025; the pip package
`sanafe`, a simulator calibrated on Loihi silicon), to cross-check the chip model against it.

The network: one SANA-FE neuron group per neuron layer with its `leaky_integrate_fire` soma,
leak_decay = (4096 - d) / 4096 (the 12-bit decay as a float), the layer's integer threshold,
reset "soft" for subtract and "hard" for zero; layer 1's injected current (fixedpoint.inject of
the host's float32 current) as each neuron's bias, set per observation; the synapse layers as
dense connections of the integer weights times 2^shift, their biases as the neurons' biases;
each layer on the cores of our placement, at the same mesh position: the two tools number tiles
differently (ours row by row, x = tile % width; SANA-FE's column by column, src/arch.cpp:
x = id / height, y = id % height on its 8 x 4 mesh), so a core at (x, y) goes to SANA-FE tile
x * 4 + y, the cores of a tile in our order. SANA-FE delivers a spike one timestep after it is
sent, so it compares with our hardware timing. Its soma is float and resets a soft spike at
once (v - thr, then the leak), where Loihi leaks then subtracts: spike trains agree closely,
not bit for bit. Only integer LIF graphs (no CubaLIF, no delays) are built.
"""

from __future__ import annotations

import contextlib
import os
import sys

import numpy as np

from snncompile.backends.loihi import reach
from snncompile.backends.loihi.chip import Chip, event_sources
from snncompile.errors import SnnCompileError
from snncompile.integer.targets import get_profile
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops
from snncompile.ir.neurons import KINDS, kind_of


def _sanafe():
    try:
        import sanafe
    except ImportError:
        raise SnnCompileError("the SANA-FE cross-check needs the package sanafe "
                              "(pip install sanafe)") from None
    return sanafe


def _chip_layers(graph) -> list[str]:
    layers = graph.neuron_nodes()
    for name in layers:
        kind = kind_of(graph.op(name))
        if kind.sanafe is None or type(graph.op(name)) is not kind.int_op:
            mapped = ", ".join(k for k, entry in KINDS.items() if entry.sanafe is not None)
            raise SnnCompileError(f"{graph.line(name)}: the SANA-FE bridge builds integer "
                                  f"layers of the kinds with a SANA-FE soma ({mapped}) only")
    for edge in graph.edges():
        if edge.delay:
            raise SnnCompileError(f"edge {edge.source} -> {edge.target}: the SANA-FE bridge "
                                  "builds graphs without delays")
    return layers


class SanafeChip:
    """The graph on SANA-FE's Loihi preset, built once; `run` sets layer 1's biases per
    observation and simulates `timesteps` (default C)."""

    def __init__(self, graph, profile=None, outputs_on_chip: bool = False):
        """`profile`: the chip the placement was made for (default: the graph's target);
        `outputs_on_chip`: the readout heads as non-spiking, non-leaking compartments on the
        output cores our chip model gives them (Chip(..., outputs_on_chip=True)). A graph
        whose input events feed a convolution gets SANA-FE input neurons for them, on the
        generator cores our chip model gives them (Chip(..., inputs_on_chip=True)), each on
        its own input soma (the preset's loihi_inputs[k]: an input unit holds one spike
        train)."""
        profile = profile or get_profile(graph.attrs.get("target", "loihi2"))
        if profile.family != "loihi":
            raise SnnCompileError(f"the SANA-FE bridge builds SANA-FE's Loihi preset; "
                                  f"{profile.name} is a {profile.family} chip")
        sanafe = _sanafe()
        self.graph, self.layers = graph, _chip_layers(graph)
        self.first = self.layers[0]
        self.events = event_sources(graph)
        self.ours = Chip(graph, profile, outputs_on_chip, inputs_on_chip=bool(self.events))
        self.arch = sanafe.load_loihi()
        self.chip = sanafe.SpikingChip(self.arch)
        self.chip.load(self._network(sanafe))
        self.mapped = self.chip.mapped_neuron_groups

    def _network(self, sanafe):
        g, net, groups = self.graph, sanafe.Network(), {}
        for name in self.layers:
            op = g.op(name)
            groups[name] = net.create_neuron_group(name, op.size,
                                                   model_attributes=kind_of(op).sanafe(op),
                                                   log_spikes=True)
            for i, neuron in enumerate(groups[name]):
                neuron.set_attributes(model_attributes={"threshold": float(op.threshold[i])})
        for name in self.events:
            groups[name] = net.create_neuron_group(name, g.op(name).size, log_spikes=False)
        biases = {}  # per target layer, the biases of every synapse node feeding it, summed
        for syn in g.nodes_where(lambda op: isinstance(op, (ops.IntDense, ops.IntConv2d))):
            targets = [n for n in g.consumers(syn) if n in groups]
            if targets and reach.needs_reach(g, syn):
                self._connect_sparse(groups, syn, targets[0])
            elif targets and g.source(syn) in groups:
                self._connect_dense(groups, syn, targets[0])
            else:
                continue  # the readout head runs on the host
            op = g.op(syn)
            bias = np.repeat(op.bias.astype(np.float64), op.size // len(op.bias))
            biases[targets[0]] = biases.get(targets[0], 0.0) + bias
        for target, bias in biases.items():
            for i, neuron in enumerate(groups[target]):
                neuron.set_attributes(model_attributes={"bias": float(bias[i])})
        for head, (core, layer) in self.ours.output_cores.items():
            self._add_outputs(net, groups, head, layer)
        self._map(groups)
        return net

    def _connect_dense(self, groups, syn: str, target: str) -> None:
        """A Dense of spikes: every weight times 2^shift (a negative shift: a float weight,
        where ours floors after the sum: close, not exact)."""
        op = self.graph.op(syn)
        weight = op.weight.astype(np.float64) * 2.0 ** op.shift
        groups[self.graph.source(syn)].connect_neurons_dense(
            groups[target], {"weight": weight.T.ravel().tolist()})

    def _connect_sparse(self, groups, syn: str, target: str) -> None:
        """A convolution (or synapses after pools) as its synapses one by one (reach.
        weighted_pairs), weights times 2^shift as a Dense's."""
        op = self.graph.op(syn)
        source, src, dst, weight = reach.weighted_pairs(self.graph, syn)
        scaled = weight.astype(np.float64) * 2.0 ** op.shift
        groups[source].connect_neurons_sparse(groups[target], {"weight": scaled.tolist()},
                                              list(zip(src.tolist(), dst.tolist())))

    def _add_outputs(self, net, groups, head: str, layer: str) -> None:
        """The head's outputs: compartments that never spike nor leak, fed by `layer`."""
        op = self.graph.op(head)
        groups[head] = net.create_neuron_group(head, op.size, model_attributes={
            "leak_decay": 1.0, "reset_mode": "none", "threshold": 1e300})
        weight = op.weight.astype(np.float64) * 2.0 ** op.shift
        groups[layer].connect_neurons_dense(groups[head],
                                            {"weight": weight.T.ravel().tolist()})

    def _map(self, groups) -> None:
        for ours, core in zip(self.ours.cores, self._cores()):
            for k, neuron in enumerate(list(groups[ours.node])[ours.lo:ours.hi]):
                if ours.node in self.events:
                    neuron.set_attributes(soma_hw_name=f"loihi_inputs[{k}]")
                neuron.map_to_core(core)

    def _cores(self) -> list:
        """SANA-FE's core for each of our chip's cores, at the same mesh position."""
        height, taken, cores = 4, {}, []
        for ours in self.ours.cores:
            if ours.x >= 8 or ours.y >= height:
                raise SnnCompileError(f"core {ours.index} at mesh ({ours.x}, {ours.y}): "
                                      "outside SANA-FE's 8 x 4 Loihi mesh")
            slot = taken.setdefault((ours.x, ours.y), 0)
            taken[(ours.x, ours.y)] = slot + 1
            tile = self.arch.tiles[ours.x * height + ours.y]
            if slot >= len(tile.cores):
                raise SnnCompileError(f"tile at mesh ({ours.x}, {ours.y}): more cores than the "
                                      f"{len(tile.cores)} of a SANA-FE Loihi tile")
            cores.append(tile.cores[slot])
        return cores

    def run(self, injected: np.ndarray, timesteps: int | None = None,
            timing_model: str = "simple", traces: bool = True) -> dict:
        """For each row of layer 1's injected currents: spikes per layer, messages and their
        east-west / north-south hops (None without `traces`), SANA-FE's energy (J, by
        component) and simulated time (s) in its `timing_model` ("simple" or "detailed").
        Returns lists, one entry per row."""
        out = _results()
        for row in np.asarray(injected):
            for i, neuron in enumerate(self.mapped[self.first]):
                neuron.set_attributes(model_attributes={"bias": float(row[i])})
            self._simulate(timesteps or self.graph.cycles, timing_model, out, traces)
        return out

    def run_events(self, streams: np.ndarray, timing_model: str = "simple",
                   traces: bool = True) -> dict:
        """For each stream (T, inputs) of one-bit input events (a convolution's input):
        `run`'s figures over its T timesteps. A generator's spike reaches layer 1 a timestep
        later in SANA-FE, so generator k fires event k + 1 at timestep k: layer 1 gets frame t
        at timestep t as in our model, frame 0 being none (a stream must start empty)."""
        streams = np.asarray(streams)
        if len(self.events) != 1:
            raise SnnCompileError(f"run_events takes graphs with one input-event source, this "
                                  f"one has {len(self.events)}")
        width = len(self.mapped[self.events[0]])
        if streams.ndim == 3 and streams.shape[2] != width:
            raise SnnCompileError(f"streams of {streams.shape[2]} inputs, node "
                                  f"{self.events[0]!r} takes {width}")
        if streams.ndim != 3 or np.any(streams[:, 0] != 0) or \
                not np.isin(streams, (0, 1)).all():
            raise SnnCompileError("streams must be (B, T, inputs) one-bit events, each "
                                  "starting with an empty frame")
        out = _results()
        for stream in streams:
            ahead = np.concatenate([stream[1:], np.zeros_like(stream[:1])]) != 0
            for i, neuron in enumerate(self.mapped[self.events[0]]):
                neuron.set_attributes(model_attributes={"spikes": ahead[:, i].tolist()})
            self._simulate(len(stream), timing_model, out, traces)
        return out

    def _simulate(self, timesteps: int, timing_model: str, out: dict, traces: bool) -> None:
        self.chip.reset()
        with _quiet_stdout():  # SANA-FE's C++ prints its progress on stdout (JSON goes there)
            result = self.chip.sim(timesteps, timing_model=timing_model,
                                   spike_trace=traces or None, message_trace=traces or None)
        counts = dict.fromkeys(self.layers, 0) if traces else None
        for step in result["spike_trace"] if traces else ():
            for neuron in step:
                if neuron.group_name in counts:
                    counts[neuron.group_name] += 1
        out["spikes"].append(counts)
        out["messages"].append(_message_counts(result["message_trace"]) if traces else None)
        out["energy_j"].append(result["energy"]["total"])
        out["energy_by_part_j"].append(dict(result["energy"]))
        out["sim_time_s"].append(result["sim_time"])


@contextlib.contextmanager
def _quiet_stdout():
    """File descriptor 1 to /dev/null for the block (output written by C++ included)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _results() -> dict:
    return {key: [] for key in ("spikes", "messages", "energy_j", "energy_by_part_j",
                                "sim_time_s")}


def _message_counts(trace) -> dict:
    """Messages sent and their hops, from SANA-FE's message trace (placeholders skipped)."""
    messages = [m for step in trace for m in step if not m["placeholder"]]
    return {"messages": len(messages),
            "hops_ew": sum(abs(m["dest_x"] - m["src_x"]) for m in messages),
            "hops_ns": sum(abs(m["dest_y"] - m["src_y"]) for m in messages)}


def injected_currents(graph, obs: np.ndarray) -> np.ndarray:
    """Layer 1's injected current per observation, as the host computes it (HostDense in
    float32, then fixedpoint.inject)."""
    dense = next(n for n in graph.nodes() if isinstance(graph.op(n), ops.HostDense))
    inject = next(n for n in graph.consumers(dense) if isinstance(graph.op(n), ops.Quantize))
    h, q = graph.op(dense), graph.op(inject)
    current = fx.dense_float32(obs, h.weight, h.bias)
    return fx.inject(current, q.scale, q.bits, q.mant_bits, q.exp_bits, q.step_bits)[0]
