"""Open-loop checks: a graph on several backends bit for bit (`verify`), a float graph against
the torch policy it came from (`check`), and any graph on one backend with its outputs saved
(`run_file`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.pipeline import (
    check_provenance,
    checked_task,
    file_kind,
    load_graph,
    run_graph,
    verify_backends,
)


def _a(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


def _names(given) -> list[str]:
    """Names given as a list, or as one comma-separated string ("numpy-int,c")."""
    if isinstance(given, str):
        return [name.strip() for name in given.split(",") if name.strip()]
    return list(given)


CHECK_BACKENDS = {"numpy": "float64", "numpy-f32": "float32"}


def default_backends(graph) -> tuple[str, ...]:
    """The backends that must agree bit for bit on this graph: the C's float32 follows
    numpy-f32-seq's order; integer graphs run numpy-int, the C, and on a mesh chip the chip
    model."""
    from snncompile.integer.targets import mesh_chips

    if not graph.nodes_where(lambda op: op.traits.integer):
        return ("numpy-f32-seq", "c")
    if graph.attrs.get("target") in mesh_chips():
        return ("numpy-int", "chip", "c")
    return ("numpy-int", "c")


def verify(file, obs, backends=None) -> dict:
    """`snncompile verify`: the graph of `file` on `backends` (default: default_backends) over
    `obs`, a .npy path or an array of observations (B, in) or streams (B, T, in); outputs
    compared bit for bit with the first backend's, with a verdict."""
    from snncompile.arrays import load_array
    from snncompile.backends import BACKENDS, NAMES

    graph = load_graph(file)
    names = _names(backends) if backends is not None else list(default_backends(graph))
    unknown = [b for b in names if b not in NAMES]
    if unknown or len(set(names)) != len(names) or len(names) < 2:
        what = f"unknown {', '.join(map(repr, unknown))}; " if unknown else ""
        raise SnnCompileError(f"--backends {','.join(names)!r}: {what}give two or more "
                              f"distinct backends of {', '.join(BACKENDS)}")
    label = f"--obs {obs}" if isinstance(obs, (str, Path)) else "obs"
    array = load_array(obs, "--obs") if isinstance(obs, (str, Path)) else np.asarray(obs)
    n = graph.op(graph.input_node()).size
    if array.ndim not in (2, 3) or array.shape[-1] != n or 0 in array.shape or \
            array.dtype.kind not in "fiub":
        raise SnnCompileError(f"{label}: observations must be a numeric array (observations, "
                              f"{n}) or streams (streams, timesteps, {n}), got {array.dtype} "
                              f"{array.shape}")
    return verify_backends(graph, array, tuple(names))


def check(file, against, *, backend: str = "numpy", observations: int = 10000,
          episodes: int = 0, seed: int = 0, targets=None, trained=None,
          env: str | None = None, env_kwargs: str | None = None,
          progress: bool = False) -> dict:
    """`snncompile check`: the float graph of `file` on `backend` (numpy or numpy-f32) against
    the policy zip `against` it was lowered from: `observations` in-flight observations
    action by action (spikes too), `episodes` closed-loop episodes, and with `targets` the
    post-training quantization loss per integer target (beside the `trained` policies).
    Returns the report with its verdict and verdict lines."""
    from snncompile.flight import compare
    from snncompile.flight.evaluate import load_sb3_policy

    if backend not in CHECK_BACKENDS:
        raise SnnCompileError(f"--backend {backend!r}: check runs the float graph on "
                              f"{' or '.join(CHECK_BACKENDS)}")
    if file_kind(against) != "policy":
        raise SnnCompileError(f"--against {against}: {_a(file_kind(against))} file; check "
                              "compares a graph with the policy zip it came from")
    task = checked_task(against, env, env_kwargs)
    graph, model = load_graph(file), load_sb3_policy(against, task)
    try:
        check_provenance(graph, against)
    except SnnCompileError as err:
        raise SnnCompileError(f"{file}: {err}") from None
    targets = _checked_targets(file, graph, targets, trained)  # before anything flies
    trained_by_target = _trained_policies(targets, trained)
    report = {"file": str(file), "against": str(against), "backend": backend,
              "open_loop": _open_loop(graph, model, backend, observations, seed, progress, task)}
    if episodes:
        from snncompile import backends

        controller = backends.controller_factory(backend)(graph)
        report["closed_loop"] = compare.closed_loop(model, controller, episodes, seed, progress,
                                                    task)
    if targets:
        from snncompile.demo import quantization_loss

        report["quantization"] = quantization_loss.target_losses(
            graph, targets, trained_by_target, episodes or 100, seed, task, progress=progress)
    lines = compare.verdict(report)
    report["verdict"] = "PASS" if all(line.startswith("PASS") for line in lines) else "FAIL"
    report["verdict_lines"] = lines
    return report


def _open_loop(graph, model, backend: str, observations: int, seed: int, progress: bool, task):
    from snncompile.backends import numpy_ref
    from snncompile.flight import compare

    dtype = CHECK_BACKENDS[backend]
    run = lambda g, o: numpy_ref.run(g, o, dtype, membranes=True)  # noqa: E731
    if compare.is_stateful(model):  # whole episodes as streams, the state carried
        streams = compare.recorded_streams(model, observations, seed, progress, task)
        return compare.stream_open_loop(graph, model, run, streams)
    obs = compare.recorded_observations(model, observations, seed, progress, task)
    return compare.open_loop(graph, model, run, obs)


def _checked_targets(file, graph, targets, trained) -> list:
    """The integer targets to compare on (each once, each known); `trained` needs them."""
    from snncompile.integer.targets import integer_targets

    if targets is None:
        if trained:
            raise SnnCompileError("--trained: give --targets too (the targets to compare on)")
        return []
    if graph.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError(f"--targets: {file} is an integer graph; give the float "
                              "policy (check compiles it for each target)")
    targets = _names(targets)
    known = integer_targets()
    for target in targets:
        if target not in known:
            raise SnnCompileError(f"--targets: unknown integer target {target!r}; one of "
                                  f"{', '.join(known)}")
    if len(set(targets)) != len(targets) or not targets:
        raise SnnCompileError(f"--targets {','.join(targets)!r}: name each target once")
    return targets


def _trained_policies(targets: list, trained) -> dict:
    """{target: (path, policy)} of the `trained` zips, each on a target compared."""
    if not targets:
        return {}
    from snncompile.demo import quantization_loss

    by_target = quantization_loss.trained_targets([trained] if isinstance(trained, str)
                                                  else trained or [])
    for target, (path, _) in by_target.items():
        if target not in targets:
            raise SnnCompileError(f"--trained {path}: trained for {target}, which "
                                  f"--targets {','.join(targets)} leaves out")
    return by_target


def run_file(file, inputs, output, backend: str | None = None) -> dict:
    """`snncompile run`: the graph of `file` on one backend over `inputs` (a .npy path or an
    array: (B, in) observations or (B, T, in) streams), its outputs saved to the .npy
    `output`. Returns what was written, the outputs' shape and each layer's spikes."""
    from snncompile.arrays import load_array

    graph = load_graph(file)
    out = Path(output)
    if out.suffix.lower() != ".npy":
        raise SnnCompileError(f"-o {out}: the outputs are written as a .npy array; name it .npy")
    is_path = isinstance(inputs, (str, Path))
    if is_path and out.resolve() == Path(inputs).resolve():
        raise SnnCompileError(f"-o {out}: would overwrite the input {inputs}")
    array = load_array(inputs, "--input") if is_path else np.asarray(inputs)
    result = run_graph(graph, array, backend, out, f"--input {inputs}" if is_path else "input")
    spikes = {n: int(a.spikes) for n, a in result.activity.items() if a.neuron_updates}
    return {"wrote": str(out), "outputs_shape": list(result.outputs.shape),
            "stream": array.ndim == 3, "spikes": spikes}
