"""Closed-loop flights of any gymnasium task (snncompile/task.py): N seeded episodes at once.

Episode i of seed s is the env reset with seed episode_seeds(s, N)[i], so a run's first k
episodes are the k episodes of a shorter run, as for the quadcopter. The episodes run in chunks
of CHUNK envs: one batched controller call per step for all of a chunk's envs, through the env's
vector form where its registration has one (gymnasium's vector_entry_point), else by stepping
single envs in a loop. A finished env is no longer stepped (a vector env's next-step autoreset
is ignored) and its row keeps its last observation; the controller is told which are active."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snncompile.task import Task, env_actions, make_env

CHUNK = 256
SUCCESS_KEYS = ("is_success", "success")  # SB3's and gymnasium-robotics' info keys
CRASH_KEYS = ("crash", "crashed", "collision")


@dataclass(frozen=True)
class GymEpisode:
    """One finished episode: its return and length, how it ended ('terminated' or
    'time_limit'), and success / crash where the env's final info reports them (else None)."""

    episode_return: float
    length: int
    end_reason: str
    success: bool | None = None
    crashed: bool | None = None


def fly_gym(controller, task: Task, episodes: int, seed: int = 0, record_obs: int = 0,
            progress: bool = False) -> tuple[list[GymEpisode], np.ndarray]:
    """Fly `episodes` seeded episodes of `task`; returns them and up to `record_obs`
    observations seen while flying (float32, (k, obs_size))."""
    from snncompile.flight.evaluate import episode_seeds, progress_bar

    seeds = episode_seeds(seed, episodes)
    bar = progress_bar(episodes) if progress else None
    results, recorded = [], []
    for start in range(0, episodes, CHUNK):
        batch = _Batch(task, seeds[start:start + CHUNK])
        still_to_record = record_obs - sum(map(len, recorded))
        try:
            chunk_results, seen = _fly_chunk(controller, batch, still_to_record, bar)
        finally:
            batch.close()
        results += chunk_results
        recorded.append(seen)
    if bar is not None:
        bar.close()
    return results, np.concatenate(recorded)[:record_obs]


def _fly_chunk(controller, batch: "_Batch", record_obs: int, bar):
    from snncompile.flight.evaluate import ObservationRecorder, act, start_episodes

    obs = batch.reset()
    start_episodes(controller)
    n = obs.shape[0]
    active, returns, lengths = np.ones(n, bool), np.zeros(n), np.zeros(n, np.int64)
    results: list[GymEpisode | None] = [None] * n
    recorder = ObservationRecorder(record_obs)
    while active.any():
        recorder.add(obs, active)
        actions = env_actions(act(controller, obs, active), batch.low, batch.high)
        stepped, rewards, terminated, truncated, infos = batch.step(actions, active)
        returns[active] += rewards[active]
        lengths[active] += 1
        for k in np.flatnonzero(active & (terminated | truncated)):
            results[k] = _episode(returns[k], lengths[k], bool(terminated[k]), infos[k])
            active[k] = False
            if bar is not None:
                bar.update(1)
        obs[active] = stepped[active]
    return results, recorder.observations(obs.shape[1])


def _episode(total: float, length: int, terminated: bool, info: dict) -> GymEpisode:
    def flag(keys):
        found = [info[k] for k in keys if k in info]
        return bool(found[0]) if found else None

    return GymEpisode(float(total), int(length), "terminated" if terminated else "time_limit",
                      flag(SUCCESS_KEYS), flag(CRASH_KEYS))


class _Batch:
    """A chunk's envs: one vector env (the registration's vector form) or a list of envs."""

    def __init__(self, task: Task, seeds: list[int]):
        self.seeds = seeds
        self.vector = _vector_env(task, len(seeds))
        self.envs = [] if self.vector is not None else [make_env(task) for _ in seeds]
        space = (self.vector.single_action_space if self.vector is not None
                 else self.envs[0].action_space)
        self.low = space.low.astype(np.float64)
        self.high = space.high.astype(np.float64)
        self.dtype = space.dtype

    def reset(self) -> np.ndarray:
        if self.vector is not None:
            return np.asarray(self.vector.reset(seed=self.seeds)[0], np.float32).copy()
        return np.stack([np.asarray(env.reset(seed=s)[0], np.float32)
                         for env, s in zip(self.envs, self.seeds)])

    def step(self, actions: np.ndarray, active: np.ndarray):
        """(observations, rewards, terminated, truncated, infos per env) after one step of
        the active envs (inactive rows: zeros and empty infos)."""
        actions = actions.astype(self.dtype)
        if self.vector is not None:
            obs, rewards, terminated, truncated, info = self.vector.step(actions)
            return (np.asarray(obs, np.float32), np.asarray(rewards, np.float64),
                    np.asarray(terminated, bool), np.asarray(truncated, bool),
                    _split_vector_info(info, len(self.seeds)))
        n = len(self.envs)
        obs = np.zeros((n, self.envs[0].observation_space.shape[0]), np.float32)
        rewards, terminated, truncated = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
        infos = [{} for _ in range(n)]
        for k in np.flatnonzero(active):
            o, rewards[k], terminated[k], truncated[k], infos[k] = self.envs[k].step(actions[k])
            obs[k] = o
        return obs, rewards, terminated, truncated, infos

    def close(self) -> None:
        for env in ([self.vector] if self.vector is not None else self.envs):
            env.close()


def _vector_env(task: Task, n: int):
    """gymnasium's vector form of a registered env, or None where it has none."""
    import gymnasium as gym

    if task.is_quad or ":" in task.env:
        return None
    try:
        spec = gym.spec(task.env)
    except gym.error.Error:
        return None  # make_env names the problem
    if spec.vector_entry_point is None:
        return None
    make_env(task).close()  # the spaces checked once, with snncompile's errors
    return gym.make_vec(task.env, num_envs=n, vectorization_mode="vector_entry_point",
                        **task.kwargs)


def _split_vector_info(info: dict, n: int) -> list[dict]:
    """A vector env's dict of arrays (with '_key' masks) as one dict per env."""
    per_env = [{} for _ in range(n)]
    for key, values in info.items():
        if key.startswith("_"):
            continue
        mask = info.get("_" + key, np.ones(n, bool))
        for k in np.flatnonzero(mask):
            per_env[k][key] = values[k]
    return per_env


def summarize_gym(episodes: list[GymEpisode]) -> dict:
    """Return, its standard error, length; success and crash rates where the env reports them
    (an episode whose final info lacks the key counts as not successful / not crashed), and the
    groups they split: successful / unsuccessful, else crashed / successful (not crashed, the
    quadcopter's sense)."""
    from snncompile.flight.evaluate import group_returns, rate_with_se

    table = group_returns(episodes)
    table["end_reasons"] = {r: sum(e.end_reason == r for e in episodes)
                            for r in ("terminated", "time_limit")}
    for key, attr in (("success_rate", "success"), ("crash_rate", "crashed")):
        if any(getattr(e, attr) is not None for e in episodes):
            count = sum(bool(getattr(e, attr)) for e in episodes)
            table[key], table[key + "_se"] = rate_with_se(count, len(episodes))
    if "success_rate" in table:
        table["successful"] = group_returns([e for e in episodes if e.success])
        table["unsuccessful"] = group_returns([e for e in episodes if not e.success])
    elif "crash_rate" in table:
        table["crashed"] = group_returns([e for e in episodes if e.crashed])
        table["successful"] = group_returns([e for e in episodes if not e.crashed])
    return table
