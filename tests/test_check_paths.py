"""check's torch side: one implementation (snnTorch) for actions and spikes, and the fused
training kernels against it, on small spiking policies trained here from five seeds.

The stated rule: a fused action within 1e-6 of snnTorch's, or its difference follows a first
spike flip whose snnTorch membrane is within compare.NEAR_THRESHOLD (1e-5) of threshold."""

import json

import numpy as np
import pytest
import torch

from snncompile.backends import numpy_ref
from snncompile.cli import main
from snncompile.flight import compare
from snncompile.flight.evaluate import fly_episodes, torch_controller
from snncompile.lower import lower_sb3_zip
from snncompile.quad.vecenv import QuadVecEnv
from snncompile.training.policies import fused_lif, native
from snncompile.training.policies.spiking import SpikingActorCritic
from snncompile.training.policies.trace import record_layers
from snncompile.training.train import PPOSettings, make_model

SEEDS = (0, 1, 2, 3, 4)
TINY = PPOSettings(n_envs=4, n_steps=64, batch_size=128, n_epochs=1)
CYCLES = 5


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """seed -> (PPO model, its zip, observations): C = 5 spiking policies, one PPO update (256
    env steps, two minibatch gradient steps) each, trained with the fused kernels as `train`
    does; 2000 observations seen in flight (snnTorch path) and 2000 random ones around them."""
    folder = tmp_path_factory.mktemp("check_paths")
    models = {}
    for seed in SEEDS:
        model = make_model("snn", CYCLES, QuadVecEnv(TINY.n_envs, seed=seed), seed, TINY)
        model.learn(TINY.n_envs * TINY.n_steps)
        path = folder / f"snn_s{seed}.zip"
        model.save(path)
        models[seed] = (model, path, _observations(model, seed))
    return models


def _observations(model, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    with compare.using(model, "snntorch"):
        seen = fly_episodes(torch_controller(model), 50, seed=seed, record_obs=10**6)[1]
    flown = seen[rng.choice(len(seen), 2000, replace=len(seen) < 2000)]
    noisy = flown + rng.normal(0.0, 0.3, flown.shape)
    return np.concatenate([flown, noisy]).astype(np.float32)


def _actions(model, obs, implementation):
    model.policy.set_implementation(implementation)
    try:
        with torch.no_grad():
            dist = model.policy.get_distribution(torch.as_tensor(obs))
        return dist.distribution.mean.numpy()
    finally:
        model.policy.set_implementation("fused")


def _first_flip_margin(ref_spikes, ref_mems, fused_spikes, b: int) -> float:
    """|snnTorch membrane - thr| at observation b's first differing spike (cycle, then layer),
    or inf when no spike differs."""
    for c in range(CYCLES):
        for r, m, f in zip(ref_spikes, ref_mems, fused_spikes):
            differ = np.flatnonzero(r[c, b] != f[c, b])
            if differ.size:
                return float(np.abs(m[c, b, differ] - 1.0).max())
    return np.inf


@pytest.mark.parametrize("seed", SEEDS)
def test_fused_actions_equal_snntorch_or_follow_a_near_threshold_flip(trained, seed):
    model, _, obs = trained[seed]
    net = model.policy.mlp_extractor
    fused, ref = _actions(model, obs, "fused"), _actions(model, obs, "snntorch")
    ref_spikes, ref_mems = record_layers(net, obs)
    fused_spikes, fused_mems = record_layers(net, obs, implementation="fused")
    assert 0.05 < np.mean([s.mean() for s in ref_spikes]) < 0.95  # spiking, not saturated
    # the kernels' own record is the forward they ran: its last layer gives the fused rates
    with torch.no_grad():
        rates = net.forward_actor(torch.as_tensor(obs)).numpy()
    np.testing.assert_array_equal(fused_spikes[2].sum(0) / np.float32(CYCLES), rates)
    diff = np.abs(fused - ref).max(axis=1)
    for b in np.flatnonzero(diff > compare.FUSED_ACTION_TOLERANCE):
        margin = _first_flip_margin(ref_spikes, ref_mems, fused_spikes, int(b))
        assert margin < compare.NEAR_THRESHOLD, (b, diff[b], margin)
    report = compare.fused_vs_reference(model, obs)
    assert report["unexplained_count"] == 0
    assert report["observations_off"] == int((diff > compare.FUSED_ACTION_TOLERANCE).sum())
    assert report["max_action_diff"] == pytest.approx(float(diff.max()), abs=1e-12)
    # around the threshold the two float32 paths stay closer than the stated distance
    assert report["max_membrane_diff_near_threshold"] < compare.NEAR_THRESHOLD / 2
    print(f"seed {seed}: {len(obs)} observations, max action diff {report['max_action_diff']:.3g}"
          f", {report['observations_off']} off, {report['observations_with_flips']} with flips "
          f"(max first-flip margin {report['max_first_flip_margin']:.3g}), membrane drift near "
          f"threshold {report['max_membrane_diff_near_threshold']:.3g}")


def _torch_sums_like_the_kernels() -> bool:
    """Whether this torch's nn.Linear sums binary inputs as the kernels do: the weights of the
    spiking inputs from zero in ascending order, then the bias (MKL sgemm, batches >= 8)."""
    torch.manual_seed(0)
    linear = torch.nn.Linear(64, 64)
    spikes = (torch.rand(64, 64) < 0.4).float()
    with torch.no_grad():
        ours = linear(spikes).numpy()
    w, bias = linear.weight.detach().numpy().T, linear.bias.detach().numpy()
    for row, s in zip(ours, spikes.numpy()):
        acc = np.zeros(64, np.float32)
        for j in np.flatnonzero(s):
            acc = acc + w[j]
        if not np.array_equal(acc + bias, row):
            return False
    return True


def test_fused_membranes_are_snntorch_bits_where_torch_sums_in_the_kernels_order(trained):
    """The fix of issue 18: the kernels once added the bias first, so a current differed from
    nn.Linear's by an ulp and a membrane at 1.0 spiked in one path only."""
    if not _torch_sums_like_the_kernels():
        pytest.skip("this torch's BLAS sums nn.Linear in another order (flips are explained)")
    for seed in SEEDS:
        model, _, obs = trained[seed]
        net = model.policy.mlp_extractor
        ref_mems = record_layers(net, obs)[1]
        for fused, ref in zip(record_layers(net, obs, implementation="fused")[1], ref_mems):
            np.testing.assert_array_equal(fused, ref)


@pytest.mark.parametrize("kernel", fused_lif.KERNELS)
def test_the_trace_is_the_kernels_forward(trained, kernel, monkeypatch):
    if kernel == "c" and not native.available():
        pytest.skip(f"C kernels need a C compiler (gcc): {native.unavailable_reason()}")
    monkeypatch.setenv("SNNCOMPILE_KERNELS", kernel)
    model = trained[SEEDS[0]][0]
    x = torch.as_tensor(np.random.default_rng(5).normal(0, 1, (5000, 20)), dtype=torch.float32)
    net = model.policy.mlp_extractor
    rates, mems = net.fused_trace(x)
    with torch.no_grad():
        assert torch.equal(torch.as_tensor(rates), net.forward_actor(x))
    assert mems.shape == (3, CYCLES, 5000, 64)
    monkeypatch.setenv("SNNCOMPILE_KERNELS", "numba")
    np.testing.assert_array_equal(net.fused_trace(x)[1], mems)  # layer 1 of C: recomputed


def _at_threshold(net, base: np.ndarray, rng) -> np.ndarray:
    """Observations moved along a layer-1 weight row until that neuron's current (its cycle-0
    membrane) is 1.0 = thr, up to float32 rounding."""
    w = net.actor[0].weight.detach().double().numpy()
    b = net.actor[0].bias.detach().double().numpy()
    out = []
    for o in base.astype(np.float64):
        n = rng.integers(w.shape[0])
        out.append(o + (1.0 - b[n] - w[n] @ o) / (w[n] @ w[n]) * w[n])
    return np.array(out, np.float32)


def _a_few_ulps_up(monkeypatch, ulps: float = 3.0):
    """Fused layer-1 currents a few ulps above nn.Linear's, as another summation order might
    round them (forward and trace alike): membranes at 1.0 spike in the fused path only."""
    original = fused_lif._layer1_currents

    def shifted(x, w1, b1):
        i1 = original(x, w1, b1)
        return i1 + i1.abs() * (ulps * 2.0 ** -23)

    monkeypatch.setattr(fused_lif, "_layer1_currents", shifted)


def test_check_passes_where_the_fused_path_flips_at_the_threshold(trained, monkeypatch):
    """Actions and spikes both from snnTorch: the graph agrees with them although the fused
    path differs (by near-threshold flips, which the fused line explains). Before the fix,
    check took actions from the fused path and spikes from snnTorch, and failed here."""
    model, path, seen = trained[SEEDS[1]]
    net = model.policy.mlp_extractor
    flown = seen[:500]
    obs = np.concatenate([flown, _at_threshold(net, flown, np.random.default_rng(7))])
    _a_few_ulps_up(monkeypatch)
    graph = lower_sb3_zip(path)
    report = compare.open_loop(graph, model,
                               lambda g, o: numpy_ref.run(g, o, np.float64, membranes=True), obs)
    lines = compare.verdict({"open_loop": report})
    fused = report["fused_vs_snntorch"]
    assert fused["observations_off"] > 0 and fused["max_action_diff"] > 1e-3  # flips happened
    assert fused["unexplained_count"] == 0
    assert fused["max_first_flip_margin"] < compare.NEAR_THRESHOLD
    assert len(lines) == 2 and all(line.startswith("PASS") for line in lines), lines
    assert "each after a spike flip within 1e-05 of threshold" in lines[1]
    # issue 18's check: the same graph against fused actions but snnTorch spikes fails
    snntorch_actions = compare.torch_actions
    monkeypatch.setattr(compare, "torch_actions",
                        lambda m, o, *_: snntorch_actions(m, o, compare.FUSED))
    mixed = compare.open_loop(graph, model,
                              lambda g, o: numpy_ref.run(g, o, np.float64, membranes=True), obs)
    assert mixed["unexplained_action_mismatches"] > 0


@pytest.mark.parametrize("path_broken", ["fused", "snntorch"])
def test_check_names_the_observation_and_the_torch_path_that_disagrees(
        trained, tmp_path, capsys, monkeypatch, path_broken):
    """An injected disagreement (one observation's rates of one torch path changed, no spike
    changed) fails check, naming the observation and the paths that disagree."""
    _, path, seen = trained[SEEDS[2]]
    monkeypatch.setattr(compare, "recorded_observations",  # check's flight, shortened
                        lambda model, count, seed, progress=False, task=None: seen[:count])
    graph = tmp_path / "snn.snn"
    assert main(["compile", str(path), "-o", str(graph)]) == 0
    victim = 123
    method = "_fused" if path_broken == "fused" else "_snntorch"
    original = getattr(SpikingActorCritic, method)

    def broken(self, x, nets):
        rates = original(self, x, nets)
        if x.shape[0] == 300:  # check's open-loop batch
            rates = rates.clone()
            rates[..., victim, :] = 1.0 - rates[..., victim, :]
        return rates

    monkeypatch.setattr(SpikingActorCritic, method, broken)
    capsys.readouterr()
    assert main(["check", str(graph), "--against", str(path), "--observations", "300",
                 "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    lines = report["verdict_lines"]
    fused_line = lines[1]
    assert fused_line.startswith("FAIL: torch paths, fused kernels")
    assert (f"the fused kernels disagree with snnTorch on observation {victim} "
            in fused_line) and "no spike flip" in fused_line
    if path_broken == "fused":  # the graph is compared with snnTorch only: it still passes
        assert lines[0].startswith("PASS: open loop, 0 of 300")
    else:
        assert lines[0].startswith("FAIL: open loop, 1 of 300")
        assert f"(first: observation {victim}, graph vs snnTorch " in lines[0]
    assert lines[0].endswith("torch actions and spikes from the snnTorch path")
