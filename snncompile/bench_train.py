"""`snncompile bench train`: PPO env-steps/s of the ANN, the snnTorch SNN and the fused SNN.

All three run in one process on the same env and the paper's PPO settings, a few PPO iterations
each (rollout of 100 x 1000 steps, then 10 epochs of minibatches of 5000), so the ratios
compare like with like on this machine at this moment."""

from __future__ import annotations

import time

from snncompile.quad.vecenv import QuadVecEnv
from snncompile.train import PPOSettings, make_model


def _steps_per_s(kind: str, cycles: int, implementation: str, iterations: int,
                 settings: PPOSettings, seed: int) -> float:
    env = QuadVecEnv(settings.n_envs, seed=seed)
    model = make_model(kind, cycles, env, seed, settings, implementation)
    steps = iterations * settings.n_steps * settings.n_envs
    model.learn(settings.n_steps * settings.n_envs)  # warm-up: numba compile, allocator
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def bench_train(iterations: int = 2, cycles: int = 10, seed: int = 0,
                settings: PPOSettings = PPOSettings()) -> dict:
    """JSON-ready dict of env-steps/s for the three policies and their ratios."""
    ann = _steps_per_s("ann", cycles, "fused", iterations, settings, seed)
    snn_ref = _steps_per_s("snn", cycles, "snntorch", iterations, settings, seed)
    snn_fused = _steps_per_s("snn", cycles, "fused", iterations, settings, seed)
    return {"benchmark": "train", "cycles": cycles, "iterations": iterations,
            "ann_steps_per_s": ann, "snn_snntorch_steps_per_s": snn_ref,
            "snn_fused_steps_per_s": snn_fused, "fused_over_snntorch": snn_fused / snn_ref,
            "ann_over_fused": ann / snn_fused}
