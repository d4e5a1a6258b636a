"""Lava export (`snncompile lava G.snn -o DIR`): an integer graph compiled for loihi1 or loihi2
as a runnable Lava network (lava-nc 0.10's LIF and Dense, fixed-point models), bit-exact with
this project's chip backend in hardware timing; whatever Lava's standard processes cannot
compute exactly is refused with one line naming the node and the reason (network.py).

This package never imports lava (it needs Python < 3.11; the project runs on 3.11): it writes
a folder (folder.py) whose run_lava.py (script/) builds the processes and runs them in a
Python 3.10 venv with lava-nc (`make .venv-lava/.installed`). The host's part of a control
step, the layer-1 current of each observation, is computed here (host.py) into inputs.npz; a
policy's export also carries that part and the readout head as code (host_part.py), so its
policy.py turns observations into actions from the folder alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile.backends.lava_export.folder import check_destination, write_export
from snncompile.backends.lava_export.host import checked_inputs, host_biases, stream_a_in
from snncompile.backends.lava_export.host_part import host_program
from snncompile.backends.lava_export.network import LavaExportError, LavaNetwork, lava_network

__all__ = ["LavaExportError", "LavaNetwork", "export", "lava_network", "load_observations"]


def export(graph, folder: str | Path, observations: np.ndarray | None = None) -> LavaNetwork:
    """Write the Lava export of `graph` into `folder`, with the host's biases for
    `observations` (B, n) in inputs.npz (default: one observation of zeros); for a stream graph
    the a_in of every timestep of `observations` (B, T, n)."""
    check_destination(Path(folder))
    network = lava_network(graph)
    if observations is None:
        shape = (1, 1) if network.stream else (1,)
        observations = np.zeros((*shape, graph.op(graph.input_node()).size))
    observations = checked_inputs(graph, observations)
    if network.stream:
        inputs = stream_a_in(graph, network, observations)
        inputs["steps"] = np.int64(observations.shape[1])
    else:
        inputs = host_biases(graph, network, observations)
    inputs["observations"] = observations
    host = None if network.stream else host_program(graph, network)
    write_export(graph, network, inputs, folder, host)
    return network


def load_observations(path: str | Path) -> np.ndarray:
    """An .npy array of observations (B, n), or a one-line error."""
    from snncompile.arrays import load_array

    return load_array(path, "--obs")
