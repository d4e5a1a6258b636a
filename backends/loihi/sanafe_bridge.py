"""A placed loihi graph built in SANA-FE (Boyle et al., IEEE TCAD 2025; the pip package
`sanafe`, a simulator calibrated on Loihi silicon), to cross-check the chip model against it.

The network: one SANA-FE neuron group per neuron layer with its `leaky_integrate_fire` soma,
leak_decay = (4096 - d) / 4096 (the 12-bit decay as a float), the layer's integer threshold,
reset "soft" for subtract and "hard" for zero; layer 1's injected current (fixedpoint.inject of
the host's float32 current) as each neuron's bias, set per observation; the synapse layers as
dense connections of the integer weights times 2^shift, their biases as the neurons' biases;
each layer on the cores of our placement (core k on SANA-FE tile k // 4, core k % 4 of the
Loihi preset, whose tiles hold 4 cores). SANA-FE delivers a spike one timestep after it is
sent, so it compares with our hardware timing. Its soma is float and resets a soft spike at
once (v - thr, then the leak), where Loihi leaks then subtracts: spike trains agree closely,
not bit for bit. Only integer LIF graphs (no CubaLIF, no delays) are built.
"""

from __future__ import annotations

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops

RESET_MODES = {"subtract": "soft", "zero": "hard"}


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
        if type(graph.op(name)) is not ops.IntLIF:
            raise SnnCompileError(f"{graph.line(name)}: the SANA-FE bridge builds IntLIF layers "
                                  "only")
    for edge in graph.edges():
        if edge.delay:
            raise SnnCompileError(f"edge {edge.source} -> {edge.target}: the SANA-FE bridge "
                                  "builds graphs without delays")
    return layers


class SanafeChip:
    """The graph on SANA-FE's Loihi preset, built once; `run` sets layer 1's biases per
    observation and simulates `timesteps` (default C)."""

    def __init__(self, graph):
        sanafe = _sanafe()
        self.graph, self.layers = graph, _chip_layers(graph)
        self.first = self.layers[0]
        self.arch = sanafe.load_loihi()
        self.chip = sanafe.SpikingChip(self.arch)
        self.chip.load(self._network(sanafe))
        self.mapped = self.chip.mapped_neuron_groups

    def _network(self, sanafe):
        g, net, groups = self.graph, sanafe.Network(), {}
        for name in self.layers:
            op = g.op(name)
            groups[name] = net.create_neuron_group(name, op.size, model_attributes={
                "leak_decay": fx.effective_beta(op.decay), "reset_mode": RESET_MODES[op.reset]},
                log_spikes=True)
            for i, neuron in enumerate(groups[name]):
                neuron.set_attributes(model_attributes={"threshold": float(op.threshold[i])})
        for syn in g.nodes_where(lambda op: isinstance(op, ops.IntDense)):
            source, targets = g.source(syn), [n for n in g.consumers(syn) if n in groups]
            if source not in groups or not targets:
                continue  # the readout head runs on the host
            op = g.op(syn)
            weight = op.weight.astype(np.int64) * (1 << op.shift) if op.shift >= 0 else \
                op.weight.astype(np.float64) / (1 << -op.shift)
            groups[source].connect_neurons_dense(groups[targets[0]],
                                                 {"weight": weight.T.astype(float).ravel()
                                                  .tolist()})
            for i, neuron in enumerate(groups[targets[0]]):
                neuron.set_attributes(model_attributes={"bias": float(op.bias[i])})
        self._map(groups)
        return net

    def _map(self, groups) -> None:
        per_tile = len(self.arch.tiles[0].cores)
        for segment in self.graph.attrs["placement"]["cores"]:
            core = self.arch.tiles[segment["core"] // per_tile].cores[segment["core"] % per_tile]
            lo, hi = segment["neurons"]
            for i, neuron in enumerate(groups[segment["node"]]):
                if lo <= i < hi:
                    neuron.map_to_core(core)

    def run(self, injected: np.ndarray, timesteps: int | None = None) -> dict:
        """For each row of layer 1's injected currents: spikes per layer, SANA-FE's energy
        (J, by component) and simulated time (s). Returns lists, one entry per row."""
        timesteps = timesteps or self.graph.cycles
        out = {"spikes": [], "energy_j": [], "energy_by_part_j": [], "sim_time_s": []}
        for row in np.asarray(injected):
            for i, neuron in enumerate(self.mapped[self.first]):
                neuron.set_attributes(model_attributes={"bias": float(row[i])})
            self.chip.reset()
            result = self.chip.sim(timesteps, timing_model="simple", spike_trace=True)
            counts = dict.fromkeys(self.layers, 0)
            for step in result["spike_trace"]:
                for neuron in step:
                    counts[neuron.group_name] += 1
            out["spikes"].append(counts)
            out["energy_j"].append(result["energy"]["total"])
            out["energy_by_part_j"].append(dict(result["energy"]))
            out["sim_time_s"].append(result["sim_time"])
        return out


def injected_currents(graph, obs: np.ndarray) -> np.ndarray:
    """Layer 1's injected current per observation, as the host computes it (HostDense in
    float32, then fixedpoint.inject)."""
    dense = next(n for n in graph.nodes() if isinstance(graph.op(n), ops.HostDense))
    inject = next(n for n in graph.consumers(dense) if isinstance(graph.op(n), ops.Quantize))
    h, q = graph.op(dense), graph.op(inject)
    current = fx.dense_float32(obs, h.weight, h.bias)
    return fx.inject(current, q.scale, q.bits, q.mant_bits, q.exp_bits)[0]
