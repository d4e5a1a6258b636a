"""The demo's pictures (matplotlib, PNG): trajectories over the gates, a spike raster, firing
rates per layer, energy per target, action traces float vs integer, training curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile import backends
from snncompile.backends import numpy_ref
from snncompile.flight.evaluate import fly_trajectory
from snncompile.quad.layout import MOTORS
from snncompile.quad.track import FIGURE_EIGHT, GATE_HALF_SIZE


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


def _gates(ax_top, ax_side) -> None:
    for k, (x, y, z, yaw) in enumerate(FIGURE_EIGHT):
        across = np.array([-np.sin(yaw), np.cos(yaw)]) * GATE_HALF_SIZE
        ax_top.plot([x - across[0], x + across[0]], [y - across[1], y + across[1]], "k-", lw=3)
        ax_top.annotate(str(k), (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8)
        ax_side.plot([x, x], [-(z - GATE_HALF_SIZE), -(z + GATE_HALF_SIZE)], "k-", lw=3,
                     alpha=0.3)


def showcase_seed(run, tries: int = 32) -> int:
    """The seed (of 0 .. tries - 1) whose episode the float graph flies furthest: a start from
    which the policy races, so that the pictures show flight rather than a crash."""
    from snncompile.flight.evaluate import fly_episodes

    stats, _ = fly_episodes(numpy_ref.make_controller(run.graph), tries, seed=0)
    return int(np.argmax([s.gates_passed for s in stats]))


def trajectories(run, out: Path, controllers: dict, seed: int) -> Path:
    """One episode per backend, from above (x, y) and from the side (x, height)."""
    plt = _pyplot()
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    _gates(top, side)
    for label, controller in controllers.items():
        positions, _, _, stats = fly_trajectory(controller, seed=seed)
        line, = top.plot(positions[:, 0], positions[:, 1], lw=1.2,
                         label=f"{label}: {stats.gates_passed} gates, {stats.end_reason}")
        side.plot(positions[:, 0], -positions[:, 2], lw=1.2, color=line.get_color())
    top.set(xlabel="x north (m)", ylabel="y east (m)", title=f"{run.name}: episode seed {seed}",
            aspect="equal")
    side.set(xlabel="x north (m)", ylabel="height (m)", title="side view")
    # below the axes: inside, the legend would cover gates
    fig.legend(*top.get_legend_handles_labels(), fontsize=8, loc="lower center", ncol=2)
    fig.tight_layout(rect=(0, 0.06 + 0.035 * ((len(controllers) + 1) // 2), 1, 1))
    return _save(fig, out / "trajectories.png", layout=False)


def spike_raster(run, out: Path) -> Path:
    """Spikes of every layer over the C cycles of one control step (one in-flight observation)."""
    plt = _pyplot()
    result = numpy_ref.run(run.graph, run.probe[:1], record=("spikes",))
    layers = list(result.spikes)
    fig, axes = plt.subplots(1, len(layers), figsize=(4 * len(layers), 4), sharey=True)
    for ax, layer in zip(np.atleast_1d(axes), layers):
        cycles, neurons = np.nonzero(result.spikes[layer][:, 0, :])
        ax.scatter(cycles, neurons, marker="|", s=60, color="k")
        ax.set(title=f"{layer}: {len(cycles)} spikes", xlabel="cycle",
               xlim=(-0.5, run.graph.cycles - 0.5))
    np.atleast_1d(axes)[0].set_ylabel("neuron")
    fig.suptitle(f"{run.name}: spike raster of one control step (float graph)")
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
        ax.bar(np.arange(len(rates)) + k * width, rates, width, label=label)
    ax.set_xticks(np.arange(len(rates)) + width * (len(graphs) - 1) / 2, list(spikes))
    ax.set(ylabel="spikes per neuron per cycle", title=f"{run.name}: firing rate per layer "
                                                       "(500 in-flight observations)")
    ax.legend()
    return _save(fig, out / "firing_rates.png")


def energy(runs: dict, out: Path) -> Path:
    """Energy per inference on one log axis for every target (Loihi tables and the
    Cortex-M7), and the Loihi energy by category beside it."""
    plt = _pyplot()
    fig, (total, chip) = plt.subplots(1, 2, figsize=(14, 5), gridspec_kw={"width_ratios": [2, 3]})
    _totals(total, runs)
    _loihi_categories(chip, runs)
    return _save(fig, out / "energy.png")


def _loihi_costs(runs: dict, own_table_only: bool = False):
    """(label, cost) for each policy, Loihi target and table (or only the target's own
    table), aligned timing."""
    from snncompile.integer.targets import get_profile

    for name, run in runs.items():
        for (target, timing), report in run.loihi_reports.items():
            if timing == "aligned":
                for table, cost in report["energy_by_table"].items():
                    if not own_table_only or table == get_profile(target).energy_tables[0]:
                        yield f"{name}\n{target}\n{table}", cost


def _totals(ax, runs: dict) -> None:
    labels, values, colors = [], [], []
    for label, cost in _loihi_costs(runs, own_table_only=True):
        labels.append(label.rsplit("\n", 1)[0].replace("\n", " "))
        values.append(cost["energy_per_inference_j"] + cost["host"]["energy_j"])
        colors.append("tab:blue")
    for name, run in runs.items():
        for target, result in run.mcu.items():
            labels.append(f"{name} {target}")
            values.append(result["energy_per_inference_j"])
            colors.append("tab:gray")
    ax.bar(np.arange(len(labels)), values, color=colors)
    for k, value in enumerate(values):
        ax.annotate(_joules(value), (k, value), ha="center", va="bottom", fontsize=7)
    ax.set_xticks(np.arange(len(labels)), labels, fontsize=7, rotation=35, ha="right")
    ax.set_yscale("log")
    ax.set(ylabel="J per inference (log scale)",
           title="every target: Loihi (blue, own table, host included),\nCortex-M7 (gray, "
                 "QEMU instructions x 0.85 nJ, an estimate)")
    if not any(run.mcu for run in runs.values()):
        ax.text(0.98, 0.95, "Cortex-M7 not measured\n(no ARM toolchain / QEMU)",
                transform=ax.transAxes, ha="right", va="top", fontsize=8)


def _joules(value: float) -> str:
    return f"{value * 1e9:.0f} nJ" if value < 1e-6 else f"{value * 1e6:.1f} uJ"


def _loihi_categories(ax, runs: dict) -> None:
    costs = list(_loihi_costs(runs))
    stacks = [dict({k.replace("_", " "): j * 1e9 for k, j in cost["energy_by_category_j"]
                    .items()}, **{"host transfers": cost["host"]["energy_j"] * 1e9})
              for _, cost in costs]
    biggest = max((sum(stack.values()) for stack in stacks), default=1.0)
    x, base = np.arange(len(costs)), np.zeros(len(costs))
    for category in dict.fromkeys(k for stack in stacks for k in stack):
        values = np.array([stack.get(category, 0.0) for stack in stacks])
        if values.max(initial=0.0) > 0.005 * biggest:  # no legend entries one cannot see
            ax.bar(x, values, bottom=base, label=category)
            base += values
    ax.scatter(x, [cost["shortcut_energy_j"] * 1e9 for _, cost in costs], marker="_", s=600,
               color="k", zorder=3, label="shortcut: synops x 23.6 pJ")
    ax.set_xticks(x, [label.replace("\n", " ") for label, _ in costs], fontsize=7, rotation=35,
                  ha="right")
    ax.set(ylabel="nJ per inference", title="Loihi simulator by category, each table "
                                            "(aligned timing; categories under 0.5 % left out)")
    ax.legend(fontsize=7)


def actions(run, out: Path, seed: int, target: str = "loihi2") -> Path:
    """The four motor commands the env applies (clipped to [-1, 1]) along one float episode,
    float graph vs the integer graph, and their difference."""
    plt = _pyplot()
    _, seen, float_actions, _ = fly_trajectory(numpy_ref.make_controller(run.graph), seed=seed)
    integer = numpy_ref.run(run.int_graphs[target], seen.astype(np.float64), record=()).outputs
    applied_float, applied_int = np.clip(float_actions, -1, 1), np.clip(integer, -1, 1)
    fig, axes = plt.subplots(5, 1, figsize=(10, 9), sharex=True)
    t = np.arange(len(seen)) * 0.01
    for k, ax in enumerate(axes[:4]):
        ax.plot(t, applied_float[:, k], lw=1.2, color="tab:blue", label="float")
        ax.plot(t, applied_int[:, k], lw=1, ls="--", color="tab:orange",
                label=f"integer ({target})")
        ax.set_ylim(-1.1, 1.1)
        ax.set_ylabel(f"a{k}, applied\n{MOTORS[k]}", fontsize=8)
    difference = applied_int - applied_float
    for k in range(4):
        axes[4].plot(t, difference[:, k], lw=0.8, label=f"a{k}")
    axes[4].set_ylabel("integer - float", fontsize=8)
    axes[4].legend(fontsize=7, ncol=4, loc="upper right")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s), open loop on the float episode's observations")
    fig.suptitle(f"{run.name}: applied actions, float vs integer "
                 f"(max |difference| {np.abs(difference).max():.2f})")
    return _save(fig, out / "actions.png")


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
