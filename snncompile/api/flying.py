"""Closed loop: a policy or graph on a backend as a controller, flown N seeded episodes
(`evaluate`), and a graph flown on the chip model with its counters, energy and latency, each
step checked against numpy-int where asked (`simulate`); `simulate_inputs` runs the chip model
on given inputs without an environment."""

from __future__ import annotations

import sys
import warnings

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.pipeline import (
    check_sizes,
    checked_task,
    compile_graph,
    file_kind,
    load_graph,
    result_cost,
)

SIMULATE_SUMMARY = ("energy_per_inference_j", "latency_per_inference_s", "synops_per_inference",
                    "spikes_per_inference", "neuron_updates_per_inference", "cores_used",
                    "hops_per_inference")


def _check_episodes(episodes) -> None:
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise SnnCompileError(f"--episodes: a positive whole number, got {episodes!r}")


def refuse_quad_only(task, **given) -> None:
    """`dr` and `start` shape the quadcopter's episodes; other tasks refuse them."""
    flags = [f"--{name}" for name, value in given.items() if value]
    if flags and not task.is_quad:
        raise SnnCompileError(f"{', '.join(flags)} applies to the quadcopter, not {task.env}")


def make_controller(policy, backend: str | None = None, *, task=None, graph=None,
                    deterministic: bool = True, seed: int = 0, timing: str | None = None,
                    window: str | None = None, readout: str | None = None,
                    energy_table: str | None = None):
    """(controller, backend name): the torch policy of an SB3 zip (backend None or "torch"), or
    the graph of `policy` (`graph` when loaded already) on a backend (default numpy). The chip
    options (`timing`, `window`, `readout`, `energy_table`) apply to the chip backend only;
    `seed` seeds torch's sampling where `deterministic` is False."""
    task = task if task is not None else checked_task(policy, graph=graph)
    chip_options = {"timing": timing, "window": window, "readout": readout}
    given = [f"--{k}" for k, v in chip_options.items() if v is not None]
    given += ["--energy-table"] if energy_table else []
    if window is not None and timing != "hardware":
        raise SnnCompileError("--window applies to --timing hardware")
    if backend in (None, "torch") and file_kind(policy) == "policy":
        return _torch_controller(policy, task, given, deterministic, seed), "torch"
    if backend == "torch":
        raise SnnCompileError(f"{policy}: --backend torch needs a policy zip")
    if not deterministic:
        raise SnnCompileError("--stochastic needs the torch policy (graphs output mean actions)")
    from snncompile import backends

    graph = graph if graph is not None else load_graph(policy)
    name = backend or "numpy"
    check_sizes(policy, graph, task, "flying")
    if backends.canonical(name) != "chip":
        if given:
            raise SnnCompileError(f"{', '.join(given)} applies to --backend chip only")
        return backends.controller_factory(name)(graph), name
    return _chip_controller(graph, name, chip_options, energy_table), name


def _torch_controller(policy, task, given: list, deterministic: bool, seed: int):
    from snncompile.flight.evaluate import load_sb3_policy, torch_controller

    if given:
        raise SnnCompileError(f"{', '.join(given)} applies to --backend chip only")
    if not deterministic:
        import torch

        torch.manual_seed(seed)
    return torch_controller(load_sb3_policy(policy, task), deterministic)


def _chip_controller(graph, name: str, chip_options: dict, energy_table: str | None):
    from snncompile import backends
    from snncompile.integer.energy import DETAILED

    options = {k: v for k, v in chip_options.items() if v is not None}
    if energy_table == DETAILED:  # each message timed: the Python model runs
        options["detailed_timing"] = True
    controller = backends.controller_factory(name)(graph, **options)
    if energy_table:  # refused before flying, not after
        controller.report(energy_table)
    return controller


def fly(controller, task, episodes: int, *, seed: int = 0, dr: bool = False,
        start: str | None = None, energy_table: str | None = None, progress: bool = False,
        **labels) -> dict:
    """The episodes' table (summarize's metrics), labelled with `labels` and the episode
    settings; a chip controller's counters, energy and latency under "hardware"."""
    from snncompile.flight.evaluate import fly_episodes, summarize

    stats, _ = fly_episodes(controller, episodes, seed=seed, randomize=dr,
                            start=start or "paper", progress=progress, task=task)
    table = summarize(stats)
    table.update(labels, seed=seed)
    if task.is_quad:
        table.update(domain_randomization=dr, start=start or "paper")
    else:
        table.update(env=task.env, env_kwargs=task.kwargs)
    if hasattr(controller, "report"):
        table["hardware"] = controller.report(energy_table)
    return table


def evaluate(policy, episodes: int = 1000, *, backend: str | None = None, seed: int = 0,
             deterministic: bool = True, dr: bool = False, start: str | None = None,
             env: str | None = None, env_kwargs: str | None = None, timing: str | None = None,
             window: str | None = None, readout: str | None = None,
             energy_table: str | None = None, progress: bool = False) -> dict:
    """`snncompile eval`: a policy zip (torch) or graph (on `backend`) flown `episodes` seeded
    episodes of its task (`env` / `env_kwargs`, else the file's); the metrics table."""
    _check_episodes(episodes)
    graph = None if file_kind(policy) == "policy" else load_graph(policy)
    task = checked_task(policy, env, env_kwargs, graph)
    refuse_quad_only(task, dr=dr, start=start)  # before any compile or flight
    controller, name = make_controller(policy, backend, task=task, graph=graph,
                                       deterministic=deterministic,
                                       seed=seed, timing=timing, window=window, readout=readout,
                                       energy_table=energy_table)
    return fly(controller, task, episodes, seed=seed, dr=dr, start=start,
               energy_table=energy_table, progress=progress, policy=str(policy), backend=name,
               deterministic=deterministic)


class Lockstep:
    """Flies the chip's actions and checks each step against numpy-int, bit for bit."""

    def __init__(self, chip, reference):
        self.chip, self.reference = chip, reference
        self.steps, self.mismatched = 0, 0
        self.report = chip.report
        self.mask = None

    def reset(self) -> None:
        """New episodes: controllers that carry state start afresh, both."""
        for controller in (self.chip, self.reference):
            if hasattr(controller, "reset"):
                controller.reset()

    def set_active(self, mask) -> None:
        self.chip.set_active(mask)
        self.mask = mask

    def __call__(self, obs):
        actions = self.chip(obs)
        rows = self.mask if self.mask is not None else slice(None)
        if hasattr(self.reference, "reset"):  # carried state: every row steps, as the chip's
            expected = self.reference(obs)[rows]
        else:
            expected = self.reference(obs[rows])
        self.steps += expected.shape[0]
        # bit patterns, widened to float64 first (exact): a float32 head's actions compare too
        bits = lambda a: np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)  # noqa: E731
        self.mismatched += int((bits(actions[rows]) != bits(expected)).any(axis=1).sum())
        return actions


def simulate(policy, episodes: int = 100, *, target: str | None = None, seed: int = 0,
             dr: bool = False, start: str | None = None, env: str | None = None,
             env_kwargs: str | None = None, verify: bool = False, timing: str | None = None,
             window: str | None = None, readout: str | None = None,
             energy_table: str | None = None, progress: bool = False) -> dict:
    """`snncompile simulate`: an integer graph (or a policy zip compiled in memory for
    `target`) flown on the chip model; per-inference figures, the flight table, the full
    hardware report and, with `verify`, every step's actions against numpy-int (a "verify"
    entry with its verdict)."""
    from snncompile import backends

    _check_episodes(episodes)
    if verify and timing == "hardware":
        raise SnnCompileError("--verify compares aligned timing with numpy-int; hardware timing "
                              "delays every layer hop, so its actions differ by design")
    if window is not None and timing != "hardware":  # before any compile
        raise SnnCompileError("--window applies to --timing hardware")
    graph = None if file_kind(policy) == "policy" else load_graph(policy)
    if graph is not None:  # a graph of another chip: said before the env
        from snncompile.backends.loihi import profile_of

        profile_of(graph)
    task = checked_task(policy, env, env_kwargs, graph)
    refuse_quad_only(task, dr=dr, start=start)
    graph = simulated_graph(policy, task, target, progress, graph)
    controller, _ = make_controller(policy, "chip", task=task, graph=graph, timing=timing,
                                    window=window, readout=readout, energy_table=energy_table)
    if verify:
        controller = Lockstep(controller, backends.controller_factory("numpy-int")(graph))
    table = fly(controller, task, episodes, seed=seed, dr=dr, start=start,
                energy_table=energy_table, progress=progress, policy=str(policy),
                backend="chip", deterministic=True)
    hw = table.pop("hardware")
    summary = {k: hw[k] for k in SIMULATE_SUMMARY}
    summary.update(flight=table, hardware=hw)
    if verify:
        summary["verify"] = {"against": "numpy-int", "steps": controller.steps,
                             "mismatched_steps": controller.mismatched,
                             "verdict": "FAIL" if controller.mismatched else "PASS"}
    return summary


def simulated_graph(policy, task, target: str | None = None, progress: bool = False,
                    graph=None):
    """The graph to fly on the chip: a compiled .snn (its own target; `graph` when loaded
    already), or a policy zip compiled for `target` (loihi2) in memory, calibrated on 50
    episodes as compile does."""
    if graph is not None or file_kind(policy) != "policy":
        if target is not None:
            raise SnnCompileError(f"--target applies to a policy zip; {policy} is compiled "
                                  "already (for its own target)")
        return graph if graph is not None else load_graph(policy)
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import calibration_observations
    from snncompile.integer.targets import reset_approximation

    target = target or "loihi2"
    graph = load_graph(policy)
    if graph.cycles == 1:
        raise SnnCompileError(f"{policy}: a non-spiking policy; the Loihi chip runs spiking "
                              "ones (the ANN's targets: cortex-m7, cortex-m7-float)")
    approx = reset_approximation(target)
    approximated = f", reset approximated by {approx['reset']}" if approx else ""
    print(f"note: compiling {policy} for {target} (50 calibration episodes{approximated})",
          file=sys.stderr)
    check_sizes(policy, graph, task, "calibrating in")
    obs = calibration_observations(numpy_ref.make_controller(graph), 50, task=task,
                                   progress=progress)
    return compile_graph(graph, target, obs, approx)[0]


def simulate_inputs(graph_file, inputs, *, source: str = "--input", verify: bool = False,
                    timing: str | None = None, window: str | None = None,
                    readout: str | None = None, energy_table: str | None = None,
                    event_inputs: str | None = None) -> dict:
    """`snncompile simulate --input`: a compiled graph on the chip model over given inputs (an
    array or a .npy path), no env: (B, in) observations (one inference each) or (B, T, in)
    streams (one inference per timestep, the state carried); counters, energy and latency per
    inference and per stream, and with `verify` the outputs against numpy-int."""
    from pathlib import Path

    from snncompile.arrays import load_array
    from snncompile.backends import run
    from snncompile.backends.loihi.chip import event_sources
    from snncompile.backends.result import check_inputs, input_warnings

    if verify and timing == "hardware":
        raise SnnCompileError("--verify compares aligned timing with numpy-int; hardware timing "
                              "delays every layer hop, so its outputs differ by design")
    if file_kind(graph_file) == "policy":
        raise SnnCompileError(f"{graph_file}: --input runs a compiled graph; compile the policy "
                              "first (snncompile compile POLICY --target CHIP -o G.snn)")
    graph = load_graph(graph_file)
    if event_inputs and not event_sources(graph):
        raise SnnCompileError(f"{graph_file}: --event-inputs applies to a graph whose input "
                              "events feed a convolution")
    if isinstance(inputs, (str, Path)):
        source, inputs = f"--input {inputs}", load_array(inputs, "--input")
    inputs = check_inputs(graph, inputs, source)
    for message in input_warnings(graph, inputs):
        warnings.warn(f"{source}: {message}", stacklevel=2)
    if window is not None and (timing != "hardware" or inputs.ndim == 3):
        raise SnnCompileError("--window applies to --timing hardware on observations (B, in); "
                              "a stream runs C timesteps per input")
    result, hw = _priced_run(graph, inputs, timing, window, readout, energy_table, event_inputs)
    steps = inputs.shape[1] if inputs.ndim == 3 else 1
    summary = {"inputs_shape": list(inputs.shape), "inferences": hw["inferences"],
               "energy_per_inference_j": hw["energy_per_inference_j"],
               "latency_per_inference_s": hw["latency_per_inference_s"],
               "energy_per_stream_j": hw["energy_per_inference_j"] * steps,
               "latency_per_stream_s": hw["latency_per_inference_s"] * steps, "hardware": hw}
    if verify:
        same = result.outputs == run("numpy-int", graph, inputs).outputs
        rows = same.reshape(len(inputs), -1).all(axis=1)
        summary["verify"] = {"against": "numpy-int", "mismatched_inputs": int((~rows).sum()),
                             "verdict": "PASS" if rows.all() else "FAIL"}
    return summary


def _priced_run(graph, inputs, timing, window, readout, energy_table, event_inputs):
    """(Result, hardware report) of the chip model on these inputs."""
    from snncompile.backends.loihi import profile_of
    from snncompile.backends.loihi.sim import Simulator
    from snncompile.integer.energy import DETAILED

    sim = Simulator(graph, profile_of(graph), timing or "aligned", window or "extend",
                    readout or "host", detailed_timing=energy_table == DETAILED,
                    event_inputs=event_inputs or "host")
    result = sim.run(inputs, ())
    return result, result_cost(graph, result, energy_table)
