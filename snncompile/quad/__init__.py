"""The 5-inch quadcopter gate-racing environment (dynamics, track, gymnasium env, VecEnv).

Importing this package (which `import snncompile` does) registers the gymnasium id
`snncompile/QuadGates-v0` and loads nothing else: the env's modules (numba kernels) load
when the env is made or an attribute below is first used."""

import importlib

import gymnasium as gym

ENV_ID = "snncompile/QuadGates-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="snncompile.quad.env:QuadGatesEnv")

_LAZY = {"EpisodeStats": "snncompile.quad.core", "QuadBatch": "snncompile.quad.core",
         "QuadGatesEnv": "snncompile.quad.env", "NOMINAL": "snncompile.quad.params",
         "QuadParams": "snncompile.quad.params"}

__all__ = ["ENV_ID", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'snncompile.quad' has no attribute {name!r}")
