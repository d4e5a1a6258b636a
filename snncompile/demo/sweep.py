"""`snncompile sweep`: the paper's cycle study in simulation (its Fig. 5 and Tables 3-5).

One SNN per cycle count C and seed is trained (or reused, or resumed) with the paper's PPO
settings, then flown (the float graph, nominal parameters, deterministic) under three
conditions, each with the env's dt set to the control period:
- "100 Hz": the training rate;
- "inference-constrained": a fixed budget of network cycles per second tau (the paper's
  flight controller reached 806-852, its Table 3), so the control rate is tau / C;
- "frequency-constrained": one common control rate for every C (the paper's Table 5).
The Cortex-M7 figures of the emitted integer C (QEMU instructions per step) and the Loihi 2
simulator's latency say which rate each C would allow on those targets. Every (C, seed) task
writes its result.json atomically, so an interrupted sweep continues where it stopped; with
`ray` the tasks run as Ray tasks (a cluster's address, or "local")."""

from __future__ import annotations

import json
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from snncompile.atomic import write_text
from snncompile.errors import SnnCompileError
from snncompile.flight.evaluate import fly_episodes, summarize

PAPER_TAU = 850.0  # network cycles per second on the paper's STM32H743 (Table 3: 806-852)
FLIGHT_KEYS = ("mean_reward", "crash_rate", "mean_gates", "mean_speed")


@dataclass(frozen=True)
class Task:
    """One cycle count and seed of the study."""

    cycles: int
    seed: int
    timesteps: int
    out: str
    episodes: int = 100
    tau: float = PAPER_TAU
    common_hz: float = 333.0
    hardware: bool = True

    @property
    def folder(self) -> Path:
        return Path(self.out) / f"c{self.cycles}_s{self.seed}"


def _trained(task: Task) -> Path:
    """best.zip of the task's run, training or resuming it up to task.timesteps."""
    from snncompile.training.train import train

    state = task.folder / "train_state.json"
    done = json.loads(state.read_text())["num_timesteps"] if state.exists() else 0
    if done < task.timesteps:
        train("snn", task.cycles, task.timesteps, task.folder, seed=task.seed,
              resume=(task.folder / "last.zip").exists())
    return task.folder / "best.zip"


def _fly(graph, episodes: int, hz: float) -> dict:
    from snncompile.backends import numpy_ref

    table = summarize(fly_episodes(numpy_ref.make_controller(graph), episodes, dt=1.0 / hz)[0])
    return {"control_hz": hz, **{k: table[k] for k in FLIGHT_KEYS}}


def _hardware(graph, cycles: int) -> dict:
    """Instructions per step on the emulated Cortex-M7 and latency on simulated Loihi 2."""
    from snncompile.backends import numpy_ref
    from snncompile.backends.c import mcu
    from snncompile.backends.c.emit import emit_c
    from snncompile.backends.c.host import selftest_cases, write_sources
    from snncompile.backends.loihi import LoihiController
    from snncompile.flight.evaluate import calibration_observations
    from snncompile.integer.quantize import quantize
    from snncompile.integer.targets import CORTEX_M7, LOIHI2

    calibration = calibration_observations(numpy_ref.make_controller(graph), 10)
    figures = {}
    if not mcu.missing_tools():
        m7 = quantize(graph, CORTEX_M7, calibration)[0]
        with tempfile.TemporaryDirectory() as tmp:
            write_sources(emit_c(m7, *selftest_cases(m7, 8)), Path(tmp))
            result = mcu.report(tmp)
        figures["cortex_m7"] = {k: result[k] for k in ("instructions_per_step", "est_latency_s",
                                                       "max_control_hz", "selftest_mismatches")}
    loihi = LoihiController(quantize(graph, LOIHI2, calibration)[0])
    loihi(calibration[:200])
    report = loihi.report()
    figures["loihi2"] = {"latency_s": report["latency_per_inference_s"],
                         "energy_j": report["energy_per_inference_j"],
                         "max_control_hz": 1.0 / report["latency_per_inference_s"]}
    return figures


def run_task(task: Task) -> dict:
    """Train (or reuse), evaluate, write result.json; a finished task is read back."""
    from snncompile.lower import lower_sb3_zip

    result_file = task.folder / "result.json"
    if result_file.exists():
        done = json.loads(result_file.read_text())
        if done.get("task") == asdict(task):
            return done  # the same task finished earlier: read back, not redone
    graph = lower_sb3_zip(_trained(task))
    result = {"task": asdict(task), "conditions": {
        "100 Hz": _fly(graph, task.episodes, 100.0),
        "inference-constrained": _fly(graph, task.episodes, task.tau / task.cycles),
        "frequency-constrained": _fly(graph, task.episodes, task.common_hz)}}
    if task.hardware:
        result["hardware"] = _hardware(graph, task.cycles)
    write_text(result_file, json.dumps(result, indent=2) + "\n")
    return result


def _run_all(tasks: list[Task], ray_address: str | None) -> list[dict]:
    if ray_address is None:
        from tqdm import tqdm

        return [run_task(t) for t in tqdm(tasks, desc="sweep", unit="run")]
    try:
        import ray
    except ImportError:
        raise SnnCompileError("--ray needs Ray: pip install snncompile[ray]") from None
    ray.init(address=None if ray_address == "local" else ray_address,
             ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(run_task)
    return ray.get([remote.remote(t) for t in tasks])


def aggregate(results: list[dict]) -> dict:
    """Mean and standard deviation over seeds, per cycle count and condition."""
    by_cycles: dict[int, list[dict]] = {}
    for r in results:
        by_cycles.setdefault(r["task"]["cycles"], []).append(r)
    table = {}
    for cycles, runs in sorted(by_cycles.items()):
        row = {}
        for condition in runs[0]["conditions"]:
            values = {k: [run["conditions"][condition][k] for run in runs] for k in FLIGHT_KEYS}
            row[condition] = {"control_hz": runs[0]["conditions"][condition]["control_hz"],
                              **{k: [float(np.mean(v)), float(np.std(v))]
                                 for k, v in values.items()}}
        row["seeds"] = len(runs)
        row["hardware"] = runs[0].get("hardware", {})
        table[str(cycles)] = row
    return table


def markdown(table: dict, timesteps: int) -> str:
    lines = [f"# Cycle study: {timesteps:,} training steps per run\n",
             "mean +- std over seeds; reward / gates / speed (m/s) / crash %\n",
             "| C | seeds | 100 Hz | inference-constrained | frequency-constrained | "
             "Cortex-M7 max rate | Loihi 2 max rate |", "|---|---|---|---|---|---|---|"]
    for cycles, row in table.items():
        cells = []
        for condition in ("100 Hz", "inference-constrained", "frequency-constrained"):
            c = row[condition]
            cells.append(f"{c['mean_reward'][0]:.1f} +- {c['mean_reward'][1]:.1f} / "
                         f"{c['mean_gates'][0]:.1f} / {c['mean_speed'][0]:.2f} / "
                         f"{c['crash_rate'][0]:.0f} % at {c['control_hz']:.0f} Hz")
        hw = row["hardware"]
        rates = [f"{hw[k]['max_control_hz']:,.0f} Hz" if k in hw else "-"
                 for k in ("cortex_m7", "loihi2")]
        lines.append(f"| {cycles} | {row['seeds']} | " + " | ".join(cells + rates) + " |")
    return "\n".join(lines) + "\n"


def plot(table: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cycles = [int(c) for c in table]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, key, label in zip(axes, ("mean_reward", "mean_gates", "mean_speed"),
                              ("mean reward", "gates per episode", "mean speed (m/s)")):
        for condition in ("100 Hz", "inference-constrained", "frequency-constrained"):
            mean = [table[str(c)][condition][key][0] for c in cycles]
            std = [table[str(c)][condition][key][1] for c in cycles]
            ax.errorbar(cycles, mean, yerr=std, marker="o", capsize=3, label=condition)
        ax.set(xlabel="cycles per control step C", ylabel=label)
    axes[0].legend(fontsize=8)
    fig.suptitle("cycle study (error bars: std over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep(cycles: list[int], seeds: int, timesteps: int, out: Path, episodes: int = 100,
          ray_address: str | None = None, tau: float = PAPER_TAU, common_hz: float = 333.0,
          hardware: bool = True) -> list[Path]:
    """Run (or continue) the study; returns the files written."""
    tasks = [Task(c, s, timesteps, str(out), episodes, tau, common_hz, hardware)
             for c in cycles for s in range(seeds)]
    table = aggregate(_run_all(tasks, ray_address))
    written = [write_text(out / "sweep.json", json.dumps(table, indent=2) + "\n"),
               write_text(out / "sweep.md", markdown(table, timesteps)),
               plot(table, out / "sweep.png")]
    return written
