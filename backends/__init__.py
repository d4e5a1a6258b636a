"""Backend registry: name -> "module:function" building a closed-loop controller from a graph.

Imported lazily so that a backend's own dependencies load only when it is used; an unknown
name fails loudly with the list of known ones.
"""

from __future__ import annotations

import importlib

from snncompile.errors import SnnCompileError

CONTROLLERS = {
    "numpy": "snncompile.backends.numpy_ref:make_controller",  # float64 reference
    "numpy-f32": "snncompile.backends.numpy_ref:make_float32_controller",
    "numpy-int": "snncompile.backends.numpy_ref:make_int_controller",  # integer graphs, bit-exact
}


def controller_factory(name: str):
    """The function graph -> controller registered under `name`."""
    if name not in CONTROLLERS:
        raise SnnCompileError(f"unknown backend {name!r}; known backends: {', '.join(CONTROLLERS)}")
    module, function = CONTROLLERS[name].split(":")
    return getattr(importlib.import_module(module), function)
