"""`snncompile bench train`: PPO env-steps/s of every kind of training, each on the snnTorch
path and on the fused kernels in the same run: the paper's SNN; the SNN trained for loihi1
(train --target: reset to zero, integer decay, fake-quantized synapses); trained for loihi2
in its hardware timing (--timing hardware: a spike reaches the next layer a timestep later, C + 2
timesteps); energy-aware (--energy-weight: the actor's spike totals priced in the loss); on
Pendulum-v1 (a gymnasium task, RL Zoo's PPO settings: batches of 64); the stateful SNN (C = 1,
sb3-contrib RecurrentPPO) on its Leaky loop and its fused kernels; and the ANN for scale.

The quadcopter cases run the paper's PPO settings (or the rollout given) for a few iterations
after one warm-up iteration (numba compilation, allocator); Pendulum runs its own settings
(rollouts of 4 x 1024, or of the shorter rollout given). Each runs in a fresh Python process,
so thread pools and caches of one do not slow the next. This machine is shared and its speed
drifts by tens of percent over minutes, so the cases run round-robin `repeats` times and each
figure is the best of its runs (every run is kept under "samples"); the ratios compare like
with like."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from dataclasses import dataclass

from stable_baselines3 import PPO

from snncompile.training.energy_aware import EnergyAwarePPO
from snncompile.training.energy_cost import DEFAULT_ENERGY_TARGET, spike_cost
from snncompile.training.train import PPOSettings, make_model

TARGET = "loihi1"  # the target-faithful case: the reset to zero, the target most apart
HARDWARE_TARGET = "loihi2"  # the hardware-timing case (a mesh chip with the subtract reset)
ENERGY_WEIGHT = 1e-4  # per nJ, as the committed energy-aware runs (examples/training)
PENDULUM = "Pendulum-v1"


@dataclass(frozen=True)
class Case:
    """One training configuration to time."""

    kind: str
    implementation: str
    target: str | None = None
    timing: str = "aligned"
    energy_weight: float = 0.0
    env: str | None = None  # a gymnasium task with its own PPO settings; None: the quadcopter


def _pair(name: str, **options) -> dict:
    return {f"{name}_snntorch_steps_per_s": Case(implementation="snntorch", **options),
            f"{name}_fused_steps_per_s": Case(implementation="fused", **options)}


CASES = {"ann_steps_per_s": Case("ann", "fused"),
         **_pair("snn", kind="snn"),
         **_pair("target", kind="snn", target=TARGET),
         **_pair("hardware", kind="snn", target=HARDWARE_TARGET, timing="hardware"),
         **_pair("energy", kind="snn", energy_weight=ENERGY_WEIGHT),
         **_pair("pendulum", kind="snn", env=PENDULUM),
         **_pair("stateful", kind="stateful-snn")}
# each pair's fused over snnTorch speed-up, under these names
RATIOS = {"fused_over_snntorch": "snn", "target_fused_over_snntorch": "target",
          "hardware_fused_over_snntorch": "hardware", "energy_fused_over_snntorch": "energy",
          "pendulum_fused_over_snntorch": "pendulum",
          "stateful_fused_over_snntorch": "stateful"}


def _model(case: Case, cycles: int, settings: PPOSettings, seed: int):
    """(model, the settings it trains with) for a case."""
    from snncompile.task import parse_task
    from snncompile.training.train import default_settings, training_env

    if case.env is not None:  # its own settings; a rollout shorter than theirs shortens theirs
        own = default_settings(parse_task(case.env))
        settings = dataclasses.replace(own, n_steps=min(own.n_steps, settings.n_steps))
    env = training_env(parse_task(case.env), settings, seed)
    model = make_model(case.kind, cycles, env, seed, settings, case.implementation,
                       target=case.target, timing=case.timing,
                       algorithm=EnergyAwarePPO if case.energy_weight else PPO)
    if case.energy_weight:
        model.configure_energy(case.energy_weight, spike_cost(
            DEFAULT_ENERGY_TARGET, model.policy.spiking_config.hidden))
    return model, settings


def steps_per_s(case: Case, cycles: int, iterations: int, seed: int = 0,
                settings: PPOSettings = PPOSettings()) -> float:
    """Env-steps/s of `iterations` PPO iterations after a warm-up iteration, in this process."""
    model, settings = _model(case, cycles, settings, seed)
    rollout = settings.n_steps * settings.n_envs
    model.learn(rollout)
    start = time.perf_counter()
    model.learn(iterations * rollout, reset_num_timesteps=False)
    return iterations * rollout / (time.perf_counter() - start)


def small_settings(num_envs: int, n_steps: int) -> PPOSettings:
    """The paper's settings with another rollout (num_envs x n_steps), for a short check; the
    minibatch shrinks to the rollout when the rollout is smaller."""
    return dataclasses.replace(PPOSettings(), n_envs=num_envs, n_steps=n_steps,
                               batch_size=min(PPOSettings().batch_size, num_envs * n_steps))


def _in_subprocess(case: Case, cycles: int, iterations: int, settings: PPOSettings) -> float:
    code = ("import json; from snncompile.training.bench import Case, steps_per_s; "
            "from snncompile.training.train import PPOSettings; "
            f"print(json.dumps(steps_per_s(Case(**{dataclasses.asdict(case)!r}), {cycles}, "
            f"{iterations}, settings=PPOSettings(**{dataclasses.asdict(settings)!r}))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"bench train: the {case.kind} ({case.implementation}) run failed: "
                           f"{last}")
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


def bench_train(iterations: int = 2, cycles: int = 10, repeats: int = 2,
                settings: PPOSettings = PPOSettings()) -> dict:
    """JSON-ready dict of env-steps/s for every case (best of `repeats` interleaved runs) and
    each pair's fused over snnTorch ratio."""
    from snncompile.training.policies.fused_lif import kernel_name

    samples = {key: [] for key in CASES}
    for _ in range(repeats):
        for key, case in CASES.items():
            c = 1 if case.kind == "stateful-snn" else cycles  # a stateful step is one timestep
            samples[key].append(_in_subprocess(case, c, iterations, settings))
    result = {"benchmark": "train", "cycles": cycles, "iterations": iterations,
              "repeats": repeats, "fused_kernels": kernel_name(), "samples": samples,
              "num_envs": settings.n_envs, "rollout_steps": settings.n_steps,
              "target": TARGET, "hardware_target": HARDWARE_TARGET,
              "energy_weight": ENERGY_WEIGHT, "pendulum": PENDULUM}
    result.update({key: max(runs) for key, runs in samples.items()})
    for ratio, name in RATIOS.items():
        result[ratio] = result[f"{name}_fused_steps_per_s"] / \
            result[f"{name}_snntorch_steps_per_s"]
    result["ann_over_fused"] = result["ann_steps_per_s"] / result["snn_fused_steps_per_s"]
    return result
