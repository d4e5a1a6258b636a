"""`snncompile bench train`: PPO env-steps/s of the ANN, the snnTorch SNN and the fused SNN.

All three run on the same env and the paper's PPO settings, a few PPO iterations each (rollout
of 100 x 1000 steps, then 10 epochs of minibatches of 5000) after one warm-up iteration (numba
compilation, allocator). Each runs in a fresh Python process, so thread pools and caches of one
do not slow the next. This machine is shared and its speed drifts by tens of percent over
minutes, so the three cases run round-robin `repeats` times and each figure is the best of its
runs (every run is kept under "samples"); the ratios compare like with like."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from snncompile.quad.vecenv import QuadVecEnv
from snncompile.training.train import PPOSettings, make_model

CASES = {"ann_steps_per_s": ("ann", "fused"), "snn_snntorch_steps_per_s": ("snn", "snntorch"),
         "snn_fused_steps_per_s": ("snn", "fused")}


def steps_per_s(kind: str, cycles: int, implementation: str, iterations: int, seed: int = 0,
                settings: PPOSettings = PPOSettings()) -> float:
    """Env-steps/s of `iterations` PPO iterations after a warm-up iteration, in this process."""
    env = QuadVecEnv(settings.n_envs, seed=seed)
    model = make_model(kind, cycles, env, seed, settings, implementation)
    steps = iterations * settings.n_steps * settings.n_envs
    model.learn(settings.n_steps * settings.n_envs)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def _in_subprocess(kind: str, cycles: int, implementation: str, iterations: int) -> float:
    code = ("import json, sys; from snncompile.bench_train import steps_per_s; "
            f"print(json.dumps(steps_per_s({kind!r}, {cycles}, {implementation!r}, "
            f"{iterations})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


def bench_train(iterations: int = 2, cycles: int = 10, repeats: int = 2) -> dict:
    """JSON-ready dict of env-steps/s for the three policies (best of `repeats` interleaved runs)
    and their ratios."""
    from snncompile.training.policies.fused_lif import kernel_name

    samples = {key: [] for key in CASES}
    for _ in range(repeats):
        for key, (kind, implementation) in CASES.items():
            samples[key].append(_in_subprocess(kind, cycles, implementation, iterations))
    result = {"benchmark": "train", "cycles": cycles, "iterations": iterations,
              "repeats": repeats, "fused_kernels": kernel_name(), "samples": samples}
    result.update({key: max(runs) for key, runs in samples.items()})
    result["fused_over_snntorch"] = result["snn_fused_steps_per_s"] / \
        result["snn_snntorch_steps_per_s"]
    result["ann_over_fused"] = result["ann_steps_per_s"] / result["snn_fused_steps_per_s"]
    return result
