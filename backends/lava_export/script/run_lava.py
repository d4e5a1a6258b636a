"""Run an snncompile Lava export in Lava (lava-nc 0.10) and save what every neuron did.

    python run_lava.py [FOLDER] [--inputs INPUTS.npz] [--out TRACE.npz]

FOLDER (default: this script's folder) holds network.json and arrays/ written by
`snncompile lava`; INPUTS (default FOLDER/inputs.npz) the host's biases of the first layer,
one row per observation. Each observation is one control step: the network runs once per
observation, as side-by-side copies of every layer (block-diagonal Dense weights) in one run
of network.json's `timesteps`, every state starting at 0. A stream network (network.json
"stream") runs each of its streams once, `timesteps` per step, the state carried; a RingBuffer
(lava.proc.io.source) sends each a_in-fed layer the a_in of every timestep (inputs.npz).
Lava's standard processes only: LIF (lava.proc.lif), Dense and DelayDense (lava.proc.dense),
RingBuffer (lava.proc.io.source), with the fixed-point models
(Loihi2SimCfg(select_tag="fixed_pt")); Monitors record, per layer and timestep, the spikes,
the current u and the voltage v (after Lava's reset: 0 where the neuron spiked).

TRACE (default FOLDER/lava_trace.npz) holds "<layer>.spikes", "<layer>.u", "<layer>.v", each
(timesteps, observations, neurons) int64, and "timesteps".
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from lava.magma.core.run_conditions import RunSteps
from lava.magma.core.run_configs import Loihi2SimCfg
from lava.proc.dense.process import DelayDense, Dense
from lava.proc.io.source import RingBuffer
from lava.proc.lif.process import LIF
from lava.proc.monitor.process import Monitor
from lava.utils.weightutils import SignMode

RUN_CONFIG = Loihi2SimCfg(select_tag="fixed_pt")  # on a board: Loihi2HwCfg() (docs/lava.md)
RECORDED = ("spikes", "u", "v")


def load_network(folder: Path) -> dict:
    network = json.loads((folder / "network.json").read_text())
    if network.get("format") != "snncompile-lava" or network.get("version") != 1:
        raise SystemExit(f"{folder}: not an snncompile Lava export (version 1)")
    for item in network["layers"] + network["connections"]:
        for key in ("bias_mant", "bias_exp", "weights"):
            if key in item:
                item[key] = np.load(folder / item[key], allow_pickle=False)
    return network


def layer_biases(layer: dict, inputs, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """The bias of every copy: the host's per observation, or the layer's constant one."""
    if layer["host_input"] and layer.get("host_mode", "bias") == "bias":
        return (inputs[f"{layer['name']}.bias_mant"].reshape(-1),
                inputs[f"{layer['name']}.bias_exp"].reshape(-1))
    return np.tile(layer["bias_mant"], batch), np.tile(layer["bias_exp"], batch)


def build(network: dict, inputs, batch: int) -> dict:
    """{layer name: LIF process} with their Dense processes connected."""
    layers = {}
    for layer in network["layers"]:
        mant, exp = layer_biases(layer, inputs, batch)
        layers[layer["name"]] = LIF(shape=(batch * layer["size"],), du=layer["du"],
                                    dv=layer["dv"], vth=layer["vth"], bias_mant=mant,
                                    bias_exp=exp, name=layer["name"])
    for c in network["connections"]:
        dense = synapses(c, batch)
        layers[c["source"]].s_out.connect(dense.s_in)
        dense.a_out.connect(layers[c["target"]].a_in)
    for layer in network["layers"]:
        if layer.get("a_in"):  # (B, timesteps, N) -> copy b's neurons first, time last
            a_in = inputs[f"{layer['name']}.a_in"]
            data = a_in.transpose(0, 2, 1).reshape(-1, a_in.shape[1]).astype(np.int32)
            RingBuffer(data=data).s_out.connect(layers[layer["name"]].a_in)
    return layers


def synapses(c: dict, batch: int):
    """A Dense (delivers in the next timestep) or a DelayDense (delay - 1 timesteps later)."""
    # copies side by side: copy b's neurons are b * size .. (b + 1) * size - 1
    weights = np.kron(np.eye(batch, dtype=np.int32), c["weights"].astype(np.int32))
    common = dict(weights=weights, weight_exp=c["weight_exp"], sign_mode=SignMode.MIXED,
                  num_weight_bits=c["num_weight_bits"], name=c["name"])
    if c["delay"] == 1:
        return Dense(**common)
    return DelayDense(delays=np.full(weights.shape, c["delay"] - 1), **common)


def probe(layers: dict, timesteps: int) -> dict:
    """One Monitor per recorded quantity: in lava-nc 0.10 a Monitor with a second probe fails
    to compile (its model has one RefPort and one InPort)."""
    monitors = {}
    for name, lif in layers.items():
        for what, target in zip(RECORDED, (lif.s_out, lif.u, lif.v)):
            monitor = Monitor()
            monitor.probe(target, timesteps)
            monitors[name, what] = (monitor, target)
    return monitors


def recorded(monitors: dict, batch: int) -> dict:
    trace = {}
    for (name, what), (monitor, target) in monitors.items():
        data = monitor.get_data()[target.process.name][target.name]  # (timesteps, batch * n)
        trace[f"{name}.{what}"] = np.rint(data).astype(np.int64).reshape(len(data), batch, -1)
    return trace


def run(folder: Path, inputs_path: Path) -> dict:
    for path, what in ((folder / "network.json", "an snncompile Lava export"),
                       (inputs_path, "the inputs (inputs.npz)")):
        if not path.is_file():
            raise SystemExit(f"{path}: no such file: give {what}")
    with np.load(inputs_path, allow_pickle=False) as inputs:
        return run_inputs(folder, dict(inputs))


def run_inputs(folder: Path, inputs: dict) -> dict:
    """The trace of one run of the export in `folder` on `inputs` (as inputs.npz holds them:
    "observations" and each host-fed layer's biases, or a stream's a_in and "steps")."""
    network = load_network(folder)
    batch = int(inputs["observations"].shape[0])
    layers = build(network, inputs, batch)
    timesteps = network["timesteps"] * int(inputs["steps"]) if network.get("stream") \
        else network["timesteps"]
    monitors = probe(layers, timesteps)
    first = next(iter(layers.values()))
    first.run(condition=RunSteps(num_steps=timesteps), run_cfg=RUN_CONFIG)
    try:
        trace = recorded(monitors, batch)
    finally:
        first.stop()
    trace["timesteps"] = np.int64(timesteps)
    return trace


def main(argv=None) -> None:
    here = Path(__file__).resolve().parent
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", type=Path, default=here)
    parser.add_argument("--inputs", type=Path, default=None, help="default FOLDER/inputs.npz")
    parser.add_argument("--out", type=Path, default=None, help="default FOLDER/lava_trace.npz")
    args = parser.parse_args(argv)
    trace = run(args.folder, args.inputs or args.folder / "inputs.npz")
    out = args.out or args.folder / "lava_trace.npz"
    np.savez(out, **trace)
    print(f"wrote {out}: {len(trace) // len(RECORDED)} layers, {int(trace['timesteps'])} "
          f"timesteps")


if __name__ == "__main__":
    main()
