"""Closed-loop evaluation: any controller flies N episodes batched in the VecEnv core.

A controller is any callable mapping observations (N, 20) float32 to actions (N, 4); torch
policies, the numpy reference and later backends all plug in here. Metrics follow the paper's
Table 1, split into crashed and successful episodes (an episode is successful when it reaches
the time limit). Given another `task` (snncompile/task.py), the same functions fly a gymnasium
env instead (flight/gym_flight.py) and summarize the columns it has."""

from __future__ import annotations

import functools
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from snncompile.errors import SnnCompileError
from snncompile.quad import dynamics as dyn
from snncompile.quad.core import EpisodeStats, QuadBatch
from snncompile.task import QUAD, Task

Controller = Callable[[np.ndarray], np.ndarray]
CRASH_REASONS = ("ground", "out_of_box", "missed_gate", "rate_limit")


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """The env seeds of the episodes of `seed`: numpy's SeedSequence(seed) expanded into
    64-bit words, so that two seeds give unrelated episodes (seeds s and s + 1 share none) and
    the first k of N episodes are the k episodes of a shorter run. Episode i is what
    QuadGatesEnv.reset(seed=episode_seeds(seed, N)[i]) draws."""
    return [int(x) for x in np.random.SeedSequence(seed).generate_state(episodes, np.uint64)]


def fly_episodes(controller: Controller, episodes: int, seed: int = 0, randomize: bool = False,
                 start: str = "paper", record_obs: int = 0, progress: bool = False,
                 dt: float = 0.01, task: Task = QUAD,
                 until_recorded: bool = False) -> tuple[list, np.ndarray]:
    """Fly `episodes` episodes at once (drone i seeded with episode_seeds(seed, episodes)[i],
    one episode each).

    Returns the per-episode statistics and, if record_obs > 0, up to that many observations seen
    in flight (for calibration and conformance checks). A controller with a `set_active(mask)`
    method is told, before each step, which drones are still flying (chip counters count only
    those). progress=True shows a bar of finished episodes (of recorded observations where
    until_recorded ends the flight). dt: the control period (s); the
    episodes last 12 s whatever it is. Another task flies its gymnasium env (randomize, start
    and dt are the quadcopter's). until_recorded=True stops once record_obs observations are
    in (the same observations; episodes still flying then have None as their statistics)."""
    if not task.is_quad:
        from snncompile.flight.gym_flight import fly_gym

        return fly_gym(controller, task, episodes, seed, record_obs, progress)
    recording = until_recorded and record_obs > 0  # the bar counts what ends the flight
    bar = (progress_bar(record_obs, "observation", "recording") if recording else
           progress_bar(episodes)) if progress else None
    start_episodes(controller)
    core = QuadBatch(episodes, randomize_params=randomize, start=start, dt=dt)
    core.seed(episode_seeds(seed, episodes))
    obs = core.reset_all()
    active = np.ones(episodes, dtype=bool)
    results: list[EpisodeStats | None] = [None] * episodes
    recorder = ObservationRecorder(record_obs)
    while active.any():
        before = recorder.count
        recorder.add(obs, active)
        if bar is not None and recording:
            bar.update(min(recorder.count, record_obs) - min(before, record_obs))
        if until_recorded and recorder.count >= record_obs:
            break
        actions = np.asarray(act(controller, obs, active), dtype=np.float64)
        reasons = core.step(actions)
        for k in np.flatnonzero(active & (reasons != dyn.RUNNING)):
            results[k] = core.episode_stats(k)
            active[k] = False
            if bar is not None and not recording:
                bar.update(1)
        core.states[~active, 3:12] = 0.0  # parked drones: keep them numerically quiet
        core.states[~active, 0:3] = (0.0, 0.0, -1.0)
    if bar is not None:
        bar.close()
    return results, recorder.observations(dyn.OBS_SIZE)


class ObservationRecorder:
    """Up to `limit` observations of the drones (or envs) still flying, in flight order."""

    def __init__(self, limit: int):
        self.limit, self.chunks, self.count = limit, [], 0

    def add(self, obs: np.ndarray, active: np.ndarray) -> None:
        if self.count < self.limit:
            self.chunks.append(obs[active].copy())
            self.count += self.chunks[-1].shape[0]

    def observations(self, width: int) -> np.ndarray:
        if not self.chunks:
            return np.zeros((0, width), np.float32)
        return np.concatenate(self.chunks)[:self.limit]


def start_episodes(controller: Controller) -> None:
    """New episodes begin in every row: a controller that carries state (reset()) starts it
    afresh."""
    if hasattr(controller, "reset"):
        controller.reset()


def act(controller: Controller, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
    """The controller's actions for all rows; one with `set_active(mask)` is told first which
    are still flying (chip counters count only those)."""
    if hasattr(controller, "set_active"):
        controller.set_active(active.copy())
    return controller(obs.copy())


def progress_bar(total: int, unit: str = "episode", desc: str = "flying"):
    """The "flying" bar of finished episodes (the quadcopter's and any gymnasium task's), or
    the "recording" bar of observations where a flight ends once it has recorded enough."""
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, desc=desc, leave=False)


def group_returns(stats: list) -> dict:
    """Episodes, mean / std / max return and its standard error, mean length (any task)."""
    if not stats:
        return {"episodes": 0}
    r = np.array([s.episode_return for s in stats])
    # std_reward describes the episodes (population std); the standard error of the mean uses
    # the sample std, and is undefined (None) for a single episode
    sem = float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else None
    return {"episodes": len(stats), "mean_reward": float(r.mean()), "std_reward": float(r.std()),
            "sem_reward": sem, "risk_reward": risk(r),
            "max_reward": float(r.max()),
            "mean_length": float(np.mean([s.length for s in stats]))}


RISK_FRACTION = 0.05


def risk(returns: np.ndarray) -> float:
    """NeuroBench's closed-loop "risk" (BenchmarkClosedLoop, branch 2025_GC, beside the mean
    and standard deviation of the episode rewards): the mean of the worst 5 % of episode
    returns, here the worst ceil(0.05 n) of n episodes (at least one)."""
    worst = max(1, int(np.ceil(RISK_FRACTION * len(returns))))
    return float(np.sort(np.asarray(returns, dtype=np.float64))[:worst].mean())


def _group(stats: list[EpisodeStats]) -> dict:
    table = group_returns(stats)
    if stats:
        table.update(mean_speed=float(np.mean([s.mean_speed for s in stats])),
                     max_speed=float(np.max([s.max_speed for s in stats])),
                     mean_gates=float(np.mean([s.gates_passed for s in stats])))
    return table


def rate_with_se(count: int, total: int) -> tuple[float, float]:
    """A percentage and its standard error in points: a binomial proportion's (normal
    approximation: 0 at a rate of 0 or 100 %, where it says little for few episodes)."""
    rate = count / total
    return 100.0 * rate, 100.0 * float(np.sqrt(rate * (1.0 - rate) / total))


def summarize(stats: list) -> dict:
    """Table 1 metrics over all episodes plus `crashed` and `successful` groups, with the
    standard errors of the mean reward and of the crash rate (percentage points). Episodes of
    another task: summarize_gym's columns."""
    if stats and not isinstance(stats[0], EpisodeStats):
        from snncompile.flight.gym_flight import summarize_gym

        return summarize_gym(stats)
    crashed = [s for s in stats if s.end_reason in CRASH_REASONS]
    successful = [s for s in stats if s.end_reason not in CRASH_REASONS]
    table = _group(stats)
    table["crash_rate"], table["crash_rate_se"] = rate_with_se(len(crashed), len(stats))
    table["end_reasons"] = {r: sum(s.end_reason == r for s in stats)
                            for r in (*CRASH_REASONS, "time_limit")}
    table["crashed"], table["successful"] = _group(crashed), _group(successful)
    return table


def load_sb3_policy(path: str | Path, task: Task = QUAD):
    """PPO model from an SB3 zip made by `snncompile train` for `task`, with one-line errors.

    Trusted files only: SB3 unpickles parts of the zip (compile reads zips safely instead)."""
    from snncompile.training.policies import load_ppo

    path = Path(path)
    if not path.is_file():
        raise SnnCompileError(f"{path}: no such policy file")
    if not zipfile.is_zipfile(path):
        raise SnnCompileError(f"{path}: not a stable-baselines3 zip (corrupt or wrong file)")
    try:
        model = load_ppo(path)
    except Exception as err:  # SB3 raises many types for broken zips
        raise SnnCompileError(f"{path}: cannot load policy ({type(err).__name__}: {err})") from None
    _check_spaces(path, model, task)
    return model


@functools.lru_cache(maxsize=16)
def task_sizes(task: Task) -> tuple[int, int]:
    """(observation size, action size) of the task's env (made once per task)."""
    if task.is_quad:
        return dyn.OBS_SIZE, dyn.ACTION_SIZE
    from snncompile.task import make_env

    env = make_env(task)
    env.close()
    return env.observation_space.shape[0], env.action_space.shape[0]


def _check_spaces(path: Path, model, task: Task) -> None:
    obs_shape, act_shape = model.observation_space.shape, model.action_space.shape
    obs_size, act_size = task_sizes(task)
    if obs_shape != (obs_size,) or act_shape != (act_size,):
        raise SnnCompileError(f"{path}: policy expects observations {obs_shape} and actions "
                              f"{act_shape}, the env {task.env} has ({obs_size},) and "
                              f"({act_size},)")


class RecurrentTorchController:
    """Controller of a stateful policy (sb3-contrib RecurrentPPO): its network state carries
    from call to call, every row its own episode, zeroed by reset() when episodes start."""

    def __init__(self, model, deterministic: bool = True):
        self.model, self.deterministic = model, deterministic
        self.reset()

    def reset(self) -> None:
        self.state, self.starting = None, True

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        starts = np.full(len(obs), self.starting)
        actions, self.state = self.model.predict(obs, state=self.state, episode_start=starts,
                                                 deterministic=self.deterministic)
        self.starting = False
        return actions


def torch_controller(model, deterministic: bool = True) -> Controller:
    """Controller from an SB3 model (mean action when deterministic); a stateful policy's
    carries its state (RecurrentTorchController)."""
    if getattr(model.policy, "lstm_actor", None) is not None:
        return RecurrentTorchController(model, deterministic)

    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=deterministic)[0]

    return act


def calibration_observations(float_controller, episodes: int, count: int = 5000,
                             seed: int = 10_000, task: Task = QUAD,
                             progress: bool = False) -> np.ndarray:
    """Observations from flying the float graph (nominal parameters, seeds apart from eval's):
    up to `count` rows (B, in); for a controller that carries its state (a stream graph),
    whole episodes as streams (E, T, in): those lasting at least the median length T, cut to
    it (a stream's horizon bounds how far its states integrate)."""
    if hasattr(float_controller, "reset"):
        recorder = StreamRecorder(float_controller)
        fly_episodes(recorder, episodes, seed=seed, task=task, progress=progress)
        streams = recorder.streams()
        length = int(np.median([len(s) for s in streams]))
        return np.stack([s[:length] for s in streams if len(s) >= length])
    _, obs = fly_episodes(float_controller, episodes, seed=seed, record_obs=count, task=task,
                          until_recorded=True, progress=progress)
    return obs


class StreamRecorder:
    """Wraps a controller; keeps each row's observations while its episode flies."""

    def __init__(self, controller):
        self.controller, self.seen, self.active = controller, [], None

    def reset(self) -> None:
        if hasattr(self.controller, "reset"):
            self.controller.reset()
        self.seen = []

    def set_active(self, mask: np.ndarray) -> None:
        self.active = mask
        if hasattr(self.controller, "set_active"):
            self.controller.set_active(mask)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        active = np.ones(len(obs), bool) if self.active is None else self.active
        self.seen.append((obs.copy(), active.copy()))
        return self.controller(obs)

    def streams(self) -> list[np.ndarray]:
        """Each row's observations (T_row, obs) while it flew, rows that flew at all."""
        obs = np.stack([o for o, _ in self.seen], axis=1)  # (rows, T, obs)
        lengths = np.stack([a for _, a in self.seen], axis=1).sum(axis=1)
        return [obs[r, :n] for r, n in enumerate(lengths) if n]


def fly_trajectory(controller: Controller, seed: int = 0, start: str = "paper",
                   episode: int = 0):
    """Episode `episode` of fly_episodes(..., seed) flown by one drone (nominal parameters):
    positions (T, 3) NED in m, the observations it saw (T, 20), its actions (T, 4) and its
    EpisodeStats."""
    core = QuadBatch(1, randomize_params=False, start=start)
    core.seed(episode_seeds(seed, episode + 1)[episode:])  # a run's first k: a shorter run's
    obs = core.reset_all()
    positions, seen, actions = [], [], []
    while True:
        positions.append(core.states[0, 0:3].copy())
        seen.append(obs[0].copy())
        action = np.asarray(controller(obs.copy()), dtype=np.float64)
        actions.append(action[0].copy())
        if core.step(action)[0] != dyn.RUNNING:
            return np.array(positions), np.array(seen), np.array(actions), core.episode_stats(0)
