"""The CLI as a user meets it: JSON outputs, show, eval on a backend, one-line errors."""

import json

import pytest

from snncompile.cli import main


def test_bench_env_json_has_the_promised_keys(capsys):
    assert main(["bench", "env", "--json", "--seconds", "0.2", "--num-envs", "10"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["drone_steps_per_s"] > 0 and result["single_env_steps_per_s"] > 0


def test_compile_show_and_eval_on_the_numpy_backend(policy_zips, tmp_path, capsys):
    graph = tmp_path / "snn.snn"
    assert main(["compile", str(policy_zips["snn"]), "-o", str(graph), "--critic"]) == 0
    assert (tmp_path / "snn_critic.snn").exists()
    capsys.readouterr()
    assert main(["show", str(graph)]) == 0
    shown = capsys.readouterr().out.splitlines()
    assert "lif3 = LIF(n=64, beta=0.999, threshold=1.0, reset=subtract, reset_timing=delayed)"\
        " <- fc3" in shown
    tables = {}
    for policy, backend in ((policy_zips["snn"], "torch"), (graph, "numpy-f32")):
        assert main(["eval", str(policy), "--backend", backend, "--episodes", "8", "--json"]) == 0
        tables[backend] = json.loads(capsys.readouterr().out)
    # same seeded episodes; float rounding (MKL vs OpenBLAS) may nudge a chaotic flight a little
    assert tables["torch"]["episodes"] == tables["numpy-f32"]["episodes"] == 8
    for key in ("mean_reward", "mean_length", "mean_speed"):
        assert tables["torch"][key] == pytest.approx(tables["numpy-f32"][key], rel=0.1)
    assert tables["numpy-f32"]["backend"] == "numpy-f32"


def test_unknown_backend_is_a_one_line_error(policy_zips, tmp_path, capsys):
    graph = tmp_path / "snn.snn"
    main(["compile", str(policy_zips["snn"]), "-o", str(graph)])
    capsys.readouterr()
    assert main(["eval", str(graph), "--backend", "loihi9", "--episodes", "2"]) == 2
    assert capsys.readouterr().err.strip() == ("snncompile: error: unknown backend 'loihi9'; "
                                               "known backends: numpy, numpy-f32, "
                                               "numpy-f32-seq, numpy-int, chip, c")


def test_check_reports_agreement_and_explains_flips(policy_zips, tmp_path, capsys):
    graph = tmp_path / "snn.snn"
    main(["compile", str(policy_zips["snn"]), "-o", str(graph)])
    capsys.readouterr()
    assert main(["check", str(graph), "--against", str(policy_zips["snn"]), "--observations",
                 "600", "--episodes", "6", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    ol = report["open_loop"]
    assert ol["observations"] == 600 and ol["actions_within_1e-5"] >= 0.99
    spikes = ol["spikes"]
    assert len(spikes["per_layer_agreement"]) == 3 and min(spikes["per_layer_agreement"]) > 0.999
    assert spikes["first_flips_near_threshold"] == spikes["observations_with_flips"]
    assert report["closed_loop"]["episodes"] == 6


def test_eval_refuses_a_critic_graph(policy_zips, tmp_path, capsys):
    main(["compile", str(policy_zips["snn"]), "-o", str(tmp_path / "p.snn"), "--critic"])
    capsys.readouterr()
    assert main(["eval", str(tmp_path / "p_critic.snn"), "--episodes", "2"]) == 2
    assert ("graph maps 20 inputs to 1 outputs ('value'); flying snncompile/QuadGates-v0 needs "
            "20 -> 4") in capsys.readouterr().err


def test_bench_train_keeps_the_best_of_interleaved_runs(monkeypatch):
    from snncompile.training import bench as bench_train

    # every case in CASES' order, twice (round-robin): first round 1.0 each and the fused
    # cases 4.0, second round the snnTorch cases 2.0 and the fused 6.0 (the ANN 40, then 44)
    cases = list(bench_train.CASES.values())
    first = [40.0] + [4.0 if c.implementation == "fused" else 1.0 for c in cases[1:]]
    second = [44.0] + [6.0 if c.implementation == "fused" else 2.0 for c in cases[1:]]
    runs, seen = iter(first + second), []
    monkeypatch.setattr(bench_train, "_in_subprocess",
                        lambda case, c, *args: seen.append((case, c)) or next(runs))
    result = bench_train.bench_train(iterations=1, repeats=2)
    assert result["samples"]["snn_fused_steps_per_s"] == [4.0, 6.0]
    assert (result["ann_steps_per_s"], result["snn_snntorch_steps_per_s"],
            result["snn_fused_steps_per_s"]) == (44.0, 2.0, 6.0)
    for ratio in bench_train.RATIOS:
        assert result[ratio] == 3.0
    assert result["ann_over_fused"] == 44.0 / 6.0 and result["target"] == "loihi1"
    assert {(case.kind, c) for case, c in seen} == {("ann", 10), ("snn", 10),
                                                   ("stateful-snn", 1)}
    assert any(case.env == "Pendulum-v1" for case, _ in seen)
    assert any(case.timing == "hardware" for case, _ in seen)
    assert any(case.energy_weight > 0 and case.implementation == "fused" for case, _ in seen)


def _wide_float_graph(path, hidden: int):
    """A 20 -> hidden -> 64 -> 4 spiking float graph with seeded random weights, saved."""
    import numpy as np

    from snncompile.ir import serialize
    from snncompile.lower.builders import policy_attrs, spiking_mlp

    rng = np.random.default_rng(0)
    sizes = [20, hidden, 64]
    layers = [(rng.normal(0, 1 / np.sqrt(a), (b, a)), rng.normal(0.2, 0.1, b))
              for a, b in zip(sizes, sizes[1:])]
    head = (rng.normal(0, 0.1, (4, 64)), np.zeros(4))
    lif = dict(beta=0.95, threshold=1.0, reset="subtract", reset_timing="delayed")
    attrs = policy_attrs(5, 20, 4, {"kind": "snn", "network": "actor", "file": "wide"})
    return serialize.save(spiking_mlp(layers, head, lif, attrs, "action"), path)


def test_show_prints_the_placement_of_a_2048_neuron_layer_on_loihi1(tmp_path, capsys):
    wide = _wide_float_graph(tmp_path / "wide.snn", 2048)
    out = tmp_path / "wide_loihi1.snn"
    assert main(["compile", str(wide), "--target", "loihi1", "--allow-approx", "reset=zero",
                 "--calibrate-episodes", "1", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["show", str(out)]) == 0
    shown = capsys.readouterr().out.splitlines()
    assert "# placement on loihi1: 3 layer slice(s) on 3 core(s)" in shown
    assert any(line.startswith("core   0: lif1[0:1024]  in-axons 0, out-axons 1024")
               for line in shown)
    assert any(line.startswith("core   1: lif1[1024:2048]") for line in shown)
    assert any(line.startswith("core   2: lif2[0:64]  in-axons 2048") for line in shown)
    assert any(line.startswith("# schedule: held fc1, fc1_inject") for line in shown)


def test_a_layer_beyond_the_axon_limits_is_a_one_line_error(tmp_path, capsys):
    wide = _wide_float_graph(tmp_path / "wide.snn", 5000)
    out = tmp_path / "wide_loihi1.snn"
    assert main(["compile", str(wide), "--target", "loihi1", "--allow-approx", "reset=zero",
                 "--calibrate-episodes", "1", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["snncompile: error: node 'lif2': fan-in 5000 axons (from 'fc2') exceeds 4096 "
                   "input axons per core of loihi1"]
    assert not out.exists() and not out.with_name("wide_loihi1.report.json").exists()


def test_demo_writes_the_report_and_its_pictures(tmp_path, capsys, monkeypatch):
    """Every code path of the demo, its flights cut to 2 s (their figures are not the demo's;
    the full 12 s flights are examples/report/)."""
    import functools

    from snncompile.flight import evaluate
    from snncompile.quad.core import QuadBatch

    monkeypatch.setattr(evaluate, "QuadBatch", functools.partial(QuadBatch, episode_seconds=2.0))
    out = tmp_path / "report"
    assert main(["demo", "--episodes", "1", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"report.md", "report.json", "trajectories.png", "spike_raster.png",
            "firing_rates.png", "energy.png", "actions.png", "training.png"} <= names
    rows = json.loads((out / "report.json").read_text())["rows"]
    backends = {(r["policy"], r["backend"], r["target"]) for r in rows}
    assert ("snn_c10", "chip (hardware)", "loihi2") in backends
    assert ("ann", "c", "cortex-m7-float") in backends
    assert all(r["agreement"] == 0 for r in rows if r["backend"] == "numpy")
    assert "| snn_c10 | c | cortex-m7 |" in (out / "report.md").read_text()
    # the shipped fine-tunes beside the post-training graphs of their targets
    assert ("snn_c10_loihi1", "numpy-int", "loihi1") in backends
    assert ("snn_c10_loihi2_hw", "chip (hardware)", "loihi2") in backends
    text = (out / "report.md").read_text()
    assert "### Post-training quantization against training for the target" in text
    assert "| loihi1 | numpy-int |" in text and "snn_c10_loihi1: " in text


def test_sweep_trains_evaluates_and_resumes(tmp_path, capsys, monkeypatch):
    from snncompile.demo import sweep

    out = tmp_path / "sweep"
    argv = ["sweep", "--cycles", "2", "--seeds", "1", "--timesteps", "1e5", "--episodes", "2",
            "--out", str(out)]
    assert main(argv + ["--no-hardware"]) == 0
    table = json.loads((out / "sweep.json").read_text())
    row = table["2"]["conditions"]["inference-constrained"]
    assert row["control_hz"] == pytest.approx(850.0 / 2) and len(row["mean_reward"]) == 2
    result = out / "c2_s0" / "result.json"
    stamp = result.stat().st_mtime_ns
    assert main(argv + ["--no-hardware"]) == 0  # a finished task is read back, not redone
    assert result.stat().st_mtime_ns == stamp and (out / "sweep.png").exists()

    # the targets' rates: 1 / latency, capped at the paper's 500 Hz (the training is reused)
    figures = {"cortex_m7": {"latency_s": 1 / 300, "energy_j": 2e-5, "max_control_hz": 300.0},
               "loihi2": {"latency_s": 4e-5, "energy_j": 5e-7, "max_control_hz": 25_000.0}}
    monkeypatch.setattr(sweep, "_hardware", lambda graph, cycles, env_task=None: figures)
    assert main(argv) == 0
    conditions = json.loads(result.read_text())["conditions"]
    assert conditions["C backend on Cortex-M7"]["control_hz"] == 300.0
    assert conditions["Loihi 2 simulator"]["control_hz"] == sweep.RATE_CAP_HZ
    table = (out / "sweep.md").read_text()
    assert "C backend on Cortex-M7 latency" in table and "3333.3 us (300 Hz)" in table


def test_sweep_on_ray_local(tmp_path):
    """The Ray path of a sweep, on the cheapest task that trains (Pendulum-v1: one rollout of
    its own PPO settings, 4 envs x 1024 steps): the run comes back from its Ray worker."""
    pytest.importorskip("ray", reason="sweep --ray needs Ray: pip install snncompile[ray]")
    out = tmp_path / "sweep"
    assert main(["sweep", "--cycles", "2", "--seeds", "1", "--timesteps", "4096", "--episodes",
                 "2", "--no-hardware", "--env", "Pendulum-v1", "--out", str(out), "--ray",
                 "local"]) == 0
    assert (out / "c2_s0" / "result.json").exists()


def test_an_interrupted_sweep_run_is_not_stored_as_finished(tmp_path, monkeypatch, capsys):
    """Ctrl-C stops training at a checkpoint; the sweep must say so, exit 130 (an interruption,
    as every command's Ctrl-C) and keep no result."""
    import snncompile.training.train as training

    def interrupted(policy, cycles, timesteps, out, seed=0, resume=False):
        out.mkdir(parents=True, exist_ok=True)
        (out / "train_state.json").write_text('{"num_timesteps": 300100}')

    monkeypatch.setattr(training, "train", interrupted)
    out = tmp_path / "sweep"
    assert main(["sweep", "--cycles", "2", "--seeds", "1", "--timesteps", "3e6", "--episodes",
                 "2", "--no-hardware", "--out", str(out)]) == 130
    assert "training stopped at 300,100 of 3,000,000 steps; run the sweep again to resume" in \
        capsys.readouterr().err
    assert not (out / "c2_s0" / "result.json").exists() and not (out / "sweep.md").exists()


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--cycles", "2,2"], "a cycle count is given twice"),
    (["sweep", "--timesteps", "1e30"], "is beyond 1e+11"),
    (["mcu", "out", "--control-hz", "-5"], "must be a positive number, got -5"),
    (["mcu", "out", "--control-hz", "nan"], "must be a positive number, got nan")])
def test_sweep_and_mcu_numbers_are_checked(argv, message, capsys):
    """Oracle: the exit status a shell would see is 2 and stderr names the bad number. The
    checks in argparse types exit through SystemExit(2) from parse_args; the ones in a command
    make main() return 2; both count, and the 2 comes from main() alone."""
    assert _exit_status(argv) == 2
    assert message in capsys.readouterr().err


def _exit_status(argv: list[str]):
    """What main(argv) ends with: its return value, or the code of the SystemExit it raises."""
    try:
        return main(argv)
    except SystemExit as stop:
        return stop.code
