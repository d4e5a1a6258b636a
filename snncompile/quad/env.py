"""Single-drone gymnasium interface to the gate-racing core (id snncompile/QuadGates-v0)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from snncompile.quad import dynamics as dyn
from snncompile.quad.core import QuadBatch

TERMINAL_REASONS = (dyn.GROUND, dyn.OUT_OF_BOX, dyn.MISSED_GATE, dyn.RATE_LIMIT_HIT)


def observation_space() -> gym.spaces.Box:
    """20 unbounded float32 observations (no normalization, as in the paper)."""
    return gym.spaces.Box(-np.inf, np.inf, shape=(dyn.OBS_SIZE,), dtype=np.float32)


def action_space() -> gym.spaces.Box:
    """Four motor commands in [-1, 1]; values outside are clipped by the env."""
    return gym.spaces.Box(-1.0, 1.0, shape=(dyn.ACTION_SIZE,), dtype=np.float32)


class QuadGatesEnv(gym.Env):
    """One 5-inch quadcopter racing the figure-eight track.

    Actions outside [-1, 1] are clipped (U = (clip(a) + 1) / 2); an action of the wrong shape or
    with NaN/inf raises ValueError. Crashes, misses and the rate guard terminate; the 12 s time
    limit truncates. Domain randomization is on by default (training); evaluation turns it off.
    """

    metadata = {"render_modes": []}

    def __init__(self, *, dt: float = 0.01, substeps: int = 1, episode_seconds: float = 12.0,
                 randomize_params: bool = True, start: str = "paper"):
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.core = QuadBatch(1, dt=dt, substeps=substeps, episode_seconds=episode_seconds,
                              randomize_params=randomize_params, start=start)
        self._needs_reset = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; the generator continues unless a seed is given."""
        fresh = seed is not None or self._np_random is None
        super().reset(seed=seed)
        if fresh:  # reseeding restarts the drone's block of episode draws
            self.core.seed([self.np_random])
        self.core.reset_all()
        self._needs_reset = False
        return self.core.obs[0].copy(), {"target_gate": int(self.core.targets[0])}

    def step(self, action):
        """Advance one control step (dt seconds)."""
        if self._needs_reset:
            raise RuntimeError("QuadGatesEnv.step called before reset() or after the episode ended")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (dyn.ACTION_SIZE,):
            raise ValueError(f"action must have shape ({dyn.ACTION_SIZE},), got {action.shape}")
        reason = int(self.core.step(action[None, :])[0])
        terminated = reason in TERMINAL_REASONS
        truncated = reason == dyn.TIME_LIMIT
        info = {"target_gate": int(self.core.targets[0]), "end_reason": dyn.END_REASONS[reason]}
        if terminated or truncated:
            info["episode_stats"] = self.core.episode_stats(0).as_dict()
            self._needs_reset = True
        return (self.core.obs[0].copy(), float(self.core.rewards[0]), terminated, truncated,
                info)
