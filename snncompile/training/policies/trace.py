"""Per-layer spikes and membranes of a trained spiking policy, from either implementation.

Used to check other backends neuron by neuron against the snnTorch reference path, and the fused
twin (whose forward returns only rates) against that reference."""

from __future__ import annotations

import numpy as np
import torch

from snncompile.training.policies.spiking import SpikingActorCritic


@torch.no_grad()
def record_layers(net: SpikingActorCritic, obs: np.ndarray, network: str = "actor",
                  implementation: str = "snntorch"):
    """(spikes, membranes): lists over layers of (C, B, N) arrays, float32 like the policy, from
    the snnTorch reference path or (implementation='fused') the fused kernels' own records."""
    x = torch.as_tensor(obs, dtype=torch.float32)
    if implementation == "fused":
        _, mems = net.fused_trace(x, network)
        threshold = np.float32(net.config.threshold)
        return [(m - threshold > 0).astype(np.float32) for m in mems], list(mems)
    if implementation != "snntorch":
        raise ValueError(f"implementation must be 'snntorch' or 'fused', got {implementation!r}")
    layers = net.actor if network == "actor" else net.critic
    cfg = net.config
    mems = [lif.reset_mem() for lif in net._leaky]
    spikes = [[] for _ in layers]
    membranes = [[] for _ in layers]
    for _ in range(cfg.timesteps):  # as the forward: hardware timing reads last timestep's
        sent = [s[-1] if s else torch.zeros(x.shape[0], w) for s, w in zip(spikes, cfg.hidden)]
        for i, (linear, lif) in enumerate(zip(layers, net._leaky)):  # as the forward weighs
            source = x if i == 0 else torch.as_tensor(sent[i - 1] if cfg.delay
                                                      else spikes[i - 1][-1])
            s, mems[i] = lif(torch.nn.functional.linear(source, net._weight(layers, i),
                                                        linear.bias), mems[i])
            spikes[i].append(s.numpy().copy())
            membranes[i].append(mems[i].numpy().copy())
    return [np.stack(s) for s in spikes], [np.stack(m) for m in membranes]
