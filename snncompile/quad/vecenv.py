"""Batched stable-baselines3 VecEnv: N drones stepped by one kernel call, auto-resetting.

Each env gets its own info dict (the public env this task comes from shared one dict between
envs, which corrupted terminal_observation and TimeLimit.truncated). Finished episodes report
"episode" = {r, l, t} as VecMonitor would, so SB3 logs rollout/ep_rew_mean without a wrapper,
plus "episode_stats" with gates, speeds and the end reason.
"""

from __future__ import annotations

import time

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from snncompile.quad import dynamics as dyn
from snncompile.quad.core import QuadBatch
from snncompile.quad.env import TERMINAL_REASONS, action_space, observation_space


class QuadVecEnv(VecEnv):
    """N gate-racing drones; drone i seeded with s behaves as QuadGatesEnv reset with seed s."""

    render_mode = None  # nothing to render; read by VecEnv.__init__ through get_attr

    def __init__(self, num_envs: int, *, seed: int | None = None, **core_kwargs):
        self.core = QuadBatch(num_envs, **core_kwargs)
        super().__init__(num_envs, observation_space(), action_space())
        self._actions = np.zeros((num_envs, dyn.ACTION_SIZE))
        self._start_time = time.time()
        if seed is not None:
            self.seed(seed)

    def reset(self) -> np.ndarray:
        """Reset every drone; seeds given by seed() are used once, then cleared."""
        seeds = [np.random.default_rng(s) if s is not None else rng
                 for s, rng in zip(self._seeds, self.core.rngs)]
        self.core.seed(seeds)
        self._reset_seeds()
        self.core.reset_all()
        self.reset_infos = [{"target_gate": int(t)} for t in self.core.targets]
        return self.core.obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions (validated in step_wait, before any state changes)."""
        self._actions = actions

    def step_wait(self):
        """Step all drones, auto-reset the finished ones, return (obs, rewards, dones, infos)."""
        reasons = self.core.step(self._actions)
        rewards = self.core.rewards.astype(np.float32)
        finished = np.flatnonzero(reasons)
        infos = [{} for _ in range(self.num_envs)]
        for k in finished:
            infos[k] = self._terminal_info(k, int(reasons[k]))
        dones = reasons != dyn.RUNNING
        if finished.size:
            self.core.reset_drones(finished)
        return self.core.obs.copy(), rewards, dones, infos

    def _terminal_info(self, k: int, reason: int) -> dict:
        stats = self.core.episode_stats(k)
        return {
            "terminal_observation": self.core.obs[k].copy(),
            "TimeLimit.truncated": reason not in TERMINAL_REASONS,
            "episode": {"r": stats.episode_return, "l": stats.length,
                        "t": round(time.time() - self._start_time, 6)},
            "episode_stats": stats.as_dict(),
        }

    def close(self) -> None:
        """Nothing to release (no subprocesses)."""

    def get_attr(self, attr_name: str, indices=None) -> list:
        """Attributes of this VecEnv or else of its shared core, repeated per selected env."""
        owner = self if hasattr(type(self), attr_name) else self.core
        return [getattr(owner, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        """Refused: per-env attributes live in arrays of the core, not in env objects."""
        raise AttributeError(f"QuadVecEnv does not support set_attr({attr_name!r})")

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        """Refused: there are no per-env objects to call methods on."""
        raise AttributeError(f"QuadVecEnv has no per-env method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """No gymnasium wrappers are involved."""
        return [False for _ in self._get_indices(indices)]
