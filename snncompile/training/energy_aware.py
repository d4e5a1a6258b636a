"""Energy-aware PPO: the clipped PPO loss (Schulman et al. 2017, eq. 7) plus the value loss and
W times the actor's estimated cost per inference on a target (training/energy_cost.py):

    loss = L_clip + vf_coef L_value - ent_coef H + W mean_batch(cost_nJ)

The update follows the PPO settings SB3 uses for the paper's runs: n_epochs passes over
minibatches of the rollout, advantages normalized per minibatch, a fixed clip range, no value
clipping, gradient norm clipped at max_grad_norm. The cost needs the hidden layers' spike
counts with their surrogate gradients: both paths give them (the fused kernels return each
layer's spike total and take its gradient back into every spike's dL/ds). Each update logs
train/energy_nj (the mean cost of the minibatch inferences) beside SB3's figures, so
progress.csv has it per rollout.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3 import PPO
from torch.nn import functional as F

from snncompile.training.energy_cost import SpikeCost


class EnergyAwarePPO(PPO):
    """PPO whose update adds energy_weight x the actor's cost per inference (nJ)."""

    energy_weight: float = 0.0
    spike_cost: SpikeCost | None = None

    def configure_energy(self, weight: float, cost: SpikeCost) -> None:
        """Set W and the target's per-spike costs (on the policy's own implementation)."""
        self.energy_weight, self.spike_cost = float(weight), cost
        self.policy.mlp_extractor.track_actor_spikes = True

    def _minibatch_loss(self, batch, clip_range: float) -> tuple[torch.Tensor, dict]:
        values, log_prob, entropy = self.policy.evaluate_actions(batch.observations,
                                                                 batch.actions)
        advantages = batch.advantages
        if self.normalize_advantage and len(advantages) > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        ratio = torch.exp(log_prob - batch.old_log_prob)
        clipped = torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
        policy_loss = -torch.min(advantages * ratio, advantages * clipped).mean()
        value_loss = F.mse_loss(batch.returns, values.flatten())
        entropy_loss = -torch.mean(entropy)
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        cost = torch.zeros(())
        if self.spike_cost is not None:  # not configured: plain PPO (W = 0)
            cost = self.spike_cost.of(self.policy.mlp_extractor.actor_spike_counts).mean()
            loss = loss + self.energy_weight * cost
        figures = {"policy_loss": policy_loss.item(), "value_loss": value_loss.item(),
                   "energy_nj": cost.item(),
                   "clip_fraction": torch.mean((torch.abs(ratio - 1) > clip_range).float())
                   .item()}
        return loss, figures

    def train(self) -> None:
        """n_epochs passes of minibatch updates over the last rollout."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        logged: dict[str, list] = {}
        for _ in range(self.n_epochs):
            for batch in self.rollout_buffer.get(self.batch_size):
                loss, figures = self._minibatch_loss(batch, clip_range)
                self.policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
                for key, value in figures.items():
                    logged.setdefault(key, []).append(value)
        self._n_updates += self.n_epochs
        for key, values in logged.items():
            self.logger.record(f"train/{key}", float(np.mean(values)))
        self.logger.record("train/energy_weight", self.energy_weight)
        self.logger.record("train/n_updates", self._n_updates)
