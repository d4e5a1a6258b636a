"""Backend registry: each backend registers a controller factory and a runner.

- controller factory: graph -> controller (observations (N, obs) -> actions (N, out)), for
  closed-loop flight;
- runner: run(graph, obs, record=("spikes", "membranes")) -> backends.result.Result, the
  uniform entry point of the conformance suite (tests/conformance) and of checks.
Entries are "module:function" strings imported lazily, so that a backend's own dependencies
load only when it is used; an unknown name fails loudly with the list of known ones.
"""

from __future__ import annotations

import importlib

from snncompile.errors import SnnCompileError

_REF = "snncompile.backends.numpy_ref"
BACKENDS = {
    # name: (controller factory, runner, what it executes)
    "numpy": (f"{_REF}:make_controller", f"{_REF}:run_float64", "any graph, float64"),
    "numpy-f32": (f"{_REF}:make_float32_controller", f"{_REF}:run_float32",
                  "any graph, float32 (the torch policies' precision)"),
    "numpy-f32-seq": (f"{_REF}:make_float32_sequential_controller",
                      f"{_REF}:run_float32_sequential",
                      "any graph, float32 in a fixed operation order (the emitted C's)"),
    "numpy-int": (f"{_REF}:make_int_controller", f"{_REF}:run_integer",
                  "integer graphs only, bit-exact fixedpoint semantics"),
    "chip": ("snncompile.backends.loihi:make_controller", "snncompile.backends.loihi:run",
             "integer graphs on the simulated mesh chip of their profile (loihi1, loihi2, "
             "spinnaker2): cores, mesh, events, energy"),
    "c": ("snncompile.backends.c.host:make_controller", "snncompile.backends.c.host:run",
          "any graph as emitted C99 (integer: numpy-int's bits; float: numpy-f32-seq's), built "
          "with the system compiler, run through ctypes"),
}


# older names, kept for scripts written before the chip model ran other families than Loihi
ALIASES = {"loihi": "chip"}
NAMES = (*BACKENDS, *ALIASES)  # what --backend accepts


def canonical(name: str) -> str:
    """The registered name of a backend given by it or by an alias."""
    return ALIASES.get(name, name)


def _resolve(name: str, index: int):
    if canonical(name) not in BACKENDS:
        raise SnnCompileError(f"unknown backend {name!r}; known backends: {', '.join(BACKENDS)}")
    module, function = BACKENDS[canonical(name)][index].split(":")
    return getattr(importlib.import_module(module), function)


def controller_factory(name: str):
    """The function graph -> controller registered under `name`."""
    return _resolve(name, 0)


def runner(name: str):
    """The function run(graph, obs, record=()) -> Result registered under `name`."""
    return _resolve(name, 1)


def run(name: str, graph, obs, record=()):
    """Run `graph` on backend `name` for a batch of observations; record spikes/membranes."""
    return runner(name)(graph, obs, record)
