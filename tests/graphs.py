"""Small seeded graphs built in code, and the hover command, shared by the tests."""

import math

import numpy as np

from snncompile.lower.builders import policy_attrs, spiking_mlp
from snncompile.quad.params import GRAVITY, NOMINAL


def small_snn(seed=0, cycles=5, n_in=6, hidden=8, n_out=3, reset="subtract", timing="delayed"):
    rng = np.random.default_rng(seed)
    sizes = [n_in, hidden, hidden]
    layers = [(rng.normal(0, 0.8, (b, a)).astype(np.float32), rng.normal(0.3, 0.2, b)
               .astype(np.float32)) for a, b in zip(sizes, sizes[1:])]
    head = (rng.normal(0, 0.5, (n_out, hidden)).astype(np.float32), np.zeros(n_out, np.float32))
    lif = dict(beta=0.95, threshold=1.0, reset=reset, reset_timing=timing)
    attrs = policy_attrs(cycles, n_in, n_out, {"kind": "snn", "network": "actor", "file": "t"})
    return spiking_mlp(layers, head, lif, attrs, "action")


def random_snn(seed: int, cuba: bool, recurrent: bool):
    """A seeded random float graph: 5 -> 12 -> 10 -> 3, CubaLIF or LIF, optional recurrence."""
    from snncompile.ir import ops
    from snncompile.ir.graph import Graph

    rng = np.random.default_rng(seed)
    sizes = [5, 12, 10]
    graph = Graph(policy_attrs(8, 5, 3, {"kind": "snn", "network": "actor", "file": "r"}))
    prev = graph.add("obs", ops.Input(5))
    for i, (a, b) in enumerate(zip(sizes, sizes[1:]), start=1):
        prev = graph.add(f"fc{i}", ops.Dense(rng.normal(0, 0.8, (b, a)), rng.normal(0.3, 0.2, b)),
                         prev)
        neuron = ops.CubaLIF(b, 0.7, 0.9, 1.0) if cuba else ops.LIF(b, 0.9, 1.0)
        prev = graph.add(f"lif{i}", neuron, prev)
    if recurrent:
        graph.add("rec2", ops.Dense(rng.normal(0, 0.3, (10, 10)), np.zeros(10)), [("lif2", 1)])
        graph.connect("rec2", "lif2")
    graph.add("rate", ops.RateReadout(10), "lif2")
    graph.add("head", ops.Dense(rng.normal(0, 0.5, (3, 10)), np.zeros(3)), "rate")
    graph.add("action", ops.Output(3), "head")
    return graph


HOVER_W = math.sqrt(GRAVITY / (4 * NOMINAL.k_w))


def steady_command(w: float) -> float:
    """U whose steady-state motor speed is w (inverse of eq. 5)."""
    y = ((w - NOMINAL.w_min) / (NOMINAL.w_max - NOMINAL.w_min)) ** 2
    k = NOMINAL.k_l
    return (-(1 - k) + math.sqrt((1 - k) ** 2 + 4 * k * y)) / (2 * k)


def hover_command() -> float:
    """U that holds the motors at the hover speed."""
    return steady_command(HOVER_W)
