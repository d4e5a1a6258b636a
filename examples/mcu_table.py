"""The MCU comparison of the C backend issue, from one run: the shipped policies as emitted C on
the emulated Cortex-M7 (QEMU mps2-an500), instructions per control step, and the arithmetic.

    python examples/mcu_table.py [--out examples/mcu/table.json]

Variants: SNN C = 10 and C = 5 on the integer target cortex-m7 (compiled here with the default
50 calibration episodes), the float SNN C = 10 (event-driven float32), the naive dense port of
the float SNN (every layer dense over every input, every cycle: the paper-style firmware) and
the ANN. For each, a least-squares fit of the per-step instruction counts against the per-step
synaptic operations (counted by the host build) splits the cost into instructions per synaptic
op and a fixed part per step (neuron updates, layer 1, the head).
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


def variants() -> dict:
    float_c10 = lower_sb3_zip(POLICIES / "snn_c10.zip")
    return {"snn_c10_int": (_integer("snn_c10"), False), "snn_c5_int": (_integer("snn_c5"), False),
            "snn_c10_float": (float_c10, False), "snn_c10_float_dense": (float_c10, True),
            "ann": (lower_sb3_zip(POLICIES / "ann.zip"), False)}


def synops_each_step(graph, files, obs) -> list[int]:
    """Synaptic ops of every self-test step, from the host build's counters."""
    policy, counts, before = HostPolicy(graph, files), [], 0
    for row in obs:
        policy.step_batch(row[None])
        total = policy.counters()[1]
        counts.append(total - before)
        before = total
    return counts


def measure(graph, dense: bool) -> dict:
    obs, expected = selftest_cases(graph, 32)
    files = emit_c(graph, obs, expected, dense_spikes=dense)
    with tempfile.TemporaryDirectory() as tmp:
        write_sources(files, Path(tmp))
        result = mcu.report(tmp)
    synops = synops_each_step(graph, files, obs)
    steps = np.array(result.pop("instructions_each_step"), dtype=float)
    if np.ptp(synops) > 0:
        slope, fixed = np.polyfit(np.array(synops, float), steps, 1)
        result.update(instructions_per_synop=float(slope), fixed_instructions=float(fixed))
    result.update(synops_per_step=float(np.mean(synops)))
    return result


def main(out: Path) -> dict:
    table = {name: measure(graph, dense) for name, (graph, dense) in variants().items()}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(table, indent=2) + "\n")
    for name, row in table.items():
        print(f"{name:>20}: {row['instructions_per_step']:>9.0f} instructions/step, "
              f"{row['synops_per_step']:>7.0f} synops, max {row['max_control_hz']:>6.0f} Hz, "
              f"self-test {row['verdict']}"
              + (f", {row['instructions_per_synop']:.2f}/synop + {row['fixed_instructions']:.0f}"
                 if "instructions_per_synop" in row else ""))
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "mcu" / "table.json")
    main(parser.parse_args().out)
