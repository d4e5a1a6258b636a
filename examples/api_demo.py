"""The Python API under the CLI: lower a policy, run the reference backend, read the trace.

    python examples/api_demo.py [POLICY.zip] [--out DIR]

POLICY defaults to the shipped SNN C = 10. Writes DIR/POLICY.snn (the lowered graph, saved
and reloaded) and, for a spiking policy, DIR/spike_raster.png; DIR defaults to runs/api_demo
(ignored by git, so the example never overwrites a tracked file).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from snncompile.backends import numpy_ref
from snncompile.errors import SnnCompileError
from snncompile.flight.evaluate import fly_episodes
from snncompile.ir import serialize
from snncompile.lower import lower_sb3_zip

POLICIES = Path(__file__).parent / "policies"


def spike_raster(result: numpy_ref.Result, observation: int, path: Path) -> None:
    """One observation's spikes: neurons of every LIF layer against the C cycles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    layers = list(result.spikes)
    fig, axes = plt.subplots(1, len(layers), figsize=(3 * len(layers), 4), sharey=True)
    for ax, name in zip(np.atleast_1d(axes), layers):
        ax.imshow(result.spikes[name][:, observation, :].T, aspect="auto", cmap="Greys",
                  interpolation="nearest")
        ax.set(title=name, xlabel="cycle")
    np.atleast_1d(axes)[0].set_ylabel("neuron")
    fig.suptitle("spikes for one observation (black = spike)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(policy: Path, out: Path) -> None:
    """Lower, save, reload, run on in-flight observations, print per-layer activity."""
    graph = lower_sb3_zip(policy)  # reads the zip without unpickling anything
    print(graph.text())
    out.mkdir(parents=True, exist_ok=True)
    graph = serialize.load(serialize.save(graph, out / (policy.stem + ".snn")))
    interpreter = numpy_ref.Interpreter(graph)
    _, observations = fly_episodes(lambda o: interpreter.run(o).outputs, 20, record_obs=500)
    result = interpreter.run(observations)
    print(f"actions for {len(observations)} observations: shape {result.outputs.shape}")
    for name, act in result.activity.items():
        if act.spikes or act.synaptic_events or act.macs:
            per_obs = len(observations)
            print(f"  {name:>6}: {act.spikes / per_obs:8.1f} spikes, "
                  f"{act.synaptic_events / per_obs:8.1f} synaptic events, "
                  f"{act.macs / per_obs:8.1f} MACs per inference")
    print(f"wrote {out / (policy.stem + '.snn')}")
    if result.spikes:
        spike_raster(result, 0, out / "spike_raster.png")
        print(f"wrote {out / 'spike_raster.png'}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", nargs="?", type=Path, default=POLICIES / "snn_c10.zip",
                        help="SB3 policy zip")
    parser.add_argument("--out", type=Path, default=Path("runs/api_demo"),
                        help="output folder (default: runs/api_demo)")
    args = parser.parse_args()
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out}: is a file; give a folder")
    try:
        main(args.policy, args.out)
    except SnnCompileError as err:
        parser.exit(2, f"api_demo: error: {err}\n")
