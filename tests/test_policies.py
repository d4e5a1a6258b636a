"""The fused spiking twin against the snnTorch reference; SB3 integration; the ANN baseline."""

import numpy as np
import pytest
import snntorch
import torch

from snncompile.quad.vecenv import QuadVecEnv
from snncompile.training.policies import fused_lif, native
from snncompile.training.policies.spiking import SpikingActorCritic, SpikingConfig
from snncompile.training.train import PPOSettings, make_model


def _random_net(cycles=10, seed=0, scale=0.6, reset="subtract"):
    torch.manual_seed(seed)
    net = SpikingActorCritic(20, SpikingConfig(cycles=cycles, reset=reset))
    for p in net.parameters():
        torch.nn.init.normal_(p, 0.0, scale)
    return net, torch.randn(300, 20)


def _snntorch_layer_spikes(net, x, layers):
    """Per-layer spikes (C, B, N) of the actor from plain snntorch modules."""
    lifs = [snntorch.Leaky(beta=0.999, threshold=1.0) for _ in range(3)]
    mems = [lif.reset_mem() for lif in lifs]
    record = [[] for _ in range(3)]
    for _ in range(net.config.cycles):
        s = x
        for i, (linear, lif) in enumerate(zip(layers, lifs)):
            s, mems[i] = lif(linear(s), mems[i])
            record[i].append(s)
    return [torch.stack(r).detach().numpy() for r in record]


@pytest.mark.parametrize("reset", ["subtract", "zero"])
@pytest.mark.parametrize("kernel", fused_lif.KERNELS)
@pytest.mark.parametrize("cycles", [1, 5, 10])
def test_fused_and_snntorch_give_identical_rates_and_close_gradients(cycles, kernel, reset,
                                                                    monkeypatch):
    """The oracle is snnTorch's Leaky (reset_mechanism subtract, or zero: the loihi1
    target's reset), values equal and gradients within 1e-5 of their largest."""
    if kernel == "c" and not native.available():
        pytest.skip(f"C kernels need a C compiler (gcc): {native.unavailable_reason()}")
    monkeypatch.setenv("SNNCOMPILE_KERNELS", kernel)
    net, x = _random_net(cycles, reset=reset)
    grads = {}
    for impl in ("snntorch", "fused"):
        net.implementation = impl
        net.zero_grad()
        actor, critic = net(x)
        assert 0.05 < actor.mean().item() < 0.95  # the test exercises spiking, not saturation
        (actor.sum() * 1.3 + (critic**2).sum()).backward()
        grads[impl] = ([actor.detach(), critic.detach()],
                       [p.grad.clone() for p in net.parameters()])
    ref_out, ref_grad = grads["snntorch"]
    out, grad = grads["fused"]
    for a, b in zip(out, ref_out):
        assert torch.equal(a, b)
    for g, r in zip(grad, ref_grad):
        assert (g - r).abs().max() <= 1e-5 * r.abs().max()


def test_fused_spikes_equal_snntorch_spikes_in_every_layer():
    net, x = _random_net()
    ref = _snntorch_layer_spikes(net, x, net.actor)
    with torch.no_grad():
        i1 = net.actor[0](x).numpy()
    w2t = net.actor[1].weight.detach().numpy().T.copy()
    w3t = net.actor[2].weight.detach().numpy().T.copy()
    b2, b3 = net.actor[1].bias.detach().numpy(), net.actor[2].bias.detach().numpy()
    for row in range(0, 300, 7):
        mems = np.empty((3, 10, 64), np.float32)
        spikes = np.empty_like(mems)
        fused_lif._row_forward(i1[row], w2t, b2, w3t, b3, 10, 10, 0, np.float32(0.999),
                               np.float32(1.0), 0, mems, spikes, np.empty((3, 64), np.float32))
        for layer in range(3):
            np.testing.assert_array_equal(spikes[layer], ref[layer][:, row])


def _kernel_run(kernel, monkeypatch, net, x):
    monkeypatch.setenv("SNNCOMPILE_KERNELS", kernel)
    net.zero_grad()
    actor, critic = net(x)
    (actor.sum() * 1.3 + (critic ** 2).sum()).backward()
    return [actor.detach(), critic.detach()], [p.grad.clone() for p in net.parameters()]


def test_c_kernels_match_numba_kernels_bit_for_bit_forward(monkeypatch):
    """The C twin (csrc/) against the numba kernels: same rates to the bit (same arithmetic in
    the same order), gradients to 1e-5 relative; batches large enough to use both threads."""
    if not native.available():
        pytest.skip(f"C kernels need a C compiler (gcc): {native.unavailable_reason()}")
    torch.manual_seed(3)
    net = SpikingActorCritic(20, SpikingConfig(cycles=7))
    x = torch.randn(1500, 20) * 2
    ref_out, ref_grad = _kernel_run("numba", monkeypatch, net, x)
    out, grad = _kernel_run("c", monkeypatch, net, x)
    for a, b in zip(out, ref_out):
        assert torch.equal(a, b)
    for g, r in zip(grad, ref_grad):
        assert (g - r).abs().max() <= 1e-5 * r.abs().max()


def test_unknown_kernel_choice_is_refused(monkeypatch):
    monkeypatch.setenv("SNNCOMPILE_KERNELS", "fortran")
    with pytest.raises(ValueError, match="SNNCOMPILE_KERNELS must be one of c, numba, auto"):
        fused_lif.kernel_name()


def test_interleaved_forwards_keep_their_own_membrane_records():
    """Two differentiated forwards before either backward (records come from a pool) must each
    get the gradients of their own inputs."""
    net, x = _random_net()
    y = torch.randn(300, 20)
    grads = []
    for inputs in ((x,), (y,), (x, y)):
        net.zero_grad()
        outs = [net(v)[0] for v in inputs]
        sum(o.sum() for o in outs).backward()
        grads.append([p.grad.clone() for p in net.actor.parameters()])
    for g_x, g_y, g_both in zip(*grads):
        assert torch.allclose(g_x + g_y, g_both, rtol=1e-5, atol=1e-6)


def test_fused_refuses_widths_it_was_not_compiled_for():
    net = SpikingActorCritic(20, SpikingConfig(hidden=(32, 32, 32)))
    with pytest.raises(ValueError, match="compiled for 3 layers of 64.*snntorch"):
        net(torch.randn(4, 20))
    net.implementation = "snntorch"
    assert net(torch.randn(4, 20))[0].shape == (4, 32)


def _tiny_settings():
    return PPOSettings(n_envs=4, n_steps=32, batch_size=64, n_epochs=1)


def test_sb3_policy_actions_agree_between_implementations():
    env = QuadVecEnv(4, seed=0)
    model = make_model("snn", 5, env, 0, _tiny_settings())
    obs = torch.as_tensor(env.reset())
    actions = {}
    for impl in ("snntorch", "fused"):
        model.policy.set_implementation(impl)
        with torch.no_grad():
            actions[impl] = model.policy.get_distribution(obs).distribution.mean
    assert torch.equal(actions["snntorch"], actions["fused"])


def test_policy_kwargs_are_plain_json(tmp_path):
    """compile reads the architecture from the saved zip's `data` entry as plain JSON, without
    unpickling anything. Oracle: that entry read with the json module (SB3 pickles any value
    that is not plain JSON into a ":serialized:" blob, and a tuple would come back a list) must
    equal the kwargs, and the kwargs must describe the modules the model built: their widths,
    the cycles make_model was given, the spiking network's own beta and threshold."""
    import json
    import zipfile

    for kind in ("snn", "ann"):
        model = make_model(kind, 5, QuadVecEnv(4, seed=0), 0, _tiny_settings())
        model.save(tmp_path / f"{kind}.zip")
        with zipfile.ZipFile(tmp_path / f"{kind}.zip") as zf:
            stored = json.loads(zf.read("data"))["policy_kwargs"]
        assert stored == model.policy_kwargs, kind
        extractor = model.policy.mlp_extractor
        if kind == "snn":
            actor = [m for m in extractor.actor if isinstance(m, torch.nn.Linear)]
            config = extractor.config
            assert stored["cycles"] == 5 and (stored["cycles"], stored["beta"],
                                              stored["threshold"]) == \
                (config.cycles, config.beta, config.threshold)
        else:
            actor = [m for m in extractor.policy_net if isinstance(m, torch.nn.Linear)]
            assert stored["activation"] == "relu"
            assert sum(isinstance(m, torch.nn.ReLU) for m in extractor.policy_net) == len(actor)
        assert stored["hidden"] == [m.out_features for m in actor] == [64, 64, 64], kind


def test_ann_baseline_architecture():
    model = make_model("ann", 5, QuadVecEnv(4, seed=0), 0, _tiny_settings())
    linears = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    relus = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.ReLU)]
    assert [m.out_features for m in linears] == [64, 64, 64] and len(relus) == 3


def test_without_a_c_compiler_the_fused_stack_falls_back_to_numba(monkeypatch, tmp_path):
    from snncompile import cbuild

    monkeypatch.setattr(cbuild.shutil, "which", lambda name: None)
    native._library.cache_clear()
    try:
        assert not native.available()
        assert "no C compiler" in native.unavailable_reason()
        monkeypatch.delenv("SNNCOMPILE_KERNELS", raising=False)
        assert fused_lif.kernel_name() == "numba"
        monkeypatch.setenv("SNNCOMPILE_KERNELS", "c")
        with pytest.raises(RuntimeError, match="C kernels are unavailable: no C compiler"):
            fused_lif.kernel_name()
    finally:
        monkeypatch.undo()
        native._library.cache_clear()


def test_a_broken_compiler_is_reported_in_one_line(monkeypatch, tmp_path):
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\necho 'fake-cc: cannot compile' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("SNNCOMPILE_CACHE", str(tmp_path / "cache"))
    native._library.cache_clear()
    try:
        assert native.unavailable_reason() == f"{fake} failed: fake-cc: cannot compile"
        assert not list((tmp_path / "cache").rglob("*.so"))  # nothing half-written is left
    finally:
        monkeypatch.undo()
        native._library.cache_clear()
