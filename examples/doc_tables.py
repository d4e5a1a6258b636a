"""The result tables of README.md and docs/, generated from the committed JSON files.

    python examples/doc_tables.py           # rewrite every generated table in place
    python examples/doc_tables.py --check   # exit 1, naming the table, if one is out of date

A generated table sits between `<!-- table NAME -->` and `<!-- end table -->`; NAME is a key of
TABLES, whose function reads the files it names and returns the markdown. Edit the JSON (by
rerunning the command that wrote it), not the table: tests/test_doc_numbers.py fails on a
table that differs from its files and on a number elsewhere in the docs that no file cited
beside it holds.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"(<!-- table ([\w-]+) -->\n)(.*?)(<!-- end table -->)", re.S)
POLICIES = ROOT / "examples" / "policies"


def _load(relative: str) -> dict:
    return json.loads((ROOT / relative).read_text())


def _rows(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows]) + "\n"


def _reward(flight: dict, spread: str = "sem_reward") -> str:
    return f"{flight['mean_reward']:.2f} +- {flight[spread]:.2f}"


def _episodes(flights) -> str:
    """"N" where every flight flew N episodes (the column's header says it), else a named
    error: a table cannot state one count for flights of several."""
    counts = {int(f["episodes"]) for f in flights}
    if len(counts) != 1:
        raise SystemExit(f"flights of {sorted(counts)} episodes in one column")
    return f"{counts.pop():,}"


def _source(*files: str) -> str:
    return "\nSource: " + ", ".join(f"`{f}`" for f in files) + ".\n"


def shipped() -> str:
    """Table 1 of the paper, reproduced: the shipped policies over 1000 episodes."""
    names = {"ann": "ANN", "snn_c10": "SNN C = 10", "snn_c5": "SNN C = 5"}
    evals = {k: _load(f"examples/policies/{k}_eval.json") for k in names}
    paper = _load("examples/paper.json")["table_1"]
    columns = list(evals.values()) + list(paper.values())
    header = [""] + list(names.values()) + [f"paper {k}" for k in paper]
    rows = [["crash rate (%)"] + [f"{c['crash_rate']:.1f}" for c in columns],
            ["reward, successful (+- std)"]
            + [_reward(c["successful"], "std_reward") for c in columns],
            ["reward, crashed (+- std)"] + [_reward(c["crashed"], "std_reward") for c in columns],
            ["mean speed, successful (m/s)"]
            + [f"{c['successful']['mean_speed']:.2f}" for c in columns]]
    return _rows(header, rows) + _source(*(f"examples/policies/{k}_eval.json" for k in names),
                                         "examples/paper.json")


def starts() -> str:
    """Each policy flown from the paper's box and from gate starts."""
    policies = {"ann": "box -> ANN", "snn_c10": "box -> SNN C = 10", "snn_c5": "box -> SNN C = 5",
                "ann_gate": "gate -> ANN", "snn_c10_gate": "gate -> SNN C = 10"}
    rows = []
    for key, label in policies.items():
        box, gate = (_load(f"examples/policies/{key}_eval{s}.json") for s in ("", "_gate"))
        rows.append([label] + [f"{f['mean_reward']:.2f} / {f['crash_rate']:.1f} %"
                               for f in (box, gate)])
    return _rows(["trained from -> policy", "flown from the box", "flown from gate starts"],
                 rows) + _source("examples/policies/*_eval.json", "*_eval_gate.json")


def quantization() -> str:
    """Post-training quantization per integer target, 1000 episodes on numpy-int."""
    rows = []
    for key, label in (("snn_c10", "SNN C = 10"), ("snn_c5", "SNN C = 5")):
        q = _load(f"examples/policies/{key}_quantization.json")
        rows.append([label] + [f"{q[t]['mean_reward']:.2f} / {q[t]['crash_rate']:.1f} %"
                               for t in ("float", "loihi2", "cortex-m7", "loihi1")])
    return _rows(["", "float", "loihi2", "cortex-m7", "loihi1 (reset to zero)"], rows) + \
        _source("examples/policies/snn_c10_quantization.json", "snn_c5_quantization.json")


CHIP_RUNS = {"snn_c10_loihi1_aligned": "loihi1, aligned",
             "snn_c10_loihi2_aligned": "loihi2, aligned",
             "snn_c10_loihi2_hw_extend": "loihi2, hardware timing, extend",
             "snn_c10_loihi2_hw_truncate_sanafe_chip": "loihi2, hardware, truncate, SANA-FE "
                                                       "table, outputs on chip"}


def chip() -> str:
    """The shipped SNN C = 10 flown on the chip model: per-inference figures."""
    rows, runs = [], [_load(f"examples/loihi/{key}.json") for key in CHIP_RUNS]
    for (key, label), run in zip(CHIP_RUNS.items(), runs):
        hw = run["hardware"]
        rows.append([label, hw["energy"]["table"], _reward(run["flight"]),
                     f"{run['energy_per_inference_j'] * 1e9:.1f} nJ",
                     f"{run['latency_per_inference_s'] * 1e6:.1f} us",
                     f"{run['synops_per_inference']:,.0f}", f"{run['spikes_per_inference']:.0f}",
                     run["verify"]["verdict"] if "verify" in run else "-"])
    episodes = _episodes(run["flight"] for run in runs)
    return _rows(["target, timing", "energy table", f"reward +- SE ({episodes})", "energy",
                  "latency",
                  "synops", "spikes", "--verify"], rows) + _source("examples/loihi/*.json")


def sanafe_speed() -> str:
    """`bench sim`: the chip kernel against SANA-FE, synaptic events per second."""
    bench = _load("examples/bench_sim.json")["sanafe"]
    rows = [[r["network"], r["target"], str(r["cores_used"]),
             f"{r['ours_synops_per_s'] / 1e6:,.0f} M", f"{r['sanafe_synops_per_s'] / 1e6:,.2f} M",
             f"{r['speedup_vs_sanafe']:,.0f}x", f"{r['speedup_vs_sanafe_with_traces']:,.0f}x"]
            for r in bench["networks"]]
    return _rows(["network", "target", "cores", "ours", f"SANA-FE {bench['sanafe_version']}",
                  "ours / SANA-FE", "with SANA-FE's traces"], rows) + \
        _source("examples/bench_sim.json")


MCU_ROWS = {"snn_c10_int": "SNN C = 10, integer", "snn_c5_int": "SNN C = 5, integer",
            "snn_c5_energy_m7_int": "SNN C = 5, energy-aware on the M7 (snn_c5_energy_m7)",
            "snn_c10_float": "SNN C = 10, float32, event-driven",
            "snn_c10_float_dense": "SNN C = 10, float32, dense (the paper-style port)",
            "ann": "ANN, float32", "ann_int8": "ANN, int8"}


def mcu() -> str:
    """The emulated Cortex-M7: instructions, rates and energy per control step."""
    table = _load("examples/mcu/table.json")
    rows = [[label, f"{r['instructions_per_step']:,.0f}",
             f"{r['instructions_worst_case']:,.0f}", f"{r['est_latency_s'] * 1e6:,.0f} us",
             f"{r['max_control_hz']:,.0f} / {r['guaranteed_control_hz']:,.0f} Hz",
             f"{r['energy_per_inference_j'] * 1e6:.1f} uJ", f"{r['flash_bytes']:,}"]
            for key, label in MCU_ROWS.items() for r in [table[key]]]
    return _rows(["policy", "instructions / step (mean)", "worst case", "latency (mean)",
                  "max rate: mean / guaranteed", "energy / step", "flash (B)"], rows) + \
        _source("examples/mcu/table.json")


def target_training() -> str:
    """Trained for the target against compiled after training, 1000 episodes."""
    rows = []
    for key, target in (("snn_c10_loihi1", "loihi1"), ("snn_c10_loihi2_hw", "loihi2")):
        record = _load(f"examples/policies/{key}_eval.json")
        for backend, post in record["post_training"].items():
            trained = next(v for k, v in record["target_trained"].items()
                           if k.split(" (")[0] == backend.split(" (")[0])
            label = backend.replace("loihi ", "chip, ")
            rows.append([f"{target}, {label}",
                         f"{_reward(post)}, {post['crash_rate']:.1f} %",
                         f"{key}.zip: {_reward(trained)}, {trained['crash_rate']:.1f} %"])
    return _rows(["target, backend", "post-training (snn_c10.zip)", "trained for the target"],
                 rows) + _source("examples/policies/snn_c10_loihi1_eval.json",
                                 "snn_c10_loihi2_hw_eval.json")


def _weight(w: float) -> str:
    """3e-5, not 3e-05 or 0.0001, every digit kept (the run folders' tags)."""
    from snncompile.demo.frontier import weight_tag

    return "0" if w == 0 else weight_tag(w)


def _frontier(relative: str) -> str:
    data = _load(relative)
    rows = [[_weight(p["point"]["weight"]), f"{p['steps'] / 1e6:.1f} M", _reward(p["flight"]),
             f"{p['loihi2']['synops']:,.0f}", f"{p['loihi2']['energy_j'] * 1e9:.0f} nJ",
             f"{p['cortex_m7']['instructions']:,.0f}",
             f"{p['cortex_m7']['instructions_worst_case']:,.0f}"] for p in data["points"]]
    ann = data["ann"]
    rows.append(["int8 ANN", "-", _reward(ann["flight"]), "-", "-",
                 f"{ann['cortex_m7']['instructions']:,.0f}",
                 f"{ann['cortex_m7']['instructions_worst_case']:,.0f}"])
    episodes = _episodes(p["point"] for p in data["points"])
    return _rows(["W", "steps", f"reward +- SE ({episodes})", "loihi2 synops", "loihi2 energy",
                  "M7 instructions (mean)", "worst case"], rows) + _source(relative)


def frontier() -> str:
    """Energy-aware fine-tunes of snn_c10 priced on loihi2."""
    return _frontier("examples/training/frontier/frontier.json")


def frontier_m7() -> str:
    """Energy-aware fine-tunes of snn_c5 priced on the Cortex-M7."""
    return _frontier("examples/training/m7/frontier/frontier.json")


def sweep() -> str:
    """The cycle study: mean +- std over seeds."""
    data = _load("examples/training/sweep/sweep.json")
    mean_std = lambda pair, digits=1: f"{pair[0]:.{digits}f} +- {pair[1]:.{digits}f}"  # noqa: E731
    rows = []
    for cycles, cell in sorted(data.items(), key=lambda item: int(item[0])):
        c = cell["conditions"]
        rows.append([cycles, mean_std(cell["training"]["converged_reward"]),
                     mean_std(c["100 Hz"]["mean_reward"]),
                     f"{mean_std(c['inference-constrained']['mean_reward'])} at "
                     f"{c['inference-constrained']['control_hz']:.0f} Hz",
                     mean_std(c["frequency-constrained"]["mean_reward"]),
                     f"{cell['hardware']['cortex_m7']['latency_s'][0] * 1e6:.0f} us",
                     f"{cell['hardware']['loihi2']['latency_s'][0] * 1e6:.1f} us"])
    any_cell = next(iter(data.items()))
    tau = any_cell[1]["conditions"]["inference-constrained"]["control_hz"] * int(any_cell[0])
    common = any_cell[1]["conditions"]["frequency-constrained"]["control_hz"]
    return _rows(["C", "converged training reward", "reward at 100 Hz",
                  f"at {tau:g} / C Hz (the paper's tau)", f"at {common:g} Hz", "M7 latency",
                  "Loihi 2 latency"], rows) + _source("examples/training/sweep/sweep.json")


def stateful() -> str:
    """The stateful Pendulum controller on every backend, 100 episodes."""
    data = _load("examples/stateful/pendulum_stateful_c1_ft.json")
    rows = [[name.replace("loihi (", "chip ("), f"{f['mean_reward']:.1f} +- {f['std_reward']:.1f}",
             f"{100 * f['rel_diff_to_torch']:.1f} %"] for name, f in data["flights"].items()]
    return _rows(["backend", "return +- std", "from torch"], rows) + \
        _source("examples/stateful/pendulum_stateful_c1_ft.json")


def pendulum() -> str:
    """The Pendulum-v1 SNN C = 10 on every backend, 100 episodes (examples/pendulum/run.sh)."""
    folder = "examples/pendulum"
    rows, flights = [], []
    for graph, backend, name in (("float policy", "torch", "eval_torch"),
                                 ("loihi2 graph", "numpy-int", "eval_loihi2_numpy-int"),
                                 ("loihi2 graph", "chip, aligned", "simulate_loihi2_aligned"),
                                 ("loihi2 graph", "chip, hardware timing",
                                  "simulate_loihi2_hardware"),
                                 ("cortex-m7 graph", "numpy-int", "eval_cortex-m7_numpy-int"),
                                 ("cortex-m7 graph", "c", "eval_cortex-m7_c")):
        run = _load(f"{folder}/{name}.json")
        flight = run.get("flight", run)
        flights.append(flight)
        cost = (f"{run['synops_per_inference']:,.0f} synops, "
                f"{run['energy_per_inference_j'] * 1e9:.0f} nJ, "
                f"{run['latency_per_inference_s'] * 1e6:.1f} us") if "flight" in run else ""
        verify = f" (--verify {run['verify']['verdict']})" if "verify" in run else ""
        rows.append([graph, backend + verify, _reward(flight), cost])
    m7 = _load(f"{folder}/mcu_cortex-m7.json")
    rows[-1][-1] = (f"QEMU: {m7['instructions_per_step']:,.0f} instructions (mean), "
                    f"{m7['instructions_worst_case']:,.0f} worst case")
    return _rows(["Pendulum-v1, SNN C = 10", "backend", f"return +- SE ({_episodes(flights)})",
                  "per inference"], rows) + _source(f"{folder}/*.json")


def nir_lif() -> str:
    """The NIR paper's one-LIF test: spike steps on every platform and backend."""
    data = _load("examples/nir_paper.json")["lif"]
    groups = {}
    for source, runs in (("the NIR paper's", data["platforms"]),
                         ("snncompile", data["snncompile"])):
        for name, steps in runs.items():
            groups.setdefault((source, tuple(steps)), []).append(name)
    rows = [[f"{source}: {', '.join(names)}".replace("loihi loihi", "chip loihi").replace(
                 "loihi spinnaker2", "chip spinnaker2"), ", ".join(map(str, steps))]
            for (source, steps), names in groups.items()]
    return _rows(["source", "spike steps"], rows) + _source("examples/nir_paper.json")


def nir_paper() -> str:
    """The NIR paper's Braille networks: output spikes equal to the float graph's."""
    data = _load("examples/nir_paper.json")["braille"]
    targets = ("loihi1", "loihi2", "cortex-m7", "spinnaker2")
    rows = [[name] + [f"{100 * cell['targets'][t]['outputs_equal_float']:.1f} %"
                      for t in targets] for name, cell in data.items()]
    return _rows(["file"] + list(targets), rows) + _source("examples/nir_paper.json")


def training_speed() -> str:
    """Fused kernels against snnTorch's, env-steps/s in one run."""
    b = _load("examples/bench_train_kinds.json")
    cases = (("the paper's SNN", "snn_", ""), (f"trained for {b['target']}", "target_", "target_"),
             (f"trained in {b['hardware_target']}'s hardware timing", "hardware_", "hardware_"),
             ("energy-aware", "energy_", "energy_"), (b["pendulum"], "pendulum_", "pendulum_"),
             ("stateful SNN", "stateful_", "stateful_"))
    rows = [[label, f"{b[steps + 'fused_steps_per_s']:,.0f}",
             f"{b[steps + 'snntorch_steps_per_s']:,.0f}",
             f"{b[ratio + 'fused_over_snntorch']:.1f}x"] for label, steps, ratio in cases]
    return _rows(["case", "fused", "snnTorch", "fused / snnTorch"], rows) + \
        _source("examples/bench_train_kinds.json")


def backends() -> str:
    """The backends, from their registry (snncompile.backends.BACKENDS)."""
    from snncompile.backends import ALIASES, BACKENDS

    old = {new: old for old, new in ALIASES.items()}
    rows = [[f"`{name}`" + (f" (old name `{old[name]}`)" if name in old else ""), what]
            for name, (_, _, what) in BACKENDS.items()]
    return _rows(["backend", "what it runs"], rows) + _source("backends/__init__.py")


def targets() -> str:
    """The target profiles, from their registry (snncompile.integer.targets.PROFILES)."""
    from snncompile.integer.targets import PROFILES

    rows = []
    for name, p in PROFILES.items():
        tables = list(p.energy_tables)  # the first prices a report by default
        kinds = ", ".join(p.neuron_kinds) if p.neuron_kinds else "any (programmable)"
        place = f"{p.cores_per_chip} cores of {p.neurons_per_core:,} neurons" if p.core_per_layer \
            else "one CPU"
        rows.append([f"`{name}`", p.family, "integer" if p.integer else "float32",
                     f"{p.weight_bits}-bit" if p.integer else "-", ", ".join(p.reset_modes),
                     kinds if p.core_per_layer else "any", place,
                     ", ".join(tables) or ("cycle cost" if "cpu_cycle" in p.energy else "-")])
    return _rows(["target", "family", "arithmetic", "weights", "resets", "neuron kinds",
                  "hardware", "energy tables (first: the default)"], rows) + \
        _source("snncompile/integer/targets.py", "snncompile/integer/energy.py")


TABLES = {"backends": backends, "targets": targets, "shipped": shipped, "starts": starts,
          "quantization": quantization, "chip": chip, "sanafe-speed": sanafe_speed, "mcu": mcu,
          "target-training": target_training, "frontier": frontier,
          "frontier-m7": frontier_m7, "sweep": sweep, "stateful": stateful,
          "pendulum": pendulum, "nir-paper": nir_paper, "nir-lif": nir_lif,
          "training-speed": training_speed}


def render(text: str, where: str = "") -> str:
    """The text with every generated table rewritten from its files."""
    def table(match: re.Match) -> str:
        name = match.group(2)
        if name not in TABLES:
            raise SystemExit(f"{where}: unknown table {name!r}; tables: {', '.join(TABLES)}")
        return match.group(1) + TABLES[name]() + match.group(4)

    return BLOCK.sub(table, text)


def stale(paths=None) -> list[str]:
    """'file: table NAME' for every generated table that differs from its files."""
    found = []
    for path in DOCS if paths is None else paths:
        text = path.read_text()
        fresh = dict((m.group(2), m.group(3)) for m in BLOCK.finditer(render(text, path.name)))
        found += [f"{path.name}: table {m.group(2)}" for m in BLOCK.finditer(text)
                  if fresh[m.group(2)] != m.group(3)]
    return found


def main(argv: list[str]) -> int:
    if argv[1:] == ["--check"]:
        out_of_date = stale()
        for line in out_of_date:
            print(f"out of date: {line} (run python examples/doc_tables.py)")
        print("FAIL" if out_of_date else "PASS: every generated table equals its files")
        return 1 if out_of_date else 0
    if argv[1:]:
        print("usage: python examples/doc_tables.py [--check]", file=sys.stderr)
        return 2
    for path in DOCS:
        text = path.read_text()
        if render(text, path.name) != text:
            path.write_text(render(text, path.name))
            print(f"rewrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
