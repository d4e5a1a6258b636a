"""The steps every command is made of: read a file, name its task, compile for a target,
compare backends, price a run on the chip. `snncompile.api` (the program) re-exports them;
`snncompile.demo` uses them directly (it sits below the API).

Errors are SnnCompileError with one line naming the file, node, value or parameter.
"""

from __future__ import annotations

import hashlib
import json
import warnings
import zipfile
from pathlib import Path

import numpy as np

from snncompile.arrays import load_array  # noqa: F401 (part of the API)
from snncompile.errors import SnnCompileError

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
EXTENSIONS = {".snn": "graph", ".zip": "policy", ".nir": "nir"}
VERIFY_BACKENDS = ("numpy-int", "chip", "c")


def file_kind(path: str | Path) -> str:
    """"graph", "policy" or "nir" by content (by extension when the content says nothing),
    else "unknown"; a missing path or a folder is a named error."""
    file = Path(path)
    if file.is_dir():
        raise SnnCompileError(f"{file}: is a directory, not a file")
    if not file.is_file():
        label = {"graph": "graph ", "policy": "policy ", "nir": "NIR "}.get(
            EXTENSIONS.get(file.suffix.lower()), "")
        raise SnnCompileError(f"{file}: no such {label}file")
    with open(file, "rb") as handle:
        if handle.read(8) == HDF5_SIGNATURE:
            return "nir"
    try:
        with zipfile.ZipFile(file) as zf:
            names = set(zf.namelist())
        if "graph.json" in names:
            return "graph"
        if {"data", "policy.pth"} <= names:
            return "policy"
    except (zipfile.BadZipFile, OSError):
        pass
    return EXTENSIONS.get(file.suffix.lower(), "unknown")


def load_graph(path: str | Path):
    """A .snn graph, or the actor of a policy zip lowered on the fly (no code from the zip
    runs; imports torch)."""
    kind = file_kind(path)
    if kind == "policy":
        from snncompile.lower import lower_sb3_zip

        return lower_sb3_zip(path)
    if kind == "nir":
        raise SnnCompileError(f"{path}: is a NIR file; import it first: snncompile nir import "
                              f"{path} -o GRAPH.snn (ir.nir_io.import_nir)")
    if kind == "unknown":
        raise SnnCompileError(f"{path}: neither an snncompile graph (.snn), a policy zip nor a "
                              "NIR file")
    from snncompile.ir import serialize

    return serialize.load(path)


def task_of(path: str | Path, env: str | None = None, env_kwargs: str | None = None,
            graph=None):
    """The task a policy zip or graph flies: `env` (with `env_kwargs` JSON) when given, else
    the one recorded in the file (a zip's task entry, a graph's attrs["task"]), else the
    quadcopter; `env_kwargs` alone applies to the file's env. `graph`: the file's graph when
    it is loaded already."""
    from snncompile.task import parse_task, task_from_json

    if env is not None:
        return parse_task(env, env_kwargs)
    if graph is None and file_kind(path) == "policy":
        from snncompile.lower.sb3 import read_task_record

        recorded = task_from_json(read_task_record(Path(path)), str(path))
    else:
        graph = graph if graph is not None else load_graph(path)
        recorded = task_from_json(graph.attrs.get("task"), str(path))
    if env_kwargs is None:
        return recorded
    if recorded.is_quad:
        raise SnnCompileError(f"--env-kwargs: {path} flies the quadcopter, which takes none")
    return parse_task(recorded.env, env_kwargs)


def compile_graph(graph, target: str, calibration: np.ndarray, allow_approx: dict | None = None,
                  out: str | Path | None = None):
    """(integer graph, quantization report) for `target`, calibrated on `calibration`
    (observations, inputs). With `out`, the graph and its report (out's stem + .report.json)
    are written as a pair: both or neither."""
    from snncompile.backends import numpy_ref
    from snncompile.integer import report as quant_report
    from snncompile.integer.quantize import check_resets
    from snncompile.integer.targets import PROFILES, get_profile

    if target == "float":
        raise SnnCompileError("target 'float' keeps the float graph: there is nothing to "
                              "compile (the graph itself runs on the float backends)")
    profile = get_profile(target)
    if not profile.integer:
        integer = ", ".join(name for name, p in PROFILES.items() if p.integer)
        raise SnnCompileError(f"target {target!r} is not an integer target ({integer}); float "
                              "targets need no calibration")
    check_resets(graph, profile, allow_approx or {})
    obs = quant_report.checked_calibration(np.asarray(calibration),
                                           graph.op(graph.input_node()).size, "calibration")
    int_graph, report = quant_report.compile_integer(graph, profile, obs, allow_approx or {},
                                                     numpy_ref.run)
    if out is not None:
        write_pair(int_graph, report, Path(out))
    return int_graph, report


def report_path(out: Path) -> Path:
    """Where a compiled graph's quantization report goes."""
    return out.with_name(out.stem + ".report.json")


def write_pair(int_graph, report: dict, out: Path) -> list[Path]:
    """The graph and its report, both or neither."""
    from snncompile.atomic import atomic_path, write_text
    from snncompile.ir import serialize

    with atomic_path(out) as graph_tmp:  # the graph lands only once the report is written
        serialize.save(int_graph, graph_tmp)
        try:
            write_text(report_path(out), json.dumps(report, indent=2) + "\n")
        except OSError as err:
            raise SnnCompileError(f"{report_path(out)}: cannot write the report ({err}); "
                                  "nothing written") from None
    return [out, report_path(out)]


def verify_backends(graph, obs: np.ndarray, backends=VERIFY_BACKENDS) -> dict:
    """Open loop: every backend on the same observations (B, in), or streams (B, T, in) with
    the state carried, outputs compared bit for bit with the first backend's (a stream is one
    observation: all its timesteps must agree). A JSON-ready dict with a verdict (PASS when
    every output of every backend is identical)."""
    from snncompile import backends as registry
    from snncompile.backends.result import check_inputs, input_warnings

    obs = check_inputs(graph, obs, "obs").astype(np.float64)
    if len(backends) < 2:
        raise SnnCompileError(f"backends: give at least two to compare, got {list(backends)}")
    for message in input_warnings(graph, obs):
        warnings.warn(f"obs: {message}", stacklevel=2)
    outputs = {name: registry.run(name, graph, obs).outputs for name in backends}
    reference = outputs[backends[0]]
    compared = {name: _bit_difference(out, reference) for name, out in outputs.items()
                if name != backends[0]}
    passed = all(c["mismatched_observations"] == 0 for c in compared.values())
    return {"reference": backends[0], "observations": int(obs.shape[0]),
            "unit": "streams" if obs.ndim == 3 else "observations",
            "outputs": int(reference.shape[-1]), "backends": compared,
            "verdict": "PASS" if passed else "FAIL"}


def run_graph(graph, inputs: np.ndarray, backend: str | None = None, out=None,
              source: str = "input"):
    """Any graph on one backend (default: numpy-int for an integer graph, numpy otherwise):
    (B, in) observations, one control step each on fresh state, or (B, T, in) streams with
    every state carried over the T steps. Returns the backend's Result; with `out`, its
    outputs ((B, out) or (B, T, out)) are saved there as .npy, atomically. Inputs a user may
    not have meant (rows into a stream graph, non-finite values) are warned about; `source`
    names them in messages."""
    from snncompile import backends as registry
    from snncompile.atomic import atomic_path
    from snncompile.backends.result import check_inputs, input_warnings

    integer = bool(graph.nodes_where(lambda op: op.traits.integer))
    name = backend or ("numpy-int" if integer else "numpy")
    x = check_inputs(graph, inputs, source)
    for message in input_warnings(graph, x):
        warnings.warn(f"{source}: {message}", stacklevel=2)
    result = registry.run(name, graph, x)
    if out is not None:
        try:
            with atomic_path(out) as tmp, open(tmp, "wb") as handle:
                np.save(handle, result.outputs)
        except OSError as err:
            raise SnnCompileError(f"-o {out}: cannot write ({err.strerror or err})") from None
    return result


def _bit_difference(out: np.ndarray, reference: np.ndarray) -> dict:
    ours, theirs = np.asarray(out, np.float64), np.asarray(reference, np.float64)
    bits = ours.view(np.uint64) != theirs.view(np.uint64)  # equal NaNs are equal bits
    gap = np.where(bits, np.nan_to_num(np.abs(ours - theirs), nan=np.inf), 0.0)
    per_row = bits.reshape(len(bits), -1).any(axis=1)  # a stream: any of its timesteps
    return {"mismatched_observations": int(per_row.sum()),
            "max_abs_diff": float(gap.max(initial=0.0))}


def check_provenance(graph, policy: str | Path) -> None:
    """Refuses a float graph that was not lowered from this policy zip (its recorded sha256),
    or an integer graph (compare those with the compile report or verify_backends)."""
    if graph.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError("an integer graph; check compares float graphs with their torch "
                              "policy (for integer graphs: the compile report, or "
                              "verify_backends / `simulate --verify` against numpy-int)")
    source = graph.attrs.get("source", {})
    if not Path(policy).is_file():
        raise SnnCompileError(f"{policy}: no such policy file")
    digest = hashlib.sha256(Path(policy).read_bytes()).hexdigest()
    if source.get("sha256") and source["sha256"] != digest:
        raise SnnCompileError(f"the graph was compiled from {source.get('file')} (sha256 "
                              f"{source['sha256'][:12]}), not from {policy} (sha256 "
                              f"{digest[:12]})")


def chip_cost(graph, obs: np.ndarray, table: str | None = None, timing: str = "aligned",
              window: str = "extend", readout: str = "host") -> dict:
    """Counters, energy and latency per inference of a Loihi-family integer graph on these
    observations (the chip backend's report; `table` one of snncompile.integer.energy.TABLES,
    default by target)."""
    from snncompile.backends.loihi import LoihiController

    if np.ndim(obs) != 2:
        raise SnnCompileError(f"obs: chip_cost takes observations (B, in), got shape "
                              f"{np.shape(obs)}; for streams run backends.run('loihi', graph, "
                              "streams) and price it with api.result_cost")
    from snncompile.integer.energy import DETAILED

    controller = LoihiController(graph, timing, window, readout=readout,
                                 detailed_timing=table == DETAILED)
    controller(np.asarray(obs, dtype=np.float64))
    return controller.report(table)


def result_cost(graph, result, table: str | None = None) -> dict:
    """Energy and latency per inference of a Result of the chip backend
    (backends.run("chip", graph, obs)), priced by `table` (default by target)."""
    from snncompile.backends.loihi import inference_report, profile_of
    from snncompile.backends.loihi.sim import Simulator

    hw = result.hardware or {}
    if "critical_ns" not in hw:
        raise SnnCompileError("result: no chip counters (a Result of the chip backend has "
                              "them)")
    sim = Simulator(graph, profile_of(graph), hw["timing"], hw["window"], hw["readout"],
                    hw.get("detailed_timing", False), hw.get("event_inputs", "host"))
    period = float(graph.attrs.get("control_period_s", 0.01))
    steps = hw.get("steps", 1)  # a stream: one inference per timestep, of C chip timesteps
    return inference_report(sim, hw["total"], hw["per_core"], hw["critical_ns"],
                            hw["batch"] * steps, period, table,
                            timesteps=sim.cycles if "steps" in hw else None)


def exported_flight(graph_path: str | Path, episodes: int, seed: int = 0,
                    float_policy: str | Path | None = None, progress: bool = False) -> dict:
    """How a Lava export of the graph at `graph_path` flies: the graph on the chip backend in
    hardware timing (what Lava computes, bit for bit: tests/test_lava.py), and the float policy
    it was compiled from (`float_policy`, a zip or float graph; default: the source file named
    in the graph, found beside it with the recorded sha256), on the same seeds. Returns
    {"exported": summary, "seed": seed, "float": summary or None, "float_policy": path or
    None, "float_is_source": whether it is the file the graph was compiled from}."""
    from snncompile.backends import controller_factory
    from snncompile.backends.loihi import make_controller
    from snncompile.flight.evaluate import fly_episodes, summarize

    graph = load_graph(graph_path)
    task = task_of(graph_path, graph=graph)
    fly = lambda controller: summarize(fly_episodes(  # noqa: E731
        controller, episodes, seed=seed, task=task, progress=progress)[0])
    found = float_policy if float_policy is not None else _source_beside(graph_path, graph)
    reference = float_reference(found) if found is not None else None
    digest = (graph.attrs.get("source") or {}).get("sha256")
    return {"exported": fly(make_controller(graph, "hardware")), "seed": seed,
            "float": fly(controller_factory("numpy-f32")(reference)) if found else None,
            "float_policy": str(found) if found else None,
            "float_is_source": bool(found) and digest is not None and hashlib.sha256(
                Path(found).read_bytes()).hexdigest() == digest}


def float_reference(path: str | Path):
    """The float graph of a policy zip or float graph, or a one-line error."""
    if not Path(path).is_file():
        raise SnnCompileError(f"--float {path}: no such file")
    reference = load_graph(path)
    if reference.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError(f"--float {path}: an integer graph; give the float policy (its "
                              "zip or float graph)")
    return reference


def _source_beside(graph_path: str | Path, graph) -> Path | None:
    """The policy file the graph was compiled from, where it lies beside the graph (or at the
    path recorded) with the sha256 the graph records; else None."""
    source = graph.attrs.get("source") or {}
    name, digest = source.get("file"), source.get("sha256")
    if not name or not digest:
        return None
    for candidate in (Path(graph_path).parent / name, Path(name)):
        if candidate.is_file() and hashlib.sha256(candidate.read_bytes()).hexdigest() == digest:
            return candidate
    return None


def checked_task(path: str | Path | None = None, env: str | None = None,
                 env_kwargs: str | None = None, graph=None):
    """The task of `env` / `env_kwargs`, else the one `path` records, else the quadcopter;
    its env made, reset and stepped once (a refusal names the file the task came from)."""
    from snncompile.task import check_task, parse_task

    task = parse_task(env, env_kwargs) if path is None else task_of(path, env, env_kwargs, graph)
    try:
        check_task(task)
    except SnnCompileError as err:
        if path is None or env is not None:
            raise
        raise SnnCompileError(f"{path}: its recorded task: {err}") from None
    return task


def check_sizes(path, graph, task, doing: str, instead: str = "") -> None:
    """The graph maps the task's observations to its actions."""
    from snncompile.flight.evaluate import task_sizes

    sizes = (graph.op(graph.input_node()).size, graph.op(graph.output_node()).size)
    wanted = task_sizes(task)
    if sizes != wanted:
        raise SnnCompileError(f"{path}: graph maps {sizes[0]} inputs to {sizes[1]} outputs "
                              f"({graph.output_node()!r}); {doing} {task.env} needs "
                              f"{wanted[0]} -> {wanted[1]}{instead}")


def checked_output(path: str | Path, *inputs) -> Path:
    """The output path, refused before any work when it cannot be written as asked."""
    out = Path(path)
    if out.is_dir():
        raise SnnCompileError(f"-o {out}: is a directory; give a file name")
    if not out.parent.is_dir():
        raise SnnCompileError(f"-o {out}: folder {out.parent} does not exist")
    for given in inputs:
        if given is not None and Path(given).resolve() == out.resolve():
            raise SnnCompileError(f"-o {out}: would overwrite the input {given}")
    return out
