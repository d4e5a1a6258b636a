"""The quantization report: static per-layer figures plus what calibration flight showed.

The run functions (float and integer interpreters) are passed in, so this module depends on no
backend; the calibration observations come from flight (flight.evaluate)."""

from __future__ import annotations

import warnings

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.integer.design_rules import check_design_rules
from snncompile.integer.placement import place
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import TargetProfile
from snncompile.ir.inputs import input_warnings

MIN_CALIBRATION = 100  # observations: fewer leave the current ranges to chance
MAX_SATURATED_SHARE = 0.01  # of a layer's values saturated or wrapped on its own calibration


def checked_calibration(obs, n_inputs: int, source: str = "calibration") -> np.ndarray:
    """Calibration inputs as a finite float64 array, (N, n_inputs) observations or
    (B, T, n_inputs) streams, or a named error."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim not in (2, 3) or obs.shape[-1] != n_inputs or 0 in obs.shape:
        raise SnnCompileError(f"{source}: must be an array (observations, {n_inputs}) or "
                              f"streams (streams, timesteps, {n_inputs}), got shape {obs.shape}")
    if not np.isfinite(obs).all():
        raise SnnCompileError(f"{source}: calibration holds NaN or infinite values")
    return obs


def calibration_warnings(obs: np.ndarray) -> list[str]:
    """What makes a calibration set a poor guide to the current ranges."""
    found = []
    if obs.shape[0] < MIN_CALIBRATION:
        found.append(f"only {obs.shape[0]} calibration observations (at least "
                     f"{MIN_CALIBRATION} advised): the ranges may not cover flight")
    if not np.any(obs):
        found.append("the calibration observations are all zero: layer 1's range is its bias "
                     "alone")
    elif obs.shape[0] > 1 and np.all(obs.max(axis=0) == obs.min(axis=0)):
        found.append("the calibration observations are all the same: no input varies")
    return found


def _saturation_warnings(report: dict, int_graph) -> list[str]:
    """Layers whose values saturate or wrap in more than MAX_SATURATED_SHARE of the cases, per
    observation and cycle, on their own calibration."""
    found = []
    for layer in report["layers"]:
        events = layer.get("saturations", 0) + layer.get("wraps", 0)
        node = layer["node"] if layer["node"] in int_graph else None
        size = int_graph.op(node).size if node else 1
        values = report["calibration_observations"] * size * int_graph.cycles
        if events > MAX_SATURATED_SHARE * values:
            found.append(f"node {layer['node']!r}: {events} saturated or wrapped values on its "
                         f"own calibration ({100 * events / values:.1f} % > "
                         f"{100 * MAX_SATURATED_SHARE:.0f} %)")
    return found


def compile_integer(graph, profile: TargetProfile, obs: np.ndarray, allow_approx: dict, run):
    """quantize + design rules + report; run(graph, obs) -> Result is the interpreter to use.
    Warns (UserWarning) about a degenerate calibration set and heavy saturation; the report
    lists the same under "warnings".

    Returns (integer graph, report dict)."""
    n_inputs = graph.op(graph.input_node()).size
    runs = checked_calibration(obs, n_inputs)
    values = runs.reshape(-1, n_inputs)  # the ranges: every input seen, whatever its step
    if not graph.attrs.get("stream"):
        runs = values  # held input: every row is a control step of its own, on fresh state
    for message in input_warnings(graph, runs):
        warnings.warn(f"calibration: {message}", stacklevel=2)
    steps = runs.shape[1] if runs.ndim == 3 else None
    int_graph, layers, notes = quantize(graph, profile, values, allow_approx, steps)
    int_graph = place(int_graph, profile)
    cores = check_design_rules(int_graph, profile)
    report = build_report(profile.name, layers, notes, cores, lambda o: run(graph, o),
                          lambda o: run(int_graph, o), runs)
    report["placement"] = int_graph.attrs["placement"]
    report["warnings"] = calibration_warnings(values) + _saturation_warnings(report, int_graph)
    for message in report["warnings"]:
        warnings.warn(message, stacklevel=2)
    return int_graph, report


def build_report(target: str, layers, notes, cores, float_run, int_run, obs) -> dict:
    """JSON-ready report: per layer figures, saturation/wrap events on the calibration
    observations, action error of the integer graph against float."""
    ref, result = float_run(obs), int_run(obs)
    per_layer = []
    for layer in layers:
        act = result.activity.get(layer.node)
        events = {"saturations": act.saturations, "wraps": act.wraps} if act else {}
        per_layer.append({"node": layer.node, "kind": layer.kind, **layer.figures, **events,
                          "cores": cores.get(layer.node)})
    error = np.abs(result.outputs - ref.outputs)
    return {"target": target, "calibration_observations": int(np.prod(obs.shape[:-1])),
            "approximations": list(notes), "layers": per_layer,
            "action_error": {"max": float(error.max()), "mean": float(error.mean()),
                             "p99": float(np.quantile(error, 0.99))}}


def format_report(report: dict) -> str:
    """Human-readable table of the report."""
    lines = [f"target {report['target']}: action error vs float "
             f"max {report['action_error']['max']:.4f}, mean {report['action_error']['mean']:.4f}"
             f" over {report['calibration_observations']} calibration observations"]
    lines += [f"  approximation: {note}" for note in report["approximations"]]
    for layer in report["layers"]:
        figures = ", ".join(f"{k}={_short(v)}" for k, v in layer.items()
                            if k not in ("node", "kind") and v is not None)
        lines.append(f"  {layer['node']:>11} ({layer['kind']}): {figures}")
    placement = report.get("placement")
    if placement:
        lines.append(f"  placement on {placement['target']}: {len(placement['cores'])} "
                     "layer slice(s)" + (f", mesh mapping {placement['mapping']} (static hop "
                                         f"cost {placement['mesh_cost']})"
                                         if "mesh_cost" in placement else ""))
        lines += [f"    core {c['core']:>3}: {c['node']}[{c['neurons'][0]}:{c['neurons'][1]}] "
                  f"in-axons {c['input_axons']}, out-axons {c['output_axons']}, synapses "
                  f"{c['synapse_bytes']} B" for c in placement["cores"]]
    return "\n".join(lines)


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)
