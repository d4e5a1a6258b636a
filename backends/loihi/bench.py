"""`snncompile bench sim`: synaptic events per second of the chip simulator and of the integer
reference on the same work, in the same run (interleaved repeats, best of each kept).

Cases: the shipped SNN C = 10 compiled for loihi2 on in-flight observations (batch 100 and 1),
a large synthetic network (four layers of 4096 LIF neurons, seeded random weights, two
activity levels) placed over many cores of a multi-chip loihi2 profile (the cores one chip
lacks are stated in the output), and SANA-FE against the chip model on three networks
(bench_sanafe.py)."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from snncompile.backends import numpy_ref
from snncompile.backends.loihi.sim import Simulator
from snncompile.flight.evaluate import calibration_observations, fly_episodes
from snncompile.integer.placement import place
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import LOIHI2
from snncompile.lower import lower_sb3_zip
from snncompile.lower.builders import policy_attrs, spiking_mlp

SHIPPED = Path(__file__).resolve().parents[2] / "examples" / "policies" / "snn_c10.zip"
MULTI_CHIP = replace(LOIHI2, name="loihi2", cores_per_chip=4 * 128)  # four chips' worth


def _best_seconds(fn, repeats: int, calls: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def _compare(sim: Simulator, graph, obs: np.ndarray, repeats: int, calls: int) -> dict:
    """Simulator and numpy-int on the same batch: interleaved, best of `repeats` each."""
    interpreter = numpy_ref.Interpreter(graph)
    synops = sim.run(obs, record=()).hardware["total"]["synaptic_ops"]
    chip, ref = float("inf"), float("inf")
    for _ in range(repeats):
        chip = min(chip, _best_seconds(lambda: sim.run(obs, record=()), 1, calls))
        ref = min(ref, _best_seconds(lambda: interpreter.run(obs, record=()), 1,
                                     max(1, calls // 4)))
    return {"batch": int(obs.shape[0]), "synops_per_control_step": synops / obs.shape[0],
            "synops_per_s": synops / chip, "numpy_int_synops_per_s": synops / ref,
            "speedup_vs_numpy_int": ref / chip,
            "control_steps_per_s": obs.shape[0] / chip,
            "numpy_int_control_steps_per_s": obs.shape[0] / ref}


def shipped_setup() -> tuple:
    """(the shipped SNN C = 10 compiled for loihi2, 100 in-flight observations)."""
    graph = lower_sb3_zip(SHIPPED)
    calibration = calibration_observations(numpy_ref.make_controller(graph), 20)
    int_graph = place(quantize(graph, LOIHI2, calibration)[0], LOIHI2)
    _, seen = fly_episodes(numpy_ref.make_int_controller(int_graph), 100, seed=1,
                           record_obs=20_000)
    return int_graph, seen[-100:]  # late in flight: drones at speed through the track


def shipped_policy(repeats: int, int_graph, obs: np.ndarray) -> dict:
    """The shipped SNN C = 10 on loihi2, in-flight observations."""
    sim = Simulator(int_graph, LOIHI2)
    return {"policy": SHIPPED.name, "target": "loihi2", "cores_used": len(sim.chip.cores),
            "kernel": "c" if sim.kernel else f"python ({sim.kernel_reason})",
            "batch_100": _compare(sim, int_graph, obs, repeats, 20),
            "batch_1": _compare(sim, int_graph, obs[:1], repeats, 200)}


def synthetic_mlp(bias: float, width: int = 4096, layers: int = 4, seed: int = 0):
    """A float spiking MLP 20 - width x layers - 4 (seeded normal weights, one bias for all,
    subtract reset, C = 10): the benchmark's large networks and the multi-tile comparisons."""
    rng = np.random.default_rng(seed)
    sizes = [20] + [width] * layers
    weights = [(rng.normal(0, 1.5 / np.sqrt(a), (b, a)), np.full(b, bias))
               for a, b in zip(sizes, sizes[1:])]
    head = (rng.normal(0, 0.05, (4, width)), np.zeros(4))
    attrs = policy_attrs(10, 20, 4, {"kind": "snn", "network": "actor", "file": "synthetic"})
    return spiking_mlp(weights, head, dict(beta=0.9, threshold=1.0, reset="subtract",
                                           reset_timing="delayed"), attrs, "action")


def large_network(repeats: int, batch: int = 4, bar=None) -> list[dict]:
    """Four layers of 4096 neurons at two activity levels, split over cores."""
    rows = []
    rng = np.random.default_rng(1)
    for bias in (-0.4, -0.05):  # about 7 % and 18 % of neuron-timesteps spike
        if bar is not None:
            bar.set_postfix_str(f"4 x 4096 LIF, bias {bias}")
        graph = synthetic_mlp(bias)
        obs = rng.normal(0, 1, (batch, 20))
        int_graph = place(quantize(graph, MULTI_CHIP, obs)[0], MULTI_CHIP)
        sim = Simulator(int_graph, MULTI_CHIP)
        spikes = sum(r.sum() for r in numpy_ref.run(int_graph, obs).spikes.values())
        neurons = sum(int_graph.op(n).size for n in int_graph.neuron_nodes())
        row = {"layers": "4 x 4096 LIF", "bias": bias, "cores_used": len(sim.chip.cores),
               "chips_needed": -(-len(sim.chip.cores) // LOIHI2.cores_per_chip),
               "activity": float(spikes / (neurons * graph.cycles * batch))}
        row.update(_compare(sim, int_graph, obs, repeats, 2))
        rows.append(row)
        if bar is not None:
            bar.update()
    return rows


def bench_sim(repeats: int = 3, large: bool = True, sanafe: bool = True) -> dict:
    """The benchmark's JSON-ready result; a progress bar per case on stderr. `sanafe`: also
    SANA-FE against the chip model on three networks (bench_sanafe.py)."""
    from tqdm import tqdm

    from snncompile.backends.loihi.bench_sanafe import sanafe_comparison

    with tqdm(total=1 + 2 * large + 3 * sanafe, desc="bench sim", unit="case") as bar:
        bar.set_postfix_str("shipped SNN C = 10: compile, fly, time")
        int_graph, obs = shipped_setup()
        result = {"shipped": shipped_policy(repeats, int_graph, obs)}
        bar.update()
        if large:
            result["large_network"] = large_network(repeats, bar=bar)
        if sanafe:
            result["sanafe"] = sanafe_comparison(int_graph, obs, repeats, bar=bar)
    shipped = result["shipped"]["batch_100"]
    result.update(synops_per_s=shipped["synops_per_s"],
                  numpy_int_synops_per_s=shipped["numpy_int_synops_per_s"],
                  speedup_vs_numpy_int=shipped["speedup_vs_numpy_int"],
                  control_steps_per_s_batch_100=shipped["control_steps_per_s"],
                  control_steps_per_s_batch_1=result["shipped"]["batch_1"]["control_steps_per_s"])
    return result
