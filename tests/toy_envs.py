"""A toy gymnasium task whose episodes are computed by hand in the tests: a point on a line.

x starts at a seeded uniform draw in [-1, 1]; the action u in [-3, 3] moves it, x += u; the
reward is -|x|; the episode terminates (info["is_success"] True) once |x| > 10 and is
truncated after MAX_STEPS steps. Observations: [x, steps taken / MAX_STEPS]. The vector form
(IntegratorVectorEnv) steps N of them at once, as gymnasium's vector_entry_point envs do."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv

MAX_STEPS = 5
LOW, HIGH = -3.0, 3.0


class IntegratorEnv(gym.Env):
    """One point on a line (see the module docstring)."""

    def __init__(self, limit: float = 10.0):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(LOW, HIGH, (1,), np.float32)
        self.limit = limit

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.steps = float(self.np_random.uniform(-1.0, 1.0)), 0
        return self._obs(), {}

    def step(self, action):
        self.x += float(np.clip(action[0], LOW, HIGH))
        self.steps += 1
        done = abs(self.x) > self.limit
        info = {"is_success": True} if done else {}
        return self._obs(), -abs(self.x), done, self.steps >= MAX_STEPS and not done, info

    def _obs(self):
        return np.array([self.x, self.steps / MAX_STEPS], np.float32)


class IntegratorVectorEnv(VectorEnv):
    """N IntegratorEnvs stepped at once (next-step autoreset, as gymnasium's vector envs)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, limit: float = 10.0):
        self.envs = [IntegratorEnv(limit) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._done = np.zeros(num_envs, bool)

    def reset(self, *, seed=None, options=None):
        seeds = seed if isinstance(seed, list) else [seed] * self.num_envs
        obs = [env.reset(seed=s)[0] for env, s in zip(self.envs, seeds)]
        self._done[:] = False
        return np.stack(obs), {}

    def step(self, actions):
        obs, rewards = np.zeros((self.num_envs, 2), np.float32), np.zeros(self.num_envs)
        term, trunc = np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool)
        success = np.zeros(self.num_envs, bool)
        for k, env in enumerate(self.envs):
            if self._done[k]:  # autoreset on the step after an episode ended
                obs[k] = env.reset()[0]
                self._done[k] = False
                continue
            obs[k], rewards[k], term[k], trunc[k], info = env.step(actions[k])
            success[k] = info.get("is_success", False)
            self._done[k] = term[k] or trunc[k]
        return obs, rewards, term, trunc, {"is_success": success, "_is_success": success}


def register() -> None:
    """snncompile-test/Integrator-v0: the single env with its vector form."""
    if "snncompile-test/Integrator-v0" not in gym.registry:
        gym.register("snncompile-test/Integrator-v0", entry_point=IntegratorEnv,
                     vector_entry_point=IntegratorVectorEnv)
