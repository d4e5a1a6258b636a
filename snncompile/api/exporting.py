"""What leaves the compiler: C for the MCU (`emit_c`, then `mcu` in QEMU), a Lava network
(`lava`, with the export flown beside its float policy), NIR files (`nir_export`,
`nir_import`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.pipeline import (
    EXTENSIONS,
    check_sizes,
    checked_output,
    exported_flight,
    file_kind,
    float_reference,
    load_graph,
    task_of,
)

MAX_SELFTEST = 4096  # cases in the MCU's flash: 4,096 of a 20 -> 4 policy take 459 KB of 2 MB


def emit_c(file, output, *, selftest: int = 32, selftest_obs=None, prefix: str = "snn_policy",
           dense: bool = False) -> dict:
    """`snncompile emit-c`: C99 for the graph of `file` in the folder `output` (header, source,
    runtime header, self-test of `selftest` in-flight observations, or of `selftest_obs`, a
    .npy path or array, with the reference backend's outputs). Returns what was written and
    a note where the graph was compiled for a target that is not an MCU."""
    from snncompile.backends.c.emit import emit_c as emit
    from snncompile.backends.c.host import selftest_cases, write_sources
    from snncompile.integer.targets import family, in_words

    out = Path(output)
    if out.exists() and not out.is_dir():
        raise SnnCompileError(f"-o {out}: is a file; give a folder")
    if not out.parent.is_dir():
        raise SnnCompileError(f"-o {out}: folder {out.parent} does not exist")
    if not prefix.isidentifier() or not prefix.isascii():
        raise SnnCompileError(f"--prefix {prefix!r}: not a C identifier")
    graph = load_graph(file)
    if dense and graph.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError(f"--dense applies to float graphs; {file} is an integer graph "
                              "(its spike-fed layers are event-driven by design)")
    target, mcu = graph.attrs.get("target", "float"), family("cortex-m")
    notes = [f"{file} was compiled for {target}; the C computes that graph exactly, but the "
             f"MCU targets are {in_words(mcu)}"] if target != "float" and target not in mcu \
        else []
    if selftest > MAX_SELFTEST:
        raise SnnCompileError(f"--selftest {selftest:,}: at most {MAX_SELFTEST:,} (the cases "
                              "lie in the MCU's flash with the network: 4,096 of a 20 -> 4 "
                              "policy take 459 KB of the STM32H743's 2 MB)")
    obs, expected = selftest_cases(graph, selftest) if selftest_obs is None else \
        given_selftest(graph, selftest_obs)
    written = write_sources(emit(graph, obs, expected, prefix, dense), out)
    return {"wrote": [str(p) for p in written], "prefix": prefix,
            "selftest_cases": int(len(obs)), "target": target, "notes": notes}


def given_selftest(graph, given):
    """The self-test's inputs from a .npy path or array: (N, in) observations, or for a graph
    that reads streams one stream (T, in) or (1, T, in); with the reference's outputs."""
    from snncompile import backends
    from snncompile.arrays import load_array
    from snncompile.backends.c.host import reference_name
    from snncompile.ir.inputs import check_inputs

    is_path = isinstance(given, (str, Path))
    source = f"--selftest-obs {given}" if is_path else "selftest_obs"
    array = load_array(given, "--selftest-obs") if is_path else np.asarray(given)
    stream = bool(graph.attrs.get("stream"))
    if stream and array.ndim == 2:
        array = array[None]
    x = check_inputs(graph, array, source)
    if stream != (x.ndim == 3) or (stream and x.shape[0] != 1):
        raise SnnCompileError(f"{source} of shape {array.shape}: the self-test is one stream "
                              f"(T, {x.shape[-1]}) for a graph reading streams, else (N, "
                              f"{x.shape[-1]}) observations")
    count = x.shape[1] if stream else x.shape[0]
    if count > MAX_SELFTEST:
        raise SnnCompileError(f"{source}: {count:,} cases, at most {MAX_SELFTEST:,}")
    obs = x.astype(np.float32)
    expected = backends.run(reference_name(graph), graph, obs.astype(np.float64)).outputs
    return (obs[0], expected[0]) if stream else (obs, expected)


def mcu(folder, control_hz: float = 100.0, fpu: str | None = None) -> dict:
    """`snncompile mcu`: the emitted C in `folder` cross-compiled for the Cortex-M7
    (STM32H743), its self-test run in QEMU, instructions counted per control step; flash,
    RAM, latency, control rates and energy, with a verdict."""
    from snncompile.backends.c import mcu as board

    return board.report(folder, control_hz, fpu or board.FPUS[0])


def lava(file, output, *, obs=None, episodes: int = 20, seed: int = 0,
         float_policy=None, progress: bool = False) -> dict:
    """`snncompile lava`: the integer graph of `file` (loihi1, or loihi2 with zero resets) as a
    runnable lava-nc 0.10 network in the folder `output`, the host's layer-1 currents for
    `obs` (a .npy path or array); then, for a policy graph, the export flown `episodes`
    episodes in hardware timing (what Lava computes) beside the float policy. Returns the
    network's figures, the command that runs it, the flights and notes."""
    from snncompile.backends.lava_export import export, load_observations
    from snncompile.ir.inputs import input_warnings

    graph = load_graph(file)
    inputs = (load_observations(obs) if isinstance(obs, (str, Path)) else np.asarray(obs)) \
        if obs is not None else None
    if float_policy is not None and episodes:
        float_reference(float_policy)  # refused before anything is written
    network = export(graph, output, inputs)
    notes = [f"--obs: {w}" for w in input_warnings(graph, inputs)] if inputs is not None else []
    steps = f"{inputs.shape[1] if inputs is not None else 1} steps of {network.timesteps} " \
        "timestep(s), the state carried" if network.stream else \
        f"{network.timesteps} timesteps per control step"
    command = f"{output}/policy.py --obs OBS.npy" if not network.stream else \
        f"{output}/run_lava.py"
    result = {"wrote": str(output), "lif_processes": len(network.layers),
              "dense_processes": len(network.connections), "neurons": network.neurons,
              "steps": steps, "run": f".venv-lava/bin/python {command}", "flights": None,
              "notes": notes}
    if not network.stream and episodes:
        try:
            check_sizes(file, graph, task_of(file, graph=graph), "flying", " (no flight)")
        except SnnCompileError as err:
            result["notes"].append(str(err))
            return result
        result["flights"] = exported_flight(file, episodes, seed, float_policy, progress)
    return result


def nir_export(file, output, snntorch: bool = False) -> dict:
    """`snncompile nir export`: the graph of `file` as a NIR file (lossless, with snncompile's
    metadata), or with `snntorch` the subset snnTorch's import_from_nir reads."""
    from snncompile.ir import nir_io

    out = checked_output(output, file)
    refuse_other_kind(out, "nir")
    graph = load_graph(file)
    nir_io.export_nir(graph, out, snntorch=snntorch)
    notes = [f"--snntorch writes what snnTorch reads and drops the rest: the reset (snnTorch "
             f"imports reset to zero), cycles={graph.cycles}, the rate readout (average the "
             "outputs over the C steps) and the action mapping; a plain export round-trips "
             "exactly"] if snntorch else []
    return _nir_summary(out, "export", graph, notes)


def nir_import(file, output, *, cycles=None, reset=None, reset_timing=None, convention=None,
               dt=None, discretization=None) -> dict:
    """`snncompile nir import`: a NIR file as a graph in `output`, read with snncompile's
    metadata where it has it, else in `convention` (ir.nir_conventions) with its options."""
    from snncompile.ir import nir_io, serialize

    out = checked_output(output, file)
    refuse_other_kind(out, "graph")
    graph = nir_io.import_nir(file, cycles=cycles, reset=reset, reset_timing=reset_timing,
                              convention=convention, dt=dt, discretization=discretization)
    serialize.save(graph, out)
    return _nir_summary(out, "import", graph, [])


def _nir_summary(out, action: str, graph, notes: list) -> dict:
    return {"wrote": str(out), "action": action, "nodes": len(graph.nodes()),
            "cycles": graph.cycles, "neuron_layers": graph.neuron_nodes(), "notes": notes}


def refuse_other_kind(out: Path, writes: str) -> None:
    """The output must not name (or replace) a file of another kind: nir export writes NIR,
    import a graph (issue 19: `nir export g.snn -o other.snn` overwrote a graph with NIR)."""
    names = {"nir": "a NIR file (.nir)", "graph": "a graph (.snn)"}
    if EXTENSIONS.get(out.suffix.lower(), writes) != writes:
        raise SnnCompileError(f"-o {out}: this writes {names[writes]}; the name says "
                              f"{out.suffix}")
    if out.exists() and file_kind(out) not in (writes, "unknown"):
        raise SnnCompileError(f"-o {out}: an existing {file_kind(out)} file; this writes "
                              f"{names[writes]}, so choose another name")

