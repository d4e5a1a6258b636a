"""The 5-inch quadcopter gate-racing environment (dynamics, track, gymnasium env, VecEnv)."""

import gymnasium as gym

from snncompile.quad.core import EpisodeStats, QuadBatch
from snncompile.quad.env import QuadGatesEnv
from snncompile.quad.params import NOMINAL, QuadParams

ENV_ID = "snncompile/QuadGates-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="snncompile.quad.env:QuadGatesEnv")

__all__ = ["ENV_ID", "NOMINAL", "EpisodeStats", "QuadBatch", "QuadGatesEnv", "QuadParams"]
