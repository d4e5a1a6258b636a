"""The demo's report: the table as Markdown and JSON, written atomically into report/."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from snncompile.atomic import write_text

COLUMNS = ("policy", "backend", "target", "reward", "crash %", "gates", "speed (m/s)",
           "max |a - a_float|", "synops / step", "spikes / step", "energy / step",
           "latency / step", "max rate")


def _si(value: float | None, unit: str) -> str:
    if value is None:
        return "-"
    for factor, prefix in ((1e-9, "n"), (1e-6, "u"), (1e-3, "m"), (1.0, "")):
        if abs(value) < factor * 1000:
            return f"{value / factor:.3g} {prefix}{unit}"
    return f"{value:.3g} {unit}"


def _cells(row) -> list[str]:
    f, h = row.flight, row.hardware
    rate = h.get("max_control_hz")
    return [row.policy, row.backend, row.target, f"{f['mean_reward']:.2f}",
            f"{f['crash_rate']:.1f}", f"{f['mean_gates']:.1f}", f"{f['mean_speed']:.2f}",
            "-" if row.agreement is None else f"{row.agreement:.2g}",
            f"{h['synops']:,.0f}" if "synops" in h else "-",
            f"{h['spikes']:,.0f}" if "spikes" in h else "-",
            _si(h.get("energy_j"), "J"), _si(h.get("latency_s"), "s"),
            f"{rate:,.0f} Hz" if rate else "-"]


AGREEMENT_TOLERANCE = 1e-5  # float32 torch vs the float64 graph: rounding only


def verdicts(rows) -> list[str]:
    """Per policy: does the compiled float graph compute what the torch policy computes?"""
    lines = []
    for row in rows:
        if row.backend == "torch":
            ok = row.agreement is not None and row.agreement <= AGREEMENT_TOLERANCE
            lines.append(f"- {row.policy}: {'PASS' if ok else 'FAIL'}, the compiled float graph "
                         f"and the torch policy differ by at most {row.agreement:.2g} "
                         f"(tolerance {AGREEMENT_TOLERANCE:g}) on 500 in-flight observations")
    return lines


def markdown(rows, episodes: int, mcu_note: str) -> str:
    """The table, with what was flown and how to read it."""
    head = ["# snncompile demo: does it still fly, how fast, at what energy?\n",
            f"Every shipped policy on every backend and target over the same {episodes} seeded "
            "episodes (paper start box, nominal parameters, deterministic actions); a small "
            "sample: rerun with `--episodes` for tighter figures. `max |a - a_float|` is the "
            "largest action difference from the float64 reference on 500 in-flight "
            "observations (the commands the env applies, clipped to [-1, 1]). Hardware figures "
            "are per control step (one inference): the Loihi "
            "simulator's counters and energy model (Davies 2018 table for loihi1, a labelled "
            "estimate for loihi2; host transfers included), and the Cortex-M7 under QEMU "
            "(instructions at CPI 1, 480 MHz, 0.85 nJ per cycle, an estimate). Loihi "
            "hardware timing delays every layer hop by one timestep, as the chip does, so its "
            f"flight differs from aligned timing by design. {mcu_note}\n"]
    legend = ["Columns: reward = mean episode reward; crash % of episodes; gates passed per "
              "episode; mean speed in m/s; energy in J and latency in s per control step; max "
              "rate = the highest control rate the target's latency allows.\n",
              "Verdicts (torch vs compiled):\n", *verdicts(rows), ""]
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in rows]
    return "\n".join(head + legend + lines) + "\n"


def write(rows, out: Path, episodes: int, mcu_note: str, pictures: list[Path]) -> list[Path]:
    """report.md and report.json in out; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(rows, episodes, mcu_note)
    text += "\n" + "\n".join(f"![{p.stem}]({p.name})" for p in pictures) + "\n"
    md = write_text(out / "report.md", text)
    data = {"episodes": episodes, "rows": [asdict(r) for r in rows],
            "pictures": [p.name for p in pictures]}
    js = write_text(out / "report.json", json.dumps(data, indent=2) + "\n")
    return [md, js]
