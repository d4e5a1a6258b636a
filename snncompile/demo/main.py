"""The demo in one call: runs, pictures, report."""

from __future__ import annotations

from pathlib import Path

from snncompile import backends
from snncompile.backends.c import mcu
from snncompile.demo import pictures, report
from snncompile.demo.run import POLICIES, SHIPPED, TRAINED, Demo
from snncompile.flight.evaluate import load_sb3_policy, torch_controller


def demo(out: Path, episodes: int = 20, policies_dir: Path = SHIPPED) -> list[Path]:
    """Fly everything, draw the pictures, write report/; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    done = Demo(episodes, policies_dir=policies_dir).run(POLICIES)
    snn = done.runs["snn_c10"]
    controllers = {
        "torch": torch_controller(load_sb3_policy(policies_dir / "snn_c10.zip")),
        "numpy-int (loihi2)": backends.controller_factory("numpy-int")(snn.int_graphs["loihi2"]),
        "chip, hardware timing (loihi2)": backends.controller_factory("chip")(
            snn.int_graphs["loihi2"], timing="hardware"),
        "c (cortex-m7)": backends.controller_factory("c")(snn.int_graphs["cortex-m7"]),
        "ANN, torch (for comparison)": torch_controller(load_sb3_policy(policies_dir /
                                                                        "ann.zip")),
    }
    seed = pictures.showcase_seed(snn)
    drawn = [pictures.trajectories(snn, out, controllers, seed), pictures.spike_raster(snn, out),
             pictures.firing_rates(snn, out), pictures.energy(done.runs, out),
             pictures.actions(snn, out, seed), pictures.training(policies_dir, POLICIES, out)]
    note = "" if done.with_mcu else f"(Cortex-M7 not measured: install {mcu.PACKAGES}.)"
    frontier = policies_dir.parent / "training" / "frontier"  # `snncompile frontier`'s output
    return report.write(done.rows, out, episodes, note, drawn, frontier, TRAINED) + drawn
