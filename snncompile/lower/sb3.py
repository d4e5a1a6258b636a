"""Lower an SB3 PPO zip made by `snncompile train` without executing anything from the file.

SB3's own PPO.load unpickles code stored in the zip. Here the architecture comes only from plain
JSON values (policy_kwargs and the spaces' shapes in the zip's `data` entry; ":serialized:"
entries are ignored) and the weights from policy.pth read with torch.load(weights_only=True).
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np
import torch

from snncompile.errors import SnnCompileError
from snncompile.ir import fixedpoint as fx
from snncompile.lower.builders import policy_attrs, relu_mlp, spiking_mlp

NETWORKS = {"actor": ("actor", "policy_net", "action_net", "action"),
            "critic": ("critic", "value_net", "value_net", "value")}


def read_task_record(path: Path) -> dict | None:
    """The task record `snncompile train` writes into its zips (snncompile/task.py: env id,
    kwargs, sizes, bounds, control period, layout), plain JSON; None in zips from before."""
    from snncompile.task import ZIP_ENTRY

    try:
        with zipfile.ZipFile(path) as zf:
            if ZIP_ENTRY not in zf.namelist():
                return None
            record = json.loads(zf.read(ZIP_ENTRY))
    except (zipfile.BadZipFile, OSError, ValueError) as err:
        raise SnnCompileError(f"{path}: unreadable task record ({err})") from None
    if not isinstance(record, dict) or not isinstance(record.get("env"), str):
        raise SnnCompileError(f"{path}: task record {ZIP_ENTRY} lacks an 'env'")
    return record


def read_sb3_zip(path: Path) -> tuple[dict, dict]:
    """(data JSON, state dict of numpy arrays) from the zip; one-line errors naming the file."""
    if not path.is_file():
        raise SnnCompileError(f"{path}: no such policy file")
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
            raw = zf.read("policy.pth")
        state = torch.load(io.BytesIO(raw), weights_only=True, map_location="cpu")
    except zipfile.BadZipFile:
        raise SnnCompileError(f"{path}: not a stable-baselines3 zip (corrupt or wrong file)") \
            from None
    except KeyError as err:
        raise SnnCompileError(f"{path}: missing zip entry {err}") from None
    except Exception as err:  # json / torch unpickler errors come in many types
        raise SnnCompileError(f"{path}: unreadable policy ({type(err).__name__}: {err})") from None
    arrays = {k: v.detach().numpy().copy() for k, v in state.items()}
    for key, array in arrays.items():
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            raise SnnCompileError(f"{path}: tensor {key} holds NaN or infinite values")
    return data, arrays


def space_sizes(path: Path) -> tuple[int, int]:
    """(observation size, action size) of a policy zip, read from its plain JSON."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError):
        raise SnnCompileError(f"{path}: not a stable-baselines3 zip with its 'data'") from None
    return _space_sizes(path, data)


def _space_sizes(path: Path, data: dict) -> tuple[int, int]:
    """(observation size, action size) from the zip's plain JSON space shapes (flat spaces)."""
    sizes = []
    for key in ("observation_space", "action_space"):
        shape = data.get(key, {}).get("_shape")
        if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int)
                and shape[0] > 0):
            raise SnnCompileError(f"{path}: {key} has shape {shape}; policies take flat "
                                  "observation and action vectors")
        sizes.append(shape[0])
    return sizes[0], sizes[1]


def _weights(path: Path, state: dict, key: str):
    try:
        return state[f"{key}.weight"], state[f"{key}.bias"]
    except KeyError:
        raise SnnCompileError(f"{path}: policy weights lack {key}.weight/bias") from None


def _check_inputs(path: Path, layers: list, obs_size: int) -> None:
    if layers[0][0].shape[1] != obs_size:
        raise SnnCompileError(f"{path}: observation_space has shape [{obs_size}] but the first "
                              f"layer takes {layers[0][0].shape[1]} inputs")


def policy_kind(path: Path, data: dict) -> str:
    """'snn' or 'ann' from the plain policy_kwargs written by snncompile's policy classes."""
    kwargs = data.get("policy_kwargs", {})
    if "cycles" in kwargs:
        return "snn"
    if "activation" in kwargs:
        return "ann"
    module = data.get("policy_class", {}).get("__module__", "?")
    raise SnnCompileError(f"{path}: not an snncompile policy (policy class from {module!r}); "
                          "train with `snncompile train` or lower an nn.Sequential")


def lower_sb3_zip(path: str | Path, network: str = "actor"):
    """Graph of the actor (action means) or the critic (value) of a policy zip."""
    path = Path(path)
    data, state = read_sb3_zip(path)
    obs_size, act_size = _space_sizes(path, data)
    kind, kwargs = policy_kind(path, data), data["policy_kwargs"]
    snn_key, ann_key, head_key, output = NETWORKS[network]
    n_layers = len(kwargs["hidden"])
    source = {"kind": kind, "network": network, "file": path.name,
              "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    head = _weights(path, state, head_key)
    if network == "actor" and head[0].shape[0] != act_size:
        raise SnnCompileError(f"{path}: action_space has shape [{act_size}] but the action head "
                              f"has {head[0].shape[0]} outputs")
    record = read_task_record(path)
    if kwargs.get("stateful"):
        return _stateful_actor(path, state, kwargs, network, head, dict(source, obs=obs_size),
                               record)
    if kind == "snn":
        layers = [_weights(path, state, f"mlp_extractor.{snn_key}.{i}") for i in range(n_layers)]
        _check_inputs(path, layers, obs_size)
        if kwargs.get("target") and network == "actor":  # trained under a target's semantics
            source["trained_for"] = str(kwargs["target"])
            if kwargs.get("timing", "aligned") != "aligned":  # the graph itself is aligned
                source["trained_timing"] = {"timing": str(kwargs["timing"]),
                                            "window": str(kwargs.get("window", "extend"))}
            layers = _snapped(path, layers, kwargs)
        reset = kwargs.get("reset", "subtract")  # a target-trained policy may reset to zero
        if reset not in ("subtract", "zero"):
            raise SnnCompileError(f"{path}: policy_kwargs reset {reset!r} is not snnTorch "
                                  "Leaky's subtract or zero")
        lif = {"beta": float(kwargs["beta"]), "threshold": float(kwargs["threshold"]),
               "reset": reset, "reset_timing": "delayed"}
        attrs = _task_layout(policy_attrs(kwargs["cycles"], obs_size, head[0].shape[0], source),
                             record)
        return spiking_mlp(layers, head, lif, attrs, output)
    layers = [_weights(path, state, f"mlp_extractor.{ann_key}.{2 * i}") for i in range(n_layers)]
    _check_inputs(path, layers, obs_size)
    attrs = _task_layout(policy_attrs(1, obs_size, head[0].shape[0], source), record)
    return relu_mlp(layers, head, attrs, output)


def _snapped(path: Path, layers: list, kwargs: dict) -> list:
    """A target-trained actor's layers 2.. on the weight grid it trained on (train --target:
    fixedpoint.snap_weights with the grid its policy_kwargs record), as float32 like the
    forward that trained them: the float graph is the trained network."""
    grid = kwargs.get("weight_grid")
    if not isinstance(grid, dict) or not {"bits", "per_channel"} <= set(grid):
        raise SnnCompileError(f"{path}: trained for {kwargs['target']} but its policy_kwargs "
                              "hold no weight_grid (bits, per_channel) to snap its synapses to")
    snapped = [layers[0]]
    for weight, bias in layers[1:]:
        grid_w = fx.snap_weights(weight, int(grid["bits"]), bool(grid["per_channel"]))
        snapped.append((grid_w.astype(np.float32), bias))
    return snapped


def _stateful_actor(path: Path, state: dict, kwargs: dict, network: str, head, source: dict,
                    record: dict | None):
    """A stateful policy's actor (training/policies/stateful.py) as a stream graph: the same
    Dense -> LIF stack and its head (on the rate, or on the leaky integrator of readout "li"),
    run `cycles` per control step on the state the previous step left (attrs "stream"), zeroed
    when an episode starts."""
    if network != "actor":
        raise SnnCompileError(f"{path}: a stateful policy's critic is a tanh MLP used in training "
                              "only; lower its actor")
    missing = [k for k in ("hidden", "cycles", "beta", "threshold") if k not in kwargs]
    if missing:
        raise SnnCompileError(f"{path}: policy_kwargs lack {', '.join(missing)}")
    layers = [_weights(path, state, f"lstm_actor.layers.{i}") for i in range(len(kwargs["hidden"]))]
    _check_inputs(path, layers, source.pop("obs"))
    source["kind"] = "stateful-snn"
    lif = {"beta": float(kwargs["beta"]), "threshold": float(kwargs["threshold"]),
           "reset": "subtract", "reset_timing": "delayed"}
    attrs = policy_attrs(kwargs["cycles"], layers[0][0].shape[1], head[0].shape[0], source)
    attrs = dict(_task_layout(attrs, record), stream=True)
    readout = kwargs.get("readout", "rate")
    if readout not in ("rate", "li"):
        raise SnnCompileError(f"{path}: readout {readout!r} is not one a stateful actor has "
                              "(rate, li)")
    beta = float(kwargs.get("readout_beta", 0.8)) if readout == "li" else None
    return spiking_mlp(layers, head, lif, attrs, "action", integrator_beta=beta)


def _task_layout(attrs: dict, record: dict | None) -> dict:
    """The task's observation and (for actors) action layout, with units, go into the graph
    (the emitted C header documents them), with its control period; another task than the
    quadcopter is recorded as attrs["task"] (its env id and kwargs) for the flights."""
    from snncompile.quad import layout
    from snncompile.task import QUAD_ID

    if record is None or record["env"] == QUAD_ID:
        if attrs["obs_size"] != 20:
            return attrs
        attrs = dict(attrs, obs_layout=list(layout.OBSERVATION))
        return dict(attrs, action_layout=list(layout.ACTION)) if "action_map" in attrs \
            else attrs
    attrs = dict(attrs, task={"env": record["env"], "env_kwargs": record.get("env_kwargs", {})},
                 control_period_s=float(record.get("control_period_s", attrs["control_period_s"])),
                 obs_layout=list(record.get("obs_layout", [])))
    if "action_map" in attrs:
        attrs.update(action_map="the env applies low + (clip(a, -1, 1) + 1) (high - low) / 2",
                     action_layout=list(record.get("action_layout", [])))
    return attrs
