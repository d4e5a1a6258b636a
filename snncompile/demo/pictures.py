"""The demo's pictures (matplotlib, PNG): trajectories over the gates, a spike raster, firing
rates per layer, energy per target, action traces float vs integer, training curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile import backends
from snncompile.backends import numpy_ref
from snncompile.flight.evaluate import fly_trajectory
from snncompile.quad.track import FIGURE_EIGHT, GATE_HALF_SIZE

MOTORS = ("front right", "rear right", "rear left", "front left")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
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
    top.legend(fontsize=8, loc="lower left")
    return _save(fig, out / "trajectories.png")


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
    """Energy per inference: Loihi by category (each table), the Cortex-M7, and the shortcut."""
    plt = _pyplot()
    fig, (chip, mcu_ax) = plt.subplots(1, 2, figsize=(13, 4.5),
                                       gridspec_kw={"width_ratios": [3, 2]})
    stacks, shortcuts, labels = [], [], []
    for name, run in runs.items():
        for (target, timing), report in run.loihi_reports.items():
            if timing != "aligned":
                continue
            for table, cost in report["energy_by_table"].items():
                labels.append(f"{name}\n{target}\n{table}")
                stack = {k.replace("_", " "): j * 1e9
                         for k, j in cost["energy_by_category_j"].items()}
                stacks.append(dict(stack, **{"host transfers": cost["host"]["energy_j"] * 1e9}))
                shortcuts.append(cost["shortcut_energy_j"] * 1e9)
    categories = list(dict.fromkeys(k for stack in stacks for k in stack))
    bars = {c: [stack.get(c, 0.0) for stack in stacks] for c in categories}
    x = np.arange(len(labels))
    base = np.zeros(len(labels))
    for category, values in bars.items():
        values = np.array(values)
        if values.any():
            chip.bar(x, values, bottom=base, label=category)
            base += values
    chip.scatter(x, shortcuts, marker="_", s=600, color="k", zorder=3,
                 label="shortcut: synops x 23.6 pJ")
    chip.set_xticks(x, labels, fontsize=7)
    chip.set(ylabel="nJ per inference", title="Loihi simulator (aligned timing)")
    chip.legend(fontsize=7)
    _mcu_bars(mcu_ax, runs)
    return _save(fig, out / "energy.png")


def _mcu_bars(ax, runs: dict) -> None:
    labels, values = [], []
    for name, run in runs.items():
        for target, result in run.mcu.items():
            labels.append(f"{name}\n{target}")
            values.append(result["energy_per_inference_j"] * 1e6)
    if not labels:
        ax.text(0.5, 0.5, "no ARM toolchain / QEMU:\nCortex-M7 not measured", ha="center")
        ax.set_axis_off()
        return
    ax.bar(np.arange(len(labels)), values, color="tab:gray")
    ax.set_xticks(np.arange(len(labels)), labels, fontsize=8)
    ax.set(ylabel="uJ per inference", title="Cortex-M7 (QEMU instructions x 0.85 nJ, estimate)")


def actions(run, out: Path, seed: int, target: str = "loihi2") -> Path:
    """The four motor commands along one float episode: float graph vs the integer graph."""
    plt = _pyplot()
    _, seen, float_actions, _ = fly_trajectory(numpy_ref.make_controller(run.graph), seed=seed)
    integer = numpy_ref.run(run.int_graphs[target], seen.astype(np.float64), record=()).outputs
    fig, axes = plt.subplots(4, 1, figsize=(10, 7), sharex=True)
    t = np.arange(len(seen)) * 0.01
    for k, ax in enumerate(axes):
        ax.plot(t, float_actions[:, k], lw=1, label="float")
        ax.plot(t, integer[:, k], lw=1, ls="--", label=f"integer ({target})")
        ax.set_ylabel(f"a{k} (-1..1)\n{MOTORS[k]}", fontsize=8)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time (s), open loop on the float episode's observations")
    fig.suptitle(f"{run.name}: actions float vs integer")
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
