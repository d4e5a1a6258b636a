"""Studies over many runs: every shipped policy on every backend and target (`demo`), the
paper's cycle study (`sweep`) and the energy-aware frontier (`frontier`); the last two
resumable and able to fan out over a Ray cluster."""

from __future__ import annotations

import sys
from pathlib import Path

from snncompile.errors import SnnCompileError
from snncompile.pipeline import checked_task, file_kind

MAX_SWEEP_CYCLES = 256  # what the fused training kernels run


def demo(out="report", episodes: int = 20) -> list[Path]:
    """`snncompile demo`: every shipped policy flown on every backend and target, the report
    (out/report.md, report.json) and the pictures; returns the files written."""
    from snncompile.demo.main import demo as run_demo

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SnnCompileError(f"--out {out}: is a file; give a folder")
    return run_demo(out, episodes)


def sweep(cycles, seeds: int = 2, timesteps: int = int(2e7), out="runs/sweep",
          episodes: int = 100, *, ray: str | None = None, tau: float | None = None,
          common_hz: float = 333.0, hardware: bool = True, env: str | None = None,
          env_kwargs: str | None = None) -> list[Path]:
    """`snncompile sweep`: one SNN per cycle count in `cycles` and seed (0 .. seeds-1) trained
    (or reused) to `timesteps`, each flown at 100 Hz, at the paper's budget tau / C, at the
    rates the targets allow and at `common_hz`; the table, JSON and plot under `out`."""
    from snncompile.demo.sweep import PAPER_TAU, estimate
    from snncompile.demo.sweep import sweep as run_sweep
    from snncompile.training.train import ppo_settings

    cycles = checked_cycles(cycles)
    task = checked_task(None, env, env_kwargs)  # a bad env fails before training
    settings = ppo_settings(task)  # the sweep trains with the task's default PPO settings
    cost = estimate(cycles, seeds, int(timesteps), Path(out), settings.n_envs * settings.n_steps)
    print(f"sweep: {_cost_line(cost, task.is_quad)}; Ctrl-C stops at a checkpoint and the "
          "same command resumes", file=sys.stderr)
    return run_sweep(cycles, seeds, int(timesteps), Path(out), episodes, ray,
                     tau if tau is not None else PAPER_TAU, common_hz, hardware, task)


def checked_cycles(cycles) -> list[int]:
    """Distinct cycle counts from 1 to MAX_SWEEP_CYCLES, sorted."""
    given = list(cycles)
    unique = sorted(set(given))
    if len(unique) != len(given):
        raise SnnCompileError(f"--cycles {','.join(map(str, given))!r}: a cycle count is "
                              "given twice")
    if not unique or min(unique) < 1 or max(unique) > MAX_SWEEP_CYCLES:
        raise SnnCompileError(f"--cycles {','.join(map(str, given))!r}: cycle counts must be 1 "
                              f"to {MAX_SWEEP_CYCLES} (what the fused training kernels run)")
    return unique


def _cost_line(cost: dict, is_quad: bool) -> str:
    hours = cost["hours_on_2_cores"]
    took = f"{hours:.1f} h" if hours >= 1 else f"{hours * 60:.0f} min" if hours >= 1 / 60 \
        else "under a minute"
    runs = f"{cost['runs']} run{'s' if cost['runs'] != 1 else ''}"
    took = f": about {took} on a 2-core machine (plus the flights)" if is_quad else \
        " (no time estimate: the fitted rates are the quadcopter's)"
    return f"{runs}, {cost['steps_to_train']:,} training steps to do{took}"


def frontier(energy_weights=(0, 3e-5, 1e-4, 3e-4), *, init="examples/policies/snn_c10.zip",
             ann="examples/policies/ann.zip", cycles: int = 10, timesteps: int = int(2e7),
             out="runs", episodes: int = 100, energy_target: str | None = None,
             train: bool = True, ray: str | None = None) -> list[Path]:
    """`snncompile frontier`: `init` fine-tuned under each energy weight (W per nJ of
    `energy_target`, 0 the policy itself; resumable), each point's reward against loihi2
    energy and Cortex-M7 instructions beside the int8 `ann`; results in out/frontier. With
    `train` False, each run's last.zip is measured as it stands."""
    from snncompile.demo.frontier import Point
    from snncompile.demo.frontier import frontier as run_frontier
    from snncompile.training.energy_cost import DEFAULT_ENERGY_TARGET

    weights = _checked_weights(energy_weights)
    _check_policies(init, ann, cycles)
    out = Path(out)
    if out.exists() and not out.is_dir() or not out.resolve().parent.is_dir():
        raise SnnCompileError(f"--out {out}: give a folder (it or its parent must exist)")
    points = [Point(w, cycles, init, int(timesteps), str(out), episodes,
                    energy_target or DEFAULT_ENERGY_TARGET, train) for w in weights]
    if not train:
        missing = [p for p in points if p.weight and not (p.folder / "last.zip").is_file()]
        for point in missing:
            print(f"note: {point.folder}: no last.zip; W = {point.weight:g} left out "
                  "(--no-train)", file=sys.stderr)
        points = [p for p in points if p not in missing]
    return run_frontier(points, Path(ann), out / "frontier", ray)


def _checked_weights(energy_weights) -> list[float]:
    weights = [float(w) for w in energy_weights]
    text = ",".join(f"{w:g}" for w in weights)
    if len(set(weights)) != len(weights) or not weights or min(weights) < 0 or not all(
            w == w and w != float("inf") for w in weights):
        raise SnnCompileError(f"--energy-weights {text!r}: distinct finite weights >= 0")
    return sorted(weights)


def _check_policies(init, ann, cycles: int) -> None:
    from snncompile.training.train import check_init

    for path, flag in ((init, "--init"), (ann, "--ann")):
        if file_kind(path) != "policy":
            raise SnnCompileError(f"{flag} {path}: not a policy zip")
    check_init(init, "snn", cycles)
    try:
        check_init(ann, "ann", 1)
    except SnnCompileError as err:
        raise SnnCompileError(str(err).replace("--init", "--ann", 1)) from None


BENCH_OPTIONS = {"env": ("num_envs", "seconds"),
                 "train": ("iterations", "repeats", "num_envs", "rollout_steps"),
                 "sim": ("repeats", "no_large", "no_sanafe")}


def bench(what: str, *, num_envs: int | None = None, seconds: float | None = None,
          iterations: int | None = None, repeats: int | None = None,
          rollout_steps: int | None = None, no_large: bool = False,
          no_sanafe: bool = False) -> dict:
    """`snncompile bench`: "env" (VecEnv drone-steps/s: `num_envs` 100, `seconds` 3 a case),
    "train" (PPO env-steps/s of the ANN, snnTorch and fused SNNs: `iterations` 2, `repeats` 2,
    `num_envs` 100, `rollout_steps` 1000) or "sim" (the chip model's synaptic events/s and
    SANA-FE's: `repeats` 2; `no_large`, `no_sanafe` skip those parts). Options left None take
    those defaults; one that does not apply to `what` is refused."""
    if what not in BENCH_OPTIONS:
        raise SnnCompileError(f"bench {what!r}: one of {', '.join(BENCH_OPTIONS)}")
    given = {"num_envs": num_envs, "seconds": seconds, "iterations": iterations,
             "repeats": repeats, "rollout_steps": rollout_steps, "no_large": no_large,
             "no_sanafe": no_sanafe}
    wrong = [f"--{k.replace('_', '-')}" for k, v in given.items()
             if v not in (None, False) and k not in BENCH_OPTIONS[what]]
    if wrong:
        raise SnnCompileError(f"{', '.join(wrong)} does not apply to bench {what}")
    if seconds is not None and seconds <= 0:
        raise SnnCompileError(f"--seconds must be positive, got {seconds}")
    if what == "env":
        from snncompile.flight.bench_env import bench_env

        return bench_env(num_envs=num_envs or 100, seconds=seconds or 3.0)
    if what == "sim":
        from snncompile.backends.loihi.bench import bench_sim

        return bench_sim(repeats=repeats or 2, large=not no_large, sanafe=not no_sanafe)
    from snncompile.training import bench as bench_train

    settings = bench_train.small_settings(num_envs or 100, rollout_steps or 1000)
    return bench_train.bench_train(iterations=iterations or 2, repeats=repeats or 2,
                                   settings=settings)
