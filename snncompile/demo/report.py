"""The demo's report: the table as Markdown and JSON, written atomically into report/."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from snncompile.atomic import write_text

COLUMNS = ("policy", "backend", "target", "reward", "crash %", "gates", "speed (m/s)",
           "max |a - a_float|", "synops / step", "spikes / step", "energy / step",
           "latency / step", "max rate")


def si(value: float | None, unit: str) -> str:
    """A value with its SI prefix, three significant digits: 564 nJ, 60.3 uJ ("-" for None)."""
    if value is None:
        return "-"
    for factor, prefix in ((1e-9, "n"), (1e-6, "u"), (1e-3, "m"), (1.0, "")):
        if abs(value) < factor * 999.5:  # what rounds to 1000 takes the next prefix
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
            si(h.get("energy_j"), "J"), si(h.get("latency_s"), "s"),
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


def _delta(row, ref, key: str, se_key: str) -> tuple[float, float]:
    """(row - reference, the standard error of that difference: the two SEs in quadrature)."""
    a, b = row.flight, ref.flight
    # a standard error is None for a single episode: taken as 0 (no spread to judge by)
    return a[key] - b[key], float(np.hypot(a.get(se_key) or 0.0, b.get(se_key) or 0.0))


def _flies(row, ref) -> str:
    """Reward and crash deltas against float, flagged where a drop exceeds its SE."""
    reward, reward_se = _delta(row, ref, "mean_reward", "sem_reward")
    crash, crash_se = _delta(row, ref, "crash_rate", "crash_rate_se")
    worse = (-reward > reward_se) or (crash > crash_se)
    text = (f"reward {row.flight['mean_reward']:.2f} ({reward:+.2f} +- {reward_se:.2f}), "
            f"crashes {row.flight['crash_rate']:.0f} % ({crash:+.0f} +- {crash_se:.0f} pp)")
    return f"**{text}: worse than float beyond its standard error**" if worse else \
        f"{text}: within its standard error of float"


def _same_flight(rows) -> list[list]:
    """Rows grouped by identical flights (bit-identical backends fly the same episodes)."""
    groups: dict = {}
    for row in rows:
        key = tuple(row.flight.get(k) for k in ("mean_reward", "crash_rate", "mean_gates"))
        groups.setdefault(key, []).append(row)
    return list(groups.values())


def _speed_and_energy(rows) -> list[str]:
    parts = []
    for row in rows:
        h = row.hardware
        if "latency_s" not in h:
            continue
        guaranteed = h.get("guaranteed_control_hz")
        rate = f"{h['max_control_hz']:,.0f} Hz at the mean" + (
            f", {guaranteed:,.0f} Hz guaranteed (its worst case)" if guaranteed else "")
        parts.append(f"{row.backend} on {row.target}: {si(h['latency_s'], 's')} per step "
                     f"({rate}), {si(h['energy_j'], 'J')} per inference")
    return parts


def _against_the_ann(rows) -> str:
    """Each SNN against the ANN on the same MCU (its cheapest MCU form): the ratio on the
    Cortex-M7 and the range over the Loihi rows."""
    ann = [r for r in rows if r.policy == "ann" and "energy_j" in r.hardware]
    if not ann:
        return ""
    best = min(ann, key=lambda r: r.hardware["energy_j"])
    base, lines = best.hardware["energy_j"], []
    for policy in dict.fromkeys(r.policy for r in rows if r.policy != "ann"):
        mine = [r for r in rows if r.policy == policy and "energy_j" in r.hardware]
        mcu = [r.hardware["energy_j"] / base for r in mine if r.backend == "c"]
        chip = [base / r.hardware["energy_j"] for r in mine if r.backend.startswith("chip")]
        parts = [f"{m:.2f}x its energy on the Cortex-M7" for m in mcu]
        if chip:
            low, high = f"{min(chip):,.0f}", f"{max(chip):,.0f}"
            parts.append(f"{low if low == high else f'{low}-{high}'}x less on the mesh chips")
        if parts:
            lines.append(f"{policy} {' and '.join(parts)}")
    return (f"Against the ANN on the Cortex-M7 ({best.target}, "
            f"{si(base, 'J')} per inference): " + "; ".join(lines) + ". (Loihi: dynamic "
            "energy only, no static power; loihi2 priced with Loihi 1's figures, an estimate. "
            "The MCU: the whole CPU at 0.85 nJ per cycle, an estimate.)")


def cost_table(rows) -> list[str]:
    """Every SNN beside the int8 ANN on the same MCU (instructions mean and worst case,
    latency, energy) and on Loihi beside both: Markdown lines, empty without MCU figures."""
    mcu = [r for r in rows if "instructions" in r.hardware]
    ann = next((r for r in mcu if r.policy == "ann" and r.target == "cortex-m7"), None)
    if ann is None:
        return []
    base = ann.hardware["energy_j"]
    lines = ["| policy | where | instructions / step: mean, worst case | latency / step | "
             "guaranteed rate | energy / step | energy vs the int8 ANN on the MCU |",
             "|---|---|---|---|---|---|---|"]
    for row in mcu + [r for r in rows if r.backend == "chip (aligned)"]:
        h = row.hardware
        ins = (f"{h['instructions']:,.0f}, {h.get('instructions_worst_case', 0):,.0f}"
               if "instructions" in h else "-")
        rate = h.get("guaranteed_control_hz")
        lines.append(f"| {row.policy} | {row.backend} on {row.target} | {ins} | "
                     f"{si(h['latency_s'], 's')} | {f'{rate:,.0f} Hz' if rate else '-'} | "
                     f"{si(h['energy_j'], 'J')} | {h['energy_j'] / base:.3g}x |")
    return ["### What each costs, against the int8 ANN on the Cortex-M7\n", *lines, ""]


def target_training_table(rows, trained: dict) -> list[str]:
    """Per target and backend: the base policy compiled after training (post-training
    quantization) beside the policy trained for that target (train --target), each against the
    base policy's float graph: Markdown lines, empty without target-trained rows."""
    lines = []
    for name, (target, base) in trained.items():
        ref = next((r for r in rows if (r.policy, r.backend, r.target) ==
                    (base, "numpy", "float")), None)
        mine = [r for r in rows if r.policy == name and r.target == target]
        for row in mine:
            post = next((r for r in rows if (r.policy, r.backend, r.target) ==
                         (base, row.backend, target)), None)
            if ref is None or post is None:
                continue
            lines.append(f"| {target} | {row.backend} | {_loss_cell(post, ref)} | "
                         f"{name}: {_loss_cell(row, ref)} |")
    if not lines:
        return []
    return ["### Post-training quantization against training for the target\n",
            "Loss = the float graph's reward - the compiled one's (+- the two standard errors "
            "in quadrature), the same seeded episodes; `train --target` trains under the "
            "target's reset, integer decay and weight grid (and its hardware timing for a "
            "`_hw` policy), so compiling it approximates nothing.\n",
            "| target | backend | post-training | target-trained |", "|---|---|---|---|",
            *lines, ""]


def _loss_cell(row, ref) -> str:
    reward, se = _delta(row, ref, "mean_reward", "sem_reward")
    return (f"{row.flight['mean_reward']:.2f} (loss {-reward:+.2f} +- {se:.2f}), "
            f"{row.flight['crash_rate']:.1f} % crashes")


def verdict_paragraphs(rows) -> list[str]:
    """Per policy, in words: does each target still fly (against the float graph, with
    standard errors), how fast, at what energy; then every SNN against the ANN."""
    out = []
    for policy in dict.fromkeys(r.policy for r in rows):
        mine = [r for r in rows if r.policy == policy]
        ref = next((r for r in mine if r.backend == "numpy" and r.target == "float"), None)
        if ref is None:
            continue
        flights = [f"{' = '.join(f'{r.backend} ({r.target})' for r in group)}: "
                   f"{_flies(group[0], ref)}"
                   for group in _same_flight([r for r in mine if r.target != "float"])]
        text = [f"**{policy}** (float graph: reward {ref.flight['mean_reward']:.2f} +- "
                f"{ref.flight.get('sem_reward') or 0:.2f}, crashes "
                f"{ref.flight['crash_rate']:.0f} %). Does it still fly? " + "; ".join(flights)
                + "."]
        fast = _speed_and_energy(mine)
        if fast:
            text.append("How fast, at what energy: " + "; ".join(fast) + ".")
        out.append(" ".join(text) + "\n")
    ann = _against_the_ann(rows)
    return out + ([ann + "\n"] if ann else [])


def markdown(rows, episodes: int, mcu_note: str, trained: dict | None = None) -> str:
    """The table, with what was flown and how to read it."""
    head = ["# snncompile demo: does it still fly, how fast, at what energy?\n",
            f"## Verdict ({episodes} episodes a row; +- one standard error)\n",
            *verdict_paragraphs(rows), *cost_table(rows),
            *target_training_table(rows, trained or {}), "## How the figures were made\n",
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
              "rate = the highest control rate the target's latency allows. A `max |a - "
              "a_float|` near 1 means that at some step the integer policy applies a quite "
              "different command (one motor, one step, open loop); whether that matters is "
              "what the flight deltas in the verdict say.\n",
              "Lowering (torch vs the compiled float graph):\n", *verdicts(rows), ""]
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in rows]
    return "\n".join(head + legend + lines) + "\n"


def write(rows, out: Path, episodes: int, mcu_note: str, pictures: list[Path],
          frontier: Path | None = None, trained: dict | None = None) -> list[Path]:
    """report.md and report.json in out (with the energy-aware frontier's table and picture
    when a `snncompile frontier` result folder is given); returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(rows, episodes, mcu_note, trained)
    text += "\n" + "\n".join(f"![{p.stem}]({p.name})" for p in pictures) + "\n"
    if frontier is not None and (frontier / "frontier.md").is_file():
        import shutil

        shutil.copyfile(frontier / "frontier.png", out / "frontier.png")
        section = (frontier / "frontier.md").read_text().replace("# ", "## ", 1)
        text += (f"\n{section}\n(from {frontier.name}/ of the policies' training folder, "
                 "`snncompile frontier`)\n\n![frontier](frontier.png)\n")
    md = write_text(out / "report.md", text)
    data = {"episodes": episodes, "rows": [asdict(r) for r in rows],
            "pictures": [p.name for p in pictures]}
    js = write_text(out / "report.json", json.dumps(data, indent=2) + "\n")
    return [md, js]
