"""Benchmarks: scripts with JSON output (never timed tests). Each compares inside one run."""

from __future__ import annotations

import time

import numpy as np

from snncompile.quad.env import QuadGatesEnv
from snncompile.quad.vecenv import QuadVecEnv

HOVER_ACTION = -0.544  # hover: U = 0.228 with the nominal parameters (params.py), a = 2 U - 1


def _flight_actions(rng: np.random.Generator, shape: tuple) -> np.ndarray:
    """Hover command plus noise: drones fly for a while and also crash and reset sometimes."""
    return (HOVER_ACTION + 0.3 * rng.standard_normal(shape)).astype(np.float32)


def bench_env(num_envs: int = 100, seconds: float = 3.0, seed: int = 0) -> dict:
    """Drone-steps per second of the VecEnv at N = num_envs and of the single gymnasium env."""
    rng = np.random.default_rng(seed)
    vec = QuadVecEnv(num_envs, seed=seed)
    vec.reset()
    actions = [_flight_actions(rng, (num_envs, 4)) for _ in range(64)]
    vec_rate, resets = _time_loop(lambda i: vec.step(actions[i % 64]), seconds, num_envs)
    single = QuadGatesEnv()
    single.reset(seed=seed)
    single_actions = [a[0] for a in actions]

    def single_step(i: int) -> None:
        _, _, terminated, truncated, _ = single.step(single_actions[i % 64])
        if terminated or truncated:
            single.reset()

    single_rate, _ = _time_loop(single_step, seconds, 1)
    return {"benchmark": "env", "num_envs": num_envs, "drone_steps_per_s": vec_rate,
            "single_env_steps_per_s": single_rate, "vec_over_single": vec_rate / single_rate}


def _time_loop(step, seconds: float, drones_per_step: int) -> tuple[float, int]:
    """Run step(i) for about `seconds` after a short warm-up; returns (drone-steps/s, calls)."""
    for i in range(50):
        step(i)
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(200):
            step(calls)
            calls += 1
    return calls * drones_per_step / elapsed, calls
