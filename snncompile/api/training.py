"""`train`: PPO on a task with every option resolved first (a resumed run keeps its task, PPO
settings, readout, target, timing and window), then a summary of how the run ended."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from snncompile.errors import SnnCompileError
from snncompile.pipeline import checked_task, file_kind


def train(policy: str, timesteps: int, out, *, cycles: int | None = None, seed: int = 0,
          resume: bool = False, impl: str = "fused", start: str | None = None,
          env: str | None = None, env_kwargs: str | None = None, ppo: dict | None = None,
          energy_weight: float = 0.0, energy_target: str | None = None, init=None,
          target: str | None = None, timing: str | None = None, window: str | None = None,
          readout: str | None = None) -> dict:
    """`snncompile train`: `policy` ("snn", "stateful-snn" or "ann") trained `timesteps` env
    steps into the folder `out` (checkpoints, best.zip, last.zip, train_state.json). Every
    refusal comes before any file is written. With `resume`, the run in `out` continues: left
    None, its task, PPO settings, readout, target, timing and window are the ones it was
    trained with; `cycles` and `start` must be given as it was trained (default 10, or 1 for
    the stateful SNN, and "paper"), else the run is refused naming the difference. Returns the
    summary (steps, whether it stopped early, best rollout reward, the files)."""
    from snncompile.training.train import ppo_settings
    from snncompile.training.train import train as run_ppo

    options = resolve_options(policy, timesteps, out, cycles=cycles, resume=resume,
                              start=start, env=env, env_kwargs=env_kwargs, ppo=ppo,
                              energy_weight=energy_weight, energy_target=energy_target,
                              init=init, target=target, timing=timing, window=window,
                              readout=readout)
    settings = ppo_settings(options["task"], options.pop("ppo"))
    rounding_note(settings, steps_done(out) if resume else 0, timesteps)
    started = time.monotonic()
    model = run_ppo(policy, options.pop("cycles"), timesteps, out, seed=seed, resume=resume,
                    implementation=impl, settings=settings, **options)
    return summary(model, out, timesteps, time.monotonic() - started)


def resolve_options(policy: str, timesteps: int, out, *, cycles, resume: bool, start, env,
                    env_kwargs, ppo, energy_weight, energy_target, init, target, timing,
                    window, readout) -> dict:
    """The training's keyword arguments, every refusal before any note or file."""
    from snncompile.training.energy_cost import DEFAULT_ENERGY_TARGET

    if Path(out).exists() and not Path(out).is_dir():
        raise SnnCompileError(f"--out {out}: a file; give a folder for the run")
    if policy == "ann" and cycles is not None:
        raise SnnCompileError("--cycles applies to spiking policies (the ANN runs once per step)")
    cycles = cycles or (1 if policy == "stateful-snn" else 10)
    run = resumed_run(out) if resume else None
    task = training_task(out, run, resume, env, env_kwargs, init)
    if start and not task.is_quad:
        raise SnnCompileError(f"--start applies to the quadcopter, not {task.env}")
    energy = energy_options(policy, cycles, task, energy_weight,
                            energy_target or DEFAULT_ENERGY_TARGET, init)
    chosen = {option: resumed_choice(run, policy, out, option, given, default)
              for option, given, default in (("readout", readout, "rate"),
                                             ("target", target, None),
                                             ("timing", timing, "aligned"),
                                             ("window", window, "extend"))}
    _check_choices(policy, window, **chosen)
    return dict(task=task, cycles=cycles, start=start or "paper", energy=energy,
                ppo=ppo if ppo is not None else (run or {}).get("ppo"), **chosen)


def _check_choices(policy: str, window_given, readout, target, timing, window) -> None:
    if window_given is not None and timing != "hardware":
        raise SnnCompileError(f"--window {window_given}: applies to --timing hardware")
    if readout != "rate" and policy != "stateful-snn":
        raise SnnCompileError(f"--readout {readout}: applies to --policy stateful-snn")
    if target is not None and policy != "snn":
        raise SnnCompileError(f"--target {target}: applies to --policy snn")


def rounding_note(settings, done: int, timesteps: int) -> None:
    """PPO collects whole rollouts: a budget that is not a whole number of them is said."""
    rollout = settings.n_envs * settings.n_steps
    if done < timesteps and (timesteps - done) % rollout:
        whole = done + -(-(timesteps - done) // rollout) * rollout
        print(f"note: PPO collects whole rollouts of {rollout:,} steps ({settings.n_envs} envs "
              f"x {settings.n_steps}), so --timesteps {timesteps:,} trains to {whole:,}",
              file=sys.stderr)


def summary(model, out, timesteps: int, seconds: float) -> dict:
    """How a run ended: steps done and asked, whether it stopped early, the best rollout
    reward (None before any episode finished) and the files."""
    from snncompile.training.train import best_reward_of

    state = json.loads((Path(out) / "train_state.json").read_text())
    done, best = model.num_timesteps, best_reward_of(state)
    return {"steps": done, "steps_asked": timesteps, "stopped": done < timesteps,
            "minutes_this_run": seconds / 60,
            "best_rollout_reward": None if best == float("-inf") else best,
            "best": str(Path(out) / "best.zip"), "last": str(Path(out) / "last.zip")}


def steps_done(out) -> int:
    """Steps a resumed run has done already (a damaged state is train's to name: 0 here)."""
    from snncompile.training.train import steps_done as recorded_steps

    try:
        return recorded_steps(out)
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def resumed_run(out) -> dict | None:
    """The run record (train_state.json's "run") of the run in `out`, else None."""
    state = Path(out) / "train_state.json"
    if not state.is_file():
        return None
    try:
        record = json.loads(state.read_text())
    except ValueError:
        raise SnnCompileError(f"{state}: not JSON (a damaged run)") from None
    run = record.get("run") if isinstance(record, dict) else None
    return run if isinstance(run, dict) else None


def resumed_choice(run: dict | None, policy: str, out, option: str, given, default=None):
    """An option as given, or as the resumed run of this policy recorded it; one that
    differs from the run's own is refused, naming both."""
    resumed = run or {}
    if resumed.get("policy") not in (None, policy):
        return given if given is not None else default  # train names the other policy
    recorded = resumed.get(option, default)
    if resumed and given is not None and given != recorded:
        raise SnnCompileError(f"--resume: {out} trained with --{option} {recorded}, not "
                              f"{given} (leave --{option} out to continue it)")
    return given if given is not None else recorded


def training_task(out, run: dict | None, resume: bool, env, env_kwargs, init):
    """`env`, else the task of the run resumed (`run`, its train_state.json's record) or of
    the `init` zip, else the quadcopter."""
    from snncompile.task import check_task, task_from_json

    state = Path(out) / "train_state.json"
    if env is None and resume and state.is_file():
        record = (run or {}).get("task")
        if env_kwargs is not None:
            if record is None:
                raise SnnCompileError("--env-kwargs: this run trains the quadcopter, which "
                                      "takes none")
            return checked_task(None, record["env"], env_kwargs)
        task = task_from_json(record, str(state))
        check_task(task)
        return task
    if env is None and init is not None and Path(init).is_file() \
            and file_kind(init) == "policy":  # else check_init names the problem
        return checked_task(init, env, env_kwargs)
    return checked_task(None, env, env_kwargs)


def energy_options(policy: str, cycles: int, task, weight: float, target: str, init):
    """The energy-aware term and the --init policy, checked against the task."""
    from snncompile.flight.evaluate import task_sizes
    from snncompile.training.energy_cost import DEFAULT_ENERGY_TARGET
    from snncompile.training.train import EnergyOptions, check_init

    if weight and policy != "snn":
        raise SnnCompileError("--energy-weight applies to spiking policies (--policy snn)")
    if target != DEFAULT_ENERGY_TARGET and not weight:
        raise SnnCompileError("--energy-target needs --energy-weight")
    if init is not None:
        if not Path(init).is_file():
            raise SnnCompileError(f"--init {init}: no such policy zip")
        check_init(init, policy, cycles, task_sizes(task))
    return EnergyOptions(weight, target, init)
