"""Graph builders shared by the lowerings: the paper's spiking MLP and the ANN baseline."""

from __future__ import annotations

import numpy as np

from snncompile.ir import ops
from snncompile.ir.graph import Graph
from snncompile.ir.lint import verify

CONTROL_PERIOD_S = 0.01  # the env's dt: one control step (the paper's 100 Hz)


def policy_attrs(cycles: int, obs_size: int, out_size: int, source: dict,
                 quadcopter: bool = True) -> dict:
    """Graph attributes every lowered policy carries. A policy trained here (quadcopter=True:
    its zip's task record may override them) also carries the quadcopter's control period
    and, for an actor, its action mapping; a network from elsewhere (lower_sequential) carries
    neither: nothing says what rate or actuators it drives."""
    attrs = {"cycles": int(cycles), "obs_size": int(obs_size), "output_size": int(out_size),
             "source": source}
    if not quadcopter:
        return attrs
    attrs["control_period_s"] = CONTROL_PERIOD_S
    if source.get("network") in ("actor", "action"):
        attrs.update(action_clip=[-1.0, 1.0], action_map="U = (clip(a, -1, 1) + 1) / 2")
    return attrs


def _dense(weight, bias) -> ops.Dense:
    return ops.Dense(np.ascontiguousarray(weight), np.ascontiguousarray(bias))


def spiking_mlp(layers, head, lif: dict, attrs: dict, output: str,
                integrator_beta: float | None = None) -> Graph:
    """Input -> (Dense -> LIF) x len(layers) -> RateReadout -> Dense head -> Output; with
    `integrator_beta` b, the readout is a leaky integrator of the last layer's spikes instead,
    r = b r + (1 - b) s: a diagonal Dense of 1 - b -> LI(b) (the stateful actor's "li")."""
    graph = Graph(attrs)
    prev = graph.add("obs", ops.Input(int(layers[0][0].shape[1])))
    for i, (w, b) in enumerate(layers, start=1):
        prev = graph.add(f"fc{i}", _dense(w, b), prev)
        prev = graph.add(f"lif{i}", ops.LIF(int(w.shape[0]), **lif), prev)
    width = int(layers[-1][0].shape[0])
    if integrator_beta is None:
        prev = graph.add("rate", ops.RateReadout(width), prev)
    else:  # 1 - b rounded to float32 once, as the torch actor's Python scalar is
        gain = np.float32(1.0 - integrator_beta)
        prev = graph.add("fc_li", _dense(np.eye(width, dtype=np.float32) * gain,
                                         np.zeros(width, np.float32)), prev)
        prev = graph.add("li", ops.LI(width, float(np.float32(integrator_beta))), prev)
    prev = graph.add("head", _dense(*head), prev)
    graph.add(output, ops.Output(int(head[0].shape[0])), prev)
    return verify(graph)


def relu_mlp(layers, head, attrs: dict, output: str) -> Graph:
    """Input -> (Dense -> ReLU) x len(layers) -> Dense head -> Output."""
    graph = Graph(attrs)
    prev = graph.add("obs", ops.Input(int(layers[0][0].shape[1])))
    for i, (w, b) in enumerate(layers, start=1):
        prev = graph.add(f"fc{i}", _dense(w, b), prev)
        prev = graph.add(f"relu{i}", ops.ReLU(int(w.shape[0])), prev)
    prev = graph.add("head", _dense(*head), prev)
    graph.add(output, ops.Output(int(head[0].shape[0])), prev)
    return verify(graph)
