"""Every command the README and docs/ show runs in a test in a small form (issue 18, item 2).

The meta-tests read README.md and docs/*.md (and the Makefile targets and examples/*.sh
scripts they lead to)
and fail when it shows a `snncompile` command that no test runs to exit status 0, or names an
examples/*.py script no test runs, so the README and the tests cannot drift apart. The other
tests are the small forms of the commands and scripts that had none: `train`, `nir import`,
`bench sim`, `mcu` on a folder from `emit-c`, `eval` of a shipped policy, and the example
scripts (run as a user runs them, writing only into tmp_path)."""

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snncompile.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
POLICIES = EXAMPLES / "policies"
GOLDEN = ROOT / "tests" / "golden"
# `snncompile <command> [<sub>]`; `.venv/bin/snncompile` counts, `snncompile/ir` does not
COMMAND = re.compile(r"(?<![\w.-])snncompile[ \t]+([a-z][\w-]*)(?:[ \t]+([a-z][\w-]*))?")
RUN_OK = re.compile(r'main\(\[\s*"([\w-]+)"(?:\s*,\s*"([\w-]+)")?[^\]]*\]\)\s*==\s*0')
ARM_TOOLS = ("arm-none-eabi-gcc", "qemu-system-arm")


def _docs_text() -> str:
    """README.md and every page of docs/, as one text."""
    return "\n".join(p.read_text() for p in [ROOT / "README.md",
                                               *sorted((ROOT / "docs").glob("*.md"))])


# ---------------------------------------------------------------------------- the meta-tests


def _cli_commands() -> dict[str, tuple[str, ...]]:
    """command -> the choices of its first positional (bench: env, train, sim; nir: export,
    import), () for the others."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    commands = {}
    for name, p in sub.choices.items():
        first = next((a for a in p._actions if not a.option_strings), None)
        commands[name] = tuple(first.choices or ()) if first is not None else ()
    return commands


def _key(words: tuple, commands: dict, where: str) -> tuple[str, ...]:
    """(command,) or (command, sub) for a command with sub-commands; fails on a command the
    CLI does not have."""
    command, sub = words[0], words[1] if len(words) > 1 else None
    assert command in commands, f"{where} shows `snncompile {command}`; the CLI has no such " \
        f"command (it has {', '.join(commands)})"
    if commands[command]:
        shown = " ".join(filter(None, words))
        assert sub in commands[command], f"{where} shows `snncompile {shown}`; {command} " \
            f"takes one of {', '.join(commands[command])}"
        return command, sub
    return (command,)


def _code(markdown: str) -> list[str]:
    """The fenced blocks (python blocks left out: `from snncompile import x` is no command) and
    the inline code spans between them."""
    texts = []
    for k, part in enumerate(re.split(r"^```", markdown, flags=re.M)):
        if k % 2:
            if not part.startswith("python"):
                texts.append(part)
        else:
            texts += re.findall(r"`([^`]+)`", part)
    return texts


def _table(markdown: str) -> list[tuple[str, ...]]:
    """The first column of the README's table of commands: `bench env` / `train` / `sim` is
    bench env, bench train and bench sim."""
    lines = markdown.splitlines()
    start = next((i for i, line in enumerate(lines) if re.match(r"\|\s*command\s*\|", line)),
                 None)
    assert start is not None, "README.md and docs/ have no table with a `command` column"
    commands, rows = _cli_commands(), []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        prefix = None
        for span in re.findall(r"`([^`]+)`", line.split("|")[1]):
            words = tuple(span.split())
            if len(words) == 2:
                prefix = words[0]
            elif prefix and words[0] in commands.get(prefix, ()):
                words = (prefix, *words)
            rows.append(words)
    return rows


def readme_commands() -> dict[tuple[str, ...], str]:
    """Every command the README and docs/ show, with where it shows it first."""
    markdown = _docs_text()
    commands, found = _cli_commands(), {}
    for text in _code(markdown):
        for match in COMMAND.finditer(text):
            words = tuple(w for w in match.groups() if w)
            found.setdefault(_key(words, commands, "README.md"), match.group(0))
    for words in _table(markdown):
        found.setdefault(_key(words, commands, "README.md's table of commands"),
                         " ".join(words))
    return found


def _tests_text() -> str:
    return "\n".join(p.read_text() for p in sorted((ROOT / "tests").glob("*.py")))


def commands_run_by_tests() -> set[tuple[str, ...]]:
    """Commands some test runs to exit status 0: `main(["eval", ...]) == 0`."""
    commands, tested = _cli_commands(), set()
    for match in RUN_OK.finditer(_tests_text()):
        command, sub = match.groups()
        if command in commands:
            tested.add((command, sub) if commands[command] else (command,))
    return tested


def _untested(commands, tested) -> list[str]:
    return sorted(" ".join(c) for c in set(commands) - tested)


def test_every_readme_command_runs_in_a_test():
    commands = readme_commands()
    assert {("train",), ("eval",), ("bench", "train"), ("bench", "sim"), ("mcu",),
            ("nir", "import")} <= commands.keys(), "the README parser found too little"
    missing = _untested(commands, commands_run_by_tests())
    assert not missing, f"README commands no test runs to exit status 0 " \
        f"(`main([\"command\", ...]) == 0` in tests/*.py): {missing}"


def test_every_example_script_the_readme_names_runs_in_a_test():
    names = set(re.findall(r"examples/([\w-]+\.py)", _docs_text()))
    assert names, "the README names no example script"
    text = _tests_text()
    for name in sorted(names):
        assert (EXAMPLES / name).is_file(), f"README names examples/{name}, which is not there"
        assert f'"{name}"' in text, f"README names examples/{name}; no test runs it"


def _shell_commands(script: str) -> tuple[list[tuple[str, ...]], list[str]]:
    """(snncompile commands, examples/*.py scripts) a shell script runs, through variables
    (SNN=.venv/bin/snncompile, PY=.venv/bin/python) or by name."""
    variables = dict(re.findall(r"^(\w+)=(\S+)$", script, flags=re.M))
    snn = "|".join([r"\$\{?" + v + r"\}?" for v, value in variables.items()
                    if value.endswith("snncompile")] + ["snncompile"])
    py = "|".join([r"\$\{?" + v + r"\}?" for v, value in variables.items()
                   if re.search(r"python3?$", value)] + ["python3?"])
    commands, scripts = [], []
    for line in script.splitlines():
        if line.lstrip().startswith("#") or re.match(r"^\w+=", line):
            continue
        commands += [tuple(w for w in m.groups() if w) for m in
                     re.finditer(rf"(?:{snn})\s+([a-z][\w-]*)(?:\s+([a-z][\w-]*))?", line)]
        scripts += re.findall(rf"(?:{py})\s+examples/([\w-]+\.py)", line)
        runs = len(re.findall(rf"(?:{snn}|{py})(?![\w/])", line))
        assert runs == len(re.findall(rf"(?:{snn})\s+[a-z]", line)) + \
            len(re.findall(rf"(?:{py})\s+examples/", line)), f"cannot read: {line}"
    return commands, scripts


def test_the_readme_make_targets_and_example_shell_scripts_run_tested_commands():
    """`make demo` / `make test` and examples/refresh_figures.sh (the figure refresh, about an
    hour on 2 cores: not run here) are sequences of commands and scripts; each of those must
    be tested."""
    commands, tested, text = _cli_commands(), commands_run_by_tests(), _tests_text()
    makefile = (ROOT / "Makefile").read_text()
    for target in re.findall(r"^make\s+([\w-]+)", "\n".join(_code(_docs_text())),
                             flags=re.M):
        recipe = re.search(rf"^{re.escape(target)}:.*\n((?:\t.*\n?)*)", makefile, flags=re.M)
        assert recipe, f"README shows `make {target}`; the Makefile has no such target"
        for match in COMMAND.finditer(recipe.group(1)):
            key = _key(tuple(w for w in match.groups() if w), commands, f"make {target}")
            assert key in tested, f"make {target} runs `snncompile {' '.join(key)}`; no test " \
                "runs it"
    scripts = sorted(EXAMPLES.glob("*.sh"))
    assert EXAMPLES / "refresh_figures.sh" in scripts
    for script in scripts:
        run, python = _shell_commands(script.read_text())
        assert run, f"{script.name}: no snncompile command found"
        missing = _untested([_key(c, commands, script.name) for c in run], tested)
        assert not missing, f"{script.name} runs commands no test runs: {missing}"
        for name in python:
            assert f'"{name}"' in text, f"{script.name} runs examples/{name}; no test runs it"


# ---------------------------------------------------------------------------- helpers


@pytest.fixture
def one_torch_thread():
    """torch on one thread: on a shared 2-core machine two threads can run 10x slower."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _tracked_stamps() -> dict:
    """Modification times of the example files (training runs may be writing meanwhile)."""
    return {p: p.stat().st_mtime_ns for p in EXAMPLES.rglob("*")
            if p.is_file() and "training" not in p.relative_to(EXAMPLES).parts}


def run_example(*args: str) -> str:
    """Run an example script as a user does (from the repository root); its stdout. Fails if
    the script touched a file under examples/."""
    before = _tracked_stamps()
    done = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)
    assert done.returncode == 0, f"{args}: exit {done.returncode}\n{done.stderr[-3000:]}"
    assert _tracked_stamps() == before, f"{args} wrote under examples/"
    return done.stdout


@pytest.fixture(scope="module")
def ann_seed3_run(tmp_path_factory) -> Path:
    """A copy of the run the shipped ANN came from (its best.zip, progress and state)."""
    run = tmp_path_factory.mktemp("runs") / "ann_seed3"
    run.mkdir()
    source = EXAMPLES / "training" / "ann_seed3"
    for path in [source / "best.zip", source / "train_state.json",
                 *sorted(source.glob("progress*.csv"))]:
        shutil.copyfile(path, run / path.name)
    return run


def _strict(constant: str):
    raise AssertionError(f"non-strict JSON: {constant}")


def _load_json(path: Path) -> dict:
    """The file's JSON, strictly: NaN and +-Infinity are not JSON (other readers refuse them)."""
    return json.loads(path.read_text(), parse_constant=_strict)


# ---------------------------------------------------------------------------- the CLI


def test_train_writes_checkpoints_and_state(tmp_path, one_torch_thread, capsys):
    """`snncompile train`, one rollout (100 envs x 1000 steps, the paper's settings) of the
    ANN: the cheapest policy; the SNN's training runs in bench train and test_train."""
    out = tmp_path / "ann"
    assert main(["train", "--policy", "ann", "--timesteps", "1e5", "--out", str(out)]) == 0
    assert {"best.zip", "last.zip", "progress.csv", "train_state.json"} <= \
        {p.name for p in out.iterdir()}
    state = _load_json(out / "train_state.json")
    assert state["num_timesteps"] == 100_000
    assert state["run"] == {"policy": "ann", "cycles": None, "start": "paper"}
    from snncompile.training.curves import read_training_csv

    steps, rewards = read_training_csv(out / "progress.csv")
    assert steps == [100_000] and state["best_reward"] == pytest.approx(rewards[0])
    assert -100 < rewards[0] < 100
    capsys.readouterr()
    # --json: the summary as JSON; a run already at its steps trains nothing more
    assert main(["train", "--policy", "ann", "--timesteps", "1e5", "--out", str(out),
                 "--resume", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 100_000 and not summary["stopped"]
    assert summary["best_rollout_reward"] == pytest.approx(rewards[0])
    assert summary["best"] == str(out / "best.zip")


def test_nir_export_import_round_trip_through_the_cli(tmp_path, capsys):
    """The README's pipeline: compile, nir export, nir import; the graph comes back bit for
    bit, with no warning."""
    pytest.importorskip("nir", reason="needs the nir package")
    from snncompile.backends import numpy_ref
    from snncompile.ir import ops, serialize

    graph, nir_file, back = tmp_path / "snn.snn", tmp_path / "snn.nir", tmp_path / "back.snn"
    assert main(["compile", str(POLICIES / "snn_c5.zip"), "-o", str(graph)]) == 0
    assert main(["nir", "export", str(graph), "-o", str(nir_file)]) == 0
    capsys.readouterr()
    assert main(["nir", "import", str(nir_file), "-o", str(back)]) == 0
    assert "warning" not in capsys.readouterr().err
    ours, theirs = serialize.load(graph), serialize.load(back)
    assert theirs.text() == ours.text() and theirs.attrs == ours.attrs
    assert all(ops.ops_equal(ours.op(n), theirs.op(n)) for n in ours.nodes())
    obs = np.random.default_rng(0).normal(0, 1, (50, 20))
    assert np.array_equal(numpy_ref.run(ours, obs).outputs, numpy_ref.run(theirs, obs).outputs)


def test_bench_sim_json_in_a_small_form(monkeypatch, capsys):
    """`snncompile bench sim --json --repeats 1 --no-large`, with the flights that pick the
    benchmark's observations shortened (8 episodes instead of 100, 2 calibration episodes
    instead of 20): the keys of examples/bench_sim.json and figures that agree."""
    from snncompile.backends.loihi import bench

    fly, calibrate = bench.fly_episodes, bench.calibration_observations
    monkeypatch.setattr(bench, "fly_episodes",
                        lambda controller, episodes, **kw: fly(controller, min(episodes, 8), **kw))
    monkeypatch.setattr(bench, "calibration_observations",
                        lambda controller, episodes: calibrate(controller, min(episodes, 2)))
    assert main(["bench", "sim", "--json", "--repeats", "1", "--no-large", "--no-sanafe"]) == 0
    result = json.loads(capsys.readouterr().out)
    shipped_file = _load_json(EXAMPLES / "bench_sim.json")
    assert set(result) == set(shipped_file) - {"large_network", "sanafe"}
    assert set(result["shipped"]) == set(shipped_file["shipped"])
    shipped = result["shipped"]
    assert (shipped["policy"], shipped["target"]) == ("snn_c10.zip", "loihi2")
    assert shipped["cores_used"] >= 1 and shipped["kernel"] == "c"
    for batch in (100, 1):
        row = shipped[f"batch_{batch}"]
        assert set(row) == set(shipped_file["shipped"][f"batch_{batch}"])
        assert row["batch"] == batch and row["synops_per_control_step"] > 100
        for key in ("synops_per_s", "numpy_int_synops_per_s", "control_steps_per_s",
                    "numpy_int_control_steps_per_s", "speedup_vs_numpy_int"):
            assert math.isfinite(row[key]) and row[key] > 0, key
        # synops/s = synops per step x steps/s, for the chip and for numpy-int alike
        assert row["synops_per_s"] == pytest.approx(
            row["synops_per_control_step"] * row["control_steps_per_s"])
        assert row["speedup_vs_numpy_int"] == pytest.approx(
            row["synops_per_s"] / row["numpy_int_synops_per_s"])
    assert result["synops_per_s"] == shipped["batch_100"]["synops_per_s"]
    assert result["control_steps_per_s_batch_1"] == shipped["batch_1"]["control_steps_per_s"]


@pytest.mark.skipif(not all(shutil.which(t) for t in ARM_TOOLS),
                    reason="mcu needs arm-none-eabi-gcc and qemu-system-arm (apt packages "
                           "gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-system-arm)")
def test_mcu_json_on_a_folder_from_emit_c(tmp_path, capsys):
    """`snncompile emit-c GRAPH -o out/` then `snncompile mcu out/ --json` (QEMU, about 5 s):
    the self-test passes in the emulator and the rates follow from the instruction counts."""
    out = tmp_path / "out"
    assert main(["emit-c", str(GOLDEN / "snn_c10_cortex-m7.v1.snn"), "-o", str(out),
                 "--selftest", "8"]) == 0
    capsys.readouterr()
    assert main(["mcu", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (out / "cortex-m7").is_dir() and any((out / "cortex-m7").iterdir())
    assert result["verdict"] == "PASS" and result["problems"] == []
    assert result["selftest_mismatches"] == 0 and result["steps_measured"] == 8
    assert len(result["instructions_each_step"]) == 8
    assert 10_000 < result["instructions_min"] <= result["instructions_per_step"] <= \
        result["instructions_max"] <= result["instructions_worst_case"]
    assert result["flash_bytes"] <= result["flash_limit_bytes"]
    assert result["ram_bytes"] <= result["ram_limit_bytes"]
    cycle = result["cpi_assumed"] / result["clock_hz"]
    assert result["est_latency_s"] == pytest.approx(result["instructions_per_step"] * cycle)
    assert result["max_control_hz"] == pytest.approx(1 / result["est_latency_s"])
    assert result["guaranteed_control_hz"] == pytest.approx(
        1 / (result["instructions_worst_case"] * cycle))


# ---------------------------------------------------------------------------- the scripts


def test_ship_policy_and_eval_of_the_shipped_policy(tmp_path, ann_seed3_run, one_torch_thread,
                                                    capsys):
    """examples/ship_policy.py on the shipped ANN's run reproduces the shipped zip and training
    curve; --reevaluate --gate-start-eval (what refresh_figures.sh runs) adds the gate-start
    table; `snncompile eval POLICY.zip --json` flies the same episodes to the same table."""
    policies = tmp_path / "policies"
    script = str(EXAMPLES / "ship_policy.py")
    run_example(script, str(ann_seed3_run), "ann", "--episodes", "2", "--policies",
                str(policies))
    assert (policies / "ann.zip").read_bytes() == (POLICIES / "ann.zip").read_bytes()
    assert (policies / "ann_training.csv").read_text() == \
        (POLICIES / "ann_training.csv").read_text()
    assert (policies / "ann_training.png").stat().st_size > 10_000
    first = _load_json(policies / "ann_eval.json")
    shipped = _load_json(POLICIES / "ann_eval.json")
    for key in ("num_timesteps", "trained_from_start", "seed", "deterministic", "start"):
        assert first[key] == shipped[key], key
    assert first["training_run"] == ann_seed3_run.as_posix() and first["episodes"] == 2

    stdout = run_example(script, "--reevaluate", "ann", "--gate-start-eval", "--episodes", "2",
                         "--policies", str(policies))
    assert [line.split()[:2] for line in stdout.splitlines()] == [["ann", "paper"],
                                                                  ["ann", "gate"]]
    again = _load_json(policies / "ann_eval.json")
    gate = _load_json(policies / "ann_eval_gate.json")
    assert again == first  # deterministic: the same seeded episodes fly the same
    assert gate["start"] == "gate" and gate["episodes"] == 2
    assert gate["training_run"] == first["training_run"]

    for table, start in ((first, "paper"), (gate, "gate")):
        assert main(["eval", str(POLICIES / "ann.zip"), "--episodes", "2", "--start", start,
                     "--json"]) == 0
        cli = json.loads(capsys.readouterr().out)
        assert (cli["backend"], cli["episodes"], cli["start"]) == ("torch", 2, start)
        for key in ("mean_reward", "crash_rate", "mean_gates", "end_reasons", "successful"):
            assert cli[key] == table[key], (start, key)
        assert sum(cli["end_reasons"].values()) == 2 and cli["mean_reward"] > 30


def test_quantization_table_writes_where_told(tmp_path, capsys):
    """examples/quantization_table.py --out: float and integer rows on the same 2 episodes; the
    float row is `snncompile eval POLICY --backend numpy` on those episodes."""
    out = tmp_path / "q" / "snn_c5_quantization.json"
    stdout = run_example(str(EXAMPLES / "quantization_table.py"), str(POLICIES / "snn_c5.zip"),
                         "--episodes", "2", "--calibrate-episodes", "2", "--out", str(out))
    table = _load_json(out)
    assert (table["policy"], table["episodes"]) == ("snn_c5.zip", 2)
    assert {"float", "loihi2", "cortex-m7", "loihi1"} <= set(table)
    assert [line.split(":")[0].strip() for line in stdout.splitlines()] == \
        ["loihi2", "cortex-m7", "loihi1", "float"]
    assert main(["eval", str(POLICIES / "snn_c5.zip"), "--backend", "numpy", "--episodes", "2",
                 "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    for key in ("mean_reward", "crash_rate", "mean_gates", "mean_speed"):
        assert table["float"][key] == cli[key], key
    for target in ("loihi2", "cortex-m7", "loihi1"):
        row = table[target]
        assert row["report"]["target"] == target and row["report"]["layers"]
        assert row["report"]["calibration_observations"] > 0
        assert row["reward_rel_diff"] == pytest.approx(
            abs(row["mean_reward"] - table["float"]["mean_reward"])
            / abs(table["float"]["mean_reward"]))
        assert 0 <= row["crash_rate"] <= 100
    assert table["loihi1"]["report"]["approximations"]  # reset=zero, stated
    assert not table["loihi2"]["report"]["approximations"]


@pytest.mark.skipif(not all(shutil.which(t) for t in ARM_TOOLS),
                    reason="mcu_table.py needs arm-none-eabi-gcc and qemu-system-arm (apt "
                           "packages gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-system-arm)")
def test_mcu_table_on_two_variants(tmp_path):
    """examples/mcu_table.py --variants snn_c5_int ann --out: the rows of the shipped
    examples/mcu/table.json for those two (no kernel fit: it needs both integer SNNs)."""
    out = tmp_path / "mcu" / "table.json"
    stdout = run_example(str(EXAMPLES / "mcu_table.py"), "--out", str(out), "--variants",
                         "snn_c5_int", "ann")
    table, shipped = _load_json(out), _load_json(EXAMPLES / "mcu" / "table.json")
    assert list(table) == ["snn_c5_int", "ann"] and "kernels" not in stdout
    for name, row in table.items():
        assert row["verdict"] == "PASS" and row["selftest_mismatches"] == 0, name
        assert len(row["steps"]) == row["steps_measured"] == 32, name
        assert row["instructions_per_step"] == pytest.approx(
            np.mean([s["instructions"] for s in row["steps"]]), rel=1e-3)
        assert row["synops_per_step"] == np.mean([s["synops"] for s in row["steps"]])
        # host-counted activity is exact; instruction counts may move with the toolchain
        for key in ("synops_per_step", "spikes_per_step", "neuron_updates_per_step"):
            assert row[key] == shipped[name][key], (name, key)
        assert row["instructions_per_step"] == pytest.approx(
            shipped[name]["instructions_per_step"], rel=0.05), name
    assert table["snn_c5_int"]["synops_per_step"] > 1000
    assert table["ann"]["synops_per_step"] == 0 == table["ann"]["spikes_per_step"]


def test_training_runs_summarizes_a_run_as_shipped(tmp_path, ann_seed3_run):
    """examples/training_runs.py on the shipped ANN's run: its entry of
    examples/training/ann_runs.json, and the plot."""
    png = tmp_path / "runs.png"
    stdout = run_example(str(EXAMPLES / "training_runs.py"), str(ann_seed3_run), "--png",
                         str(png), "--title", "ANN seed 3")
    (summary,) = json.loads(stdout)
    shipped = {r["run"]: r for r in _load_json(EXAMPLES / "training" / "ann_runs.json")}
    assert summary == shipped["ann_seed3"]
    state = _load_json(ann_seed3_run / "train_state.json")
    assert summary["best"] == pytest.approx(state["best_reward"])
    assert summary["steps"] == state["num_timesteps"]
    assert png.stat().st_size > 10_000
