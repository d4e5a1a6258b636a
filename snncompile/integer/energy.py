"""Energy and latency per inference: a pure function of event counters and a per-event table.

One inference is one control step of C cycles (timesteps on the chip). Tables, with sources:
- "davies2018": Loihi 1, Davies et al., IEEE Micro 38(1) 2018, Table 2 (pre-silicon, 0.75 V):
  synaptic spike op 23.6 pJ / 3.5 ns; neuron update active 81 pJ / 8.4 ns, inactive 52 pJ /
  5.3 ns; spike within a tile 1.7 pJ / 2.1 ns; tile hop east-west 3.0 pJ / 4.1 ns, north-south
  4.0 pJ / 6.5 ns; barrier sync over 1-32 tiles 113-465 ns (interpolated linearly in the
  tiles used, 465 ns beyond 32: an assumption between the two published figures). Timing: a
  core does its events one after another; a timestep lasts as long as its slowest core, plus
  the barrier.
- "sanafe": Loihi 1 calibrated against silicon, SANA-FE (Boyle et al., IEEE TCAD 2025,
  arch/loihi.yaml): synapse op (dense) 35.5 pJ / 3.8 ns; neuron update = soma access + update
  51.2 + 21.6 pJ / 6.0 + 3.7 ns; spike generation 69.3 pJ / 30 ns; axon out 111 pJ / 5.1 ns per
  message; axon in 0 pJ / 16 ns per received message; hops 3.0 pJ / 4.1 ns (E-W), 4.2 pJ /
  6.5 ns (N-S); sync per timestep 0.6 / 1.0 / 1.4 / 1.8 us from 1 / 2 / 4 / 29 tiles used (a
  step function: the entry of the largest tile count not above the tiles used). Timing as
  SANA-FE's "simple" model (src/schedule.cpp, schedule_messages_timestep_simple): each core
  has a neuron stage (updates, spikes, messages out) and a message stage (messages in,
  synaptic ops); a timestep lasts as long as the slowest stage of any core, plus the sync; hop
  time is transit, on no core. The paper reports errors within 12 % (energy) and 25 %
  (latency) against real Loihi.
- "loihi2-estimate": the Davies 2018 figures, labelled an estimate: Intel publishes no Loihi 2
  per-op table.
- "spinnaker2-keras-spiking": SpiNNaker2, the device table of keras-spiking
  (nengo/keras-spiking, keras_spiking/model_energy.py, which cites Hoeppner et al. 2019,
  arXiv 1903.08941, measured on a 28 nm SpiNNaker2 prototype): 450 pJ per synaptic op and
  2.19 nJ per neuron update (software neurons: every neuron is updated every timestep, so
  active and idle updates cost the same). An estimate for the 22 nm chip; no per-event times
  are given. Timing: SpiNNaker software advances one timestep per timer tick (a 1 ms
  machine_time_step in SpiNNakerManchester's examples), so a timestep lasts the tick: the
  sync entry is the tick and the events take no time of their own.
Latency sums each timestep's critical path (per drone, then averaged): the simulator folds its
per-timestep, per-core counters into it (`timestep_critical_ns`) as it runs.
Static (leakage) power is not modelled: none of these sources gives a per-core figure; reports
say so. Host transfers are reported apart, as a plainly labelled estimate (HOST_LINK).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from snncompile.errors import SnnCompileError

COUNTERS = ("synaptic_ops", "neuron_updates_active", "neuron_updates_idle", "spikes",
            "messages", "messages_in_tile", "hops_ew", "hops_ns", "messages_received",
            "barrier_syncs", "host_messages")
CHIP_COUNTERS = COUNTERS[:-1]  # counted per core and timestep; host messages per inference


@dataclass(frozen=True)
class EventCost:
    """Energy (pJ) and time (ns) of one event, the one cost record of every target (a Loihi
    table's events, the MCU's CPU cycle). `stage`: the part of a core whose time it takes
    ("core": all of a core's events in series; "neuron" / "message": SANA-FE's two stages;
    "transit": time on the network, on no core). `source` and `estimate` (no measured or
    published figure for this target) where the record stands alone, outside a table that
    carries them."""

    energy_pj: float
    time_ns: float
    stage: str = "core"
    source: str = ""
    estimate: bool = False


@dataclass(frozen=True)
class EnergyTable:
    """Per-event costs keyed by counter name, the sync time per timestep by tiles used
    (`sync_ns`: (tiles, ns) points, `sync_rule` "linear" between them or "step"), the table's
    source and whether it is an estimate for the target it is applied to."""

    name: str
    source: str
    costs: dict
    sync_ns: tuple
    sync_rule: str
    estimate: bool = False
    describes: tuple = ()  # the chips the table was measured or published for

    def estimate_for(self, chip: str) -> bool:
        """Whether figures priced by this table are an estimate for `chip`: the table is one,
        or it describes another chip (a table prices events; any Loihi-family graph takes
        any table, labelled)."""
        return self.estimate or chip not in self.describes


DAVIES2018 = EnergyTable("davies2018", "Davies et al. 2018, IEEE Micro, Table 2 (Loihi 1)", {
    "synaptic_ops": EventCost(23.6, 3.5),
    "neuron_updates_active": EventCost(81.0, 8.4),
    "neuron_updates_idle": EventCost(52.0, 5.3),
    "messages_in_tile": EventCost(1.7, 2.1),
    "hops_ew": EventCost(3.0, 4.1),
    "hops_ns": EventCost(4.0, 6.5),
}, sync_ns=((1, 113.0), (32, 465.0)), sync_rule="linear", describes=("loihi1",))

SANAFE = EnergyTable("sanafe", "SANA-FE, Boyle et al. 2025, IEEE TCAD, arch/loihi.yaml "
                               "(silicon-calibrated Loihi 1)", {
    "synaptic_ops": EventCost(35.5, 3.8, "message"),
    "messages_received": EventCost(0.0, 16.0, "message"),
    "neuron_updates_active": EventCost(51.2 + 21.6, 6.0 + 3.7, "neuron"),
    "neuron_updates_idle": EventCost(51.2, 6.0, "neuron"),  # soma access without an update
    "spikes": EventCost(69.3, 30.0, "neuron"),
    "messages": EventCost(111.0, 5.1, "neuron"),
    "hops_ew": EventCost(3.0, 4.1, "transit"),
    "hops_ns": EventCost(4.2, 6.5, "transit"),
}, sync_ns=((1, 600.0), (2, 1000.0), (4, 1400.0), (29, 1800.0)), sync_rule="step",
    describes=("loihi1",))

# the sanafe table's events, each timestep timed message by message as SANA-FE's detailed model
# does (integer/noc_timing.py): the network's queueing and congestion, not only the slowest core
DETAILED = "sanafe-detailed"
SANAFE_DETAILED = EnergyTable(DETAILED, SANAFE.source + "; timing: SANA-FE's detailed model "
                              "(src/schedule.cpp), integer/noc_timing.py", SANAFE.costs,
                              SANAFE.sync_ns, SANAFE.sync_rule, describes=("loihi1",))

LOIHI2_ESTIMATE = EnergyTable("loihi2-estimate", "estimate: the Loihi 1 figures of Davies et "
                              "al. 2018 Table 2; Intel publishes no Loihi 2 per-op table",
                              DAVIES2018.costs, DAVIES2018.sync_ns, DAVIES2018.sync_rule,
                              estimate=True, describes=("loihi2",))

SPINNAKER2_KERAS_SPIKING = EnergyTable(
    "spinnaker2-keras-spiking", "estimate: keras-spiking's SpiNNaker2 device figures "
    "(keras_spiking/model_energy.py, citing Hoeppner et al. 2019, arXiv 1903.08941, a 28 nm "
    "prototype); a timestep is one 1 ms timer tick of SpiNNaker software", {
        "synaptic_ops": EventCost(450.0, 0.0),
        "neuron_updates_active": EventCost(2190.0, 0.0),
        "neuron_updates_idle": EventCost(2190.0, 0.0),
    }, sync_ns=((1, 1e6),), sync_rule="step", estimate=True, describes=("spinnaker2",))
TABLES = {t.name: t for t in (DAVIES2018, SANAFE, SANAFE_DETAILED, LOIHI2_ESTIMATE,
                              SPINNAKER2_KERAS_SPIKING)}
# which tables price which chip, its own first: TargetProfile.energy_tables (targets.py); every
# table prices the events of any Loihi-family chip, and one that describes another chip (or is
# an estimate) is labelled so in each report (EnergyTable.estimate_for)

# Host <-> chip transfers: no published per-message figure; a plainly labelled estimate of a
# 32-bit word over the chip's parallel I/O at 10 pJ/bit and 10 ns per word.
HOST_LINK = {"energy_pj_per_message": 320.0, "time_ns_per_message": 10.0, "bytes_per_message": 4,
             "source": "estimate (no published figure): 32-bit word, 10 pJ/bit, 10 ns/word"}
SHORTCUT_SYNOP_PJ = 23.6  # the common shortcut: SynOps x the Loihi 1 synaptic op (Davies 2018)


def get_table(name: str) -> EnergyTable:
    """Table by name; unknown names list the known ones."""
    if name not in TABLES:
        raise SnnCompileError(f"unknown energy table {name!r}; known: {', '.join(TABLES)}")
    return TABLES[name]




def sync_ns(table: EnergyTable, tiles: int) -> float:
    """The table's sync (barrier) time per timestep over `tiles` tiles."""
    points = table.sync_ns
    tiles = max(tiles, points[0][0])
    if table.sync_rule == "step":  # the entry of the largest tile count not above `tiles`
        return max((p for p in points if p[0] <= tiles), key=lambda p: p[0])[1]
    (x0, y0), (x1, y1) = points[0], points[-1]
    return y0 + (y1 - y0) * (min(tiles, x1) - x0) / (x1 - x0)


def stage_times(table: EnergyTable) -> dict[str, np.ndarray]:
    """Per stage, the time (ns) of one of each CHIP_COUNTERS event (zero when elsewhere)."""
    stages = {c.stage for c in table.costs.values()} - {"transit"}
    return {stage: np.array([table.costs[k].time_ns if k in table.costs and
                             table.costs[k].stage == stage else 0.0 for k in CHIP_COUNTERS])
            for stage in sorted(stages)}


def timestep_critical_ns(table: EnergyTable, counts: np.ndarray) -> np.ndarray:
    """The critical path of timesteps, sync excluded: `counts` (..., cores, CHIP_COUNTERS)
    holds each core's events of one timestep; the result (...) is the slowest stage of any
    core."""
    counts = np.asarray(counts, dtype=np.float64)
    per_stage = [(counts @ times).max(axis=-1) for times in stage_times(table).values()]
    return np.max(per_stage, axis=0)


def critical_ns_totals(tables: list, counts: np.ndarray) -> list[float]:
    """For each table, `timestep_critical_ns` summed over every timestep of `counts` (...,
    cores, CHIP_COUNTERS), all tables' stages from one product of the counts."""
    times, widths = stage_matrix(tuple(t.name for t in tables))
    counts = np.asarray(counts, dtype=np.float64)
    cores = counts.shape[-2]
    # (stages, timesteps x cores): one matrix product, then each stage's slowest core along
    # the contiguous last axis
    per_stage = (times.T @ counts.reshape(-1, counts.shape[-1]).T).reshape(len(times.T), -1,
                                                                           cores)
    slowest = _slowest_core(per_stage)  # (stages, timesteps)
    totals, first = [], 0
    for width in widths:
        totals.append(float(slowest[first:first + width].max(axis=0).sum()))
        first += width
    return totals


def _slowest_core(per_stage: np.ndarray) -> np.ndarray:
    """The maximum over the last axis (cores): for a few cores, core by core over whole
    (stages, timesteps) slices (numpy reduces a short contiguous axis element by element,
    about ten times slower)."""
    cores = per_stage.shape[-1]
    if cores > 16:
        return per_stage.max(axis=-1)
    slowest = per_stage[..., 0].copy()
    for core in range(1, cores):
        np.maximum(slowest, per_stage[..., core], out=slowest)
    return slowest


@lru_cache(maxsize=8)
def stage_matrix(names: tuple) -> tuple[np.ndarray, tuple]:
    """(CHIP_COUNTERS x every stage of the named tables, each table's number of stages): a
    core's time in each stage is its counters times the stage's column."""
    stages = [list(stage_times(get_table(n)).values()) for n in names]
    return np.stack([v for per_table in stages for v in per_table], axis=1), \
        tuple(len(per_table) for per_table in stages)


def inference_cost(total: dict, critical_ns: float, timesteps: int, table: EnergyTable,
                   control_period_s: float, tiles: int = 32) -> dict:
    """Energy and latency of one inference from its counters: `total` (all cores, per
    inference) and `critical_ns` (its timesteps' critical paths summed, sync excluded,
    `timestep_critical_ns`). Pure: counts x table; latency = critical path + one sync per
    timestep."""
    by_category = {k: total.get(k, 0) * c.energy_pj * 1e-12 for k, c in table.costs.items()}
    sync = sync_ns(table, tiles)
    latency = (critical_ns + timesteps * sync) * 1e-9
    energy = sum(by_category.values())
    host = total.get("host_messages", 0)
    return {
        "table": table.name, "table_source": table.source, "estimate": table.estimate,
        "describes": list(table.describes),
        "energy_per_inference_j": energy, "energy_by_category_j": by_category,
        "time_per_timestep_s": latency / max(timesteps, 1), "sync_per_timestep_s": sync * 1e-9,
        "timesteps": timesteps, "latency_per_inference_s": latency,
        "power_at_control_rate_w": energy / control_period_s,
        "control_period_fraction": latency / control_period_s,
        "static_power": "not modelled (no published per-core figure in the sources)",
        "host": {"messages": host, "bytes": host * HOST_LINK["bytes_per_message"],
                 "energy_j": host * HOST_LINK["energy_pj_per_message"] * 1e-12,
                 "time_s": host * HOST_LINK["time_ns_per_message"] * 1e-9,
                 "source": HOST_LINK["source"]},
        "shortcut_energy_j": total.get("synaptic_ops", 0) * SHORTCUT_SYNOP_PJ * 1e-12,
    }
