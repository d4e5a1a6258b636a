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
from snncompile.integer.quantize import _weight_scale
from snncompile.integer.targets import get_profile
from snncompile.ir import fixedpoint as fx
from snncompile.training.policies.spiking import SpikingActorCritic, SpikingConfig
from snncompile.training.target import TargetSemantics, fake_quantize


def test_loihi1s_semantics_are_its_reset_to_zero_and_its_integer_decay():
    semantics = TargetSemantics.of("loihi1", 0.999)
    assert semantics.reset == "zero" and semantics.beta == 1 - 4 / 4096  # d = round(4.096)
    assert TargetSemantics.of("loihi2", 0.999).reset == "subtract"


@pytest.mark.parametrize("target", ["loihi1", "cortex-m7"])
def test_fake_quantized_weights_sit_on_the_compilers_grid_and_pass_gradients_straight(target):
    torch.manual_seed(0)
    weight = torch.randn(64, 64, requires_grad=True)
    snapped = fake_quantize(weight, target)
    scale = _weight_scale("w", weight.detach().double().numpy(), get_profile(target))
    units = snapped.detach().double().numpy() * scale[:, None]
    # grid points of the compiler's scale, within the float32 the weights are stored in
    np.testing.assert_allclose(units, np.round(units), atol=1e-4)
    assert np.abs(np.round(units)).max() <= 127 and len(np.unique(np.round(units))) > 50
    (snapped * torch.arange(64.0)).sum().backward()
    assert torch.equal(weight.grad, torch.arange(64.0).expand(64, 64))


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
