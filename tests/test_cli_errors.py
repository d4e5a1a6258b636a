"""Mistakes a user makes get one-line errors (exit 2), and nothing is left half-written."""

import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from snncompile.cli import main

POLICIES = Path(__file__).parent.parent / "examples" / "policies"
SNN = str(POLICIES / "snn_c10.zip")
GOLDEN_INT = str(Path(__file__).parent / "golden" / "snn_c10_loihi2.v1.snn")


def _error(capsys) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


@pytest.fixture(scope="module")
def float_graph(tmp_path_factory):
    path = tmp_path_factory.mktemp("g") / "snn.snn"
    assert main(["compile", SNN, "-o", str(path)]) == 0
    return path


@pytest.mark.parametrize("output,message", [
    ("missing/x.snn", "folder {tmp}/missing does not exist"),
    ("", "is a directory; give a file name"),
])
def test_bad_output_paths_are_refused_before_any_work(tmp_path, capsys, output, message):
    out = str(tmp_path / output) if output else str(tmp_path)
    assert main(["compile", SNN, "-o", out]) == 2
    (line,) = _error(capsys)
    assert line.startswith("snncompile: error: -o ") and message.format(tmp=tmp_path) in line
    assert not list(tmp_path.rglob("*.tmp"))


def test_output_equal_to_input_never_replaces_the_policy(tmp_path, capsys):
    policy = tmp_path / "p.zip"
    policy.write_bytes(Path(SNN).read_bytes())
    assert main(["compile", str(policy), "-o", str(policy)]) == 2
    assert "would overwrite the input" in _error(capsys)[0]
    assert policy.read_bytes() == Path(SNN).read_bytes()


def test_critic_of_a_graph_writes_nothing(float_graph, tmp_path, capsys):
    out = tmp_path / "c.snn"
    assert main(["compile", str(float_graph), "--critic", "-o", str(out)]) == 2
    assert "--critic needs a policy zip" in _error(capsys)[0] and not out.exists()


def test_integer_graph_and_report_are_a_pair(float_graph, tmp_path, capsys):
    out = tmp_path / "i.snn"
    (tmp_path / "i.report.json").mkdir()
    assert main(["compile", str(float_graph), "--target", "loihi2", "-o", str(out),
                 "--calibrate-episodes", "1"]) == 2
    assert "i.report.json: is a directory" in _error(capsys)[0] and not out.exists()


@pytest.mark.parametrize("argv,option", [
    (["eval", SNN, "--episodes", "0"], "--episodes"),
    (["eval", SNN, "--episodes", "-5"], "--episodes"),
    (["compile", SNN, "-o", "x.snn", "--target", "loihi2", "--calibrate-episodes", "0"],
     "--calibrate-episodes"),
    (["simulate", GOLDEN_INT, "--episodes", "0"], "--episodes"),
    (["train", "--policy", "snn", "--cycles", "0", "--timesteps", "1e5", "--out", "x"],
     "--cycles"),
])
def test_non_positive_counts_fail_in_argument_parsing(capsys, argv, option):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert f"argument {option}: must be a positive integer" in capsys.readouterr().err


def test_train_steps_must_be_positive_whole_numbers(capsys):
    for steps in ("-1", "0", "2.5", "many"):
        with pytest.raises(SystemExit):
            main(["train", "--policy", "snn", "--timesteps", steps, "--out", "x"])
        assert "argument --timesteps" in capsys.readouterr().err


def test_check_refuses_integer_graphs_and_other_policies(float_graph, capsys):
    assert main(["check", GOLDEN_INT, "--against", SNN, "--observations", "10"]) == 2
    assert main(["check", str(float_graph), "--against", str(POLICIES / "snn_c5.zip"),
                 "--observations", "10"]) == 2
    first, second = _error(capsys)
    assert "an integer graph; check compares float graphs" in first
    assert "was compiled from snn_c10.zip (sha256" in second and "not from" in second


def test_files_are_recognized_by_content(float_graph, tmp_path, capsys):
    nir_file = tmp_path / "g.nir"
    assert main(["nir", "export", str(float_graph), "-o", str(nir_file)]) == 0
    renamed = tmp_path / "policy.bin"
    renamed.write_bytes(Path(SNN).read_bytes())
    capsys.readouterr()
    assert main(["show", str(nir_file)]) == 2
    assert "is a NIR file; import it first: snncompile nir import" in _error(capsys)[0]
    assert main(["show", str(renamed)]) == 0  # a policy zip without its extension


@pytest.mark.parametrize("document", ["[]", "null", '{"format": "snncompile-graph", '
                                                    '"version": 2, "attrs": {}, "nodes": {}}'])
def test_malformed_graph_json_is_a_corrupt_file(float_graph, tmp_path, capsys, document):
    bad = tmp_path / "bad.snn"
    with zipfile.ZipFile(float_graph) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.namelist():
            zout.writestr(item, document if item == "graph.json" else zin.read(item))
    assert main(["show", str(bad)]) == 2
    (line,) = _error(capsys)
    assert line.startswith(f"snncompile: error: {bad}: ")


def test_options_are_never_silently_ignored(float_graph, tmp_path, capsys):
    nir_file = tmp_path / "g.nir"
    main(["nir", "export", str(float_graph), "-o", str(nir_file)])
    assert main(["nir", "import", str(nir_file), "--reset", "zero", "-o",
                 str(tmp_path / "b.snn")]) == 2
    assert main(["compile", SNN, "--target", "loihi1", "--allow-approx", "reset=bogus", "-o",
                 str(tmp_path / "x.snn")]) == 2
    assert main(["compile", SNN, "--calibrate-episodes", "3", "-o", str(tmp_path / "y.snn")]) == 2
    lines = [line for line in _error(capsys) if "error" in line]
    assert "reset, reset_timing, convention, dt and discretization apply only to files " \
        "without it" in lines[0]
    assert "unknown reset mode 'bogus'" in lines[1]
    assert "--calibrate-episodes applies to integer targets" in lines[2]


def test_compile_json_is_valid_json(tmp_path, capsys):
    assert main(["compile", SNN, "--json", "-o", str(tmp_path / "f.snn")]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == {"wrote": [str(tmp_path / "f.snn")]}
    assert captured.err.startswith("wrote ")


def _mutations(data: bytes, seed: int, flips: int, cuts: int):
    rng = np.random.default_rng(seed)
    for position in rng.choice(len(data), flips, replace=False):
        mutated = bytearray(data)
        mutated[position] ^= 1 << int(rng.integers(8))
        yield f"flip@{position}", bytes(mutated)
    for length in rng.choice(len(data), cuts, replace=False):
        yield f"cut@{length}", data[:length]


@pytest.mark.parametrize("kind", ["graph", "policy"])
def test_fuzzed_files_give_clean_errors_never_tracebacks(tmp_path, kind):
    from snncompile.errors import SnnCompileError
    from snncompile.ir import serialize
    from snncompile.lower import lower_sb3_zip

    source = Path(GOLDEN_INT) if kind == "graph" else Path(SNN)
    load = serialize.load if kind == "graph" else lower_sb3_zip
    bad = tmp_path / ("x.snn" if kind == "graph" else "x.zip")
    unexpected = []
    for label, data in _mutations(source.read_bytes(), 0, 250, 60):
        bad.write_bytes(data)
        try:
            load(bad)
        except SnnCompileError as err:
            assert "\n" not in str(err) and str(bad) in str(err)
        except Exception as err:  # anything else is a bug
            unexpected.append(f"{label}: {type(err).__name__}: {err}")
    assert not unexpected, unexpected[:5]


def test_graph_files_are_byte_reproducible(tmp_path):
    from snncompile.ir import serialize
    from snncompile.lower import lower_sb3_zip

    graph = lower_sb3_zip(SNN)
    a = serialize.save(graph, tmp_path / "a.snn").read_bytes()
    b = serialize.save(lower_sb3_zip(SNN), tmp_path / "b.snn").read_bytes()
    assert a == b


def test_non_finite_weights_are_refused_naming_the_tensor(tmp_path, capsys):
    import io

    import torch

    bad = tmp_path / "nan.zip"
    with zipfile.ZipFile(SNN) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "policy.pth":
                state = torch.load(io.BytesIO(data), weights_only=True)
                state["mlp_extractor.actor.1.weight"][0, 0] = float("nan")
                buffer = io.BytesIO()
                torch.save(state, buffer)
                data = buffer.getvalue()
            zout.writestr(item, data)
    assert main(["compile", str(bad), "-o", str(tmp_path / "x.snn")]) == 2
    assert "tensor mlp_extractor.actor.1.weight holds NaN" in _error(capsys)[0]
    assert not (tmp_path / "x.snn").exists()


def test_check_ends_in_a_verdict_and_exits_1_on_fail(tmp_path, capsys):
    from snncompile.ir import ops, serialize
    from snncompile.lower import lower_sb3_zip

    policy = str(POLICIES / "snn_c5.zip")
    graph = lower_sb3_zip(policy)
    good = serialize.save(graph, tmp_path / "good.snn")
    off = graph.map_ops(lambda n, op: ops.Dense(op.weight + 0.1, op.bias) if n == "head" else op)
    bad = serialize.save(off, tmp_path / "bad.snn")
    assert main(["check", str(good), "--against", policy, "--observations", "200"]) == 0
    assert "PASS: open loop, 0 of 200" in capsys.readouterr().out
    assert main(["check", str(bad), "--against", policy, "--observations", "200", "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["verdict"] == "FAIL" and report["verdict_lines"][0].startswith("FAIL")


def _options(parser, path=("snncompile",)):
    """(command, option) of every argument of every subcommand."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, path + (name,))
        elif action.dest != "help":
            yield " ".join(path), action


def test_every_option_has_help_and_shows_its_default(capsys):
    from snncompile.cli import build_parser

    missing = [f"{command} {action.option_strings or action.dest}"
               for command, action in _options(build_parser()) if not action.help]
    assert missing == []
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "episodes to fly (default: 1000)" in text
    assert "{torch,numpy," in text and "(default: True)" not in text


def test_version(capsys):
    from snncompile import __version__

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out.strip() == f"snncompile {__version__}"


def test_the_project_carries_an_osi_license():
    import tomllib

    root = Path(__file__).parent.parent
    assert (root / "LICENSE").read_text().startswith("MIT License")
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]  # SPDX


def test_the_api_example_writes_only_into_its_output_folder(tmp_path):
    import importlib.util

    examples = Path(__file__).parent.parent / "examples"

    def stamps():  # training runs (examples/training) may be writing checkpoints meanwhile
        return {p: p.stat().st_mtime_ns for p in examples.rglob("*")
                if p.is_file() and "training" not in p.parts}

    before = stamps()
    spec = importlib.util.spec_from_file_location("api_demo", examples / "api_demo.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(examples / "policies" / "snn_c10.zip", tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["snn_c10.snn",
                                                                    "spike_raster.png"]
    assert stamps() == before


def test_check_against_a_graph_says_it_needs_the_policy(tmp_path, capsys):
    graph = tmp_path / "g.snn"
    assert main(["compile", str(Path(__file__).parent.parent / "examples/policies/snn_c5.zip"),
                 "-o", str(graph)]) == 0
    capsys.readouterr()
    assert main(["check", str(graph), "--against", str(graph)]) == 2
    assert capsys.readouterr().err.strip() == (f"snncompile: error: --against {graph}: a graph "
                                               "file; check compares a graph with the policy zip "
                                               "it came from")


@pytest.mark.parametrize("argv, named", [
    (["train", "--policy", "ann", "--timesteps", "100", "--out", "README.md"],
     "--out README.md: a file; give a folder for the run"),
    (["demo", "--episodes", "1", "--out", "/proc/no/such/folder"],
     "/proc/no: No such file or directory")])
def test_a_path_the_system_refuses_is_a_one_line_error(capsys, argv, named):
    """Paths the user gives that cannot be used (issue 19: FileExistsError and
    FileNotFoundError tracebacks) end as one line naming the path, exit 2."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"snncompile: error: {named}"]


def _own_network(path):
    """A 10 -> 32 -> 16 -> 2 spiking float graph of a user's own task (not the quadcopter)."""
    from snncompile.ir import ops, serialize
    from snncompile.ir.graph import Graph
    from snncompile.lower.builders import policy_attrs

    rng = np.random.default_rng(0)
    graph = Graph(policy_attrs(5, 10, 2, {"kind": "snn", "network": "actor", "file": "own"}))
    graph.add("obs", ops.Input(10))
    graph.add("fc1", ops.Dense(rng.normal(0, 0.5, (32, 10)), rng.normal(0.2, 0.1, 32)), "obs")
    graph.add("lif1", ops.LIF(32, 0.9, 1.0), "fc1")
    graph.add("fc2", ops.Dense(rng.normal(0, 0.4, (16, 32)), rng.normal(0.1, 0.1, 16)), "lif1")
    graph.add("lif2", ops.LIF(16, 0.9, 1.0), "fc2")
    graph.add("rate", ops.RateReadout(16), "lif2")
    graph.add("head", ops.Dense(rng.normal(0, 0.5, (2, 16)), np.zeros(2)), "rate")
    graph.add("action", ops.Output(2), "head")
    return serialize.save(graph, path)


@pytest.mark.parametrize("target", ["loihi2", "cortex-m7"])
def test_an_own_network_compiles_with_a_calibration_file_and_runs_bit_exact(tmp_path, capsys,
                                                                           target):
    """Issue 19: a 10-input network compiles for an integer target from the CLI with
    --calibration FILE.npy, and numpy-int, loihi (loihi2) and c agree bit for bit."""
    from snncompile import backends
    from snncompile.ir import serialize

    own = _own_network(tmp_path / "own.snn")
    rng = np.random.default_rng(1)
    np.save(tmp_path / "cal.npy", rng.normal(0, 1, (500, 10)))
    out = tmp_path / f"own_{target}.snn"
    assert main(["compile", str(own), "--target", target, "-o", str(out), "--calibration",
                 str(tmp_path / "cal.npy")]) == 0
    assert "warning" not in capsys.readouterr().err
    graph, obs = serialize.load(out), rng.normal(0, 1.5, (300, 10))
    reference = backends.run("numpy-int", graph, obs).outputs
    for name in ["c"] + (["loihi"] if target == "loihi2" else []):
        assert backends.run(name, graph, obs).outputs.tobytes() == reference.tobytes(), name


def test_calibration_files_are_checked_and_degenerate_ones_warned_of(tmp_path, capsys):
    own = _own_network(tmp_path / "own.snn")
    np.save(tmp_path / "zeros.npy", np.zeros((8, 10)))
    np.save(tmp_path / "wide.npy", np.zeros((8, 11)))
    (tmp_path / "text.npy").write_text("not an array")
    base = ["compile", str(own), "--target", "loihi2", "-o", str(tmp_path / "g.snn")]
    assert main(base + ["--calibration", str(tmp_path / "zeros.npy")]) == 0
    err = capsys.readouterr().err
    assert "warning: only 8 calibration observations (at least 100 advised)" in err
    assert "warning: the calibration observations are all zero" in err
    for name, message in (("wide.npy", "must be an array (observations, 10) or streams (streams, "
                                        "timesteps, 10), got shape (8, 11)"),
                          ("text.npy", "not a .npy array"), ("none.npy", "no such file")):
        target = tmp_path / f"bad_{name}.snn"
        assert main(base[:-1] + [str(target), "--calibration", str(tmp_path / name)]) == 2
        assert message in capsys.readouterr().err and not target.exists()


def test_counts_parse_like_steps_and_argparse_errors_are_one_line(capsys):
    """Issue 19: --episodes 1e3 was refused while --timesteps 2e7 was accepted; nan gave
    "invalid _positive_steps value"; argparse errors printed the usage first."""
    from snncompile.cli import _positive

    assert _positive("1e3") == 1000 and _positive("7") == 7
    for bad in ("1.5", "nan", "inf", "x"):
        with pytest.raises(Exception, match="must be a positive integer"):
            _positive(bad)
    for argv, message in ((["eval", "x.zip", "--episodes", "1.5"], "--episodes: must be a"),
                          (["train", "--policy", "snn", "--timesteps", "nan", "--out", "o"],
                           "must be a positive whole number, got nan")):
        with pytest.raises(SystemExit) as stop:
            main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert stop.value.code == 2 and len(err) == 1 and message in err[0], err


def test_train_refuses_cycles_for_the_ann_and_says_how_a_run_ended(tmp_path, capsys):
    assert main(["train", "--policy", "ann", "--cycles", "5", "--timesteps", "100", "--out",
                 str(tmp_path / "a")]) == 2
    assert "--cycles applies to spiking policies" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    from snncompile.api.training import summary
    from snncompile.cli import _print_train_summary
    from snncompile.training.train import PPOSettings, train

    tiny, run = PPOSettings(n_envs=4, n_steps=64, batch_size=128, n_epochs=1), tmp_path / "run"
    model = train("ann", 1, 256, run, settings=tiny)
    assert _print_train_summary(summary(model, run, 256, 60.0), False) == 0
    assert "trained to 256 steps (1.0 min this run); best rollout reward" in \
        capsys.readouterr().out
    before = {p.name: p.stat().st_mtime_ns for p in run.iterdir()}
    train("ann", 1, 256, run, resume=True, settings=tiny)  # already done: nothing touched
    assert "already trained 256 steps (>= 256); nothing to do" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in run.iterdir()} == before
    # a run stopped early (Ctrl-C or SIGTERM) ends with 130
    assert _print_train_summary(summary(model, run, 512, 1.0), False) == 130
    assert "stopped at 256 of 512 steps" in capsys.readouterr().err


def test_a_reset_the_target_lacks_is_refused_before_calibration_flight(tmp_path, capsys,
                                                                       monkeypatch):
    from snncompile.flight import evaluate

    def no_flight(*args, **kwargs):
        raise AssertionError("calibration flew before the reset check")

    monkeypatch.setattr(evaluate, "calibration_observations", no_flight)
    assert main(["compile", "examples/policies/snn_c5.zip", "--target", "loihi1", "-o",
                 str(tmp_path / "l1.snn")]) == 2
    assert "allow_approx={'reset': 'zero'} (--allow-approx reset=zero) approximates it" in \
        capsys.readouterr().err


def test_nir_never_writes_over_a_file_of_another_kind(tmp_path, capsys):
    """Issue 19: `nir export g.snn -o other.snn` replaced a graph with NIR content under a .snn
    name, `nir import x.nir -o back.nir` likewise."""
    own = _own_network(tmp_path / "own.snn")
    keep = tmp_path / "other.snn"
    keep.write_bytes(own.read_bytes())
    assert main(["nir", "export", str(own), "-o", str(keep)]) == 2
    assert "this writes a NIR file (.nir); the name says .snn" in capsys.readouterr().err
    assert keep.read_bytes() == own.read_bytes()
    nir_file = tmp_path / "g.nir"
    assert main(["nir", "export", str(own), "-o", str(nir_file)]) == 0
    graph_named_nir = tmp_path / "back.nir"
    assert main(["nir", "import", str(nir_file), "-o", str(graph_named_nir)]) == 2
    assert not graph_named_nir.exists()
    renamed = tmp_path / "graph.bin"
    renamed.write_bytes(own.read_bytes())  # a graph under a neutral name is still a graph
    assert main(["nir", "export", str(own), "-o", str(renamed)]) == 2
    assert "an existing graph file" in capsys.readouterr().err
    assert renamed.read_bytes() == own.read_bytes()


def test_an_interrupt_ends_on_a_line_of_its_own_with_130(capsys, monkeypatch):
    """Issue 19: the interrupt message was glued to the progress bar's line."""
    import snncompile.cli as cli

    def interrupted(args):
        sys.stderr.write("flying:  40%|####      | 2/5")  # a progress bar, no newline
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_cmd_show", interrupted)
    assert main(["show", "tests/golden/snn_c10_loihi2.v1.snn"]) == 130
    assert capsys.readouterr().err.endswith("2/5\nsnncompile: interrupted\n")


def test_simulate_names_a_graph_of_another_chip_before_the_env(tmp_path, capsys):
    """A one-input graph compiled for cortex-m7 does not fit the quadcopter either; the first
    thing said is what simulate cannot do with it."""
    from snncompile.ir import serialize
    from snncompile.ir.graph import Graph
    from tests.conformance.cases import INT_CASES

    case = next(c for c in INT_CASES if c.name == "int32_lif_subtract").build()
    graph = Graph(dict(case.attrs, target="cortex-m7"))
    for name in case.nodes():
        graph.add(name, case.op(name))
    for edge in case.edges():
        graph.connect(edge.source, edge.target, edge.delay)
    path = serialize.save(graph, tmp_path / "m7.snn")
    assert main(["simulate", str(path), "--episodes", "1"]) == 2
    assert _error(capsys) == ["snncompile: error: graph compiled for cortex-m7, not a "
                              "neuromorphic chip; the chip backend simulates graphs compiled "
                              "for loihi1, loihi2 or spinnaker2"]


def test_an_allow_approx_that_approximates_nothing_is_refused(tmp_path, capsys):
    """loihi2 runs the subtract reset: --allow-approx reset=zero would be silently ignored."""
    out = tmp_path / "x.snn"
    assert main(["compile", SNN, "--target", "loihi2", "--allow-approx", "reset=zero", "-o",
                 str(out)]) == 2
    assert "loihi2 runs this graph's own reset (subtract) in every layer" in \
        capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.iterdir())
