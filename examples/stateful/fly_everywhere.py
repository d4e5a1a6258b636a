"""A stateful spiking policy (membranes carried across control steps, C = 1) on every backend:
compiled for cortex-m7 and loihi2, flown closed loop on torch, numpy-int, loihi and c (each row
its own episode, the state reset when episodes start), the M7's instructions per control step
counted in QEMU, and a verdict: every backend's mean return within 5 % of torch's.

    python examples/stateful/fly_everywhere.py POLICY.zip [--episodes 100] [--out FILE.json]

Exit status 0 when every backend is within 5 %, 1 otherwise (2: bad input). Every backend flies
the same seeded episodes, so their differences are the compiled policy's, but a return's
spread over episodes still makes few episodes a noisy test: the 5 % is stated for 100; below
that the script says when the standard error of torch's mean exceeds the tolerance.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

TOLERANCE = 0.05  # |backend mean return - torch's| <= 5 % of |torch's|
SNNCOMPILE = [sys.executable, "-m", "snncompile.cli"]


class CommandFailed(Exception):
    """An snncompile step refused the policy (its message says why)."""


def snncompile(*args: str) -> str:
    done = subprocess.run([*SNNCOMPILE, *args], capture_output=True, text=True)
    if done.returncode:
        last = (done.stderr.strip().splitlines() or [f"exit {done.returncode}"])[-1]
        raise CommandFailed(f"snncompile {' '.join(args)}: {last}")
    return done.stdout


def fly(policy: Path, backend: str, episodes: int) -> dict:
    table = json.loads(snncompile("eval", str(policy), "--backend", backend, "--episodes",
                                  str(episodes), "--json"))
    keep = ("mean_reward", "std_reward", "risk_reward", "crash_rate", "mean_gates", "hardware")
    return {k: table[k] for k in keep if k in table}


def m7_instructions(graph: Path, folder: Path) -> dict:
    if not (shutil.which("arm-none-eabi-gcc") and shutil.which("qemu-system-arm")):
        return {"skipped": "needs arm-none-eabi-gcc and qemu-system-arm"}
    snncompile("emit-c", str(graph), "-o", str(folder / "c"))
    report = json.loads(snncompile("mcu", str(folder / "c"), "--json"))
    keep = ("instructions_per_step", "instructions_min", "instructions_max",
            "instructions_worst_case", "flash_bytes", "ram_bytes", "verdict")
    return {k: report[k] for k in keep}


def _bad_input(args) -> str | None:
    import zipfile

    if not args.policy.is_file() or not zipfile.is_zipfile(args.policy):
        return f"{args.policy}: no such policy zip"
    if args.episodes < 1:
        return f"--episodes {args.episodes}: give 1 or more"
    if args.out is not None and not args.out.parent.is_dir():
        return f"--out {args.out}: folder {args.out.parent} does not exist"
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", type=Path)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    problem = _bad_input(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        graphs = {t: tmp / f"{t}.snn" for t in ("cortex-m7", "loihi2")}
        for target, graph in graphs.items():
            snncompile("compile", str(args.policy), "--target", target, "-o", str(graph))
        flights = {"torch": fly(args.policy, "torch", args.episodes),
                   "numpy-int (cortex-m7)": fly(graphs["cortex-m7"], "numpy-int", args.episodes),
                   "c (cortex-m7)": fly(graphs["cortex-m7"], "c", args.episodes),
                   "numpy-int (loihi2)": fly(graphs["loihi2"], "numpy-int", args.episodes),
                   "loihi (loihi2)": fly(graphs["loihi2"], "loihi", args.episodes)}
        mcu = m7_instructions(graphs["cortex-m7"], tmp)
    reference = flights["torch"]["mean_reward"]
    lines, ok = [], True
    sem = flights["torch"]["std_reward"] / args.episodes ** 0.5
    if args.episodes < 100 and sem > TOLERANCE * abs(reference):
        lines.append(f"note: over {args.episodes} episodes torch's mean return has a standard "
                     f"error of {sem:.3g}, more than the {100 * TOLERANCE:g} % tolerance "
                     f"({TOLERANCE * abs(reference):.3g}): the 5 % is stated for 100 episodes")
    for name, table in flights.items():
        off = abs(table["mean_reward"] - reference) / max(abs(reference), 1e-12)
        table["rel_diff_to_torch"] = off
        ok &= off <= TOLERANCE
        lines.append(f"{'PASS' if off <= TOLERANCE else 'FAIL'}: {name:22s} mean return "
                     f"{table['mean_reward']:9.3f} +- {table['std_reward']:.3f}, "
                     f"{100 * off:.2f} % from torch (<= {100 * TOLERANCE:g} %)")
    result = {"policy": str(args.policy), "episodes": args.episodes, "flights": flights,
              "cortex_m7": mcu, "tolerance": TOLERANCE, "verdict": "PASS" if ok else "FAIL"}
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    print("\n".join(lines))
    if "instructions_per_step" in mcu:
        print(f"cortex-m7 (QEMU): {mcu['instructions_per_step']:,.0f} instructions per control "
              f"step (worst case {mcu['instructions_worst_case']:,.0f})")
    print(result["verdict"])
    return 0 if ok else 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except CommandFailed as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
