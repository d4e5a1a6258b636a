"""What a graph takes as input, checked once for every backend and command: (B, in)
observations, one control step each on fresh state, or (B, T, in) streams, the state carried
over the T steps."""

from __future__ import annotations

import numpy as np

from snncompile.errors import SnnCompileError


def check_inputs(graph, inputs, source: str = "input") -> np.ndarray:
    """The inputs of a run as an array: (B, in) observations, one control step each on fresh
    state, or (B, T, in) streams, state carried over the T steps; SnnCompileError naming
    `source`, the shape and the input node otherwise."""
    x = np.asarray(inputs)
    name = graph.input_node()
    size = graph.op(name).size
    if x.ndim in (2, 3) and x.shape[-1] == size and 0 in x.shape[:-1]:
        what = "no rows" if x.shape[0] == 0 else "streams of no steps"
        raise SnnCompileError(f"{source} of shape {x.shape}: {what}: give at least one "
                              f"(B >= 1{', T >= 1' if x.ndim == 3 else ''})")
    if x.ndim not in (2, 3) or x.shape[-1] != size or 0 in x.shape:
        raise SnnCompileError(f"{source} of shape {x.shape}: the graph's input node {name!r} "
                              f"takes {size} values: give (B, {size}) observations or "
                              f"(B, T, {size}) streams")
    if x.dtype.kind not in "fiub":  # NaN and +-inf are inputs too (fixedpoint.inject)
        raise SnnCompileError(f"{source} of shape {x.shape}: holds {x.dtype} values, not "
                              "numbers")
    return x


def input_warnings(graph, x: np.ndarray) -> list[str]:
    """What a user may not have meant: 2-D rows into a graph that reads streams (each row
    then runs alone on fresh state), and non-finite values (computed, not refused: the
    integer graphs inject them as fixedpoint.inject defines, the float ones propagate them)."""
    found = []
    if graph.attrs.get("stream") and x.ndim == 2:
        found.append(f"the graph reads streams, and {x.shape} runs {x.shape[0]} independent "
                     f"inputs on fresh state; one stream of them is (1, {x.shape[0]}, "
                     f"{x.shape[1]})")
    bad = int(np.size(x) - np.count_nonzero(np.isfinite(x))) if x.dtype.kind == "f" else 0
    if bad:
        found.append(f"the inputs hold {bad} NaN or infinite values: they are computed as "
                     "given (integer graphs inject them as fixedpoint.inject defines)")
    return found
