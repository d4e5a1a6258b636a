"""`snncompile bench train`: PPO env-steps/s of the ANN, the snnTorch SNN and the fused SNN,
of the SNN trained for loihi1 (train --target: reset to zero, integer decay, fake-quantized
synapses) on both paths, and of the stateful SNN (C = 1, sb3-contrib RecurrentPPO) on its Leaky
loop and its fused kernels.

All run on the same env and the paper's PPO settings, a few PPO iterations each (rollout
of 100 x 1000 steps, then 10 epochs of minibatches of 5000) after one warm-up iteration (numba
compilation, allocator). Each runs in a fresh Python process, so thread pools and caches of one
do not slow the next. This machine is shared and its speed drifts by tens of percent over
minutes, so the three cases run round-robin `repeats` times and each figure is the best of its
runs (every run is kept under "samples"); the ratios compare like with like."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time

from snncompile.quad.vecenv import QuadVecEnv
from snncompile.training.train import PPOSettings, make_model

TARGET = "loihi1"  # the target-faithful case: the reset to zero, the target most apart
CASES = {"ann_steps_per_s": ("ann", "fused", None),
         "snn_snntorch_steps_per_s": ("snn", "snntorch", None),
         "snn_fused_steps_per_s": ("snn", "fused", None),
         "target_snntorch_steps_per_s": ("snn", "snntorch", TARGET),
         "target_fused_steps_per_s": ("snn", "fused", TARGET),
         "stateful_snntorch_steps_per_s": ("stateful-snn", "snntorch", None),
         "stateful_fused_steps_per_s": ("stateful-snn", "fused", None)}


def steps_per_s(kind: str, cycles: int, implementation: str, iterations: int, seed: int = 0,
                settings: PPOSettings = PPOSettings(), target: str | None = None) -> float:
    """Env-steps/s of `iterations` PPO iterations after a warm-up iteration, in this process."""
    env = QuadVecEnv(settings.n_envs, seed=seed)
    model = make_model(kind, cycles, env, seed, settings, implementation, target=target)
    steps = iterations * settings.n_steps * settings.n_envs
    model.learn(settings.n_steps * settings.n_envs)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def small_settings(num_envs: int, n_steps: int) -> PPOSettings:
    """The paper's settings with another rollout (num_envs x n_steps), for a short check; the
    minibatch shrinks to the rollout when the rollout is smaller."""
    return dataclasses.replace(PPOSettings(), n_envs=num_envs, n_steps=n_steps,
                               batch_size=min(PPOSettings().batch_size, num_envs * n_steps))


def _in_subprocess(kind: str, cycles: int, implementation: str, iterations: int,
                   settings: PPOSettings, target: str | None = None) -> float:
    fields = dataclasses.asdict(settings)
    code = ("import json; from snncompile.training.bench import steps_per_s; "
            "from snncompile.training.train import PPOSettings; "
            f"print(json.dumps(steps_per_s({kind!r}, {cycles}, {implementation!r}, "
            f"{iterations}, settings=PPOSettings(**{fields!r}), target={target!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"bench train: the {kind} ({implementation}) run failed: {last}")
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


def bench_train(iterations: int = 2, cycles: int = 10, repeats: int = 2,
                settings: PPOSettings = PPOSettings()) -> dict:
    """JSON-ready dict of env-steps/s for the three policies (best of `repeats` interleaved runs)
    and their ratios."""
    from snncompile.training.policies.fused_lif import kernel_name

    samples = {key: [] for key in CASES}
    for _ in range(repeats):
        for key, (kind, implementation, target) in CASES.items():
            c = 1 if kind == "stateful-snn" else cycles  # a stateful step is one timestep
            samples[key].append(_in_subprocess(kind, c, implementation, iterations, settings,
                                               target))
    result = {"benchmark": "train", "cycles": cycles, "iterations": iterations,
              "repeats": repeats, "fused_kernels": kernel_name(), "samples": samples,
              "num_envs": settings.n_envs, "rollout_steps": settings.n_steps}
    result.update({key: max(runs) for key, runs in samples.items()})
    result["fused_over_snntorch"] = result["snn_fused_steps_per_s"] / \
        result["snn_snntorch_steps_per_s"]
    result["ann_over_fused"] = result["ann_steps_per_s"] / result["snn_fused_steps_per_s"]
    result["stateful_fused_over_snntorch"] = result["stateful_fused_steps_per_s"] / \
        result["stateful_snntorch_steps_per_s"]
    result["target_fused_over_snntorch"] = result["target_fused_steps_per_s"] / \
        result["target_snntorch_steps_per_s"]
    result["target"] = TARGET
    return result
