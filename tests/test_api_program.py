"""The API is the program: every command's work is a function of snncompile.api, usable from
Python, and cli.py only parses and prints (its size budget and the names it must not hold).

Oracles: numpy-int (the reference interpreter of the integer semantics) for the chip and the C;
hand-written run records for train's resume resolution; the backends registry run directly for
`run_file`. The budget test is a structural check, not behaviour."""

import json
from pathlib import Path

import numpy as np
import pytest

from snncompile import api, backends
from snncompile.errors import SnnCompileError

GOLDEN_LOIHI2 = "tests/golden/snn_c10_loihi2.v1.snn"
SNN_ZIP = "examples/policies/snn_c10.zip"
CLI = Path(__file__).resolve().parent.parent / "snncompile" / "cli.py"
CLI_LINE_BUDGET = 1100  # parsing and printing only (1,838 lines before the work moved out)
PROGRAM_NAMES = ("fly_episodes", "calibration_observations", "compile_integer", "Simulator",
                 "train_state", "controller_factory", "numpy_ref", "Lockstep", "steps_done",
                 "check_resets", "verify_backends", "load_sb3_policy", "result_cost",
                 "bench_sim", "bench_env", "small_settings")


def test_cli_stays_within_its_budget_and_holds_no_program_logic():
    text = CLI.read_text()
    assert len(text.splitlines()) <= CLI_LINE_BUDGET, \
        f"cli.py is {len(text.splitlines())} lines; move work into snncompile/api/"
    held = [name for name in PROGRAM_NAMES if name in text]
    assert not held, f"cli.py names program logic {held}; it belongs in snncompile/api/"


def test_every_command_has_its_api_function():
    for name in ("train", "evaluate", "compile_file", "simulate", "simulate_inputs", "verify",
                 "check", "run_file", "emit_c", "mcu", "lava", "nir_export", "nir_import",
                 "demo", "sweep", "frontier", "bench"):
        function = getattr(api, name)
        assert callable(function) and function.__doc__, name


def test_simulate_flies_the_chip_in_lockstep_with_numpy_int():
    summary = api.simulate(GOLDEN_LOIHI2, episodes=2, seed=3, verify=True)
    verify = summary["verify"]
    assert verify["verdict"] == "PASS" and verify["mismatched_steps"] == 0
    assert verify["steps"] >= 2 and summary["flight"]["episodes"] == 2
    assert summary["energy_per_inference_j"] > 0 and summary["hardware"]["target"] == "loihi2"


def test_lockstep_counts_a_step_whose_actions_differ():
    class Chip:
        def __init__(self, offset):
            self.offset = offset

        def __call__(self, obs):
            return obs[:, :2] + self.offset

        def report(self, table=None):
            return {}

    check = api.Lockstep(Chip(np.array([0.0, 1e-12])), Chip(0.0))
    check(np.zeros((3, 4)))
    assert (check.steps, check.mismatched) == (3, 3)
    same = api.Lockstep(Chip(0.0), Chip(0.0))
    same(np.ones((2, 4)))
    assert (same.steps, same.mismatched) == (2, 0)


def test_evaluate_flies_a_graph_and_names_a_bad_option():
    table = api.evaluate(GOLDEN_LOIHI2, 2, backend="numpy-int", seed=1)
    assert table["episodes"] == 2 and table["backend"] == "numpy-int" and table["seed"] == 1
    with pytest.raises(SnnCompileError, match="--timing applies to --backend chip only"):
        api.evaluate(GOLDEN_LOIHI2, 1, backend="numpy-int", timing="hardware")
    with pytest.raises(SnnCompileError, match="--window applies to --timing hardware"):
        api.evaluate(GOLDEN_LOIHI2, 1, backend="chip", window="truncate")


def test_compile_file_from_an_array_writes_the_pair_and_every_backend_agrees(tmp_path):
    rng = np.random.default_rng(0)
    calibration = rng.normal(0, 1, (300, 20))
    done = api.compile_file(SNN_ZIP, tmp_path / "c10.snn", "cortex-m7", calibration=calibration)
    assert [Path(p).name for p in done["wrote"]] == ["c10.snn", "c10.report.json"]
    assert done["report"]["target"] == "cortex-m7"
    graph = api.load_graph(tmp_path / "c10.snn")
    assert api.default_backends(graph) == ("numpy-int", "c")
    report = api.verify(tmp_path / "c10.snn", rng.normal(0, 1, (50, 20)))
    assert report["verdict"] == "PASS" and report["backends"]["c"]["max_abs_diff"] == 0.0


def test_compile_file_refuses_an_approximation_that_approximates_nothing(tmp_path):
    with pytest.raises(SnnCompileError, match="nothing is approximated"):
        api.compile_file(SNN_ZIP, tmp_path / "x.snn", "loihi2", calibration=np.zeros((5, 20)),
                         allow_approx={"reset": "zero"})
    assert not list(tmp_path.iterdir())


def test_default_backends_follow_the_graph():
    assert api.default_backends(api.load_graph(GOLDEN_LOIHI2)) == ("numpy-int", "chip", "c")
    assert api.default_backends(api.load_graph(SNN_ZIP)) == ("numpy-f32-seq", "c")


def test_run_file_saves_what_the_backend_computes(tmp_path):
    obs = np.random.default_rng(1).normal(0, 1, (7, 20))
    done = api.run_file(GOLDEN_LOIHI2, obs, tmp_path / "y.npy", "chip")
    expected = backends.run("numpy-int", api.load_graph(GOLDEN_LOIHI2), obs).outputs
    assert done["outputs_shape"] == [7, 4] and not done["stream"]
    assert np.array_equal(np.load(tmp_path / "y.npy"), expected)
    with pytest.raises(SnnCompileError, match="name it .npy"):
        api.run_file(GOLDEN_LOIHI2, obs, tmp_path / "y.txt")


def _run_record(folder: Path, **run) -> None:
    """A train_state.json as a resumed run leaves it (written by hand: the oracle)."""
    folder.mkdir()
    record = {"policy": "stateful-snn", "cycles": 1, "readout": "li", "ppo": {"n_steps": 64}}
    record.update(run)
    (folder / "train_state.json").write_text(json.dumps({"steps": 0, "run": record}))


def test_a_resumed_run_keeps_its_recorded_options_and_refuses_others(tmp_path):
    from snncompile.api.training import resolve_options

    _run_record(tmp_path / "run")
    options = dict(cycles=None, resume=True, start=None, env=None, env_kwargs=None, ppo=None,
                   energy_weight=0.0, energy_target=None, init=None, target=None,
                   timing=None, window=None)
    resolved = resolve_options("stateful-snn", 128, tmp_path / "run", readout=None, **options)
    assert resolved["readout"] == "li" and resolved["ppo"] == {"n_steps": 64}
    assert resolved["task"].is_quad and resolved["cycles"] == 1
    with pytest.raises(SnnCompileError, match="trained with --readout li, not rate"):
        resolve_options("stateful-snn", 128, tmp_path / "run", readout="rate", **options)
    fresh = resolve_options("stateful-snn", 128, tmp_path / "new", readout=None,
                            **dict(options, resume=False))
    assert fresh["readout"] == "rate" and fresh["ppo"] is None


def test_nir_export_and_import_round_trip(tmp_path):
    done = api.nir_export(SNN_ZIP, tmp_path / "p.nir")
    assert done["action"] == "export" and (tmp_path / "p.nir").is_file()
    back = api.nir_import(tmp_path / "p.nir", tmp_path / "p.snn")
    obs = np.random.default_rng(2).normal(0, 1, (9, 20))
    original = backends.run("numpy", api.load_graph(SNN_ZIP), obs).outputs
    assert back["cycles"] == 10
    assert np.array_equal(backends.run("numpy", api.load_graph(tmp_path / "p.snn"),
                                       obs).outputs, original)
    with pytest.raises(SnnCompileError, match="this writes a graph"):
        api.nir_import(tmp_path / "p.nir", tmp_path / "q.nir")


def test_a_refused_critic_leaves_no_graph_behind(tmp_path):
    """A stateful policy's critic is refused: before, the actor's graph was already written."""
    with pytest.raises(SnnCompileError, match="critic is a tanh MLP"):
        api.compile_file("examples/stateful/pendulum_stateful_c1_ft.zip", tmp_path / "s.snn",
                         critic=True)
    assert not list(tmp_path.iterdir())
