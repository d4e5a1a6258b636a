"""Energy and latency per inference: a pure function of event counters and a per-event table.

One inference is one control step of C cycles (timesteps on the chip). Tables, with sources:
- "davies2018": Loihi 1, Davies et al., IEEE Micro 38(1) 2018, Table 2 (pre-silicon, 0.75 V):
  synaptic spike op 23.6 pJ / 3.5 ns; neuron update active 81 pJ / 8.4 ns, inactive 52 pJ /
  5.3 ns; spike within a tile 1.7 pJ / 2.1 ns; tile hop east-west 3.0 pJ / 4.1 ns, north-south
  4.0 pJ / 6.5 ns; barrier sync over 1-32 tiles 113-465 ns (interpolated linearly in the
  tiles used, 465 ns beyond 32: an assumption between the two published figures).
- "sanafe": Loihi 1 calibrated against silicon, SANA-FE (Boyle et al., IEEE TCAD 2025,
  arch/loihi.yaml): synapse op (dense) 35.5 pJ / 3.8 ns; neuron update = soma access + update
  51.2 + 21.6 pJ / 6.0 + 3.7 ns; spike generation 69.3 pJ / 30 ns; axon out 111 pJ / 5.1 ns per
  message; hops 3.0 pJ / 4.1 ns (E-W), 4.2 pJ / 6.5 ns (N-S). The paper reports errors within
  12 % (energy) and 25 % (latency) against real Loihi. Barrier time taken from Davies 2018.
- "loihi2-estimate": the Davies 2018 figures, labelled an estimate: Intel publishes no Loihi 2
  per-op table.
Static (leakage) power is not modelled: none of these sources gives a per-core figure; reports
say so. Host transfers are reported apart, as a plainly labelled estimate (HOST_LINK).
"""

from __future__ import annotations

from dataclasses import dataclass

from snncompile.errors import SnnCompileError

COUNTERS = ("synaptic_ops", "neuron_updates_active", "neuron_updates_idle", "spikes",
            "messages", "messages_in_tile", "hops_ew", "hops_ns", "barrier_syncs",
            "host_messages")


@dataclass(frozen=True)
class EventCost:
    """Energy (pJ) and time (ns) of one event; time adds to the core that does the work."""

    energy_pj: float
    time_ns: float


@dataclass(frozen=True)
class EnergyTable:
    """Per-event costs keyed by counter name, with the table's source and whether it is an
    estimate for the target it is applied to."""

    name: str
    source: str
    costs: dict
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
    "barrier_syncs": EventCost(0.0, 465.0),
}, describes=("loihi1",))

SANAFE = EnergyTable("sanafe", "SANA-FE, Boyle et al. 2025, IEEE TCAD, arch/loihi.yaml "
                               "(silicon-calibrated Loihi 1)", {
    "synaptic_ops": EventCost(35.5, 3.8),
    "neuron_updates_active": EventCost(51.2 + 21.6, 6.0 + 3.7),
    "neuron_updates_idle": EventCost(51.2, 6.0),  # soma access without an update (assumed)
    "spikes": EventCost(69.3, 30.0),
    "messages": EventCost(111.0, 5.1),
    "hops_ew": EventCost(3.0, 4.1),
    "hops_ns": EventCost(4.2, 6.5),
    "barrier_syncs": EventCost(0.0, 465.0),  # Davies et al. 2018, Table 2
}, describes=("loihi1",))

LOIHI2_ESTIMATE = EnergyTable("loihi2-estimate", "estimate: the Loihi 1 figures of Davies et "
                              "al. 2018 Table 2; Intel publishes no Loihi 2 per-op table",
                              DAVIES2018.costs, estimate=True, describes=("loihi2",))

TABLES = {t.name: t for t in (DAVIES2018, SANAFE, LOIHI2_ESTIMATE)}
DEFAULT_TABLE = {"loihi1": "davies2018", "loihi2": "loihi2-estimate"}
# every table prices the events of any Loihi-family chip; one that describes another chip (or is
# an estimate) is labelled so in each report (EnergyTable.estimate_for)
TABLES_FOR = {"loihi1": ("davies2018", "sanafe", "loihi2-estimate"),
              "loihi2": ("loihi2-estimate", "davies2018", "sanafe")}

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


def busy_ns(counts: dict, table: EnergyTable) -> float:
    """Time a core spends on its events (barrier excluded)."""
    return sum(counts.get(k, 0) * c.time_ns for k, c in table.costs.items()
               if k != "barrier_syncs")


def barrier_ns(tiles: int) -> float:
    """Barrier time over `tiles` tiles: Davies 2018 Table 2 gives 113 ns (1 tile) to 465 ns
    (32 tiles); linear in between (assumed), 465 ns beyond."""
    return 113.0 + (465.0 - 113.0) * (min(max(tiles, 1), 32) - 1) / 31


def inference_cost(total: dict, per_core: list[dict], timesteps: int, table: EnergyTable,
                   control_period_s: float, tiles: int = 32) -> dict:
    """Energy and latency of one inference from its counters: `total` (all cores) and
    `per_core` (each core's counts over the inference). Pure: counts x table. Time per
    timestep = the slowest core's mean busy time per timestep + one barrier."""
    by_category = {k: total.get(k, 0) * c.energy_pj * 1e-12 for k, c in table.costs.items()}
    slowest = max((busy_ns(core, table) for core in per_core), default=0.0) / max(timesteps, 1)
    step_ns = slowest + barrier_ns(tiles)
    host = total.get("host_messages", 0)
    latency = timesteps * step_ns * 1e-9
    energy = sum(by_category.values())
    return {
        "table": table.name, "table_source": table.source, "estimate": table.estimate,
        "describes": list(table.describes),
        "energy_per_inference_j": energy, "energy_by_category_j": by_category,
        "time_per_timestep_s": step_ns * 1e-9, "timesteps": timesteps,
        "latency_per_inference_s": latency,
        "power_at_control_rate_w": energy / control_period_s,
        "control_period_fraction": latency / control_period_s,
        "static_power": "not modelled (no published per-core figure in the sources)",
        "host": {"messages": host, "bytes": host * HOST_LINK["bytes_per_message"],
                 "energy_j": host * HOST_LINK["energy_pj_per_message"] * 1e-12,
                 "time_s": host * HOST_LINK["time_ns_per_message"] * 1e-9,
                 "source": HOST_LINK["source"]},
        "shortcut_energy_j": total.get("synaptic_ops", 0) * SHORTCUT_SYNOP_PJ * 1e-12,
    }
