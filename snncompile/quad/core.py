"""The vectorised environment core: N drones in arrays, stepped by one compiled kernel.

Both public interfaces (the gymnasium env in env.py and the SB3 VecEnv in vecenv.py) are thin
layers over QuadBatch. Each drone owns its random generator, so drone i of a VecEnv seeded with
s and a single env seeded with s + i draw the same episodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snncompile.quad import dynamics as dyn
from snncompile.quad import reset as rst
from snncompile.quad.params import NOMINAL, QuadParams
from snncompile.quad.track import FIGURE_EIGHT


@dataclass(frozen=True)
class EpisodeStats:
    """What one finished episode did."""

    episode_return: float
    length: int
    gates_passed: int
    mean_speed: float
    max_speed: float
    end_reason: str

    def as_dict(self) -> dict:
        """Plain dict (JSON friendly)."""
        return dict(self.__dict__)


class QuadBatch:
    """N drones flying the gate track; all arrays are (N, ...) and stepped in one kernel call."""

    def __init__(self, num_drones: int, *, dt: float = 0.01, substeps: int = 1,
                 episode_seconds: float = 12.0, randomize_params: bool = True,
                 start: str = "paper", params: QuadParams = NOMINAL,
                 gates: np.ndarray = FIGURE_EIGHT):
        if start not in rst.START_MODES:
            raise ValueError(f"start mode must be one of {rst.START_MODES}, got {start!r}")
        if num_drones < 1 or dt <= 0 or substeps < 1:
            raise ValueError(f"need num_drones >= 1, dt > 0, substeps >= 1; got "
                             f"{num_drones}, {dt}, {substeps}")
        self.n, self.dt, self.substeps = num_drones, float(dt), int(substeps)
        self.max_steps = int(round(episode_seconds / dt))
        self.randomize_params, self.start = randomize_params, start
        self.nominal = params.to_vector()
        self.gates = np.ascontiguousarray(gates, dtype=np.float64)
        self.states = np.zeros((num_drones, dyn.STATE_SIZE))
        self.params = np.tile(self.nominal, (num_drones, 1))
        self.targets = np.zeros(num_drones, dtype=np.int64)
        self.steps = np.zeros(num_drones, dtype=np.int64)
        self.stats = np.zeros((num_drones, dyn.N_STATS))
        self.rewards = np.zeros(num_drones)
        self.reasons = np.zeros(num_drones, dtype=np.int64)
        self.obs = np.zeros((num_drones, dyn.OBS_SIZE), dtype=np.float32)
        self.rngs = [np.random.default_rng() for _ in range(num_drones)]
        self._draws = np.zeros((num_drones, rst.BLOCK_EPISODES, rst.ROW_SIZE))
        self._next_draw = np.full(num_drones, rst.BLOCK_EPISODES)

    def seed(self, seeds) -> None:
        """One seed (or Generator) per drone; takes effect at the next reset of that drone."""
        self.rngs = [s if isinstance(s, np.random.Generator) else np.random.default_rng(s)
                     for s in seeds]
        self._next_draw[:] = rst.BLOCK_EPISODES

    def _episode_row(self, k: int) -> np.ndarray:
        """Next row of uniforms of drone k, refilling its block from its own generator."""
        if self._next_draw[k] == rst.BLOCK_EPISODES:
            self._draws[k] = self.rngs[k].random((rst.BLOCK_EPISODES, rst.ROW_SIZE))
            self._next_draw[k] = 0
        self._next_draw[k] += 1
        return self._draws[k, self._next_draw[k] - 1]

    def reset_drones(self, indices) -> None:
        """Start a new episode for the given drones, each drawing from its own generator."""
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        rows = np.array([self._episode_row(k) for k in indices]).reshape(-1, rst.ROW_SIZE)
        rst.start_episodes(indices, rows, self.start == "gate", self.randomize_params,
                           self.nominal, self.gates, self.states, self.params, self.targets,
                           self.steps, self.stats, self.obs)

    def reset_all(self) -> np.ndarray:
        """Reset every drone; returns the observation array (N, 20), float32."""
        self.reset_drones(np.arange(self.n))
        return self.obs

    def step(self, actions) -> np.ndarray:
        """Advance all drones one control step; returns the end-reason codes (0 = running).

        Actions of shape (N, 4), finite; values outside [-1, 1] are clipped (as the paper's
        U = (clip(a) + 1) / 2). Bad input raises ValueError before any state changes."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.n, dyn.ACTION_SIZE):
            raise ValueError(f"actions must have shape ({self.n}, {dyn.ACTION_SIZE}), "
                             f"got {actions.shape}")
        bad = dyn.first_invalid_action(actions)
        if bad >= 0:
            raise ValueError(f"action of drone {bad} is not finite: {actions[bad].tolist()}")
        dyn.step_batch(self.states, self.params, actions, self.targets, self.steps, self.gates,
                       self.dt, self.substeps, self.max_steps, self.rewards, self.reasons,
                       self.obs, self.stats)
        return self.reasons

    def episode_stats(self, k: int) -> EpisodeStats:
        """Statistics of drone k's current (or just finished) episode."""
        ret, length, gates, speed_sum, speed_max = self.stats[k]
        return EpisodeStats(float(ret), int(length), int(gates),
                            float(speed_sum / max(length, 1.0)), float(speed_max),
                            dyn.END_REASONS[int(self.reasons[k])])
