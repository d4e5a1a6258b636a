"""Training for the chip a policy will fly on (`train --target PROFILE`).

The spiking actor-critic then computes, in its forward pass, what the target's integer graph
will compute where the float policy and the target differ most:
- the reset: the target's own (loihi1 has only the reset to zero; the others keep snnTorch's
  subtract), so compiling needs no --allow-approx;
- the decay: beta as the target represents it, 1 - d / 4096 with d = round(4096 (1 - beta))
  (fixedpoint.decay_constant; for the paper's 0.999, d = 4: beta 0.9990234375);
- the synapses of layers 2 and 3 on the target's weight grid: fake-quantized, w_q =
  round(w s) / s with the scale s the compiler gives them (quantize._weight_scale: a power of
  two per layer on Loihi, per output channel on the MCU), and the gradient straight through
  (STE: d w_q / d w = 1).
Layer 1 stays float (the host or the MCU's FPU computes it) and so do the heads.
With `--timing hardware` (a mesh chip), also the chip's timing: a spike reaches the next layer
one timestep after it is sent, every layer runs C + 2 timesteps and the rate counts the last C
(window "extend"), or C timesteps in which the deeper layers see fewer cycles of input
("truncate"), as the chip model's hardware timing (backends/loihi/sim.py) runs them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from snncompile.errors import SnnCompileError
from snncompile.integer.targets import PROFILES, get_profile
from snncompile.ir import fixedpoint as fx

TIMINGS = ("aligned", "hardware")  # as the chip model's (backends/loihi/sim.py)
WINDOWS = ("extend", "truncate")


def trainable_targets() -> tuple:
    """The integer profiles whose spiking semantics training can take on."""
    return tuple(name for name, p in PROFILES.items() if p.integer)


@dataclass(frozen=True)
class TargetSemantics:
    """What training under a target changes (see the module docstring)."""

    name: str
    reset: str
    beta: float
    timing: str = "aligned"
    window: str = "extend"

    @staticmethod
    def of(name: str, beta: float, timing: str = "aligned",
           window: str = "extend") -> "TargetSemantics":
        if name not in trainable_targets():
            raise SnnCompileError(f"--target {name}: training takes a spiking integer target "
                                  f"({', '.join(trainable_targets())})")
        profile = get_profile(name)
        if timing not in TIMINGS or window not in WINDOWS:
            raise SnnCompileError(f"--timing must be one of {', '.join(TIMINGS)} and --window "
                                  f"one of {', '.join(WINDOWS)}; got {timing}, {window}")
        if timing == "hardware" and not profile.mesh:
            raise SnnCompileError(f"--timing hardware: {name} is not a mesh chip (its spikes "
                                  "take no timestep between layers); train it aligned")
        reset = "subtract" if "subtract" in profile.reset_modes else profile.reset_modes[0]
        return TargetSemantics(name, reset, fx.effective_beta(fx.decay_constant(beta)), timing,
                               window)


def weight_grid(target: str) -> dict:
    """The weight grid of a target's on-chip synapses, as policy_kwargs record it (so that the
    lowering snaps the trained weights as training did, without the target's profile)."""
    profile = get_profile(target)
    return {"bits": profile.weight_bits, "per_channel": profile.per_channel_weights}


def fake_quantize(weight: torch.Tensor, target: str) -> torch.Tensor:
    """The weights of one layer (N, N_in) on the target's grid, fixedpoint.snap_weights (the
    compiler's scale and clip), as float32; the gradient passes straight through."""
    grid = weight_grid(target)
    w = weight.detach().to(torch.float64).numpy()
    if not np.all(np.abs(w).max(axis=1 if grid["per_channel"] else None) > 0):
        raise SnnCompileError(f"training for {target}: a layer (or output channel) whose "
                              "weights are all zero has no scale on the target's grid")
    snapped = torch.from_numpy(fx.snap_weights(w, grid["bits"], grid["per_channel"])
                               .astype(np.float32))
    return weight + (snapped - weight).detach()
