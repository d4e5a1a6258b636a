"""The MCU comparison of the C backend issue, from one run: the shipped policies as emitted C on
the emulated Cortex-M7 (QEMU mps2-an500), instructions per control step, and the arithmetic.

    python examples/mcu_table.py [--out examples/mcu/table.json] [--variants NAME ...]

Variants: SNN C = 10 and C = 5 on the integer target cortex-m7 (compiled here with the default
50 calibration episodes), the float SNN C = 10 (event-driven float32), the naive dense port of
the float SNN (every layer dense over every input, every cycle: the paper-style firmware), the
ANN in float32 and the ANN in int8 (cortex-m7: per-channel int8 weights, CMSIS-NN-style SMLAD
kernels).

The kernel figures come from one least-squares fit over the self-test steps of both integer
SNNs: instructions of a step = a synops + b spikes + c neuron updates + d, with the synaptic
ops and spikes of each step counted by the host build, neuron updates = C x neurons (the two
policies differ in C, which separates c from d) and d the per-step part (layer 1 on the FPU,
the injection, the head, the call).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from snncompile.backends import numpy_ref
from snncompile.backends.c import mcu
from snncompile.backends.c.emit import emit_c
from snncompile.backends.c.host import HostPolicy, selftest_cases, write_sources
from snncompile.flight.evaluate import calibration_observations
from snncompile.integer.placement import place
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import CORTEX_M7
from snncompile.lower import lower_sb3_zip

POLICIES = Path(__file__).parent / "policies"


def _integer(policy: str):
    graph = lower_sb3_zip(POLICIES / f"{policy}.zip")
    obs = calibration_observations(numpy_ref.make_controller(graph), 50)
    return place(quantize(graph, CORTEX_M7, obs)[0], CORTEX_M7)


VARIANTS = ("snn_c10_int", "snn_c5_int", "snn_c5_energy_m7_int", "snn_c10_float",
            "snn_c10_float_dense", "ann", "ann_int8")


def variants(names: tuple[str, ...] = VARIANTS) -> dict:
    """(graph, dense) of each named variant, built only for the names asked for."""
    make = {"snn_c10_int": lambda: (_integer("snn_c10"), False),
            "snn_c5_int": lambda: (_integer("snn_c5"), False),
            "snn_c5_energy_m7_int": lambda: (_integer("snn_c5_energy_m7"), False),
            "snn_c10_float": lambda: (lower_sb3_zip(POLICIES / "snn_c10.zip"), False),
            "snn_c10_float_dense": lambda: (lower_sb3_zip(POLICIES / "snn_c10.zip"), True),
            "ann": lambda: (lower_sb3_zip(POLICIES / "ann.zip"), False),
            "ann_int8": lambda: (_integer("ann"), False)}
    return {name: make[name]() for name in names}


def counts_each_step(graph, files, obs) -> tuple[list[int], list[int]]:
    """(spikes, synaptic ops) of every self-test step, from the host build's counters."""
    policy, spikes, synops, before = HostPolicy(graph, files), [], [], (0, 0)
    for row in obs:
        policy.step_batch(row[None])
        total = policy.counters()
        spikes.append(total[0] - before[0])
        synops.append(total[1] - before[1])
        before = total
    return spikes, synops


def measure(graph, dense: bool) -> dict:
    obs, expected = selftest_cases(graph, 32)
    files = emit_c(graph, obs, expected, dense_spikes=dense)
    with tempfile.TemporaryDirectory() as tmp:
        write_sources(files, Path(tmp))
        result = mcu.report(tmp)
    spikes, synops = counts_each_step(graph, files, obs)
    neurons = sum(graph.op(n).size for n in graph.neuron_nodes())
    result.update(synops_per_step=float(np.mean(synops)), spikes_per_step=float(np.mean(spikes)),
                  neuron_updates_per_step=neurons * graph.cycles,
                  steps=[{"instructions": i, "synops": o, "spikes": k}
                         for i, o, k in zip(result.pop("instructions_each_step"), synops, spikes)])
    return result


def kernel_fit(rows: list[dict]) -> dict:
    """Instructions per synaptic op, per spike, per neuron update and per step, jointly over
    the steps of the given variants; with the fit's largest residual."""
    design, measured = [], []
    for row in rows:
        for step in row["steps"]:
            design.append([step["synops"], step["spikes"], row["neuron_updates_per_step"], 1.0])
            measured.append(step["instructions"])
    design, measured = np.array(design, float), np.array(measured, float)
    coef, *_ = np.linalg.lstsq(design, measured, rcond=None)
    residual = np.abs(design @ coef - measured).max()
    return {"per_synop": float(coef[0]), "per_spike": float(coef[1]),
            "per_neuron_update": float(coef[2]), "per_step": float(coef[3]),
            "max_residual_instructions": float(residual), "steps_fitted": len(measured)}


def main(out: Path, names: tuple[str, ...] = VARIANTS) -> dict:
    """Measure the named variants; the kernel fit needs both integer SNNs."""
    table = {name: measure(graph, dense) for name, (graph, dense) in variants(names).items()}
    if {"snn_c10_int", "snn_c5_int"} <= table.keys():
        table["kernel_fit"] = kernel_fit([table["snn_c10_int"], table["snn_c5_int"]])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(table, indent=2) + "\n")
    for name, row in table.items():
        if name != "kernel_fit":
            print(f"{name:>20}: {row['instructions_per_step']:>9.0f} instructions/step "
                  f"(min {row['instructions_min']:.0f}, max {row['instructions_max']:.0f}, "
                  f"worst case {row['instructions_worst_case']:.0f}), "
                  f"{row['synops_per_step']:>7.0f} synops, {row['spikes_per_step']:>5.0f} "
                  f"spikes, max {row['max_control_hz']:>6.0f} Hz (guaranteed "
                  f"{row['guaranteed_control_hz']:.0f} Hz), self-test {row['verdict']}")
    fit = table.get("kernel_fit")
    if fit is None:
        return table
    print(f"kernels (integer SNNs, {fit['steps_fitted']} steps): {fit['per_synop']:.2f} per "
          f"synaptic op, {fit['per_neuron_update']:.2f} per neuron update, "
          f"{fit['per_spike']:.1f} per spike, {fit['per_step']:.0f} per step "
          f"(largest residual {fit['max_residual_instructions']:.0f})")
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "mcu" / "table.json")
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS),
                        help="variants to measure (default: all; the kernel fit needs "
                        "snn_c10_int and snn_c5_int)")
    args = parser.parse_args()
    main(args.out, tuple(args.variants))
