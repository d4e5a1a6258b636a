"""The demo's runs: each shipped policy lowered, compiled for each target and flown on each
backend over the same seeded episodes; one row per (policy, backend, target)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from snncompile import backends
from snncompile.backends import numpy_ref
from snncompile.backends.c import mcu
from snncompile.backends.c.emit import emit_c
from snncompile.backends.c.host import HostPolicy, selftest_cases, write_sources
from snncompile.flight.evaluate import (
    calibration_observations,
    fly_episodes,
    load_sb3_policy,
    summarize,
    torch_controller,
)
from snncompile.integer.report import compile_integer
from snncompile.integer.targets import get_profile
from snncompile.lower import lower_sb3_zip

SHIPPED = Path(__file__).resolve().parents[2] / "examples" / "policies"
POLICIES = ("snn_c10", "snn_c5", "ann")
# policies trained for a target (train --target): name -> (target, the policy it was tuned from)
TRAINED = {"snn_c10_loihi1": ("loihi1", "snn_c10"), "snn_c10_loihi2_hw": ("loihi2", "snn_c10")}
INT_TARGETS = {"loihi1": {"reset": "zero"}, "loihi2": {}, "cortex-m7": {}}
FLIGHT_KEYS = ("mean_reward", "sem_reward", "crash_rate", "crash_rate_se", "mean_gates",
               "mean_speed")


@dataclass
class Row:
    """One line of the table; hardware figures are per inference (one control step)."""

    policy: str
    backend: str
    target: str
    flight: dict
    agreement: float | None = None  # max |action - float action| on in-flight observations
    hardware: dict = field(default_factory=dict)


@dataclass
class PolicyRun:
    """What the pictures need from one policy, besides its rows."""

    name: str
    graph: object
    probe: np.ndarray
    int_graphs: dict = field(default_factory=dict)
    chip_reports: dict = field(default_factory=dict)
    mcu: dict = field(default_factory=dict)
    calibration: np.ndarray | None = None  # the float graph's flights, flown once


def _flight(controller, episodes: int, seed: int) -> dict:
    table = summarize(fly_episodes(controller, episodes, seed=seed)[0])
    return {k: table[k] for k in FLIGHT_KEYS}


def _agreement(actions: np.ndarray, float_actions: np.ndarray) -> float:
    """Largest difference of the commands the env applies (actions clipped to [-1, 1])."""
    ours = np.clip(np.asarray(actions, np.float64), -1, 1)
    return float(np.abs(ours - np.clip(float_actions, -1, 1)).max())


class Demo:
    """Runs everything with a progress bar; `rows` and `runs` hold the results."""

    def __init__(self, episodes: int, seed: int = 0, calibrate: int = 50,
                 policies_dir: Path = SHIPPED, with_mcu: bool | None = None):
        self.episodes, self.seed, self.calibrate = episodes, seed, calibrate
        self.dir = Path(policies_dir)
        self.with_mcu = not mcu.missing_tools() if with_mcu is None else with_mcu
        self.rows: list[Row] = []
        self.runs: dict[str, PolicyRun] = {}
        self.trained_runs: dict[str, PolicyRun] = {}  # kept apart from the pictures' runs

    def run(self, policies=POLICIES, trained=TRAINED) -> "Demo":
        """Every policy on every backend and target; then each target-trained policy whose
        zip is there (and whose base policy ran) on its own target."""
        trained = {n: t for n, t in trained.items()
                   if t[1] in policies and (self.dir / f"{n}.zip").is_file()}
        steps = sum(2 + (8 if n.startswith("snn") else 3) for n in policies) + 4 * len(trained)
        with tqdm(total=steps, desc="demo", unit="run") as self.bar:
            for name in policies:
                self._policy(name)
            for name, (target, _) in trained.items():
                self._trained_policy(name, target)
        return self

    def _tick(self, label: str) -> None:
        self.bar.set_postfix_str(label)
        self.bar.update(1)

    def _policy(self, name: str) -> None:
        path = self.dir / f"{name}.zip"
        graph, model = lower_sb3_zip(path), load_sb3_policy(path)
        # seeds apart from the calibration flights' (10,000 on): agreement on unseen data
        _, probe = fly_episodes(numpy_ref.make_controller(graph), 4, seed=self.seed + 20_000,
                                record_obs=500)
        run = self.runs[name] = PolicyRun(name, graph, probe)
        float_actions = numpy_ref.run(graph, probe, record=()).outputs
        torch_actions = torch_controller(model)(probe)
        self._add(name, "torch", "float", torch_controller(model), torch_actions, float_actions)
        self._add(name, "numpy", "float", numpy_ref.make_controller(graph), float_actions,
                  float_actions)
        if graph.cycles == 1:  # the ANN: float32 and int8 on the MCU
            self._c_and_mcu(run, graph, "cortex-m7-float", float_actions)
            return self._integer(run, "cortex-m7", {}, float_actions)
        for target, allow in INT_TARGETS.items():
            self._integer(run, target, allow, float_actions)

    def _trained_policy(self, name: str, target: str) -> None:
        """A policy trained for `target`: its float graph, then compiled for that target with
        no approximation, on the target's backends."""
        graph = lower_sb3_zip(self.dir / f"{name}.zip")
        _, probe = fly_episodes(numpy_ref.make_controller(graph), 4, seed=self.seed + 20_000,
                                record_obs=500)
        run = self.trained_runs[name] = PolicyRun(name, graph, probe)
        float_actions = numpy_ref.run(graph, probe, record=()).outputs
        self._add(name, "numpy", "float", numpy_ref.make_controller(graph), float_actions,
                  float_actions)
        self._integer(run, target, {}, float_actions)

    def _add(self, policy, backend, target, controller, actions, float_actions):
        flight = _flight(controller, self.episodes, self.seed)
        self.rows.append(Row(policy, backend, target, flight, _agreement(actions, float_actions)))
        self._tick(f"{policy} {backend} {target}")
        return controller

    def _integer(self, run: PolicyRun, target: str, allow: dict, float_actions) -> None:
        if run.calibration is None:  # the same flights for every target of the policy
            run.calibration = calibration_observations(numpy_ref.make_controller(run.graph),
                                                       self.calibrate)
        calibration = run.calibration
        int_graph, _ = compile_integer(run.graph, get_profile(target), calibration, allow,
                                       numpy_ref.run)
        run.int_graphs[target] = int_graph
        result = numpy_ref.run(int_graph, run.probe, record=())
        self._add(run.name, "numpy-int", target, numpy_ref.make_int_controller(int_graph),
                  result.outputs, float_actions)
        if get_profile(target).mesh:  # a chip of cores on a mesh: the chip model flies it
            for timing in ("aligned", "hardware"):
                self._chip(run, int_graph, target, timing, result.outputs, float_actions)
        else:
            self._c_and_mcu(run, int_graph, target, float_actions)

    def _chip(self, run, int_graph, target, timing, int_actions, float_actions) -> None:
        controller = backends.controller_factory("chip")(int_graph, timing=timing)
        actions = controller.sim.run(run.probe, record=()).outputs
        self._add(run.name, f"chip ({timing})", target, controller, actions, float_actions)
        report = controller.report()
        run.chip_reports[(target, timing)] = report
        self.rows[-1].hardware = _loihi_figures(report)

    def _c_and_mcu(self, run: PolicyRun, graph, target: str, float_actions) -> None:
        policy = HostPolicy(graph)
        self._add(run.name, "c", target, policy.step_batch, policy.step_batch(run.probe),
                  float_actions)
        if self.with_mcu:
            import tempfile

            with tempfile.TemporaryDirectory() as tmp:
                write_sources(emit_c(graph, *selftest_cases(graph, 32)), Path(tmp))
                run.mcu[target] = mcu.report(tmp)
            self.rows[-1].hardware = _mcu_figures(run.mcu[target])


def _loihi_figures(report: dict) -> dict:
    return {"synops": report["synops_per_inference"], "spikes": report["spikes_per_inference"],
            "neuron_updates": report["neuron_updates_per_inference"],
            "energy_j": report["energy_per_inference_j"],
            "latency_s": report["latency_per_inference_s"],
            "max_control_hz": 1.0 / report["latency_per_inference_s"],
            "energy_table": report["energy"]["table"]}


def _mcu_figures(result: dict) -> dict:
    return {"energy_j": result["energy_per_inference_j"], "latency_s": result["est_latency_s"],
            "max_control_hz": result["max_control_hz"],
            "guaranteed_control_hz": result["guaranteed_control_hz"],
            "instructions": result["instructions_per_step"],
            "instructions_worst_case": result["instructions_worst_case"],
            "selftest": result["verdict"],
            "energy_table": "Cortex-M7 estimate, CPI 1"}
