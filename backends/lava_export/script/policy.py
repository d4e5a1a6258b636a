"""The whole exported policy, observations -> actions, from this folder alone.

    python policy.py [FOLDER] --obs OBS.npy [--out ACTIONS.npy] [--trace TRACE.npz]

OBS (batch, inputs) float observations; ACTIONS (default FOLDER/actions.npy) the policy's
outputs (batch, outputs), before the environment's own clip. The host's part runs here in
numpy: host.json lists its ops in order, host_ops.py holds their arithmetic (snncompile's own
fixedpoint functions, copied into the export): before the timesteps the layer-1 current, written
into the first layer's bias; after them the spike counts of the rate's window (Lava timesteps
readout_from .. timesteps - 1) through the readout head. The chip's part runs in Lava
(run_lava.py). In a closed loop, call ExportedPolicy(folder)(observations) once per control
step: each call is one control step of every observation (a batch of drones).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import host_ops  # noqa: E402 (this folder's own module; run_lava, which needs lava, on a call)


def _loaded(folder: Path, entry: dict) -> dict:
    return {k: np.load(folder / v, allow_pickle=False) if isinstance(v, str) and
            v.startswith("arrays/") else v for k, v in entry.items()}


def _dense_float32(op, xs):
    return host_ops.dense_float32(xs[0], op["weight"], op["bias"])


def _quantize(op, xs):
    return host_ops.inject(xs[0], op["scale"], op["bits"], op["mant_bits"], op["exp_bits"],
                           op["step_bits"])[0]


def _int_dense(op, xs):
    return host_ops.int_dense(xs[0], op["weight"].T, op["bias"], op["shift"],
                              op["current_bits"])[0]


HOST = {"Input": lambda op, xs: xs[0], "HostDense": _dense_float32, "Quantize": _quantize,
        "IntDense": _int_dense, "Dequantize": lambda op, xs: host_ops.dequantize(xs[0],
                                                                                 op["scale"]),
        "Output": lambda op, xs: xs[0]}


class ExportedPolicy:
    """observations (B, inputs) -> actions (B, outputs), one control step per call."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.network = json.loads((self.folder / "network.json").read_text())
        program = json.loads((self.folder / "host.json").read_text())
        self.program = dict(program, before=[_loaded(self.folder, e) for e in program["before"]],
                            after=[_loaded(self.folder, e) for e in program["after"]])

    def inputs(self, obs: np.ndarray) -> dict:
        """What run_lava.py takes: the host-fed layers' biases for each observation."""
        values = {self.program["input"]: np.asarray(obs, dtype=np.float64)}
        for op in self.program["before"]:
            values[op["node"]] = HOST[op["op"]](op, [values[s] for s in op["inputs"]])
        inputs = {"observations": values[self.program["input"]]}
        for layer in self.network["layers"]:
            if layer["host_input"]:
                mant, exp = host_ops.encode_mant_exp(values[layer["host_input"]],
                                                     self.program["bias_mant_bits"],
                                                     self.program["bias_exp_bits"])
                inputs[f"{layer['name']}.bias_mant"] = mant.astype(np.int16)
                inputs[f"{layer['name']}.bias_exp"] = exp.astype(np.int16)
        return inputs

    def actions(self, trace: dict) -> np.ndarray:
        """The head's outputs from Lava's spikes (trace as run_lava.run returns it)."""
        values, first = {}, self.program["readout_from"]
        for op in self.program["after"]:
            if op["op"] == "IntRateReadout":
                values[op["node"]] = trace[f"{op['inputs'][0]}.spikes"][first:].sum(axis=0)
            else:
                values[op["node"]] = HOST[op["op"]](op, [values[s] for s in op["inputs"]])
        outputs = [values[name] for name in self.program["outputs"]]
        return outputs[0] if len(outputs) == 1 else np.concatenate(outputs, axis=1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.actions(self.trace(obs))

    def trace(self, obs: np.ndarray) -> dict:
        """Lava's run on these observations (run_lava.run_inputs: every layer's spikes, u, v)."""
        import run_lava

        return run_lava.run_inputs(self.folder, self.inputs(obs))


def main(argv=None) -> None:
    here = Path(__file__).resolve().parent
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", type=Path, default=here)
    parser.add_argument("--obs", type=Path, required=True, help="observations (batch, inputs)")
    parser.add_argument("--out", type=Path, default=None, help="default FOLDER/actions.npy")
    parser.add_argument("--trace", type=Path, default=None,
                        help="also save Lava's trace here (as run_lava.py --out)")
    args = parser.parse_args(argv)
    if not args.obs.is_file():
        raise SystemExit(f"--obs {args.obs}: no such file")
    policy = ExportedPolicy(args.folder)
    trace = policy.trace(np.load(args.obs, allow_pickle=False))
    actions = policy.actions(trace)
    out = args.out or args.folder / "actions.npy"
    np.save(out, actions)
    if args.trace is not None:
        np.savez(args.trace, **trace)
    print(f"wrote {out}: actions {actions.shape}")


if __name__ == "__main__":
    main()
