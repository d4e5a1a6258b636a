"""The host's part of a control step on Lava: the layer-1 current of each observation, computed
as the chip backend's host computes it (float32 HostDense, then Quantize), and written into
the first layer's LIF as bias_mant << bias_exp, the encoding the Quantize op already uses; for
a stream, the current of every timestep as the a_in a RingBuffer sends (the Quantize's
multiples of 2^6, >> 6), with the layer's synapse biases into u from their first timestep."""

from __future__ import annotations

import numpy as np

from snncompile.backends.lava_export import limits as lv
from snncompile.backends.lava_export.network import LavaExportError, LavaNetwork
from snncompile.backends.loihi.sim import HOST_OPS
from snncompile.errors import SnnCompileError
from snncompile.ir import fixedpoint as fx
from snncompile.ir.graph import Graph
from snncompile.ir.schedule import schedule


def held_values(graph: Graph, obs: np.ndarray) -> dict[str, np.ndarray]:
    """Every node computed once per control step before the timesteps (the observation, the
    layer-1 current), for a batch of observations (B, n)."""
    values = {graph.input_node(): obs}
    for name in schedule(graph).held:
        if name not in values:
            op = graph.op(name)
            values[name] = HOST_OPS[type(op)](op, [values[s] for s in graph.inputs(name)], {})
    return values


def host_biases(graph: Graph, network: LavaNetwork, obs: np.ndarray) -> dict[str, np.ndarray]:
    """{"<layer>.bias_mant" | "<layer>.bias_exp": (B, N) int16} of every host-fed layer, one
    row per observation (the other layers' biases are constant: network.Layer)."""
    values = held_values(graph, _checked(graph, obs))
    biases = {}
    for layer in (layer for layer in network.layers if layer.host_input):
        mant, exp = _encoded(values[layer.host_input], layer.host_input)
        biases[f"{layer.name}.bias_mant"] = mant.astype(np.int16)
        biases[f"{layer.name}.bias_exp"] = exp.astype(np.int16)
    return biases


def stream_a_in(graph: Graph, network: LavaNetwork, streams: np.ndarray) -> dict:
    """{"<layer>.a_in": (B, T C, N) int32} of every layer fed as a_in: per timestep, the host
    current of the step's input >> 6 (held over its C timesteps) plus the synapse biases that
    have arrived."""
    batch, steps = streams.shape[:2]
    per_step = [held_values(graph, streams[:, k]) for k in range(steps)]
    inputs = {}
    for layer in network.layers:
        if layer.host_mode != "a_in" and not layer.a_in_terms:
            continue
        a_in = np.zeros((batch, steps * network.timesteps, layer.size), np.int64)
        if layer.host_mode == "a_in":
            held = np.stack([v[layer.host_input] for v in per_step], axis=1)  # (B, T, N)
            a_in += np.repeat(held >> lv.ACT_SHIFT, network.timesteps, axis=1)
        for values, first in layer.a_in_terms:
            a_in[:, first:] += values
        inputs[f"{layer.name}.a_in"] = a_in.astype(np.int32)
    return inputs


def _encoded(current: np.ndarray, node: str) -> tuple[np.ndarray, np.ndarray]:
    mant, exp = fx.encode_mant_exp(current, lv.BIAS_MANT_BITS, lv.BIAS_EXP_BITS)
    if ((mant << exp) != current).any():  # lava_network checked the encoding: never happens
        raise LavaExportError(f"node {node!r}: a current that Lava's bias cannot hold")
    return mant, exp


def checked_inputs(graph: Graph, obs) -> np.ndarray:
    """(B, n) observations for a held graph, (B, T, n) streams for a stream graph (2-D rows
    are refused there: which of them form a stream is the user's to say)."""
    obs = np.asarray(obs, dtype=np.float64)
    n = graph.op(graph.input_node()).size
    stream = bool(graph.attrs.get("stream"))
    wanted = 3 if stream else 2
    if obs.ndim != wanted or obs.shape[-1] != n or 0 in obs.shape:
        shape = f"(batch, steps, {n}) streams" if stream else f"(batch, {n}) observations"
        raise SnnCompileError(f"--obs: give {shape}, got shape {obs.shape}")
    return obs


_checked = checked_inputs
