"""The paper's fully spiking actor-critic for stable-baselines3, in two implementations.

Actor and critic are separate networks of three Linear -> Leaky layers (64 each, beta 0.999,
threshold 1, subtract reset with snnTorch's one-step delay); the observation is held for C cycles,
membranes start at zero for every control step, and the last layer's spike rate feeds SB3's linear
action and value heads.

Both implementations read the same parameters (one nn.Linear per layer), so a policy trained with
one runs with the other:
- "snntorch": built from snntorch.Leaky, the reference;
- "fused": fused_lif.FusedSpikingStack, actor and critic stacked in one compiled kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import snntorch
import torch
import torch.nn.functional as F
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from snncompile.training.policies.fused_lif import (
    LAYERS,
    WIDTH,
    FusedSpikingStack,
    StackSemantics,
    fused_trace,
)

IMPLEMENTATIONS = ("snntorch", "fused")


@dataclass(frozen=True)
class SpikingConfig:
    """Architecture of one spiking network; saved as plain JSON values in policy_kwargs."""

    cycles: int = 10
    beta: float = 0.999
    threshold: float = 1.0
    hidden: tuple = (64, 64, 64)
    reset: str = "subtract"  # snnTorch Leaky's reset_mechanism: "subtract" or "zero"
    target: str | None = None  # trained for this target: the actor's layers 2, 3 on its grid
    timing: str = "aligned"  # or "hardware": a spike reaches the next layer a timestep later
    window: str = "extend"  # hardware timing: C + depth - 1 timesteps, or C ("truncate")

    @property
    def zero_reset(self) -> int:
        return int(self.reset == "zero")

    @property
    def delay(self) -> int:
        return int(self.timing == "hardware")

    @property
    def timesteps(self) -> int:
        """Timesteps per control step: C, or in hardware timing with the window "extend" C +
        the layers - 1 (the chip model's, backends/loihi/sim.py), so the last layer sees C."""
        extend = self.timing == "hardware" and self.window == "extend"
        return self.cycles + (len(self.hidden) - 1 if extend else 0)

    def stack(self) -> StackSemantics:
        return StackSemantics(self.cycles, self.beta, self.threshold, self.zero_reset,
                              self.delay, self.timesteps)


def _linears(n_in: int, hidden: tuple) -> nn.ModuleList:
    sizes = (n_in, *hidden)
    return nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))


class SpikingActorCritic(nn.Module):
    """SB3 mlp_extractor: features -> (actor spike rates, critic spike rates)."""

    def __init__(self, feature_dim: int, config: SpikingConfig, implementation: str = "fused"):
        super().__init__()
        if implementation not in IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of {IMPLEMENTATIONS}, "
                             f"got {implementation!r}")
        self.config, self.implementation = config, implementation
        self.actor = _linears(feature_dim, config.hidden)
        self.critic = _linears(feature_dim, config.hidden)
        self.latent_dim_pi = self.latent_dim_vf = config.hidden[-1]
        # Leaky modules hold no parameters; kept out of the state dict so both twins load alike.
        self._leaky = [snntorch.Leaky(beta=config.beta, threshold=config.threshold,
                                      reset_mechanism=config.reset) for _ in config.hidden]
        # energy-aware training: the actor's spike counts per layer, (B, N) each, summed over
        # the cycles, kept (with their surrogate gradients) from the last snnTorch forward
        self.track_actor_spikes = False
        self.actor_spike_counts: list | None = None

    def forward(self, features: torch.Tensor):
        """(actor rates, critic rates), each (B, hidden[-1])."""
        if self.implementation == "fused":
            rates = self._fused(features, [self.actor, self.critic])
            return rates[0], rates[1]
        return self._snntorch(features, self.actor), self._snntorch(features, self.critic)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        """Actor spike rates only."""
        if self.implementation == "fused":
            return self._fused(features, [self.actor])[0]
        return self._snntorch(features, self.actor)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        """Critic spike rates only."""
        if self.implementation == "fused":
            return self._fused(features, [self.critic])[0]
        return self._snntorch(features, self.critic)

    def _fused_params(self, nets: list) -> list:
        if tuple(self.config.hidden) != (WIDTH,) * LAYERS:
            raise ValueError(f"the fused implementation is compiled for {LAYERS} layers of "
                             f"{WIDTH}, got {self.config.hidden}; use implementation='snntorch'")
        params = []
        for layer in range(len(self.config.hidden)):
            params.append(torch.stack([self._weight(net, layer) for net in nets]))
            params.append(torch.stack([net[layer].bias for net in nets]))
        return params

    def _weight(self, net: nn.ModuleList, layer: int) -> torch.Tensor:
        """A layer's weights as the forward uses them: trained for a target, the actor's
        on-chip synapses (layers 2, 3) on its grid (training/target.py, straight through)."""
        weight = net[layer].weight
        if self.config.target is None or layer == 0 or net is not self.actor:
            return weight
        from snncompile.training.target import fake_quantize

        return fake_quantize(weight, self.config.target)

    def _fused(self, x: torch.Tensor, nets: list) -> torch.Tensor:
        rates, totals = FusedSpikingStack.apply(x.contiguous(), self.config.stack(),
                                                *self._fused_params(nets))
        if self.track_actor_spikes and nets[0] is self.actor:  # (B, 1) per layer
            self.actor_spike_counts = [totals[0, :, layer:layer + 1] for layer in range(LAYERS)]
        return rates

    def fused_trace(self, x: torch.Tensor, network: str = "actor"):
        """(rates (B, N), membranes (3, C, B, N)) of one network from the fused kernels, as
        forward_actor / forward_critic would compute them with implementation='fused'."""
        net = self.actor if network == "actor" else self.critic
        rates, mems = fused_trace(x, self.config.stack(), *self._fused_params([net]))
        return rates[0], mems[0]

    def _snntorch(self, x: torch.Tensor, net: nn.ModuleList) -> torch.Tensor:
        """The paper's loop: for each cycle, each layer: Linear then Leaky; rate of the last.
        In hardware timing a layer reads the spikes the layer below sent a timestep before."""
        cfg = self.config
        mems = [lif.reset_mem() for lif in self._leaky]
        last, track = len(net) - 1, self.track_actor_spikes and net is self.actor
        counts = [0.0] * len(net)
        rate_sum = 0.0
        weights = [self._weight(net, layer) for layer in range(len(net))]  # once per forward
        sent = [x.new_zeros(x.shape[0], width) for width in cfg.hidden]
        for t in range(cfg.timesteps):
            now = []
            for layer, (linear, lif) in enumerate(zip(net, self._leaky)):
                source = x if layer == 0 else (sent if cfg.delay else now)[layer - 1]
                spikes, mems[layer] = lif(F.linear(source, weights[layer], linear.bias),
                                          mems[layer])
                now.append(spikes)
                if track:
                    counts[layer] = counts[layer] + spikes
            if t >= cfg.timesteps - cfg.cycles:
                rate_sum = rate_sum + now[last]
            sent = now
        if track:
            self.actor_spike_counts = counts
        return rate_sum / cfg.cycles


class SpikingActorCriticPolicy(ActorCriticPolicy):
    """ActorCriticPolicy whose actor and critic are the paper's spiking networks."""

    def __init__(self, *args, cycles: int = 10, beta: float = 0.999, threshold: float = 1.0,
                 hidden: tuple | list = (64, 64, 64), implementation: str = "fused",
                 reset: str = "subtract", target: str | None = None,
                 weight_grid: dict | None = None, timing: str = "aligned",
                 window: str = "extend", **kwargs):
        if reset not in ("subtract", "zero"):
            raise ValueError(f"reset must be 'subtract' or 'zero', got {reset!r}")
        if timing not in ("aligned", "hardware") or window not in ("extend", "truncate"):
            raise ValueError(f"timing must be aligned or hardware and window extend or "
                             f"truncate, got {timing!r}, {window!r}")
        # weight_grid: the target's, recorded for the lowering (target.weight_grid derives it)
        self.spiking_config = SpikingConfig(int(cycles), float(beta), float(threshold),
                                            tuple(int(h) for h in hidden), reset, target,
                                            timing, window)
        self.spiking_implementation = implementation
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = SpikingActorCritic(self.features_dim, self.spiking_config,
                                                self.spiking_implementation)

    def set_implementation(self, implementation: str) -> None:
        """Switch between the snnTorch reference and the fused twin (same parameters)."""
        if implementation not in IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of {IMPLEMENTATIONS}")
        self.spiking_implementation = self.mlp_extractor.implementation = implementation
