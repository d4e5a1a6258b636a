"""`snncompile bench sim`'s cross-simulator part: SANA-FE (pip package sanafe) and the chip
model on the same networks and the same inputs, each network's synaptic events per second
in both, in one run (interleaved repeats, best of each kept).

Networks: the shipped SNN C = 10 compiled for loihi2 on 100 in-flight observations; a
20-300-300-300-4 MLP of seeded weights, 20 neurons a core (45 cores on 12 tiles), on 100
seeded observations; the NIR paper's N-MNIST network in Norse's one-bit reading compiled for
loihi1 (14 cores with its input-event generators) on 20 seeded 30-step event streams. Both
simulators run hardware timing (a message takes a timestep) over C timesteps; the synaptic
events are the chip model's count, which equals SANA-FE's work on these networks
(tests/test_sanafe.py: the same spikes, messages and hops). SANA-FE runs its simple timing
model without traces (its fastest), and once with the spike and message traces the bridge
reads to compare; ours runs its C kernel (the `engine` field says which ran), energy and
latency included (best of 20 calls a repeat: its runs take milliseconds, SANA-FE's
seconds)."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from snncompile.backends.loihi.sim import Simulator
from snncompile.integer.placement import place
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import LOIHI2

NIR_CNN = Path(__file__).resolve().parents[2] / "tests" / "nir_paper" / "cnn_sinabs.nir"
STREAMS = 20  # N-MNIST event streams in flight (the shipped policy: 100 observations)


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _row(name: str, graph, profile, inputs, theirs, repeats: int, events: bool) -> dict:
    """One network: our kernel and SANA-FE on the same inputs, interleaved; `theirs(traces)`
    runs SANA-FE (with traces: as the bridge runs it to compare spikes and messages)."""
    sim = Simulator(graph, profile, timing="hardware", window="truncate",
                    event_inputs="chip" if events else "host")
    synops = sim.run(inputs, record=()).hardware["total"]["synaptic_ops"]
    ours, sanafe = float("inf"), float("inf")
    for _ in range(repeats):
        ours = min(ours, _best(lambda: sim.run(inputs, record=()), 20))
        sanafe = min(sanafe, _best(lambda: theirs(False), 1))
    traced = _best(lambda: theirs(True), 1)
    return {"network": name, "target": profile.name, "cores_used": len(sim.chip.cores),
            "engine": "c" if sim.kernel else f"python ({sim.kernel_reason})",
            "inputs": list(np.shape(inputs)), "synaptic_events": int(synops),
            "sanafe_s": sanafe, "ours_s": ours, "sanafe_synops_per_s": synops / sanafe,
            "ours_synops_per_s": synops / ours, "speedup_vs_sanafe": sanafe / ours,
            "sanafe_with_traces_s": traced, "speedup_vs_sanafe_with_traces": traced / ours}


def shipped(int_graph, obs: np.ndarray, repeats: int) -> dict:
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip, injected_currents

    chip, injected = SanafeChip(int_graph), injected_currents(int_graph, obs)
    return _row("shipped SNN C = 10", int_graph, LOIHI2, obs,
                lambda traces: chip.run(injected, traces=traces), repeats, events=False)


def mlp_45_cores(repeats: int) -> dict:
    from snncompile.backends.loihi.bench import synthetic_mlp
    from snncompile.backends.loihi.sanafe_bridge import SanafeChip, injected_currents

    profile = replace(LOIHI2, neurons_per_core=20)
    obs = np.random.default_rng(1).normal(0, 1, (100, 20))  # 100 in flight, as the shipped
    graph = place(quantize(synthetic_mlp(-0.05, width=300, layers=3), profile, obs)[0], profile)
    chip, injected = SanafeChip(graph, profile), injected_currents(graph, obs)
    return _row("MLP 20-300-300-300-4, 20 neurons a core", graph, profile, obs,
                lambda traces: chip.run(injected, traces=traces), repeats, events=False)


def nmnist(repeats: int) -> dict:
    import warnings

    from snncompile.backends.loihi.sanafe_bridge import SanafeChip
    from snncompile.integer.targets import LOIHI1
    from snncompile.ir.nir_io import import_nir

    rng = np.random.default_rng(5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the convention's assumptions, said by `nir import`
        graph = import_nir(NIR_CNN, convention="norse")
        calibration = (rng.random((4, 30, 2312)) < 0.05) * 1.0
        graph = place(quantize(graph, LOIHI1, calibration)[0], LOIHI1)
    streams = (rng.random((STREAMS, 30, 2312)) < 0.05).astype(np.float64)
    streams[:, 0] = 0  # SanafeChip.run_events: a stream starts empty
    chip = SanafeChip(graph)
    return _row("N-MNIST CNN (cnn_sinabs.nir, Norse reading)", graph, LOIHI1, streams,
                lambda traces: chip.run_events(streams, traces=traces), repeats, events=True)


def sanafe_comparison(int_graph, obs: np.ndarray, repeats: int, bar=None) -> dict:
    """Per network, both simulators' synaptic events per second, or why SANA-FE did not run."""
    try:
        import sanafe  # noqa: F401
    except ImportError:
        return {"skipped": "the package sanafe is not installed (pip install sanafe)"}
    rows = []
    for label, case in (("shipped", lambda: shipped(int_graph, obs, repeats)),
                        ("45-core MLP", lambda: mlp_45_cores(repeats)),
                        ("N-MNIST", lambda: nmnist(repeats))):
        if bar is not None:
            bar.set_postfix_str(f"SANA-FE and ours: {label}")
        rows.append(case())
        if bar is not None:
            bar.update()
    return {"sanafe_version": _version(), "timing": "hardware, C timesteps (truncate); "
            "SANA-FE's simple model, no traces", "networks": rows,
            "least_speedup_vs_sanafe": min(r["speedup_vs_sanafe"] for r in rows)}


def _version() -> str:
    from importlib.metadata import version

    return version("sanafe")
