"""The demo's pictures (matplotlib, PNG): trajectories over the gates, a spike raster, firing
rates per layer, energy per target, action traces float vs integer, training curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile import backends
from snncompile.backends import numpy_ref
from snncompile.demo.report import si
from snncompile.flight.evaluate import fly_trajectory
from snncompile.quad.layout import MOTORS
from snncompile.quad.track import FIGURE_EIGHT, GATE_HALF_SIZE

# one colour per graph, the same in every picture
TARGET_COLORS = {"float": "black", "loihi1": "tab:red", "loihi2": "tab:orange",
                 "cortex-m7": "tab:green", "spinnaker2": "tab:purple"}
DIRECTION_STEPS = range(30, 260, 40)  # arrows along the first lap, showing which way it flies


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, layout: bool = True) -> Path:
    if layout:
        fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def _gate_labels() -> dict:
    """Gate position -> the passages through it ("1, 5": the centre gate is flown twice)."""
    labels: dict = {}
    for k, (x, y, _, _) in enumerate(FIGURE_EIGHT):
        labels.setdefault((round(x, 6), round(y, 6)), []).append(str(k))
    return {position: ", ".join(names) for position, names in labels.items()}


def _gates(ax_top, ax_side) -> None:
    for x, y, z, yaw in FIGURE_EIGHT:
        across = np.array([-np.sin(yaw), np.cos(yaw)]) * GATE_HALF_SIZE
        ax_top.plot([x - across[0], x + across[0]], [y - across[1], y + across[1]], "-",
                    color="0.35", lw=4, solid_capstyle="butt", zorder=1)
        ax_side.plot([x, x], [-(z - GATE_HALF_SIZE), -(z + GATE_HALF_SIZE)], "-", color="0.35",
                     lw=4, alpha=0.4, zorder=1)
    for (x, y), label in _gate_labels().items():
        ax_top.annotate(f"gate {label}", (x, y), textcoords="offset points", xytext=(8, -12),
                        fontsize=7, color="0.25")


def showcase_seed(run, tries: int = 32) -> int:
    """The episode (of the first `tries` of seed 0) the float graph flies furthest: a start
    from which the policy races, so that the pictures show flight rather than a crash."""
    from snncompile.flight.evaluate import fly_episodes

    stats, _ = fly_episodes(numpy_ref.make_controller(run.graph), tries, seed=0)
    return int(np.argmax([s.gates_passed for s in stats]))


def _deviation(positions: np.ndarray, reference: np.ndarray) -> float:
    """Largest distance (m) from the reference path over their common steps."""
    steps = min(len(positions), len(reference))
    return float(np.linalg.norm(positions[:steps] - reference[:steps], axis=1).max())


def _direction(ax, path: np.ndarray, color: str) -> None:
    """A start marker and arrows along the path: where it starts and which way it flies."""
    ax.plot(*path[0, :2], "o", color="k", ms=6, zorder=6)
    ax.annotate("start", path[0, :2], textcoords="offset points", xytext=(6, 6), fontsize=8)
    for i in (i for i in DIRECTION_STEPS if i + 4 < len(path)):
        ax.annotate("", xy=path[i + 4, :2], xytext=path[i, :2], zorder=6,
                    arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.0,
                                "mutation_scale": 14})


def trajectories(run, out: Path, controllers: dict, seed: int) -> Path:
    """One episode per backend, from above (x, y) and from the side (x, height). The first
    controller is the reference, drawn wide and light; each other line says how far it ever
    strays from it, so that lines hidden under it are accounted for."""
    plt = _pyplot()
    fig, (top, side) = plt.subplots(1, 2, figsize=(13, 6.2),
                                    gridspec_kw={"width_ratios": [1, 1.1]})
    _gates(top, side)
    flights = {label: fly_trajectory(c, episode=seed) for label, c in controllers.items()}
    reference = next(iter(flights.values()))[0]
    for k, (label, (positions, _, _, stats)) in enumerate(flights.items()):
        strays = "the reference" if k == 0 else \
            f"at most {_deviation(positions, reference):.2f} m from it"
        style = {"lw": 5, "alpha": 0.3} if k == 0 else {"lw": 1.1}
        end = stats.end_reason.replace("_", " ")
        line, = top.plot(positions[:, 0], positions[:, 1], zorder=3 + (k > 0), **style,
                         label=f"{label}: {stats.gates_passed} gates, {end}; {strays}")
        side.plot(positions[:, 0], -positions[:, 2], color=line.get_color(), zorder=3, **style)
        if k == 0:
            _direction(top, positions, line.get_color())
    top.set(xlabel="x north (m)", ylabel="y east (m)", aspect="equal",
            title=f"{run.name}, episode {seed} of seed 0: from above (arrows: the first lap)")
    top.margins(0.08)
    side.set(xlabel="x north (m)", ylabel="height (m)", title="from the side")
    fig.legend(*top.get_legend_handles_labels(), fontsize=8, loc="lower center", ncol=1,
               frameon=False)
    fig.tight_layout(rect=(0, 0.05 + 0.035 * len(controllers), 1, 1))
    return _save(fig, out / "trajectories.png", layout=False)


def spike_raster(run, out: Path) -> Path:
    """Spikes of every layer over the C cycles of one control step (one in-flight
    observation): one cell per neuron and cycle, dark where it spiked."""
    plt = _pyplot()
    result = numpy_ref.run(run.graph, run.probe[:1], record=("spikes",))
    layers = list(result.spikes)
    fig, axes = plt.subplots(1, len(layers), figsize=(3.2 * len(layers), 4.6), sharey=True)
    for ax, layer in zip(np.atleast_1d(axes), layers):
        spikes = result.spikes[layer][:, 0, :]  # (cycles, neurons)
        ax.imshow(spikes.T, aspect="auto", origin="lower", cmap="Greys", vmin=0, vmax=1.25,
                  interpolation="nearest")
        ax.set_xticks(np.arange(spikes.shape[0]))
        ax.set_xticks(np.arange(spikes.shape[0] + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(spikes.shape[1] + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="white", lw=0.8)  # each spike its own cell
        ax.tick_params(which="minor", length=0)
        ax.set(title=f"{layer}: {int(spikes.sum())} spikes", xlabel="cycle")
    np.atleast_1d(axes)[0].set_ylabel("neuron")
    fig.suptitle(f"{run.name}: spikes of one control step (float graph, one in-flight "
                 "observation)")
    return _save(fig, out / "spike_raster.png")


def firing_rates(run, out: Path) -> Path:
    """Mean firing rate per layer (spikes per neuron per cycle), float and each integer target."""
    plt = _pyplot()
    graphs = {"float": run.graph, **run.int_graphs}
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / len(graphs)
    for k, (label, graph) in enumerate(graphs.items()):
        spikes = backends.run("numpy" if label == "float" else "numpy-int", graph, run.probe,
                              record=("spikes",)).spikes
        rates = [float(s.mean()) for s in spikes.values()]
        ax.bar(np.arange(len(rates)) + k * width, rates, width, label=label,
               color=TARGET_COLORS.get(label))
    ax.set_xticks(np.arange(len(rates)) + width * (len(graphs) - 1) / 2, list(spikes))
    ax.set(ylabel="spikes per neuron per cycle", title=f"{run.name}: firing rate per layer "
                                                       f"({len(run.probe)} in-flight "
                                                       "observations)")
    ax.legend()
    return _save(fig, out / "firing_rates.png")


POLICY_NAMES = {"snn_c10": "SNN C = 10", "snn_c5": "SNN C = 5", "ann": "ANN"}


def energy(runs: dict, out: Path) -> Path:
    """Energy per inference of every policy on every target on one log axis with its values
    written out, and the simulated Loihi energy by category and table beside it."""
    plt = _pyplot()
    fig, (total, chip) = plt.subplots(1, 2, figsize=(16, 6))
    _totals(total, runs)
    _loihi_categories(chip, runs)
    return _save(fig, out / "energy.png")


def _loihi_costs(runs: dict, own_table_only: bool = False):
    """(policy, target, table, cost) for each policy, Loihi target and table (or only the
    target's own table), aligned timing."""
    from snncompile.integer.targets import get_profile

    for name, run in runs.items():
        for (target, timing), report in run.chip_reports.items():
            if timing == "aligned":
                for table, cost in report["energy_by_table"].items():
                    if not own_table_only or table == get_profile(target).energy_tables[0]:
                        yield name, target, table, cost


def _totals(ax, runs: dict) -> None:
    from matplotlib.ticker import FuncFormatter, LogLocator

    bars = [(f"{POLICY_NAMES.get(name, name)} on {target.replace('loihi', 'Loihi ')} "
             f"(simulated, {table} table)", cost["energy_per_inference_j"] +
             cost["host"]["energy_j"], "tab:blue")
            for name, target, table, cost in _loihi_costs(runs, own_table_only=True)]
    bars += [(f"{POLICY_NAMES.get(name, name)} on the Cortex-M7 ({_arithmetic(name, target)}, "
              "QEMU)", result["energy_per_inference_j"], "tab:gray")
             for name, run in runs.items() for target, result in run.mcu.items()]
    if not bars:
        ax.text(0.5, 0.5, "no chip or Cortex-M7 figures measured", transform=ax.transAxes,
                ha="center")
        return
    y = np.arange(len(bars))[::-1]
    ax.barh(y, [v for _, v, _ in bars], color=[c for _, _, c in bars])
    for k, (_, value, _) in zip(y, bars):
        ax.annotate(f" {_joules(value)}", (value, k), va="center", fontsize=8)
    ax.set_yticks(y, [label for label, _, _ in bars], fontsize=8)
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(base=10))
    ax.xaxis.set_minor_locator(LogLocator(base=10, subs=(2, 5)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _joules(v)))
    ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: _joules(v)))
    ax.tick_params(axis="x", which="both", labelsize=7)
    ax.set_xlim(min(v for _, v, _ in bars) / 2, max(v for _, v, _ in bars) * 4)
    ax.set(xlabel="energy per inference (log scale)",
           title="every target: blue simulated Loihi (its own table, host included),\n"
                 "gray Cortex-M7 (QEMU instructions x 850 pJ per cycle, an estimate)")
    if not any(run.mcu for run in runs.values()):
        ax.text(0.98, 0.95, "Cortex-M7 not measured\n(no ARM toolchain / QEMU)",
                transform=ax.transAxes, ha="right", va="top", fontsize=8)


def _arithmetic(policy: str, target: str) -> str:
    if target.endswith("-float"):
        return "float32"
    return "int8" if policy == "ann" else "integer"


def _joules(value: float) -> str:
    return si(value, "J")


def _loihi_categories(ax, runs: dict) -> None:
    costs = list(_loihi_costs(runs))
    if not costs:
        ax.text(0.5, 0.5, "no chip runs", transform=ax.transAxes, ha="center")
        return
    stacks = [dict({k.replace("_", " "): j * 1e9 for k, j in cost["energy_by_category_j"]
                    .items()}, **{"host transfers": cost["host"]["energy_j"] * 1e9})
              for *_, cost in costs]
    biggest = max((sum(stack.values()) for stack in stacks), default=1.0)
    y, base = np.arange(len(costs))[::-1], np.zeros(len(costs))
    for category in dict.fromkeys(k for stack in stacks for k in stack):
        values = np.array([stack.get(category, 0.0) for stack in stacks])
        if values.max(initial=0.0) > 0.005 * biggest:  # no legend entries one cannot see
            ax.barh(y, values, left=base, label=category)
            base += values
    ax.scatter([cost["shortcut_energy_j"] * 1e9 for *_, cost in costs], y, marker="|", s=300,
               color="k", zorder=3, label="shortcut: synops x 23.6 pJ")
    labels = [f"{POLICY_NAMES.get(name, name)} on {target}, {table} table"
              for name, target, table, _ in costs]
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlim(0, biggest * 1.05)
    ax.set(xlabel="nJ per inference", title="simulated Loihi energy by category and table\n"
                                            "(aligned timing; categories under 0.5 % left out)")
    ax.legend(fontsize=7, loc="lower right")


ACTION_WINDOW_S = (3.0, 5.0)  # a stretch of racing, short enough to tell the traces apart


def actions(run, out: Path, seed: int) -> Path:
    """The four motor commands the env applies (clipped to [-1, 1]) over a two-second stretch
    of one float episode: the float graph and each integer target's graph on the same
    observations (open loop), one colour per graph in every panel; below, each target's
    largest difference from float per tenth of a second over the whole episode."""
    plt = _pyplot()
    _, seen, float_actions, _ = fly_trajectory(numpy_ref.make_controller(run.graph),
                                               episode=seed)
    applied = {"float": np.clip(float_actions, -1, 1)}
    for target, graph in run.int_graphs.items():
        outputs = numpy_ref.run(graph, seen.astype(np.float64), record=()).outputs
        applied[target + _approximated(run.graph, graph)] = np.clip(outputs, -1, 1)
    t = np.arange(len(seen)) * 0.01
    window = (t >= ACTION_WINDOW_S[0]) & (t < ACTION_WINDOW_S[1])
    fig, axes = plt.subplots(5, 1, figsize=(11, 10),
                             gridspec_kw={"height_ratios": [1] * 4 + [1.2]})
    for k, ax in enumerate(axes[:4]):
        for label, values in applied.items():
            ax.plot(t[window], values[window, k], color=TARGET_COLORS.get(label.split()[0]),
                    lw=2.2 if label == "float" else 1.0, alpha=0.45 if label == "float" else 1,
                    label=label if k == 0 else None)
        ax.set_ylim(-1.1, 1.1)
        ax.set_ylabel(f"motor {k + 1}\n{MOTORS[k]}", fontsize=8)
        ax.tick_params(labelbottom=k == 3)
    axes[3].set_xlabel(f"time (s): the stretch {ACTION_WINDOW_S[0]:g}-{ACTION_WINDOW_S[1]:g} s "
                       "of the episode")
    _action_differences(axes[4], t, applied)
    fig.legend(loc="upper center", ncol=len(applied), fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, 0.965))
    fig.suptitle(f"{run.name}: applied motor commands, float graph and integer graphs on the "
                 "float episode's observations")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save(fig, out / "actions.png", layout=False)


def _approximated(float_graph, int_graph) -> str:
    """" (reset approximated)" where a layer's integer reset is not the float graph's."""
    resets = [(getattr(float_graph.op(n), "reset", None), getattr(int_graph.op(n), "reset", None))
              for n in float_graph.neuron_nodes() if n in int_graph.nodes()]
    return " (reset approximated)" if any(a != b for a, b in resets) else ""


def _action_differences(ax, t: np.ndarray, applied: dict, bin_s: float = 0.1) -> None:
    steps = max(1, int(round(bin_s / 0.01)))
    bins = len(t) // steps
    for label, values in applied.items():
        if label == "float":
            continue
        gap = np.abs(values - applied["float"]).max(axis=1)[:bins * steps]
        ax.plot(t[:bins * steps:steps], gap.reshape(bins, steps).max(axis=1),
                color=TARGET_COLORS.get(label.split()[0]), lw=1.2)
    ax.axvspan(*ACTION_WINDOW_S, color="0.9", zorder=0)
    ax.set(xlabel="time (s), the whole episode (shaded: the stretch above)",
           ylabel="largest |integer - float|\nper 0.1 s, any motor")
    ax.tick_params(labelsize=8)


def training(policies_dir: Path, names, out: Path) -> Path:
    """Training curves of the shipped policies (rollout mean episode reward)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for name in names:
        path = policies_dir / f"{name}_training.csv"  # written by examples/ship_policy.py
        if path.exists():
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
            ax.plot(data[:, 0] / 1e6, data[:, 1], lw=1, label=name)
    ax.set(xlabel="environment steps (millions)", ylabel="rollout mean episode reward",
           title="training of the shipped policies (PPO, paper settings, box start)")
    ax.legend()
    return _save(fig, out / "training.png")
