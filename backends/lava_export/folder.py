"""The export folder: network.json (structure and scalars), arrays/*.npy (weights, constant
biases), inputs.npz (the host's biases per observation) and run_lava.py (builds the processes
in Lava and runs them); for a policy (a held graph) also its host part, host.json and
host_ops.py (host_part.py), and policy.py, which turns observations into actions from the
folder alone. Written into a temporary folder beside the target and renamed into
place, so an error or a kill leaves the old folder or the new one, never a half-written one."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from snncompile.backends.lava_export.network import LavaNetwork
from snncompile.errors import SnnCompileError

FORMAT = "snncompile-lava"
VERSION = 1
SCRIPTS = Path(__file__).with_name("script")
RUN_CONFIG = "Loihi2SimCfg(select_tag='fixed_pt')"
TIMING = ("Lava timestep k + 1 is timestep k of snncompile's chip backend in hardware timing "
          "(every spike edge one timestep late, as Lava's Dense); states start at 0 in every "
          "control step (a stream: once, then carried over its steps); v is recorded after "
          "Lava's reset (0 where a neuron spiked)")


def check_destination(folder: Path) -> None:
    """-o must be a new folder, an empty one or an earlier export (which is replaced)."""
    if not folder.parent.is_dir():
        raise SnnCompileError(f"-o {folder}: folder {folder.parent} does not exist")
    if folder.exists() and not folder.is_dir():
        raise SnnCompileError(f"-o {folder}: is a file; give a folder")
    if folder.is_dir() and any(folder.iterdir()) and not _is_export(folder):
        raise SnnCompileError(f"-o {folder}: a folder that is not a Lava export; give a new "
                              "or an empty one")


def _is_export(folder: Path) -> bool:
    try:
        return json.loads((folder / "network.json").read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def network_json(graph, network: LavaNetwork, batch: int) -> dict:
    layers = [{"name": x.name, "op": x.op_type, "size": x.size, "du": x.du, "dv": x.dv,
               "vth": x.vth, "host_input": x.host_input, "host_mode": x.host_mode,
               "a_in": x.host_mode == "a_in" or bool(x.a_in_terms),
               "bias_mant": f"arrays/{x.name}.bias_mant.npy",
               "bias_exp": f"arrays/{x.name}.bias_exp.npy"} for x in network.layers]
    connections = [{"name": c.name, "source": c.source, "target": c.target,
                    "weights": f"arrays/{c.name}.weights.npy", "weight_exp": c.weight_exp,
                    "delay": c.delay, "sign_mode": "MIXED", "num_weight_bits": 8}
                   for c in network.connections]
    return {"format": FORMAT, "version": VERSION, "source": graph.attrs.get("source"),
            "target": graph.attrs.get("target"), "run_config": RUN_CONFIG, "timing": TIMING,
            "cycles": network.cycles, "timesteps": network.timesteps,
            "readouts": network.readouts, "readout_from": network.readout_from,
            "stream": network.stream,
            "neurons": network.neurons, "batch": batch, "inputs": "inputs.npz",
            "layers": layers, "connections": connections}


def write_export(graph, network: LavaNetwork, inputs: dict, folder: str | Path,
                 host: tuple | None = None) -> Path:
    """Write the export into `folder` atomically (check_destination first); returns it.
    `host`: (host.json's content, its arrays) of a policy's host part (host_part.py)."""
    folder = Path(folder)
    check_destination(folder)
    staging = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        _fill(staging, graph, network, inputs)
        if host is not None:
            _fill_host(staging, *host)
        _replace(staging, folder)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return folder


def _fill(staging: Path, graph, network: LavaNetwork, inputs: dict) -> None:
    arrays = staging / "arrays"
    arrays.mkdir()
    for layer in network.layers:
        np.save(arrays / f"{layer.name}.bias_mant.npy", layer.bias_mant, allow_pickle=False)
        np.save(arrays / f"{layer.name}.bias_exp.npy", layer.bias_exp, allow_pickle=False)
    for c in network.connections:
        np.save(arrays / f"{c.name}.weights.npy", c.weights, allow_pickle=False)
    np.savez(staging / "inputs.npz", **inputs)
    batch = int(inputs["observations"].shape[0])
    text = json.dumps(network_json(graph, network, batch), indent=1, sort_keys=True)
    (staging / "network.json").write_text(text + "\n")
    shutil.copyfile(SCRIPTS / "run_lava.py", staging / "run_lava.py")
    mask = os.umask(0)  # mkdtemp makes 0700 folders; give the usual 0777 & ~umask
    os.umask(mask)
    staging.chmod(0o777 & ~mask)


def _fill_host(staging: Path, program: dict, arrays: dict) -> None:
    from snncompile.backends.lava_export.host_part import host_ops_source

    for name, array in arrays.items():
        np.save(staging / name, array, allow_pickle=False)
    (staging / "host.json").write_text(json.dumps(program, indent=1) + "\n")
    (staging / "host_ops.py").write_text(host_ops_source())
    shutil.copyfile(SCRIPTS / "policy.py", staging / "policy.py")


def _replace(staging: Path, folder: Path) -> None:
    """Rename the finished export into place; an earlier one is moved aside, then removed."""
    old = None
    if folder.exists():
        old = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.old."))
        folder.rename(old / "export")
    staging.rename(folder)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
