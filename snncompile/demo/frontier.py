"""`snncompile frontier`: reward against cost for energy-aware training (issue 21).

One run per energy weight W fine-tunes a policy (`train --energy-weight W --init POLICY`;
W = 0 is the init policy itself), each in OUT/snn_c{C}_energy_w{W} and resumable as any
training run. Each point is then measured: the float graph flown over N seeded episodes (mean
reward, its standard error, crashes), the loihi2 graph on the simulated chip (synaptic ops,
spikes, energy and latency per inference on in-flight observations, hardware timing, the
Loihi 2 estimate table) and the cortex-m7 graph on the emulated Cortex-M7 (instructions per
step: mean over the self-test steps and the every-neuron-spiking worst case). The int8 ANN of
`--ann` compiled for cortex-m7 is the baseline the MCU figures are compared with. Points are
cached per policy file (sha256) and episode count, so a rerun only measures what changed
(the W = 0 policy and the ANN are measured each time);
`--ray` measures them as Ray tasks."""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from snncompile.atomic import write_text
from snncompile.errors import SnnCompileError

MCU_SELFTEST_STEPS = 32  # as `snncompile mcu` measures by default
CHIP_SAMPLE = 500  # in-flight observations the loihi2 figures are measured on
MEASURE_METHOD = 3  # bumped when what a point's figures mean changes (cached points re-measured)


def weight_tag(weight: float) -> str:
    """3e-05 -> "3e-5", 0.0001 -> "1e-4" (the folder names of the shipped runs), 1.5e-4 ->
    "1.5e-4": every digit kept, so two weights never share a folder."""
    mantissa, exponent = f"{weight:.12e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


@dataclass(frozen=True)
class Point:
    """One energy weight of the frontier."""

    weight: float
    cycles: int
    init: str
    timesteps: int
    out: str
    episodes: int = 100
    target: str = "loihi2"
    train: bool = True

    @property
    def folder(self) -> Path:
        return Path(self.out) / f"snn_c{self.cycles}_energy_w{weight_tag(self.weight)}"

    def policy(self) -> Path:
        """The point's policy: the init policy for W = 0, else its run's last checkpoint,
        last.zip (trained or resumed up to `timesteps` when `train`). Not best.zip: that is
        the best rollout reward, and an energy-aware run starts from a policy that already
        flies well, so its best reward is often an early checkpoint that has not yet become
        cheaper (W = 3e-4's best.zip was from 1.2 M of 4.1 M steps)."""
        if self.weight == 0:
            return Path(self.init)
        if self.train:
            _train(self)
        last = self.folder / "last.zip"
        if not last.is_file():
            raise SnnCompileError(f"{self.folder}: no last.zip yet (train it, or drop W = "
                                  f"{self.weight:g})")
        return last


def _check_run(point: Point) -> None:
    """A run folder holds the run the point asks for (weight, target, init), or an error."""
    state = point.folder / "train_state.json"
    if point.weight == 0 or not state.exists():
        return
    run = json.loads(state.read_text()).get("run", {})
    asked = {"energy_weight": point.weight, "energy_target": point.target, "init": point.init}
    found = {k: run.get(k) for k in asked}
    if found != asked:
        raise SnnCompileError(f"{point.folder}: a run of {found}, not {asked}; give another "
                              "--out")


def _train(point: Point) -> None:
    from snncompile.training.train import EnergyOptions, steps_done, train

    if steps_done(point.folder) < point.timesteps:
        train("snn", point.cycles, point.timesteps, point.folder,
              resume=(point.folder / "last.zip").exists(),
              energy=EnergyOptions(point.weight, point.target, point.init))


def measure(point: Point) -> dict:
    """The point's flight and cost figures, read back from its cache when the policy and
    episode count are the same."""
    _check_run(point)
    policy = point.policy()
    digest = hashlib.sha256(policy.read_bytes()).hexdigest()
    cache = point.folder / "frontier_point.json"
    key = {"policy": str(policy), "sha256": digest, "episodes": point.episodes,
           "method": MEASURE_METHOD}
    if cache.exists() and json.loads(cache.read_text()).get("key") == key:
        return json.loads(cache.read_text())
    figures = {"key": key, "point": asdict(point), "steps": _steps(point),
               **policy_figures(policy, point.episodes)}
    if point.weight:  # W = 0 is the init policy: nothing of its own to cache in
        write_text(cache, json.dumps(figures, indent=2) + "\n")
    return figures


def _steps(point: Point) -> int:
    from snncompile.training.train import steps_done

    return 0 if point.weight == 0 else steps_done(point.folder)


def policy_figures(policy: Path, episodes: int) -> dict:
    """Flight of the float graph; loihi2 and cortex-m7 costs of its integer graphs."""
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import calibration_observations, fly_episodes, summarize
    from snncompile.lower import lower_sb3_zip

    graph = lower_sb3_zip(policy)
    table = summarize(fly_episodes(numpy_ref.make_controller(graph), episodes, seed=0)[0])
    calibration = calibration_observations(numpy_ref.make_controller(graph), 50)
    return {"flight": {k: table[k] for k in ("mean_reward", "sem_reward", "crash_rate",
                                             "crash_rate_se")},
            "loihi2": _loihi2(graph, calibration, whole_flights(graph)),
            "cortex_m7": mcu_figures(graph, calibration)}


def whole_flights(graph, episodes: int = 50, count: int = CHIP_SAMPLE) -> np.ndarray:
    """`count` observations spread evenly over every step of `episodes` flights of the float
    graph (calibration's 5,000 are the flights' first second, 50 drones x 100 steps, when
    activity is highest: an energy-aware policy's cruise would go unmeasured)."""
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import fly_episodes

    _, seen = fly_episodes(numpy_ref.make_controller(graph), episodes, seed=10_000,
                           record_obs=10**9)
    return seen[np.linspace(0, len(seen) - 1, min(count, len(seen))).astype(int)]


def _loihi2(graph, calibration: np.ndarray, sample: np.ndarray) -> dict:
    from snncompile.pipeline import chip_cost, compile_graph

    int_graph, _ = compile_graph(graph, "loihi2", calibration)
    report = chip_cost(int_graph, sample, timing="hardware")
    return {"synops": report["synops_per_inference"], "spikes": report["spikes_per_inference"],
            "energy_j": report["energy_per_inference_j"],
            "latency_s": report["latency_per_inference_s"], "table": report["energy"]["table"]}


def mcu_figures(graph, calibration: np.ndarray) -> dict:
    """Instructions per step of the graph compiled for cortex-m7 (mean, worst case), or the
    missing tools."""
    from snncompile.backends.c import mcu
    from snncompile.backends.c.emit import emit_c
    from snncompile.backends.c.host import selftest_cases, write_sources
    from snncompile.pipeline import compile_graph

    if mcu.missing_tools():
        return {"missing": mcu.missing_tools()}
    int_graph, _ = compile_graph(graph, "cortex-m7", calibration)
    with tempfile.TemporaryDirectory() as tmp:
        write_sources(emit_c(int_graph, *selftest_cases(int_graph, MCU_SELFTEST_STEPS)),
                      Path(tmp))
        result = mcu.report(tmp)
    return {"instructions": result["instructions_per_step"],
            "instructions_worst_case": result["instructions_worst_case"],
            "energy_j": result["energy_per_inference_j"], "verdict": result["verdict"]}


def ann_baseline(ann: Path, episodes: int) -> dict:
    """The int8 ANN (compiled for cortex-m7): its flight on numpy-int and its MCU figures."""
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import calibration_observations, fly_episodes, summarize
    from snncompile.lower import lower_sb3_zip
    from snncompile.pipeline import compile_graph

    graph = lower_sb3_zip(ann)
    calibration = calibration_observations(numpy_ref.make_controller(graph), 50)
    int8, _ = compile_graph(graph, "cortex-m7", calibration)
    table = summarize(fly_episodes(numpy_ref.make_int_controller(int8), episodes, seed=0)[0])
    return {"policy": str(ann), "flight": {k: table[k] for k in ("mean_reward", "sem_reward",
                                                                 "crash_rate")},
            "cortex_m7": mcu_figures(graph, calibration)}


def run_points(points: list[Point], ray_address: str | None) -> list[dict]:
    """Every point measured, with a progress bar (or as Ray tasks)."""
    from snncompile.demo.sweep import run_tasks

    return run_tasks(measure, points, ray_address, "frontier", "point")


def _se(value) -> str:
    """A standard error, "-" where there is none (a single episode)."""
    return "-" if value is None else f"{value:.2f}"


def _row(r: dict) -> str:
    f, chip, m7 = r["flight"], r["loihi2"], r["cortex_m7"]
    ins = f"{m7['instructions']:,.0f} / {m7['instructions_worst_case']:,.0f}" \
        if "instructions" in m7 else "-"
    return (f"| {r['point']['weight']:g} | {r['steps']:,} | {f['mean_reward']:.2f} +- "
            f"{_se(f['sem_reward'])} | {f['crash_rate']:.0f} | {chip['synops']:,.0f} | "
            f"{chip['spikes']:,.0f} | {chip['energy_j'] * 1e9:.0f} | {ins} |")


def verdict(results: list[dict], ann: dict) -> str:
    """The SNN closest to the int8 ANN on the M7 and the instruction gap, said plainly."""
    measured = [r for r in results if "instructions" in r["cortex_m7"]]
    base = ann["cortex_m7"].get("instructions")
    if not measured or base is None:
        return "The Cortex-M7 was not measured (no ARM toolchain / QEMU)."
    best = min(measured, key=lambda r: r["cortex_m7"]["instructions"])
    m7, f = best["cortex_m7"], best["flight"]
    gap = m7["instructions"] / base
    beaten = gap < 1.0
    return (f"Fewest instructions on the Cortex-M7, against the int8 ANN's {base:,.0f} per step ("
            f"reward {ann['flight']['mean_reward']:.2f}): W = {best['point']['weight']:g}, "
            f"C = {best['point']['cycles']}, {m7['instructions']:,.0f} instructions per step on "
            f"average ({gap:.2f}x the ANN's; worst case {m7['instructions_worst_case']:,.0f}, "
            f"{m7['instructions_worst_case'] / base:.1f}x) at reward {f['mean_reward']:.2f} +- "
            f"{_se(f['sem_reward'])}. "
            + ("It beats the ANN on average." if beaten else _gap(measured, base)))


def _gap(measured: list[dict], base: float) -> str:
    """Why no point beats the ANN: a line through the points' instructions against their
    loihi2 synaptic ops gives the step's cost with no synaptic events at all (the neuron
    updates, C x neurons, and the fixed work), which no energy weight lowers."""
    synops = [r["loihi2"]["synops"] for r in measured]
    instructions = [r["cortex_m7"]["instructions"] for r in measured]
    if len(set(synops)) < 2:
        return "No point beats the ANN."
    slope, floor = np.polyfit(synops, instructions, 1)
    if slope <= 0:
        return "No point beats the ANN (and fewer synaptic ops did not cost fewer instructions)."
    cycles = measured[0]["point"]["cycles"]
    text = (f"No point beats the ANN. Across the points, each synaptic op costs about "
            f"{slope:.1f} instructions and a step without any costs {floor:,.0f}")
    if floor >= base:
        return (text + f", already {floor / base:.2f}x the ANN: at C = {cycles} and this width "
                "no energy weight beats it; fewer cycles or narrower layers (fewer neuron "
                f"updates) would have to cut that floor below {base:,.0f}.")
    needed = (base - floor) / max(slope, 1e-9)
    return (text + f"; to match the ANN the SNN would need at most {needed:,.0f} synaptic ops "
            f"per step at C = {cycles} (the best point has {min(synops):,.0f}).")


def markdown(results: list[dict], ann: dict) -> str:
    lines = ["# Energy-aware training: reward against cost\n",
             f"Each point flown over {results[0]['point']['episodes']} seeded episodes (float "
             "graph, paper start box); loihi2: the simulator in hardware timing on 500 "
             "in-flight observations (Loihi 2 estimate table); Cortex-M7: QEMU instructions "
             f"per step over {MCU_SELFTEST_STEPS} self-test steps, and the every-neuron-spiking "
             "worst case. W = 0 is the policy the runs start from.\n",
             "| W | steps trained | reward +- SE | crash % | loihi2 synops / inference | "
             "spikes | loihi2 energy (nJ) | M7 instructions / step: mean / worst |",
             "|---|---|---|---|---|---|---|---|", *[_row(r) for r in results]]
    a = ann["cortex_m7"]
    if "instructions" in a:
        lines.append(f"| int8 ANN ({Path(ann['policy']).name}) | - | "
                     f"{ann['flight']['mean_reward']:.2f} +- {_se(ann['flight']['sem_reward'])} |"
                     f" {ann['flight']['crash_rate']:.0f} | - | - | - | "
                     f"{a['instructions']:,.0f} / {a['instructions_worst_case']:,.0f} |")
    return "\n".join(lines + ["", verdict(results, ann), ""])


def _label_points(ax, xs: list, results: list[dict]) -> None:
    """W beside each point, to its right, stepped up or down away from the nearest neighbour
    (points close in cost would otherwise print their labels over each other)."""
    order = np.argsort(xs)
    for rank, k in enumerate(order):
        r = results[k]
        weight = r["point"]["weight"]
        ax.annotate(f"W = {weight_tag(weight) if weight else 0}",
                    (xs[k], r["flight"]["mean_reward"]),
                    textcoords="offset points", xytext=(8, 10 if rank % 2 else -16),
                    fontsize=8, arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.6})


def plot(results: list[dict], ann: dict, path: Path) -> Path:
    """Reward (+- SE) against loihi2 energy and against M7 instructions, points labelled W."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (chip, m7) = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    rewards = [r["flight"]["mean_reward"] for r in results]
    errors = [r["flight"]["sem_reward"] or 0.0 for r in results]
    energy = [r["loihi2"]["energy_j"] * 1e9 for r in results]
    chip.errorbar(energy, rewards, yerr=errors, fmt="o", capsize=3)
    measured = [r for r in results if "instructions" in r["cortex_m7"]]
    m7.errorbar([r["cortex_m7"]["instructions"] for r in measured],
                [r["flight"]["mean_reward"] for r in measured],
                yerr=[r["flight"]["sem_reward"] or 0.0 for r in measured], fmt="s", capsize=3,
                label="SNN (mean instructions)")
    for ax, xs, rs in ((chip, energy, results),
                       (m7, [r["cortex_m7"].get("instructions") for r in measured], measured)):
        _label_points(ax, xs, rs)
    if "instructions" in ann["cortex_m7"]:
        m7.errorbar([ann["cortex_m7"]["instructions"]], [ann["flight"]["mean_reward"]],
                    yerr=[ann["flight"]["sem_reward"] or 0.0], fmt="D", color="k", capsize=3,
                    label="int8 ANN")
    chip.set(xlabel="loihi2 energy per inference (nJ, estimate table)", ylabel="mean reward",
             title="Loihi 2 simulator, hardware timing")
    m7.set(xlabel="instructions per control step (QEMU)", title="Cortex-M7")
    m7.legend(fontsize=8)
    for ax in (chip, m7):
        ax.margins(x=0.15)  # room for the W labels
    fig.suptitle("energy-aware training: reward (+- standard error) against cost")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def frontier(points: list[Point], ann: Path, out: Path, ray_address: str | None = None
             ) -> list[Path]:
    """Measure every point and the ANN; write frontier.json, .md and .png into `out`."""
    if not points:
        raise SnnCompileError("no point to measure (with --no-train only weights whose run "
                              "has a last.zip count)")
    results = run_points(points, ray_address)
    baseline = ann_baseline(ann, points[0].episodes)
    out.mkdir(parents=True, exist_ok=True)
    data = {"points": results, "ann": baseline, "verdict": verdict(results, baseline)}
    return [write_text(out / "frontier.json", json.dumps(data, indent=2) + "\n"),
            write_text(out / "frontier.md", markdown(results, baseline)),
            plot(results, baseline, out / "frontier.png")]
