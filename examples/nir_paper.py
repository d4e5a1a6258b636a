"""The NIR paper's networks (tests/nir_paper, from github neuromorphs/NIR paper/) on every
snncompile backend, side by side with the platforms' published results, as JSON.

    python examples/nir_paper.py [--streams 20] [--out FILE.json]

- lif: lif_norse.nir on its input spike train (1000 steps of dt = 1e-4): the spike steps of
  the exact solution and of each platform's csv, against snncompile's float reference (forward
  Euler and exact discretization), numpy-int on each integer target, and the chip model in
  hardware timing.
- braille: both Braille graphs read as Norse reads them (--convention norse --dt 1e-4: its
  from_nir defaults, reset to v_reset = 0; the "subtract" file was trained with subtraction,
  which NIR 1.0 has no field for) on seeded 256-step spike streams of 12 taxels (the paper's
  test set is not in the repository):
  the agreement of lif1's and the output's spikes with Norse's own run when Norse is installed,
  and per integer target the agreement of its outputs with the float graph's and whether
  numpy-int, the chip model and the C agree bit for bit.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

from snncompile import api, backends
from snncompile.backends.loihi.sim import Simulator
from snncompile.errors import SnnCompileError
from snncompile.ir.nir_io import NirAssumptionWarning, import_nir

PAPER = Path(__file__).resolve().parent.parent / "tests" / "nir_paper"
PLATFORMS = ("exact", "norse", "snntorch", "spinnaker2", "lava_loihi_fixed")
INTEGER_TARGETS = ("loihi1", "loihi2", "cortex-m7", "spinnaker2")
CHIPS = ("loihi1", "loihi2", "spinnaker2")


def _import(name: str, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NirAssumptionWarning)
        return import_nir(PAPER / f"{name}.nir", **options)


def _steps(outputs: np.ndarray) -> list[int]:
    return np.nonzero(outputs[0, :, 0])[0].tolist()


def lif_table() -> dict:
    traces = {p: np.loadtxt(PAPER / f"lif_{p}.csv", delimiter=",") for p in PLATFORMS}
    stream = traces["exact"][None, :, :1]
    graph = _import("lif_norse")
    ours = {"numpy (euler)": _steps(backends.run("numpy", graph, stream).outputs),
            "numpy (exact)": _steps(backends.run(
                "numpy", _import("lif_norse", discretization="exact"), stream).outputs)}
    for target in INTEGER_TARGETS:
        int_graph, _ = api.compile_graph(graph, target, stream)
        ours[f"numpy-int {target}"] = _steps(backends.run("numpy-int", int_graph, stream).outputs)
        if target in CHIPS:
            sim = Simulator(int_graph, target, timing="hardware")
            ours[f"loihi {target} hardware timing"] = _steps(sim.run(stream, ()).outputs)
    return {"platforms": {p: np.nonzero(t[:, 2])[0].tolist() for p, t in traces.items()},
            "snncompile": ours}


def _norse_agreement(name: str, streams: np.ndarray, ours) -> dict | None:
    try:
        import nir
        import norse.torch
        import torch
    except ImportError:
        return None
    module = norse.torch.from_nir(nir.read(PAPER / f"{name}.nir"), dt=1e-4)  # reset_value
    state, outputs, spikes = None, [], []
    with torch.no_grad():
        for t in range(streams.shape[1]):
            out, state = module(torch.as_tensor(streams[:, t], dtype=torch.float32), state)
            outputs.append(out.numpy().copy())
            spikes.append(state.cache["lif1_lif"].numpy().copy())
    return {"lif1_spikes_equal": float(np.mean(np.stack(spikes) == ours.spikes["lif1.lif"])),
            "output_spikes_equal": float(np.mean(np.stack(outputs, 1) == ours.outputs))}


def braille_table(count: int) -> dict:
    streams = (np.random.default_rng(0).uniform(0, 1, (count, 256, 12)) < 0.1).astype(float)
    found = {}
    for name in ("braille_noDelay_bias_zero", "braille_noDelay_noBias_subtract"):
        try:
            graph = _import(name, convention="norse", dt=1e-4)
        except SnnCompileError as err:
            found[name] = {"refused": str(err)}
            continue
        ours = backends.run("numpy", graph, streams, record=("spikes",))
        row = {"norse": _norse_agreement(name, streams, ours), "targets": {}}
        for target in INTEGER_TARGETS:
            row["targets"][target] = _integer_row(graph, target, streams, ours.outputs)
        found[name] = row
    return found


def _integer_row(graph, target: str, streams: np.ndarray, float_outputs) -> dict:
    try:
        int_graph, _ = api.compile_graph(graph, target, streams)
    except SnnCompileError as err:
        return {"refused": str(err)}
    reference = backends.run("numpy-int", int_graph, streams).outputs
    names = ["c"] + (["loihi"] if target in CHIPS else [])
    return {"outputs_equal_float": float(np.mean(reference == float_outputs)),
            "bit_exact": {b: bool(np.array_equal(backends.run(b, int_graph, streams).outputs,
                                                 reference)) for b in names}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", type=int, default=20, help="seeded Braille streams")
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    args = parser.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # calibration notes: the table says it
        table = {"lif": lif_table(), "braille": braille_table(args.streams)}
    text = json.dumps(table, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
