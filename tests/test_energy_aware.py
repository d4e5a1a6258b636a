"""Energy-aware PPO (training/energy_aware.py, energy_cost.py): the per-spike costs against
hand-computed values from the stated tables, the update against SB3's own PPO (W = 0), the
surrogate gradient lowering the cost, and the CLI's options and resume rules."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from snncompile.cli import main
from snncompile.errors import SnnCompileError
from snncompile.quad.vecenv import QuadVecEnv
from snncompile.training.energy_aware import EnergyAwarePPO
from snncompile.training.energy_cost import spike_cost
from snncompile.training.train import EnergyOptions, PPOSettings, make_model, train

TINY = PPOSettings(n_envs=4, n_steps=64, batch_size=128, n_epochs=2)
SHIPPED_C10 = Path(__file__).parent.parent / "examples" / "policies" / "snn_c10.zip"


def test_per_spike_costs_by_hand():
    """Loihi 2 (Davies 2018 Table 2, an estimate): 64 synaptic ops x 23.6 pJ + one in-tile
    message 1.7 pJ; the last layer feeds the host. Cortex-M7: 64 x 1.98 + 13.6 instructions
    at 0.85 nJ each; the last layer's spikes cost their 13.6 instructions."""
    loihi = spike_cost("loihi2", (64, 64, 64)).per_spike_nj
    assert loihi == pytest.approx((1.5121, 1.5121, 0.0))
    m7 = spike_cost("cortex-m7", (64, 64, 64)).per_spike_nj
    assert m7 == pytest.approx(((64 * 1.98 + 13.6) * 0.85, (64 * 1.98 + 13.6) * 0.85,
                                13.6 * 0.85))
    with pytest.raises(SnnCompileError, match="--energy-target must be one of"):
        spike_cost("loihi9", (64,))


def _model(algorithm):
    env = QuadVecEnv(TINY.n_envs, seed=0)
    return make_model("snn", 2, env, 0, TINY, "snntorch", algorithm=algorithm)


def test_without_an_energy_weight_the_update_is_sb3s_ppo():
    """Same seed, same rollouts: EnergyAwarePPO's own update (W = 0) leaves the parameters
    SB3's PPO.train leaves."""
    ours = _model(EnergyAwarePPO)  # each model seeds the global RNGs when it is built
    ours.learn(TINY.n_envs * TINY.n_steps)  # one rollout, one update of n_epochs
    theirs = _model(PPO)
    theirs.learn(TINY.n_envs * TINY.n_steps)
    for (name, a), (_, b) in zip(ours.policy.state_dict().items(),
                                 theirs.policy.state_dict().items()):
        assert torch.allclose(a, b, atol=1e-6), name


def test_the_energy_term_lowers_the_cost_through_the_surrogate_gradient():
    """Adam steps on W x cost alone, from the shipped SNN C = 10: its loihi2 cost on fixed
    observations falls (the spikes' surrogate gradients reach every layer's weights)."""
    from snncompile.training.policies import load_ppo

    model = load_ppo(SHIPPED_C10)
    model.__class__ = EnergyAwarePPO
    model.configure_energy(1.0, spike_cost("loihi2", (64, 64, 64)))
    extractor = model.policy.mlp_extractor
    obs = torch.as_tensor(np.random.default_rng(0).normal(0, 1, (256, 20)), dtype=torch.float32)
    optimizer = torch.optim.Adam(extractor.actor.parameters(), lr=5e-3)

    def cost() -> torch.Tensor:
        extractor.forward_actor(obs)
        return model.spike_cost.of(extractor.actor_spike_counts).mean()

    before = cost().item()
    for _ in range(5):
        optimizer.zero_grad()
        cost().backward()
        optimizer.step()
    assert before > 100 and cost().item() < 0.9 * before


def test_energy_aware_training_logs_its_cost_and_resumes_only_as_itself(tmp_path):
    out = tmp_path / "run"
    energy = EnergyOptions(1e-3, "loihi2")
    train("snn", 2, 512, out, settings=TINY, energy=energy)  # an update's log is written
    rows = (out / "progress.csv").read_text().splitlines()  # with the next rollout's
    header, last = rows[0].split(","), rows[-1].split(",")
    assert float(last[header.index("train/energy_nj")]) > 0
    state = json.loads((out / "train_state.json").read_text())
    assert state["run"]["energy_weight"] == 1e-3 and state["run"]["energy_target"] == "loihi2"
    with pytest.raises(SnnCompileError, match="energy_weight=0.001"):
        train("snn", 2, 768, out, resume=True, settings=TINY)
    assert train("snn", 2, 768, out, resume=True, settings=TINY,
                 energy=energy).num_timesteps == 768


def test_init_starts_from_the_policys_parameters_and_checks_its_kind(tmp_path):
    model = train("snn", 10, 256, tmp_path / "ft", settings=TINY,
                  energy=EnergyOptions(init=str(SHIPPED_C10)))
    assert model.num_timesteps == 256
    with pytest.raises(SnnCompileError, match="an SNN policy of C = 10, not an SNN policy of "
                                              "C = 5 as asked for"):
        train("snn", 5, 256, tmp_path / "bad", settings=TINY,
              energy=EnergyOptions(init=str(SHIPPED_C10)))


@pytest.mark.parametrize("argv, message", [
    (["--policy", "ann", "--energy-weight", "1e-4"], "applies to spiking policies"),
    (["--policy", "snn", "--energy-target", "cortex-m7"], "--energy-target needs"),
    (["--policy", "snn", "--init", "no/such.zip"], "--init no/such.zip: no such policy zip"),
    (["--policy", "snn", "--init", "README.md"], "--init README.md: not a policy zip"),
    (["--policy", "snn", "--cycles", "5", "--init", str(SHIPPED_C10)],
     "an SNN policy of C = 10, not an SNN policy of C = 5"),
    (["--policy", "snn", "--energy-weight", "-1"], "must be a number >= 0, got -1")])
def test_energy_options_are_checked(tmp_path, capsys, argv, message):
    code = None
    try:
        code = main(["train", *argv, "--timesteps", "100", "--out", str(tmp_path / "o")])
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and message in err[-1] and not any(e.startswith("note") for e in err)
    assert not (tmp_path / "o").exists()
