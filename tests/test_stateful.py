"""Stateful spiking policies: membranes carried across control steps, reset when episodes start
(training/policies/stateful.py), lowered to stream graphs and flown closed loop on every backend.

Oracles: snnTorch's Leaky (the core's steps and gradients), the torch policy itself (the lowered
graph's actions), numpy-int (the integer backends, bit for bit)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import snntorch
import torch

from snncompile import api, backends
from snncompile.cli import main
from snncompile.training.policies.stateful import SpikingRecurrentCore


def _core(seed=0, n_in=5, hidden=(16, 16), cycles=1, beta=0.9):
    torch.manual_seed(seed)
    core = SpikingRecurrentCore(n_in, hidden, cycles, beta, 1.0)
    with torch.no_grad():  # currents large enough that most neurons spike now and then
        for layer in core.layers:
            layer.weight.mul_(3.0)
    return core


def _snntorch_run(core, x, beta=0.9):
    """The same stack as snnTorch's Leaky computes it, membranes carried from step to step."""
    leaky = [snntorch.Leaky(beta=beta, threshold=1.0) for _ in core.layers]
    mems = [torch.zeros(x.shape[1], layer.out_features) for layer in core.layers]
    rates = []
    for obs in x:
        count = 0.0
        for _ in range(core.cycles):
            spikes = obs
            for i, (layer, lif) in enumerate(zip(core.layers, leaky)):
                spikes, mems[i] = lif(layer(spikes), mems[i])
            count = count + spikes
        rates.append(count / core.cycles)
    return torch.stack(rates), torch.stack(mems)


def _zero_state(core, batch):
    shape = (len(core.hidden), batch, core.hidden[-1])
    return torch.zeros(shape), torch.zeros(shape)


@pytest.mark.parametrize("cycles", [1, 3])
def test_the_stateful_core_is_snntorch_leaky_step_for_step_and_in_its_gradients(cycles):
    core = _core(cycles=cycles)
    x = torch.randn(40, 6, 5, generator=torch.Generator().manual_seed(1))
    ours, (mems, _) = core(x, _zero_state(core, 6))
    ours.sum().backward()
    ours_grads = [p.grad.clone() for p in core.parameters()]
    core.zero_grad()
    theirs, their_mems = _snntorch_run(core, x)
    theirs.sum().backward()
    assert 0.05 < float(theirs.detach().mean()) < 0.95  # the layers do spike, and not always
    assert torch.equal(ours, theirs)
    assert torch.allclose(mems, their_mems, atol=1e-6)
    for mine, reference in zip(ours_grads, [p.grad for p in core.parameters()]):
        assert torch.allclose(mine, reference, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("cycles", [1, 2])
def test_the_fused_kernels_compute_the_cores_numbers_and_gradients(cycles):
    """The numba twin (fused_stateful.py) against the Leaky loop it replaces in training, over
    sequences with an episode start inside: rates and last spikes equal (float32 both; a
    current an ulp apart could flip a spike at threshold, none here), membranes within 1e-5,
    weight gradients within 1e-5 of their largest."""
    core = _core(hidden=(64, 64, 64), cycles=cycles)
    x = torch.randn(80, 5, 5, generator=torch.Generator().manual_seed(4))
    starts = torch.zeros(80, 5)
    starts[0], starts[37, 3] = 1.0, 1.0
    found = {}
    for implementation in ("snntorch", "fused"):
        core.implementation = implementation
        core.zero_grad()
        rates, state = core(x, _zero_state(core, 5), starts)
        (rates * torch.linspace(-1, 1, 64)).sum().backward()
        found[implementation] = rates.detach(), state, [p.grad.clone() for p in core.parameters()]
    (ref_rates, ref_state, ref_grads), (rates, state, grads) = found["snntorch"], found["fused"]
    assert torch.equal(rates, ref_rates) and 0.05 < float(rates.mean()) < 0.95
    assert torch.equal(state[1], ref_state[1])  # the last spikes
    assert torch.allclose(state[0], ref_state[0], atol=1e-5)  # membranes: summed in other orders
    for mine, reference in zip(grads, ref_grads):
        assert float((mine - reference).abs().max()) <= 1e-5 * float(reference.abs().max())


def test_an_episode_start_zeroes_the_state_before_its_step():
    core = _core()
    x = torch.randn(30, 3, 5, generator=torch.Generator().manual_seed(2))
    starts = torch.zeros(30, 3)
    starts[12, 1] = 1.0
    with torch.no_grad():
        joined, _ = core(x, _zero_state(core, 3), starts)
        fresh, _ = core(x[12:, 1:2], _zero_state(core, 1))
        carried, _ = core(x, _zero_state(core, 3))
    assert torch.equal(joined[12:, 1], fresh[:, 0])
    assert torch.equal(joined[:, [0, 2]], carried[:, [0, 2]])
    assert not torch.equal(joined[12:, 1], carried[12:, 1])  # the reset did change the row


def test_the_li_readout_integrates_the_last_layers_spikes_across_steps_and_resets():
    """readout "li": r = 0.8 r + 0.2 s after every cycle, carried across steps in one more
    state slot and zeroed where an episode starts: the recurrence computed here from the
    loop's recorded spikes; the fused path (C = 1) gives the same outputs and gradients within
    1e-5 of their largest."""
    torch.manual_seed(0)
    loop = SpikingRecurrentCore(5, (16, 16, 16), 1, 0.9, 1.0, "snntorch", readout="li")
    with torch.no_grad():
        for layer in loop.layers:
            layer.weight.mul_(3.0)
    fused = SpikingRecurrentCore(5, (16, 16, 16), 1, 0.9, 1.0, "fused", readout="li")
    fused.load_state_dict(loop.state_dict())
    x = torch.randn(40, 3, 5, generator=torch.Generator().manual_seed(1)) * 2
    starts = torch.zeros(40, 3)
    starts[0], starts[17, 1] = 1.0, 1.0
    state = (torch.rand(4, 3, 16), torch.zeros(4, 3, 16))  # 3 layers + the integrator's slot
    record = []
    ours, _ = loop(x, state, starts, record=record)
    r = state[0][3]
    for t in range(40):
        r = 0.8 * (r * (1 - starts[t]).unsqueeze(-1)) + 0.2 * record[t][0][2]
        assert torch.allclose(ours[t], r, atol=1e-6), t
    assert 0.05 < float(torch.stack([rec[0][2] for rec in record]).mean()) < 0.95
    theirs, (h, c) = fused(x, state, starts)
    assert torch.equal(ours, theirs) and h.shape == (4, 3, 16) and not c[3].any()
    ours.sum().backward()
    theirs.sum().backward()
    for mine, reference in zip(fused.parameters(), loop.parameters()):
        assert float((mine.grad - reference.grad).abs().max()) <= \
            1e-5 * float(reference.grad.abs().max())


def _pendulum_policy(path, readout: str = "rate"):
    """A small untrained stateful policy on Pendulum-v1, saved as `snncompile train` saves
    it (its task record inside), weights scaled so that its layers spike."""
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.env_util import make_vec_env

    from snncompile.task import UnitActions, describe, make_env, parse_task
    from snncompile.training.policies.stateful import StatefulSpikingPolicy
    from snncompile.training.train import _save_atomically, policy_spec

    task = parse_task("Pendulum-v1")
    env = make_vec_env(lambda: UnitActions(make_env(task)), n_envs=2, seed=0)
    _, kwargs = policy_spec("stateful-snn", 1, readout=readout)
    model = RecurrentPPO(StatefulSpikingPolicy, env, n_steps=16, batch_size=16, seed=0,
                         device="cpu", policy_kwargs=dict(kwargs, hidden=[32, 32, 32]))
    with torch.no_grad():
        for layer in model.policy.lstm_actor.layers:
            layer.weight.mul_(3.0)
        model.policy.action_net.weight.mul_(100.0)  # SB3 starts it at gain 0.01
    _save_atomically(model, path, {"task": describe(task)})
    return path


@pytest.fixture(scope="module")
def pendulum_zip(tmp_path_factory):
    return _pendulum_policy(tmp_path_factory.mktemp("stateful") / "policy.zip")


@pytest.fixture(scope="module")
def pendulum_li_zip(tmp_path_factory):
    return _pendulum_policy(tmp_path_factory.mktemp("stateful_li") / "policy.zip", "li")


def test_an_li_readout_lowers_to_an_integrator_that_acts_as_the_torch_policy(pendulum_li_zip):
    from snncompile.flight.evaluate import RecurrentTorchController, load_sb3_policy
    from snncompile.ir import ops
    from snncompile.task import parse_task

    graph = api.load_graph(str(pendulum_li_zip))
    li = graph.op("li")
    assert isinstance(li, ops.LI) and li.beta == float(np.float32(0.8))
    assert graph.inputs("li") == ["fc_li"] and graph.inputs("head") == ["li"]
    obs = np.random.default_rng(3).uniform(-1, 1, (4, 60, 3)) * [1, 1, 8]
    ours = backends.run("numpy-f32", graph, obs).outputs
    torch_policy = RecurrentTorchController(load_sb3_policy(pendulum_li_zip,
                                                            parse_task("Pendulum-v1")))
    theirs = np.stack([torch_policy(obs[:, t]) for t in range(60)], axis=1)
    assert np.abs(ours).max() > 0.1
    assert np.mean(np.abs(ours - theirs) < 1e-4) > 0.98


@pytest.mark.parametrize("target, backend", [("cortex-m7", "c"), ("loihi2", "loihi")])
def test_a_compiled_li_policy_runs_bit_for_bit_on_numpy_int_and_the_target(
        pendulum_li_zip, target, backend):
    """The integrator on the host (chip) or the MCU: IntLI, its membrane dequantized into the
    float32 head; streams of 50 steps, and the float graph within the quantization's reach."""
    graph = api.load_graph(str(pendulum_li_zip))
    compiled, _ = api.compile_graph(graph, target, np.random.default_rng(4).uniform(
        -1, 1, (8, 50, 3)) * [1, 1, 8])
    obs = np.random.default_rng(5).uniform(-1, 1, (3, 50, 3)) * [1, 1, 8]
    reference = backends.run("numpy-int", compiled, obs).outputs
    assert np.array_equal(backends.run(backend, compiled, obs).outputs, reference)
    assert np.mean(np.abs(reference - backends.run("numpy", graph, obs).outputs) < 0.05) > 0.5


def test_a_stateful_policy_lowers_to_a_stream_graph_that_acts_as_the_torch_policy(pendulum_zip):
    from snncompile.flight.evaluate import RecurrentTorchController, load_sb3_policy
    from snncompile.task import parse_task

    graph = api.load_graph(str(pendulum_zip))
    assert graph.attrs["stream"] and graph.attrs["cycles"] == 1
    obs = np.random.default_rng(3).uniform(-1, 1, (4, 60, 3)) * [1, 1, 8]
    ours = backends.run("numpy-f32", graph, obs).outputs
    torch_policy = RecurrentTorchController(load_sb3_policy(pendulum_zip,
                                                            parse_task("Pendulum-v1")))
    theirs = np.stack([torch_policy(obs[:, t]) for t in range(60)], axis=1)
    assert np.abs(ours).max() > 0.1  # the actions move
    # float32 both, summed in other orders: a spike may flip within rounding of threshold
    assert np.mean(np.abs(ours - theirs) < 1e-4) > 0.98


@pytest.mark.parametrize("target, backend", [("cortex-m7", "c"), ("loihi2", "loihi")])
def test_a_compiled_stateful_policy_flies_bit_for_bit_on_numpy_int_and_the_target(
        pendulum_zip, target, backend):
    from snncompile.flight.evaluate import fly_episodes
    from snncompile.task import parse_task

    task = parse_task("Pendulum-v1")
    graph, _ = api.compile_graph(api.load_graph(str(pendulum_zip)), target,
                                 np.random.default_rng(4).uniform(-1, 1, (8, 50, 3)) * [1, 1, 8])
    returns = {}
    for name in ("numpy-int", backend):
        controller = backends.controller_factory(name)(graph)
        for flight in range(2):  # the second flight starts from reset state, as the first
            episodes, _ = fly_episodes(controller, 3, seed=7, task=task)
            returns.setdefault(name, []).append([e.episode_return for e in episodes])
    assert returns["numpy-int"][0] == returns["numpy-int"][1]
    assert returns[backend] == returns["numpy-int"]


def test_train_stateful_snn_writes_a_policy_that_resumes_and_lowers(tmp_path, capsys):
    out = tmp_path / "run"
    ppo = json.dumps({"n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1})
    args = ["train", "--policy", "stateful-snn", "--env", "Pendulum-v1", "--out", str(out),
            "--ppo", ppo]
    assert main([*args, "--timesteps", "64"]) in (None, 0)
    # resumed without --ppo: the run's own settings (else it would refuse other ones)
    assert main([*args[:-2], "--timesteps", "128", "--resume"]) in (None, 0)
    state = json.loads((out / "train_state.json").read_text())
    assert state["num_timesteps"] == 128
    assert state["run"]["policy"] == "stateful-snn" and state["run"]["cycles"] == 1
    graph = api.load_graph(str(out / "last.zip"))
    assert graph.attrs["stream"] and graph.attrs["task"]["env"] == "Pendulum-v1"
    capsys.readouterr()
    assert main([*args, "--timesteps", "64", "--init", "examples/policies/snn_c10.zip"]) == 2
    assert "20 observations and 4 actions" in capsys.readouterr().err


def test_train_readout_li_is_recorded_resumed_and_refused_where_it_does_not_apply(tmp_path,
                                                                                 capsys):
    out = tmp_path / "run"
    ppo = json.dumps({"n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1})
    args = ["train", "--policy", "stateful-snn", "--env", "Pendulum-v1", "--out", str(out),
            "--ppo", ppo]
    assert main([*args, "--timesteps", "64", "--readout", "li"]) in (None, 0)
    assert main([*args, "--timesteps", "128", "--resume"]) in (None, 0)  # keeps its readout
    state = json.loads((out / "train_state.json").read_text())
    assert state["num_timesteps"] == 128 and state["run"]["readout"] == "li"
    graph = api.load_graph(str(out / "last.zip"))
    assert type(graph.op("li")).__name__ == "LI"
    capsys.readouterr()
    assert main(["train", "--policy", "snn", "--env", "Pendulum-v1", "--out",
                 str(tmp_path / "other"), "--timesteps", "64", "--readout", "li"]) == 2
    assert "--readout li: applies to --policy stateful-snn" in capsys.readouterr().err
    assert not (tmp_path / "other").exists()


def test_the_fused_gradients_hold_from_a_carried_state_and_with_layer_1_frozen():
    """RecurrentPPO trains sequences that start from a carried state; and the kernels must
    record their trace whenever any weight takes a gradient (layer 1 frozen here)."""
    core = _core(hidden=(64, 64, 64))
    x = torch.randn(40, 3, 5, generator=torch.Generator().manual_seed(6))
    generator = torch.Generator().manual_seed(7)
    state = (torch.randn(3, 3, 64, generator=generator),
             (torch.rand(3, 3, 64, generator=generator) < 0.3).float())
    core.layers[0].requires_grad_(False)
    found = {}
    for implementation in ("snntorch", "fused"):
        core.implementation = implementation
        core.zero_grad()
        rates, _ = core(x, state)
        rates.sum().backward()
        found[implementation] = rates.detach(), [p.grad.clone() for p in core.layers[1:]
                                                 .parameters()]
    assert torch.equal(found["fused"][0], found["snntorch"][0])
    for mine, reference in zip(found["fused"][1], found["snntorch"][1]):
        assert reference.abs().max() > 0
        assert float((mine - reference).abs().max()) <= 1e-5 * float(reference.abs().max())


@pytest.fixture(scope="module")
def quad_loihi2(tmp_path_factory):
    """The shipped stateful quadcopter policy (its episodes end at different steps: rows stop
    flying one by one), compiled for loihi2."""
    path = tmp_path_factory.mktemp("quad") / "quad_loihi2.snn"
    assert main(["compile", "examples/stateful/quad_stateful_c1.zip", "--target", "loihi2",
                 "-o", str(path)]) in (None, 0)
    return path


def test_simulate_verify_holds_a_stream_graph_while_rows_stop_one_by_one(quad_loihi2, capsys):
    assert main(["simulate", str(quad_loihi2), "--episodes", "6", "--verify"]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "bit-identical to numpy-int" in out


def test_the_chip_counts_per_inference_alike_over_one_flight_and_two(quad_loihi2):
    from snncompile.flight.evaluate import fly_episodes
    from snncompile.ir import serialize

    graph = serialize.load(quad_loihi2)
    per_flight = []
    for flights in (1, 2):
        controller = backends.controller_factory("loihi")(graph)
        for _ in range(flights):
            episodes, _ = fly_episodes(controller, 5, seed=3)
        report = controller.report()
        assert report["inferences"] == flights * sum(e.length for e in episodes)
        per_flight.append((report["spikes_per_inference"], report["energy_per_inference_j"]))
    assert per_flight[0][0] > 0
    assert per_flight[0] == pytest.approx(per_flight[1], rel=1e-12)


def test_the_emitted_c_saves_every_state_of_a_delayed_recurrent_current_based_network():
    """Each row's state copied out and back (_advance_rows) equals running each stream alone
    from _reset (HostPolicy.stream): the NIR paper's Braille graph for loihi2 has CubaLIF
    states, a delayed recurrence (a spike history ring) and biased delayed synapses (value
    histories), every kind of state the emitter declares."""
    from snncompile.backends.c.host import CarriedHostController, HostPolicy
    from tests.test_nir_paper import _braille, _braille_streams

    streams = _braille_streams(3)[:, :60]
    graph = api.compile_graph(_braille("braille_noDelay_bias_zero"), "loihi2", streams)[0]
    alone = HostPolicy(graph).stream(streams)
    carried = CarriedHostController(graph)
    rows = np.stack([carried(streams[:, t]) for t in range(60)], axis=1)
    assert alone.any() and np.array_equal(rows, alone)


def test_check_compares_a_stateful_policy_with_its_graph_stream_by_stream(pendulum_zip,
                                                                          tmp_path, capsys):
    graph = tmp_path / "float.snn"
    assert main(["compile", str(pendulum_zip), "-o", str(graph)]) in (None, 0)
    capsys.readouterr()
    assert main(["check", str(graph), "--against", str(pendulum_zip), "--observations", "400",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    loop = report["open_loop"]
    assert report["verdict"] == "PASS" and loop["observations"] == 400 and loop["streams"] == 2
    # float64 graph against float32 torch: a flip at threshold is allowed, and explained
    assert min(loop["spikes"]["per_layer_agreement"]) > 0.99
