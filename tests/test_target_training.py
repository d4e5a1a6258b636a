"""Training for a target (train --target, training/target.py): the forward computes the
target's reset, decay and weight grid, so the compiled integer graph holds the very weights and
decay the policy was trained with. Oracles: snnTorch's Leaky (reset_mechanism="zero") for the
fused kernels, the compiler's own quantization for the grid (the training must land on it)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from snncompile import api
from snncompile.cli import main
from snncompile.ir import fixedpoint as fx
from snncompile.training.policies import fused_lif, native
from snncompile.training.policies.spiking import SpikingActorCritic, SpikingConfig
from snncompile.training.target import TargetSemantics, fake_quantize


def test_loihi1s_semantics_are_its_reset_to_zero_and_its_integer_decay():
    semantics = TargetSemantics.of("loihi1", 0.999)
    assert semantics.reset == "zero" and semantics.beta == 1 - 4 / 4096  # d = round(4.096)
    assert TargetSemantics.of("loihi2", 0.999).reset == "subtract"


def test_fake_quantized_weights_sit_on_the_grid_computed_here_and_pass_gradients_straight():
    """By hand: a loihi1 layer whose largest weight is 0.5 gets the power of two
    2^floor(log2(127 / 0.5)) = 128, so 0.3 -> round(38.4) / 128 = 0.296875 and -0.5 -> -64 /
    128; per channel (cortex-m7) a row of peak 0.5 gets 127 / 0.5 = 254: 0.3 -> 76 / 254.
    The gradient passes straight through."""
    weight = torch.tensor([[0.3, -0.5], [0.01, 0.2]], requires_grad=True)
    snapped = fake_quantize(weight, "loihi1")
    assert snapped.detach().tolist() == [[0.296875, -0.5], [0.0078125, 0.203125]]
    per_channel = fake_quantize(weight, "cortex-m7").detach().numpy()
    np.testing.assert_allclose(per_channel[0], [76 / 254, -0.5], rtol=1e-7)
    np.testing.assert_allclose(per_channel[1], [round(0.01 * 635) / 635, 0.2], rtol=1e-7)
    (snapped * torch.tensor([[1.0, 2.0], [3.0, 4.0]])).sum().backward()
    assert weight.grad.tolist() == [[1.0, 2.0], [3.0, 4.0]]


def test_a_target_trained_policy_lowers_to_the_network_it_trained():
    """The float graph of examples/training/snn_c10_loihi1_2e7_best.zip (train --target
    loihi1) acts as its torch forward, the synapses snapped as training snapped them."""
    from snncompile import backends
    from snncompile.flight.evaluate import load_sb3_policy, torch_controller

    zip_path = "examples/training/snn_c10_loihi1_2e7_best.zip"
    graph = api.load_graph(zip_path)
    assert graph.attrs["source"]["trained_for"] == "loihi1"
    obs = np.load("tests/golden/shipped_actions.npz")["snn_c10/obs"][:400]
    ours = np.clip(backends.run("numpy-f32", graph, obs).outputs, -1, 1)
    theirs = torch_controller(load_sb3_policy(zip_path), True)(obs)
    assert np.mean(np.abs(ours - theirs) < 1e-5) > 0.99  # a flip where BLAS rounds apart


def test_the_fused_kernels_train_under_the_target_as_snntorch_does():
    torch.manual_seed(1)
    net = SpikingActorCritic(20, SpikingConfig(cycles=10, beta=TargetSemantics.of(
        "loihi1", 0.999).beta, reset="zero", target="loihi1"))
    for p in net.parameters():
        torch.nn.init.normal_(p, 0.0, 0.6)
    x = torch.randn(300, 20)
    found = {}
    for implementation in ("snntorch", "fused"):
        net.implementation = implementation
        net.zero_grad()
        actor, critic = net(x)
        (actor.sum() + (critic ** 2).sum()).backward()
        found[implementation] = actor.detach(), [p.grad.clone() for p in net.parameters()]
    assert torch.equal(found["fused"][0], found["snntorch"][0])
    assert 0.05 < float(found["fused"][0].mean()) < 0.95
    for mine, reference in zip(found["fused"][1], found["snntorch"][1]):
        assert float((mine - reference).abs().max()) <= 1e-5 * float(reference.abs().max())


def test_a_policy_trained_for_loihi1_compiles_with_its_own_weights_and_decay(tmp_path, capsys):
    out = tmp_path / "run"
    ppo = json.dumps({"n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1})
    assert main(["train", "--policy", "snn", "--target", "loihi1", "--env", "Pendulum-v1",
                 "--timesteps", "64", "--out", str(out), "--ppo", ppo]) in (None, 0)
    state = json.loads((out / "train_state.json").read_text())
    assert state["run"]["target"] == "loihi1"
    graph = api.load_graph(str(out / "last.zip"))
    assert graph.op("lif2").reset == "zero" and graph.op("lif2").beta == 1 - 4 / 4096
    obs = np.random.default_rng(0).uniform(-1, 1, (200, 3)) * [1, 1, 8]
    compiled, _ = api.compile_graph(graph, "loihi1", obs)
    assert int(compiled.op("lif2").decay) == fx.decay_constant(graph.op("lif2").beta) == 4
    from snncompile.training.policies import load_ppo

    actor = load_ppo(out / "last.zip").policy.mlp_extractor.actor
    for layer, node in ((1, "fc2"), (2, "fc3")):
        trained = fake_quantize(actor[layer].weight, "loihi1").detach().double().numpy()
        ints = compiled.op(node).weight.astype(np.float64)
        scale = ints[ints != 0][0] / trained[ints != 0][0]
        np.testing.assert_array_equal(ints / scale, trained)  # the same grid points
    capsys.readouterr()
    assert main(["compile", str(out / "last.zip"), "--target", "loihi1", "--calibration",
                 str(_saved(tmp_path, obs)), "-o", str(tmp_path / "g.snn")]) in (None, 0)
    assert "trained for loihi1" in capsys.readouterr().err
    assert main(["train", "--policy", "ann", "--target", "loihi1", "--timesteps", "64",
                 "--out", str(tmp_path / "ann")]) == 2


def _saved(folder, obs):
    path = folder / "obs.npy"
    np.save(path, obs)
    return path


# --- hardware timing and spike totals on the fused kernels --------------------------------

def _relay_net(timing: str, window: str = "extend", implementation: str = "fused"):
    """A net whose spikes can be followed by hand: neuron 0 of layer 1 gets 1.5 per timestep and
    layers 2, 3 relay neuron 0 with weight 2 (beta 1, threshold 1, biases 0)."""
    net = SpikingActorCritic(3, SpikingConfig(cycles=5, beta=1.0, timing=timing, window=window),
                             implementation)
    with torch.no_grad():
        for layers in (net.actor, net.critic):
            for linear in layers:
                linear.weight.zero_()
                linear.bias.zero_()
            layers[0].weight[0, 0] = 1.5
            layers[1].weight[0, 0] = layers[2].weight[0, 0] = 2.0
    return net


@pytest.mark.parametrize("implementation", ["snntorch", "fused"])
def test_hardware_timing_delays_each_layer_by_one_timestep_by_hand(implementation):
    """By hand: layer 1's neuron 0 fires at every timestep from t = 0 (1.5, then 2, 2.5, ...:
    above 1 after each subtraction); with a one-timestep delay layer 2 first fires at t = 1,
    layer 3 at t = 2. C = 5: aligned, layer 3 fires in all 5 cycles (rate 1); hardware timing
    with the window extend runs 7 timesteps and counts the last 5 (rate 1); truncate runs 5,
    of which layer 3 fires in 3 (rate 0.6)."""
    x = torch.tensor([[1.0, 0.0, 0.0]])
    for timing, window, rate in (("aligned", "extend", 1.0), ("hardware", "extend", 1.0),
                                 ("hardware", "truncate", 0.6)):
        net = _relay_net(timing, window, implementation)
        net.track_actor_spikes = True
        with torch.no_grad():
            actor = net.forward_actor(x)
        assert float(actor[0, 0]) == pytest.approx(rate, abs=1e-7)
        assert float(actor[0, 1:].abs().sum()) == 0
        steps = 5 if window == "truncate" or timing == "aligned" else 7
        delay = int(timing == "hardware")
        totals = [float(c.sum()) for c in net.actor_spike_counts]
        assert totals == [steps, steps - delay, steps - 2 * delay]


def _random_timed_net(timing, window, reset="subtract", seed=2):
    torch.manual_seed(seed)
    net = SpikingActorCritic(20, SpikingConfig(cycles=6, reset=reset, timing=timing,
                                               window=window))
    for p in net.parameters():
        torch.nn.init.normal_(p, 0.0, 0.6)
    return net, torch.randn(700, 20)


def _loss_and_grads(net, x, implementation, energy=0.0):
    net.implementation = implementation
    net.track_actor_spikes = bool(energy)
    net.zero_grad()
    actor, critic = net(x)
    loss = actor.sum() * 1.3 + (critic ** 2).sum()
    if energy:  # as SpikeCost.of: per-layer weights of the spike counts
        loss = loss + energy * sum(w * c.sum() for w, c in zip((0.3, 0.2, 0.1),
                                                                net.actor_spike_counts))
    loss.backward()
    return actor.detach(), [p.grad.clone() for p in net.parameters()]


@pytest.mark.parametrize("kernel", fused_lif.KERNELS)
@pytest.mark.parametrize("timing,window,reset", [("hardware", "extend", "subtract"),
                                                 ("hardware", "truncate", "zero"),
                                                 ("aligned", "extend", "zero")])
@pytest.mark.parametrize("energy", [0.0, 0.05])
def test_fused_kernels_equal_snntorch_in_hardware_timing_and_with_spike_costs(
        kernel, timing, window, reset, energy, monkeypatch):
    """The oracle: snnTorch Leaky modules stepped with the delay (spiking.py's snnTorch path);
    rates bit for bit, gradients (through the rates and the spike totals) within 1e-5."""
    if kernel == "c" and not native.available():
        pytest.skip(f"C kernels need a C compiler (gcc): {native.unavailable_reason()}")
    monkeypatch.setenv("SNNCOMPILE_KERNELS", kernel)
    net, x = _random_timed_net(timing, window, reset)
    ref_actor, ref_grads = _loss_and_grads(net, x, "snntorch", energy)
    actor, grads = _loss_and_grads(net, x, "fused", energy)
    assert torch.equal(actor, ref_actor)
    assert 0.05 < float(actor.mean()) < 0.95
    for mine, reference in zip(grads, ref_grads):
        assert float((mine - reference).abs().max()) <= 1e-5 * float(reference.abs().max())


def _timed_shipped_zip(folder, timing, window):
    """The shipped SNN C = 10's parameters in a policy trained for loihi2 with this timing."""
    from snncompile.quad.vecenv import QuadVecEnv
    from snncompile.training.bench import small_settings
    from snncompile.training.train import _initialized, make_model

    model = make_model("snn", 10, QuadVecEnv(2, seed=0), 0, small_settings(2, 32),
                       target="loihi2", timing=timing, window=window)
    model = _initialized(model, "examples/policies/snn_c10.zip", "snn", 10)
    path = folder / f"{timing}_{window}.zip"
    model.save(path)
    return path


def test_a_hardware_timed_policy_is_the_network_the_chip_flies_in_hardware_timing(tmp_path,
                                                                                  capsys):
    """The oracle is the chip model's hardware timing (backends/loihi/sim.py). Integer
    rounding of the layer-1 current flips some spikes whatever the timing (the baseline: the
    aligned policy against the chip's aligned run); trained in hardware timing, the torch
    forward agrees with the chip's hardware timing as well as that, and not with its aligned."""
    from snncompile.backends.loihi import make_controller
    from snncompile.flight.evaluate import load_sb3_policy, torch_controller

    obs = np.load("tests/golden/shipped_actions.npz")["snn_c10/obs"][:600]
    agree = {}
    for timing, window in (("aligned", "extend"), ("hardware", "extend"),
                           ("hardware", "truncate")):
        path = _timed_shipped_zip(tmp_path, timing, window)
        graph = api.load_graph(str(path))
        compiled, _ = api.compile_graph(graph, "loihi2", obs[:200])
        torch_actions = torch_controller(load_sb3_policy(path), True)(obs[200:])
        for chip_timing in ("aligned", "hardware"):
            chip = make_controller(compiled, chip_timing, window)(obs[200:])
            agree[timing, window, chip_timing] = np.mean(np.abs(chip - torch_actions) < 1e-2)
    baseline = agree["aligned", "extend", "aligned"]
    assert baseline > 0.5
    for window in ("extend", "truncate"):
        assert agree["hardware", window, "hardware"] >= 0.85 * baseline
        assert agree["hardware", window, "aligned"] <= 0.25 * agree["hardware", window,
                                                                     "hardware"]
    graph = api.load_graph(str(_timed_shipped_zip(tmp_path, "hardware", "truncate")))
    assert graph.attrs["source"]["trained_timing"] == {"timing": "hardware",
                                                       "window": "truncate"}


def test_check_sets_the_post_training_loss_beside_the_target_trained_one():
    """Per target: the float graph's flight minus each compiled graph's, on the same seeds
    (the loss's SE: the two SEs in quadrature); loihi1's post-training graph has its reset
    approximated, the target-trained one compiles as it trained."""
    from snncompile.demo import quantization_loss as ql
    from snncompile.task import QUAD

    graph = api.load_graph("examples/policies/snn_c10.zip")
    trained = ql.trained_targets(["examples/policies/snn_c10_loihi1.zip"])
    result = ql.target_losses(graph, ["loihi1"], trained, 3, 0, QUAD)
    row, ref = result["loihi1"], result["float"]
    for side in ("post_training", "target_trained"):
        flight = row[side]
        assert flight["loss"] == pytest.approx(ref["mean_reward"] - flight["mean_reward"])
        assert flight["loss_se"] == pytest.approx(np.hypot(ref["sem_reward"],
                                                           flight["sem_reward"]))
    assert row["backend"] == "numpy-int"
    assert row["post_training"]["mean_reward"] != row["target_trained"]["mean_reward"]
    text = "\n".join(ql.format_losses(result, ["loihi1"]))
    assert "loihi1     numpy-int: post-training" in text and "target-trained" in text


@pytest.mark.parametrize("extra,message", [
    (["--trained", "examples/policies/snn_c10_loihi1.zip"], "--trained: give --targets too"),
    (["--targets", "loihi9"], "--targets: unknown integer target 'loihi9'"),
    (["--targets", "loihi1,loihi1"], "name each target once"),
    (["--targets", "loihi1", "--trained", "examples/policies/snn_c10.zip"],
     "not trained for a target"),
    (["--targets", "loihi1", "--trained", "examples/policies/snn_c10_loihi2_hw.zip"],
     "trained for loihi2, which --targets loihi1 leaves out"),
])
def test_check_refuses_wrong_targets_in_one_line(extra, message, capsys):
    argv = ["check", "examples/policies/snn_c10.zip", "--against",
            "examples/policies/snn_c10.zip", "--observations", "20", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_hardware_timing_needs_a_mesh_target_and_a_window_needs_hardware_timing(tmp_path,
                                                                               capsys):
    base = ["train", "--policy", "snn", "--timesteps", "64", "--env", "Pendulum-v1"]
    cases = [(["--timing", "hardware", "--out", str(tmp_path / "a")], "needs --target"),
             (["--target", "cortex-m7", "--timing", "hardware", "--out", str(tmp_path / "b")],
              "cortex-m7 is not a mesh chip"),
             (["--target", "loihi2", "--window", "truncate", "--out", str(tmp_path / "c")],
              "--window truncate: applies to --timing hardware")]
    for extra, message in cases:
        assert main(base + extra) == 2
        assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
