"""The Loihi-style multi-core simulator backend: chip model (chip.py), event-counting execution
(sim.py), and the registry entry points: run, make_controller, and the per-inference report
(energy and latency from snncompile.integer.energy)."""

from __future__ import annotations

import numpy as np

from snncompile.backends.loihi.sim import Simulator
from snncompile.errors import SnnCompileError
from snncompile.integer import energy
from snncompile.integer.targets import TargetProfile, get_profile, in_words, mesh_chips

CHIP_TARGETS = mesh_chips()  # the profiles whose chip (a mesh of cores) this backend simulates


def profile_of(graph, target: str | None = None):
    """The chip profile: the graph's own target (which `target`, if given, must match); loihi2
    for a graph compiled for no target (hand-built integer graphs, the conformance cases)."""
    own = graph.attrs.get("target")
    if own is not None and own not in CHIP_TARGETS:
        raise SnnCompileError(f"graph compiled for {own}, not a neuromorphic chip; the chip "
                              f"backend simulates graphs compiled for {in_words(CHIP_TARGETS)}")
    if target is not None and own is not None and target != own:
        raise SnnCompileError(f"graph compiled for {own}, not {target}: compile it for {target}")
    if target is not None and target not in CHIP_TARGETS:
        raise SnnCompileError(f"the chip backend simulates {in_words(CHIP_TARGETS)}, not "
                              f"{target!r}")
    return get_profile(target or own or "loihi2")


def run(graph, obs, record=()):
    """The registry's `loihi` runner: aligned timing, bit-exact to numpy-int."""
    return Simulator(graph, profile_of(graph)).run(obs, record)


class LoihiController:
    """Closed-loop controller that accumulates the chip's counters over every inference."""

    def __init__(self, graph, timing: str = "aligned", window: str = "extend",
                 target=None, readout: str = "host", detailed_timing: bool = False):
        """`target`: a chip name (checked against the graph's own), or a TargetProfile as
        is (a chip of other core sizes or mesh, as the placement was made for); `readout`
        and `detailed_timing`: see Simulator."""
        profile = target if isinstance(target, TargetProfile) else profile_of(graph, target)
        self.sim = Simulator(graph, profile, timing, window, readout, detailed_timing)
        self.inferences, self.total, self.per_core = 0, {}, None
        self.critical_ns = dict.fromkeys(energy.TABLES, 0.0)
        self.control_period_s = float(graph.attrs.get("control_period_s", 0.01))
        self.active = None

    def set_active(self, mask: np.ndarray) -> None:
        """Drones still flying: only they run (and count); parked drones get zero actions.
        Integer graphs are exactly batch-independent, so this changes no flying drone's bits."""
        self.active = mask

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.active is None or self.active.all():
            return self._infer(obs)
        actions = np.zeros((obs.shape[0], self.sim.graph.op(self.sim.graph.output_node()).size))
        if self.active.any():
            actions[self.active] = self._infer(obs[self.active])
        return actions

    def _infer(self, obs: np.ndarray) -> np.ndarray:
        result = self.sim.run(obs, record=())
        self.inferences += result.hardware["batch"]
        self._accumulate(result.hardware)
        return result.outputs

    def _accumulate(self, hw: dict) -> None:
        """Adds a run's hardware counters (a Result's hardware) to the controller's totals."""
        for key, value in hw["total"].items():
            self.total[key] = self.total.get(key, 0) + value
        for key, value in hw["critical_ns"].items():
            self.critical_ns[key] += value
        if self.per_core is None:
            self.per_core = [dict(c) for c in hw["per_core"]]
        else:
            for mine, new in zip(self.per_core, hw["per_core"]):
                for key, value in new.items():
                    mine[key] += value

    def report(self, table: str | None = None) -> dict:
        """Counters and energy / latency per inference (one control step)."""
        return inference_report(self.sim, self.total, self.per_core or [], self.critical_ns,
                                self.inferences, self.control_period_s, table)


class CarriedLoihiController(LoihiController):
    """Closed-loop controller of a stream graph on the chip: each call is one control step of C
    timesteps on the compartments, currents and spikes in flight the previous call left (the
    Python model: the C kernel's state lives within one call), every row its own episode,
    zeroed by reset() when episodes start. Every row runs; only the rows still flying are
    counted (the counters are per row, and integer rows are independent)."""

    def __init__(self, graph, timing: str = "aligned", window: str = "extend", target=None,
                 readout: str = "host", detailed_timing: bool = False):
        super().__init__(graph, timing, window, target, readout, detailed_timing)
        self.reset()

    def reset(self) -> None:
        """New episodes: the state starts at zero; the counters of earlier flights are kept
        (folded into self.total, self.per_core and self.critical_ns)."""
        self._fold_step()
        self.step, self.steps = None, 0

    def _fold_step(self) -> None:
        step = getattr(self, "step", None)
        if step is None:
            return
        self._accumulate(step.result(()).hardware)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        from snncompile.backends.loihi.sim import _Step

        obs = self.sim._checked(obs)
        if self.step is None or self.step.batch != len(obs):
            self._fold_step()
            self.step, self.steps = _Step(self.sim, obs, stream=True), 0
            self.step.trace = {}  # a flight records no per-timestep trace (memory)
        active = np.ones(len(obs), bool) if self.active is None else self.active
        host_before = self.step.host
        self.sim.execute_stream(self.step, [obs], self.sim.cycles, lambda k, run: None,
                                first_step=self.steps)
        self.steps += 1
        counts = np.stack(self.step.timestep_counts, axis=1)
        self.step.timestep_counts = []
        self.step.fold_timesteps(counts, active)
        self.step.host = host_before + (self.step.host - host_before) * active.sum() // len(obs)
        self.inferences += int(active.sum())
        outputs = self.step.values[self.sim.graph.output_node()].astype(np.float64)
        outputs[~active] = 0.0
        return outputs

    def report(self, table: str | None = None) -> dict:
        """Counters and energy / latency per inference: one control step of C timesteps (the
        stream's timesteps, whatever the timing: no window is added per step)."""
        self._fold_step()
        self.step = None  # folded: the next call starts a run again (as after reset)
        return inference_report(self.sim, self.total, self.per_core or [], self.critical_ns,
                                self.inferences, self.control_period_s, table,
                                timesteps=self.sim.cycles)


def inference_report(sim: Simulator, total: dict, per_core: list, critical_ns: dict,
                     inferences: int, control_period_s: float, table: str | None = None,
                     timesteps: int | None = None) -> dict:
    """Per-inference counters (NeuroBench names where they exist) and the energy model.
    `critical_ns`: per table, the critical paths of every timestep of the `inferences`
    summed (a Result's hardware["critical_ns"]); `timesteps` per inference (default the
    simulator's: a stream runs C per input)."""
    timesteps = timesteps or sim.timesteps
    n = max(inferences, 1)
    per_inference = {k: v / n for k, v in total.items()}
    cores = [{k: v / n for k, v in c.items()} for c in per_core]
    target = sim.chip.profile.name
    if table is not None:
        energy.get_table(table)  # an unknown name is a named error
    own = sim.chip.profile.energy_tables
    names = dict.fromkeys([table or own[0], *own])
    if energy.DETAILED in names and not sim.detailed:
        raise SnnCompileError(f"energy table {energy.DETAILED!r} times each message: run with "
                              "the detailed timing (snncompile simulate --energy-table "
                              f"{energy.DETAILED}, or snncompile.backends.loihi.sim."
                              "Simulator(graph, target, detailed_timing=True))")
    costs = {name: energy.inference_cost(per_inference, critical_ns[name] / n,
                                         timesteps, energy.get_table(name),
                                         control_period_s, sim.chip.tiles)
             for name in names}
    for name, cost in costs.items():  # a table of another chip is an estimate for this one
        cost["estimate"] = energy.get_table(name).estimate_for(target)
    cost = next(iter(costs.values()))
    per_layer: dict[str, dict] = {}
    for core, counts in zip(sim.chip.cores, cores):
        layer = per_layer.setdefault(core.node, dict.fromkeys(counts, 0.0))
        for key, value in counts.items():
            layer[key] += value
    neurons = sum(c.hi - c.lo for cores in sim.chip.layer_cores.values() for c in cores)
    updates = per_inference.get("neuron_updates_active", 0.0) + \
        per_inference.get("neuron_updates_idle", 0.0)
    return {"target": sim.chip.profile.name, "timing": sim.timing, "window": sim.window,
            "event_inputs": sim.events_from, "readout": sim.readout, "readout_means": {
                "host": "the host reads the last layer's spike counters and computes the head",
                "chip": "the head's outputs are compartments on chip (their messages, synaptic "
                        "ops and updates counted); the host reads them"}[sim.readout],
            "inferences": inferences, "cores_used": len(sim.chip.cores),
            "tiles_used": sim.chip.tiles, "timesteps_per_inference": timesteps,
            "synops_per_inference": per_inference.get("synaptic_ops", 0.0),
            "spikes_per_inference": per_inference.get("spikes", 0.0),
            "neuron_updates_per_inference": per_inference.get("neuron_updates_active", 0.0)
            + per_inference.get("neuron_updates_idle", 0.0),
            "hops_per_inference": per_inference.get("hops_ew", 0.0)
            + per_inference.get("hops_ns", 0.0),
            "counters_per_inference": per_inference, "counters_per_layer": per_layer,
            "neurobench": {
                "synaptic_operations_effective_acs": per_inference.get("synaptic_ops", 0.0),
                "activation_sparsity": 1.0 - per_inference.get("spikes", 0.0)
                / max(neurons * timesteps, 1),
                "membrane_updates": updates,
                "note": "ACs = delivered spikes x fan-out (every weight counted, zeros too); "
                        "the layer-1 current is computed once per control step on the host, "
                        "so its MACs are not chip operations (NeuroBench would count them "
                        "every timestep)"},
            "energy_per_inference_j": cost["energy_per_inference_j"] + cost["host"]["energy_j"],
            "latency_per_inference_s": cost["latency_per_inference_s"] + cost["host"]["time_s"],
            "host_transfers_included": "energy and latency above include the host transfers "
                                      "(a labelled estimate); `energy` holds the chip alone",
            "energy": cost, "energy_by_table": costs}


def make_controller(graph, timing: str = "aligned", window: str = "extend",
                    target: str | None = None, readout: str = "host",
                    detailed_timing: bool = False):
    """The registry's `loihi` controller factory (a stream graph's carries its state)."""
    controller = CarriedLoihiController if graph.attrs.get("stream") else LoihiController
    return controller(graph, timing, window, target, readout, detailed_timing)
