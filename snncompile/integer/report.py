"""The quantization report: static per-layer figures plus what calibration flight showed.

The run functions (float and integer interpreters) are passed in, so this module depends on no
backend; the calibration observations come from flight (flight.evaluate)."""

from __future__ import annotations

import numpy as np

from snncompile.integer.design_rules import check_design_rules
from snncompile.integer.placement import place
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import TargetProfile


def compile_integer(graph, profile: TargetProfile, obs: np.ndarray, allow_approx: dict, run):
    """quantize + design rules + report; run(graph, obs) -> Result is the interpreter to use.

    Returns (integer graph, report dict)."""
    int_graph, layers, notes = quantize(graph, profile, obs, allow_approx)
    int_graph = place(int_graph, profile)
    cores = check_design_rules(int_graph, profile)
    report = build_report(profile.name, layers, notes, cores, lambda o: run(graph, o),
                          lambda o: run(int_graph, o), obs)
    report["placement"] = int_graph.attrs["placement"]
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
    return {"target": target, "calibration_observations": int(obs.shape[0]),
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
