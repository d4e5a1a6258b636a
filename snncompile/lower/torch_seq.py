"""Lower a plain torch / snnTorch nn.Sequential of Linear, Leaky and ReLU to the graph IR.

Execution assumed (the paper's): the observation is held for `cycles` cycles, the layers up to
the last Leaky run every cycle, the last Leaky's spikes are rate-decoded (a RateReadout is
inserted after it), and the remaining layers run once per control step.
"""

from __future__ import annotations

import numpy as np
import snntorch
import torch
from torch import nn

from snncompile.ir import ops
from snncompile.errors import SnnCompileError
from snncompile.ir.graph import Graph
from snncompile.lower.builders import policy_attrs
from snncompile.ir.lint import verify

RESET_NAMES = {"subtract": "subtract", "zero": "zero", "none": "none"}


def _linear(path: str, module: nn.Linear, in_size: int):
    weight = module.weight.detach().cpu().numpy().astype("float32", copy=True)
    bias = (module.bias.detach().cpu().numpy().astype("float32", copy=True)
            if module.bias is not None else np.zeros(module.out_features, dtype=np.float32))
    return ops.Dense(weight, bias)


def _scalar(path: str, module, name: str) -> float:
    value = getattr(module, name)
    value = value.detach() if isinstance(value, torch.Tensor) else torch.tensor(value)
    if value.numel() != 1:
        raise SnnCompileError(f"module {path} (Leaky): per-neuron {name} is not supported")
    return float(value.clamp(0, 1)) if name == "beta" else float(value)


def _leaky(path: str, module: snntorch.Leaky, in_size: int):
    for flag in ("inhibition", "state_quant"):
        if getattr(module, flag, False):
            raise SnnCompileError(f"module {path} (Leaky): {flag} is not supported")
    if float(getattr(module, "graded_spikes_factor", 1.0)) != 1.0:
        raise SnnCompileError(f"module {path} (Leaky): graded_spikes_factor must be 1")
    if not module.reset_delay:
        # snnTorch's reset_delay=False also keeps the delayed reset and compensates for it,
        # which differs from a plain immediate reset when v stays above threshold after a spike.
        raise SnnCompileError(f"module {path} (Leaky): reset_delay=False is not supported; "
                              "use the default reset_delay=True")
    return ops.LIF(in_size, _scalar(path, module, "beta"), _scalar(path, module, "threshold"),
                   RESET_NAMES[module.reset_mechanism], "delayed")


def _relu(path: str, module: nn.ReLU, in_size: int):
    return ops.ReLU(in_size)


LOWERINGS = {nn.Linear: ("fc", _linear), snntorch.Leaky: ("lif", _leaky), nn.ReLU: ("relu", _relu)}


def _lower_module(path: str, module, in_size: int):
    entry = LOWERINGS.get(type(module))
    if entry is None:
        supported = ", ".join(cls.__name__ for cls in LOWERINGS)
        raise SnnCompileError(f"module {path} ({type(module).__name__}) is not supported; "
                              f"supported modules: {supported}")
    prefix, fn = entry
    return prefix, fn(path, module, in_size)


def lower_sequential(model: nn.Sequential, obs_size: int, cycles: int = 1,
                     output: str = "action", name: str = "model") -> Graph:
    """Graph of `model` run with the observation held for `cycles` cycles (see module doc)."""
    if not isinstance(model, nn.Sequential):
        raise SnnCompileError(f"{name} ({type(model).__name__}) must be an nn.Sequential")
    lowered, size = [], obs_size
    for index, module in enumerate(model):
        prefix, op = _lower_module(f"{name}.{index}", module, size)
        lowered.append((f"{prefix}{index}", op))
        size = ops.op_size(op)
    last_lif = max((i for i, (_, op) in enumerate(lowered) if isinstance(op, ops.LIF)), default=-1)
    if last_lif >= 0:
        lowered.insert(last_lif + 1, ("rate", ops.RateReadout(ops.op_size(lowered[last_lif][1]))))
    source = {"kind": "snn" if last_lif >= 0 else "ann", "network": output, "file": name}
    graph = Graph(policy_attrs(cycles if last_lif >= 0 else 1, obs_size, size, source))
    prev = graph.add("obs", ops.Input(obs_size))
    for node_name, op in lowered:
        prev = graph.add(node_name, op, prev)
    graph.add(output, ops.Output(size), prev)
    return verify(graph)
