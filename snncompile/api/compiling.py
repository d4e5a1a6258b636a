"""`compile`: a policy zip or float graph lowered, and for an integer target quantized on
calibration observations (a file, or flown) and placed; written with its report, both or
neither."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.pipeline import (
    check_sizes,
    checked_output,
    checked_task,
    file_kind,
    load_graph,
    report_path,
    write_pair,
)


def compile_file(policy, output, target: str = "float", *, calibration=None,
                 calibrate_episodes: int | None = None, allow_approx: dict | None = None,
                 env: str | None = None, env_kwargs: str | None = None,
                 critic: bool = False, progress: bool = False) -> dict:
    """`snncompile compile`: the graph of `policy` for `target` written to `output`.
    Integer targets calibrate on `calibration` (a .npy path or an array (N, inputs)) or on
    `calibrate_episodes` flown (50); `allow_approx` ({"reset": mode}) approximates semantics
    the target lacks. `env` records the task the graph flies; `critic` also writes the value
    network; `progress` shows a bar of the calibration flight. Returns {"report": the
    quantization report or None, "wrote": [paths], "notes": [lines for the user]}."""
    from snncompile.integer import targets

    out = checked_output(output, policy, calibration if isinstance(calibration, (str, Path))
                         else None)
    notes = [] if out.suffix == ".snn" else \
        [f"-o {out}: graph files are zip archives, usually named .snn"]
    profile = None if target == "float" else targets.get_profile(target)
    integer = profile is not None and profile.integer
    if critic and (integer or file_kind(policy) != "policy"):
        raise SnnCompileError("--critic needs a policy zip and a float target (the critic is "
                              "not flown, so it is not quantized)")
    critic_out = checked_output(out.with_name(out.stem + "_critic" + out.suffix), policy) \
        if critic else None
    graph = load_graph(policy)
    if graph.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError(f"{policy}: already an integer graph (target "
                              f"{graph.attrs.get('target')}); compile the float graph")
    graph = with_task(graph, policy, env, env_kwargs)
    if integer:
        report, written = _compile_integer(graph, policy, profile, out, calibration,
                                           calibrate_episodes, allow_approx or {}, env,
                                           env_kwargs, progress)
        return {"report": report, "wrote": written,
                "notes": notes + trained_for_notes(graph, profile)}
    _float_only_options(target, calibration, calibrate_episodes, allow_approx)
    return {"report": None, "wrote": _compile_float(graph, policy, profile, out, critic_out),
            "notes": notes}


def _compile_float(graph, policy, profile, out: Path, critic_out: Path | None) -> list:
    from snncompile.integer.placement import place
    from snncompile.ir import serialize

    attrs = {k: v for k, v in graph.attrs.items() if k not in ("placement", "target")}
    if profile is not None:  # a float target (cortex-m7-float) is recorded like an integer one
        attrs["target"] = profile.name
    graph = graph.map_ops(lambda name, op: op, attrs)
    graph = graph if profile is None else place(graph, profile)
    if critic_out is None:
        serialize.save(graph, out)
        return [out]
    from snncompile.lower import lower_sb3_zip

    critic = lower_sb3_zip(policy, "critic")  # refused (a stateful critic) before any write
    serialize.save(graph, out)
    serialize.save(critic, critic_out)
    return [out, critic_out]


def _compile_integer(graph, policy, profile, out: Path, calibration, calibrate_episodes,
                     approx: dict, env, env_kwargs, progress: bool = False):
    """(report, paths written): checks before calibrating (a refusal takes no flight), then
    the observations, the integer graph and its report, both or neither."""
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import calibration_observations
    from snncompile.integer import report as quant_report
    from snncompile.integer.quantize import check_resets

    checked_output(report_path(out), policy)
    check_resets(graph, profile, approx)
    refuse_unused_approx(graph, profile, approx)
    if calibration is not None:
        if calibrate_episodes:
            raise SnnCompileError("--calibration and --calibrate-episodes exclude each other: "
                                  "observations come from the file or from flight")
        obs = calibration_array(calibration, graph)
    else:
        task = checked_task(policy, env, env_kwargs, graph)
        check_sizes(policy, graph, task, "calibrating in flight in",
                    ", or observations you give with --calibration FILE.npy")
        obs = calibration_observations(numpy_ref.make_controller(graph),
                                       calibrate_episodes or 50, task=task, progress=progress)
    int_graph, report = quant_report.compile_integer(graph, profile, obs, approx, numpy_ref.run)
    return report, write_pair(int_graph, report, out)


def calibration_array(calibration, graph) -> np.ndarray:
    """Calibration observations from a .npy path (no pickles) or an array: (N, inputs),
    finite."""
    from snncompile.arrays import load_array
    from snncompile.integer.report import checked_calibration

    is_path = isinstance(calibration, (str, Path))
    obs = load_array(calibration, "--calibration") if is_path else np.asarray(calibration)
    label = f"--calibration {calibration}" if is_path else "calibration"
    with np.errstate(over="ignore"):  # 1e99 in a float32 file: refused as not finite below
        return checked_calibration(obs, graph.op(graph.input_node()).size, label)


def refuse_unused_approx(graph, profile, approx: dict) -> None:
    """An approximation that approximates nothing is a mistake to say, not to ignore (e.g.
    reset=zero on loihi2, which runs the subtract reset); an immediate subtract reset has no
    approximation at all."""
    from snncompile.ir.neurons import kind_of

    wanted = approx.get("reset")
    needs = [n for n in graph.neuron_nodes()
             if getattr(graph.op(n), "reset", None) not in profile.reset_modes]
    immediate = [n for n in graph.neuron_nodes()  # unless its kind's integer op resets so
                 if getattr(graph.op(n), "reset_timing", "delayed") == "immediate"
                 and kind_of(graph.op(n)).int_reset_timing != "immediate"]
    if immediate and graph.op(immediate[0]).reset == "subtract":
        raise SnnCompileError(f"node {immediate[0]!r}: subtracts its threshold in the spiking "
                              "step (an immediate reset); integer neurons subtract it one step "
                              "later, and no --allow-approx stands in for that (a NIR file "
                              "read with --reset zero, if its network ran so, compiles)")
    if wanted and not needs:
        resets = sorted({str(getattr(graph.op(n), "reset", None)) for n in graph.neuron_nodes()})
        raise SnnCompileError(f"--allow-approx reset={wanted}: {profile.name} runs this graph's "
                              f"own reset ({', '.join(resets)}) in every layer; nothing is "
                              "approximated, so leave it out")


def trained_for_notes(graph, profile) -> list[str]:
    """Whether the policy was trained under this target's semantics (train --target)."""
    source = graph.attrs.get("source") or {}
    trained, timing = source.get("trained_for"), source.get("trained_timing")
    if trained is not None and trained != profile.name:
        return [f"trained for {trained}, compiled for {profile.name}: the training's semantics "
                f"are {trained}'s, not this target's"]
    if trained != profile.name:
        return []
    notes = [f"trained for {profile.name} (its reset, decay and weight grid): compiled with no "
             "approximation of its neurons"]
    if timing:
        notes.append(f"trained in {profile.name}'s hardware timing (window {timing['window']}); "
                     f"the graph is the aligned network: fly it as trained with --backend chip "
                     f"--timing hardware --window {timing['window']}")
    return notes


def with_task(graph, path, env: str | None, env_kwargs: str | None):
    """The graph recording the task `env` names (the flights of eval and simulate default to
    it); without `env`, the graph as it is."""
    if env is None and env_kwargs is None:
        return graph
    task = checked_task(path, env, env_kwargs, graph)
    check_sizes(path, graph, task, "flying")  # before anything is written
    attrs = {k: v for k, v in graph.attrs.items() if k != "task"}
    if not task.is_quad:
        attrs["task"] = task.as_json()
    return graph.map_ops(lambda name, op: op, attrs)


def _float_only_options(target, calibration, calibrate_episodes, allow_approx) -> None:
    given = [flag for flag, value in (("--calibrate-episodes", calibrate_episodes),
                                      ("--calibration", calibration is not None),
                                      ("--allow-approx", allow_approx)) if value]
    if given:
        from snncompile.integer.targets import integer_targets

        raise SnnCompileError(f"{', '.join(given)} applies to integer targets "
                              f"({', '.join(integer_targets())}), not {target}")
