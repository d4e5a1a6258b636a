"""Per-layer spikes and membranes of a trained spiking policy, from the snnTorch reference path.

Used to check other backends neuron by neuron (the fused twin returns only rates)."""

from __future__ import annotations

import numpy as np
import torch

from snncompile.training.policies.spiking import SpikingActorCritic


@torch.no_grad()
def record_layers(net: SpikingActorCritic, obs: np.ndarray, network: str = "actor"):
    """(spikes, membranes): lists over layers of (C, B, N) arrays, float32 like the policy."""
    layers = net.actor if network == "actor" else net.critic
    x = torch.as_tensor(obs, dtype=torch.float32)
    mems = [lif.reset_mem() for lif in net._leaky]
    spikes = [[] for _ in layers]
    membranes = [[] for _ in layers]
    for _ in range(net.config.cycles):
        s = x
        for i, (linear, lif) in enumerate(zip(layers, net._leaky)):
            s, mems[i] = lif(linear(s), mems[i])
            spikes[i].append(s.numpy().copy())
            membranes[i].append(mems[i].numpy().copy())
    return [np.stack(s) for s in spikes], [np.stack(m) for m in membranes]
