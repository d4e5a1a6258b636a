"""Streams: a graph over (B, T, in) inputs with every state carried from one timestep to the
next. Oracles: trajectories computed by hand, and the held-input inference of one step."""

import json

import numpy as np
import pytest

from snncompile import api, backends
from snncompile.backends import numpy_ref
from snncompile.cli import main
from snncompile.errors import SnnCompileError
from snncompile.ir import ops
from snncompile.ir.graph import Graph
from tests.graphs import small_snn


def _one_lif(cycles=1, readout=False, reset="zero", timing="immediate") -> Graph:
    """x -> Dense(1x1, weight 1) -> LIF(beta 0.5, threshold 1) -> output."""
    graph = Graph({"cycles": cycles})
    graph.add("x", ops.Input(1))
    graph.add("fc", ops.Dense(np.ones((1, 1)), np.zeros(1)), "x")
    graph.add("lif", ops.LIF(1, 0.5, 1.0, reset, timing), "fc")
    last = graph.add("rate", ops.RateReadout(1), "lif") if readout else "lif"
    graph.add("y", ops.Output(1), last)
    return graph


def test_a_stream_carries_the_membrane_from_one_timestep_to_the_next():
    """By hand, v[t] = 0.5 v[t-1] + x[t], spike when v > 1, then v = 0:
    x = 0.8, 0.8, 0, 1.2, 0.3  ->  v = 0.8, 1.2 (spike, 0), 0, 1.2 (spike, 0), 0.3."""
    stream = np.array([0.8, 0.8, 0.0, 1.2, 0.3])[None, :, None]
    result = numpy_ref.run(_one_lif(), stream, membranes=True)
    assert result.outputs.shape == (1, 5, 1)
    assert result.outputs[0, :, 0].tolist() == [0, 1, 0, 1, 0]
    np.testing.assert_allclose(result.membranes["lif"][:, 0, 0], [0.8, 0, 0, 0, 0.3])
    # each timestep alone, on fresh state, never reaches the threshold at 0.8
    assert numpy_ref.run(_one_lif(), stream[0]).outputs[:, 0].tolist() == [0, 0, 0, 1, 0]


def test_the_rate_readout_restarts_at_every_control_step_while_the_membrane_carries():
    """C = 2 cycles per control step, input held within a step. By hand (delayed subtract
    reset, v[t] = 0.5 v[t-1] + x - s[t-1]):
    step 1, x = 0.7: v = 0.7, 0.35 + 0.7 = 1.05 (spike)                  -> rate 1/2
    step 2, x = 0.2: v = 0.525 + 0.2 - 1 = -0.275, -0.1375 + 0.2 = 0.0625 -> rate 0
    step 3, x = 1.0: v = 1.03125 (spike), 0.515625 + 1 - 1 = 0.515625    -> rate 1/2"""
    graph = _one_lif(cycles=2, readout=True, reset="subtract", timing="delayed")
    stream = np.array([0.7, 0.2, 1.0])[None, :, None]
    result = numpy_ref.run(graph, stream, membranes=True)
    assert result.outputs[0, :, 0].tolist() == [0.5, 0.0, 0.5]
    np.testing.assert_allclose(result.membranes["lif"][:, 0, 0],
                               [0.7, 1.05, -0.275, 0.0625, 1.03125, 0.515625])


def test_held_inference_is_the_one_step_stream_bit_for_bit():
    graph = small_snn(cycles=5)
    obs = np.random.default_rng(0).standard_normal((40, 6))
    held = backends.run("numpy", graph, obs)
    stream = backends.run("numpy", graph, obs[:, None, :])
    assert np.array_equal(held.outputs, stream.outputs[:, 0])


def test_every_numpy_backend_and_the_integer_graph_take_streams():
    graph = _one_lif()
    stream = np.random.default_rng(1).uniform(0, 1, (3, 50, 1))
    float_out = {name: backends.run(name, graph, stream).outputs
                 for name in ("numpy", "numpy-f32", "numpy-f32-seq")}
    assert all(out.shape == (3, 50, 1) for out in float_out.values())
    int_graph, _ = api.compile_graph(graph, "loihi2", stream.reshape(-1, 1))
    int_out = backends.run("numpy-int", int_graph, stream).outputs
    assert int_out.shape == (3, 50, 1) and 0 < int_out.sum() < 150
    # the integer graph spikes within one timestep of the float one, spike by spike
    for row in range(3):
        ours = np.nonzero(float_out["numpy"][row, :, 0])[0]
        theirs = np.nonzero(int_out[row, :, 0])[0]
        assert len(ours) == len(theirs) and np.all(np.abs(ours - theirs) <= 1)


def test_every_integer_backend_carries_a_stream_bit_for_bit():
    """numpy-int is the oracle (the integer semantics' definition); the chip model in both
    engines and the emitted C must equal it on every timestep of every stream."""
    from snncompile.backends.loihi.sim import Simulator

    calibration = np.random.default_rng(2).uniform(0, 1, (200, 1))
    int_graph, _ = api.compile_graph(_one_lif(), "loihi2", calibration)
    stream = np.random.default_rng(3).uniform(0, 1, (4, 60, 1))
    reference = backends.run("numpy-int", int_graph, stream).outputs
    assert 10 < reference.sum() < 200
    sim = Simulator(int_graph, "loihi2")
    for engine in ("kernel", "model"):
        assert np.array_equal(sim.run(stream, (), engine=engine).outputs, reference), engine
    assert np.array_equal(backends.run("c", int_graph, stream).outputs, reference)
    with pytest.raises(SnnCompileError, match="backend c records traces of one control step"):
        backends.run("c", int_graph, stream, record=("spikes",))


@pytest.mark.parametrize("shape", [(3, 256, 2), (4,), (2, 3, 4, 1), (0, 2)])
def test_inputs_of_the_wrong_shape_are_named(shape):
    with pytest.raises(SnnCompileError, match=r"the graph's input node 'x' takes 1 values: "
                                              r"give \(B, 1\) observations or \(B, T, 1\)"):
        backends.run("numpy", _one_lif(), np.zeros(shape))


def test_run_writes_the_outputs_of_any_graph(tmp_path, capsys):
    from snncompile.ir import serialize

    graph = serialize.save(_one_lif(), tmp_path / "g.snn")
    np.save(tmp_path / "x.npy", np.array([0.8, 0.8, 0.0, 1.2, 0.3])[None, :, None])
    assert main(["run", str(graph), "--input", str(tmp_path / "x.npy"), "-o",
                 str(tmp_path / "y.npy"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["outputs_shape"] == [1, 5, 1] and summary["stream"]
    assert summary["spikes"] == {"lif": 2}
    assert np.load(tmp_path / "y.npy")[0, :, 0].tolist() == [0, 1, 0, 1, 0]


@pytest.mark.parametrize("args, message", [
    (["--input", "{d}/missing.npy", "-o", "{d}/y.npy"], "--input {d}/missing.npy: no such file"),
    (["--input", "{d}/wide.npy", "-o", "{d}/y.npy"], "--input {d}/wide.npy of shape (1, 5, 3)"),
    (["--input", "{d}/x.npy", "-o", "{d}/y.txt"], "name it .npy"),
    (["--input", "{d}/x.npy", "-o", "{d}/x.npy"], "would overwrite the input"),
])
def test_run_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path, capsys, args, message):
    from snncompile.ir import serialize

    graph = serialize.save(_one_lif(), tmp_path / "g.snn")
    np.save(tmp_path / "x.npy", np.zeros((1, 5, 1)))
    np.save(tmp_path / "wide.npy", np.zeros((1, 5, 3)))
    argv = ["run", str(graph)] + [a.format(d=tmp_path) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message.format(d=tmp_path) in err[0]
    assert not (tmp_path / "y.npy").exists() and not (tmp_path / "y.txt").exists()


def test_simulate_prices_streams_per_timestep_and_per_stream_without_an_env(tmp_path, capsys):
    """Energy and latency per timestep are the chip model's per-inference figures of a stream
    (one inference per timestep); per stream, T times them. Oracle for the counters: the
    hand-computable case of one LIF fed by its layer-1 current (no synapses on chip)."""
    from snncompile.ir import serialize

    calibration = np.random.default_rng(2).uniform(0, 1, (200, 1))
    int_graph, _ = api.compile_graph(_one_lif(), "loihi2", calibration)
    serialize.save(int_graph, tmp_path / "g.snn")
    np.save(tmp_path / "x.npy", np.random.default_rng(3).uniform(0, 1, (2, 30, 1)))
    argv = ["simulate", str(tmp_path / "g.snn"), "--input", str(tmp_path / "x.npy")]
    assert main(argv + ["--verify", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["inferences"] == 60 and summary["verify"]["verdict"] == "PASS"
    hw = summary["hardware"]
    assert hw["timesteps_per_inference"] == 1 and hw["synops_per_inference"] == 0
    assert hw["neuron_updates_per_inference"] == 1  # one compartment, one update a timestep
    assert summary["energy_per_stream_j"] == pytest.approx(30 * summary["energy_per_inference_j"])
    assert main(argv + ["--episodes", "5"]) == 2
    assert "--episodes applies to flight" in capsys.readouterr().err


def test_verify_holds_streams_to_bit_equality_stream_by_stream(tmp_path, capsys):
    from snncompile.ir import serialize

    calibration = np.random.default_rng(2).uniform(0, 1, (200, 1))
    int_graph, _ = api.compile_graph(_one_lif(), "loihi2", calibration)
    serialize.save(int_graph, tmp_path / "g.snn")
    np.save(tmp_path / "x.npy", np.random.default_rng(3).uniform(0, 1, (3, 40, 1)))
    assert main(["verify", str(tmp_path / "g.snn"), "--obs", str(tmp_path / "x.npy"),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["unit"] == "streams" and report["observations"] == 3
    assert report["verdict"] == "PASS" and list(report["backends"]) == ["chip", "c"]


def test_rows_into_a_stream_graph_and_non_finite_inputs_are_warned_about(tmp_path, capsys):
    """Computed, not refused (NaN has a defined integer injection), but said: a user who
    dropped the batch axis of a stream gets independent fresh-state steps."""
    from snncompile.ir import serialize

    graph = _one_lif()
    graph.attrs["stream"] = True
    serialize.save(graph, tmp_path / "g.snn")
    flat = np.array([[0.8], [0.8], [np.nan]])
    np.save(tmp_path / "flat.npy", flat)
    assert main(["run", str(tmp_path / "g.snn"), "--input", str(tmp_path / "flat.npy"), "-o",
                 str(tmp_path / "y.npy")]) == 0
    err = capsys.readouterr().err
    assert "the graph reads streams, and (3, 1) runs 3 independent inputs on fresh state; " \
        "one stream of them is (1, 3, 1)" in err
    assert "the inputs hold 1 NaN or infinite values" in err


@pytest.mark.parametrize("timing, window", [("aligned", "extend"), ("hardware", "extend"),
                                            ("hardware", "truncate")])
def test_both_chip_engines_carry_a_two_layer_stream_in_every_timing(timing, window):
    """Two layers with on-chip synapses, C = 3: the C kernel equals the Python model (the
    kernel's readable reference) on outputs and every counter; a stream runs C timesteps per
    input and counts them all, whatever the window; aligned timing equals numpy-int."""
    from snncompile.backends.loihi.sim import Simulator

    calibration = np.random.default_rng(0).standard_normal((300, 6))
    int_graph, _ = api.compile_graph(small_snn(cycles=3), "loihi2", calibration)
    stream = np.random.default_rng(1).standard_normal((3, 10, 6))
    sim = Simulator(int_graph, "loihi2", timing, window)
    kernel, model = (sim.run(stream, (), engine=e) for e in ("kernel", "model"))
    assert np.array_equal(kernel.outputs, model.outputs)
    assert kernel.hardware["total"] == model.hardware["total"]
    assert kernel.hardware["timesteps"] == 3
    assert kernel.hardware["total"]["barrier_syncs"] == 3 * 10 * 3 * len(sim.chip.cores)
    if timing == "aligned":
        assert np.array_equal(kernel.outputs, backends.run("numpy-int", int_graph, stream).outputs)


def test_an_integrators_scale_does_not_depend_on_how_many_calibration_streams_there_are():
    """The horizon of a stream's state is its length (T x C), not the number of streams."""
    graph = _one_lif(reset="zero", timing="immediate")
    graph = graph.map_ops(lambda n, op: ops.LIF(1, 1.0, 1.0, "zero", "immediate")
                          if n == "lif" else op)
    graph.attrs["stream"] = True
    rng = np.random.default_rng(4)
    scales = set()
    for count in (1, 10):
        _, report = api.compile_graph(graph, "loihi2", rng.uniform(0, 0.1, (count, 200, 1)))
        scales.add(report["layers"][0]["scale_exponent"])
    assert len(scales) == 1


def test_stream_inputs_of_the_wrong_width_are_refused_by_every_backend():
    calibration = np.random.default_rng(2).uniform(0, 1, (200, 1))
    int_graph, _ = api.compile_graph(_one_lif(), "loihi2", calibration)
    for name in ("numpy-int", "loihi", "c"):
        with pytest.raises(SnnCompileError, match="takes 1 values"):
            backends.run(name, int_graph, np.zeros((2, 5, 3)))
    with pytest.raises(SnnCompileError, match="chip_cost takes observations"):
        api.chip_cost(int_graph, np.zeros((2, 5, 1)))


def test_simulate_input_refuses_what_does_not_apply(tmp_path, capsys):
    from snncompile.ir import serialize

    calibration = np.random.default_rng(2).uniform(0, 1, (200, 1))
    int_graph, _ = api.compile_graph(_one_lif(), "loihi2", calibration)
    serialize.save(int_graph, tmp_path / "g.snn")
    np.save(tmp_path / "x.npy", np.zeros((2, 5, 1)))
    base = ["simulate", str(tmp_path / "g.snn"), "--input", str(tmp_path / "x.npy")]
    cases = [(["--timing", "hardware", "--window", "truncate"], "--window applies to"),
             (["--episodes", "100"], "--episodes applies to flight")]
    for extra, message in cases:
        assert main(base + extra) == 2
        assert message in capsys.readouterr().err
    assert main(["simulate", "examples/policies/snn_c10.zip", "--input",
                 str(tmp_path / "x.npy")]) == 2
    assert "--input runs a compiled graph; compile the policy first" in capsys.readouterr().err


def test_a_stream_graph_flies_closed_loop_with_its_state_carried_and_reset_per_episode():
    """A controller whose state carries across control steps, on the toy task of
    tests/toy_envs.py (x += u, u = 3 a, reward -|x|, 5 steps). The graph: a constant current
    0.4 into an integrate-and-fire neuron (threshold 1, reset to zero), its spike the action:
    by hand v = 0.4, 0.8, 1.2 (spike), 0.4, 0.8, so u = 0, 0, 3, 0, 0 in every episode; held
    inference (fresh state each step) would never spike. A second flight starts afresh."""
    from snncompile.flight.evaluate import episode_seeds, fly_episodes
    from snncompile.task import parse_task
    from tests import toy_envs

    graph = Graph({"cycles": 1, "stream": True})
    graph.add("x", ops.Input(2))
    graph.add("fc", ops.Dense(np.zeros((1, 2)), np.array([0.4])), "x")
    graph.add("lif", ops.LIF(1, 1.0, 1.0, "zero", "immediate"), "fc")
    graph.add("y", ops.Output(1), "lif")
    task = parse_task("tests.toy_envs:IntegratorEnv")
    calibration = np.random.default_rng(5).uniform(-1, 1, (20, 10, 2))
    for name, target in (("numpy", None), ("numpy-f32", None), ("numpy-int", "cortex-m7"),
                         ("c", "cortex-m7"), ("c", None), ("loihi", "loihi2")):
        graph_run = api.compile_graph(graph, target, calibration)[0] if target else graph
        controller = backends.controller_factory(name)(graph_run)
        for flight in range(2):
            episodes, _ = fly_episodes(controller, 6, seed=flight, task=task)
            for episode, seed in zip(episodes, episode_seeds(flight, 6)):
                x0 = float(toy_envs.IntegratorEnv().reset(seed=seed)[0][0])
                by_hand = -(2 * abs(x0) + 3 * abs(x0 + 3.0))
                assert episode.episode_return == pytest.approx(by_hand, abs=1e-5), name


@pytest.mark.parametrize("shape, message", [((0, 5, 3), "no rows"), ((2, 0, 3), "no steps"),
                                            ((0, 3), "no rows")])
def test_empty_inputs_are_named_as_empty(shape, message):
    from snncompile.ir.inputs import check_inputs

    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(3))
    graph.add("y", ops.Output(3), "x")
    with pytest.raises(SnnCompileError, match=message):
        check_inputs(graph, np.zeros(shape))
