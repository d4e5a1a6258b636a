"""Command-line interface: a thin layer of argument parsing over the Python API."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings

from snncompile.errors import SnnCompileError


def _print_json(data) -> None:
    print(json.dumps(data, indent=2, sort_keys=True))


def _cmd_bench(args: argparse.Namespace) -> None:
    from snncompile.flight import bench_env as bench

    _bench_options(args)
    if args.what == "env":
        result = bench.bench_env(num_envs=args.num_envs or 100, seconds=args.seconds or 3.0)
    elif args.what == "sim":
        from snncompile.backends.loihi.bench import bench_sim

        result = bench_sim(repeats=args.repeats or 2, large=not args.no_large,
                           sanafe=not args.no_sanafe)
    else:
        from snncompile.training import bench as bench_train

        settings = bench_train.small_settings(args.num_envs or 100, args.rollout_steps or 1000)
        result = bench_train.bench_train(iterations=args.iterations or 2,
                                         repeats=args.repeats or 2, settings=settings)
    if args.json:
        _print_json(result)
    else:
        for row in result.get("sanafe", {}).get("networks", ()):
            print(f"{row['network']:>44}: ours {row['ours_synops_per_s'] / 1e6:,.1f} M synaptic "
                  f"events/s, SANA-FE {row['sanafe_synops_per_s'] / 1e6:,.2f} M "
                  f"({row['speedup_vs_sanafe']:,.0f}x)")
        for key, value in result.items():
            if key not in ("samples", "shipped", "large_network", "sanafe"):
                print(f"{key:>28}: {value:,.1f}" if isinstance(value, float) else
                      f"{key:>28}: {value}")


BENCH_OPTIONS = {"env": ("num_envs", "seconds"),
                 "train": ("iterations", "repeats", "num_envs", "rollout_steps"),
                 "sim": ("repeats", "no_large", "no_sanafe")}


def _bench_options(args: argparse.Namespace) -> None:
    wrong = [f"--{k.replace('_', '-')}" for k in ("num_envs", "seconds", "iterations", "repeats",
                                                  "no_large", "no_sanafe", "rollout_steps")
             if getattr(args, k) not in (None, False) and k not in BENCH_OPTIONS[args.what]]
    if wrong:
        raise SnnCompileError(f"{', '.join(wrong)} does not apply to bench {args.what}")
    if args.seconds is not None and args.seconds <= 0:
        raise SnnCompileError(f"--seconds must be positive, got {args.seconds}")


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks with JSON output")
    p.add_argument("what", choices=["env", "train", "sim"],
                   help="env: VecEnv steps/s; train: PPO steps/s; sim: Loihi simulator synops/s")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--num-envs", type=_positive, default=None,
                   help="env: drones (100); train: parallel envs of a rollout (100)")
    p.add_argument("--rollout-steps", type=_positive, default=None,
                   help="train: steps per env per rollout (1000, the paper's)")
    p.add_argument("--seconds", type=float, default=None, help="env: seconds per case (3)")
    p.add_argument("--iterations", type=_positive, default=None,
                   help="train: PPO iterations per policy (2)")
    p.add_argument("--repeats", type=_positive, default=None,
                   help="train, sim: interleaved runs per case, best kept (2)")
    p.add_argument("--no-large", action="store_true",
                   help="sim: skip the large synthetic network")
    p.add_argument("--no-sanafe", action="store_true",
                   help="sim: skip SANA-FE against the chip model on three networks")
    p.set_defaults(func=_cmd_bench)

def _cmd_train(args: argparse.Namespace) -> None:
    from pathlib import Path

    from snncompile.task import json_object
    from snncompile.training.train import ppo_settings, train

    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise SnnCompileError(f"--out {args.out}: a file; give a folder for the run")
    if args.policy == "ann" and args.cycles is not None:
        raise SnnCompileError("--cycles applies to spiking policies (the ANN runs once per step)")
    args.cycles = args.cycles or (1 if args.policy == "stateful-snn" else 10)
    task = _train_task(args)
    _quad_only(args, task, "--start")
    energy = _energy_options(args, task)  # every refusal before any note or file
    readout, target = _resumed_choice(args, "readout", "rate"), _resumed_choice(args, "target")
    timing = _resumed_choice(args, "timing", "aligned")
    window = _resumed_choice(args, "window", "extend")
    if args.window is not None and timing != "hardware":
        raise SnnCompileError(f"--window {args.window}: applies to --timing hardware")
    if readout != "rate" and args.policy != "stateful-snn":
        raise SnnCompileError(f"--readout {readout}: applies to --policy stateful-snn")
    if target is not None and args.policy != "snn":
        raise SnnCompileError(f"--target {target}: applies to --policy snn")
    settings = ppo_settings(task, json_object(args.ppo, "--ppo") if args.ppo is not None
                            else _resumed_ppo(args))

    rollout, done = settings.n_envs * settings.n_steps, _steps_done(args)
    if done < args.timesteps and (args.timesteps - done) % rollout:
        whole = done + -(-(args.timesteps - done) // rollout) * rollout
        print(f"note: PPO collects whole rollouts of {rollout:,} steps ({settings.n_envs} envs "
              f"x {settings.n_steps}), so --timesteps {args.timesteps:,} trains to {whole:,}",
              file=sys.stderr)
    started = time.monotonic()
    model = train(args.policy, args.cycles, args.timesteps, args.out, seed=args.seed,
                  resume=args.resume, implementation=args.impl, start=args.start or "paper",
                  energy=energy, settings=settings, task=task, readout=readout,
                  target=target, timing=timing, window=window)
    return _train_summary(args, model, time.monotonic() - started)


def _train_summary(args: argparse.Namespace, model, seconds: float) -> int:
    """What a run ended with: where best.zip is and its reward; 130 when it was stopped."""
    from pathlib import Path

    from snncompile.training.train import best_reward_of

    state = json.loads((Path(args.out) / "train_state.json").read_text())
    done, best = model.num_timesteps, best_reward_of(state)
    best_text = f"best rollout reward {best:.2f} in {Path(args.out) / 'best.zip'}" \
        if best != float("-inf") else "no episode finished yet (no best.zip)"
    if args.json:
        print(json.dumps({"steps": done, "steps_asked": args.timesteps,
                          "stopped": done < args.timesteps, "minutes_this_run": seconds / 60,
                          "best_rollout_reward": None if best == float("-inf") else best,
                          "best": str(Path(args.out) / "best.zip"),
                          "last": str(Path(args.out) / "last.zip")}, indent=2))
    if done < args.timesteps:
        print(f"stopped at {done:,} of {args.timesteps:,} steps; {best_text}; checkpoint "
              f"{Path(args.out) / 'last.zip'}: run the same command with --resume to continue",
              file=sys.stderr)
        return 130
    if not args.json:
        print(f"trained to {done:,} steps ({seconds / 60:.1f} min this run); {best_text}")
    return 0


def _steps_done(args: argparse.Namespace) -> int:
    """Steps a run resumed has done already (0 for a new run; a damaged state is train's to
    name)."""
    from snncompile.training.train import steps_done

    try:
        return steps_done(args.out) if args.resume else 0
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _resumed_ppo(args: argparse.Namespace) -> dict | None:
    """A resumed run without --ppo keeps the PPO settings it was trained with (its
    train_state.json), as it keeps its task."""
    return (_resumed_run(args) or {}).get("ppo")


def _resumed_choice(args: argparse.Namespace, option: str, default=None):
    """--readout / --target as given, or as the resumed run of this policy recorded it; one
    that differs from the run's own is refused here, naming both."""
    resumed = _resumed_run(args) or {}
    if resumed.get("policy") not in (None, args.policy):
        return getattr(args, option) or default  # _check_same_run names the policy
    recorded, given = resumed.get(option, default), getattr(args, option)
    if resumed and given is not None and given != recorded:
        raise SnnCompileError(f"--resume: {args.out} trained with --{option} {recorded}, not "
                              f"{given} (leave --{option} out to continue it)")
    return given if given is not None else recorded


def _resumed_run(args: argparse.Namespace) -> dict | None:
    """The run record (train_state.json's "run") of the run --resume continues, else None."""
    from pathlib import Path

    state = Path(args.out) / "train_state.json"
    if not (args.resume and state.is_file()):
        return None
    try:
        record = json.loads(state.read_text())
    except ValueError:
        raise SnnCompileError(f"{state}: not JSON (a damaged run)") from None
    run = record.get("run") if isinstance(record, dict) else None
    return run if isinstance(run, dict) else None


def _train_task(args: argparse.Namespace):
    """--env, else the task of the run resumed (its train_state.json) or of the --init zip,
    else the quadcopter."""
    from pathlib import Path

    from snncompile.task import check_task, task_from_json

    state = Path(args.out) / "train_state.json"
    if args.env is None and args.resume and state.is_file():
        try:
            record = json.loads(state.read_text()).get("run", {}).get("task")
        except ValueError:
            raise SnnCompileError(f"{state}: not JSON (a damaged run)") from None
        if args.env_kwargs is not None:
            if record is None:
                raise SnnCompileError("--env-kwargs: this run trains the quadcopter, which "
                                      "takes none")
            args.env = record["env"]
            return _task(args)
        task = task_from_json(record, str(state))
        check_task(task)
        return task
    if args.env is None and args.init is not None and Path(args.init).is_file() \
            and _file_kind(args.init) == "policy":  # else check_init names the problem
        return _task(args, args.init)
    return _task(args)


def _energy_options(args: argparse.Namespace, task):
    from pathlib import Path

    from snncompile.flight.evaluate import task_sizes
    from snncompile.training.energy_cost import DEFAULT_ENERGY_TARGET
    from snncompile.training.train import EnergyOptions, check_init

    if args.energy_weight and args.policy != "snn":
        raise SnnCompileError("--energy-weight applies to spiking policies (--policy snn)")
    if args.energy_target != DEFAULT_ENERGY_TARGET and not args.energy_weight:
        raise SnnCompileError("--energy-target needs --energy-weight")
    if args.init is not None:
        if not Path(args.init).is_file():
            raise SnnCompileError(f"--init {args.init}: no such policy zip")
        check_init(args.init, args.policy, args.cycles, task_sizes(task))
    return EnergyOptions(args.energy_weight, args.energy_target, args.init)


def _add_train(sub) -> None:
    from snncompile.training.energy_cost import DEFAULT_ENERGY_TARGET, energy_targets
    from snncompile.training.target import trainable_targets

    p = sub.add_parser("train", help="PPO training with the paper's settings")
    p.add_argument("--policy", choices=["snn", "stateful-snn", "ann"], required=True,
                   help="spiking actor-critic (snnTorch LIF, membranes zeroed every step), a "
                        "stateful spiking actor (membranes carried across steps, reset at "
                        "episode starts; sb3-contrib RecurrentPPO) or the paper's ANN baseline")
    p.add_argument("--cycles", type=_cycles, default=None,
                   help="SNN cycles per control step (10; stateful: 1)")
    p.add_argument("--timesteps", type=_positive_steps, required=True,
                   help="total env steps, e.g. 2e7")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=_non_negative, default=0, help="PPO and environment seed")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.zip")
    p.add_argument("--impl", choices=["fused", "snntorch"], default="fused",
                   help="SNN forward pass: fused (fast; the same numbers as snnTorch up to a "
                        "spike flip within 1e-5 of threshold, `check` measures it) or "
                        "snnTorch's Leaky")
    p.add_argument("--start", choices=["paper", "gate"], default=None,
                   help="quadcopter: episode start mode (paper, the default: the paper's wide "
                        "box)")
    _add_env_options(p, "the task of the run resumed or of --init, else the quadcopter")
    p.add_argument("--ppo", default=None, metavar="JSON",
                   help="PPO settings to override, e.g. '{\"learning_rate\": 3e-4}' (defaults: "
                        "the paper's for the quadcopter, RL Zoo's Pendulum-v1 PPO otherwise; "
                        "a resumed run keeps its own)")
    p.add_argument("--energy-weight", type=_non_negative_float, default=0.0,
                   help="W: add W x the actor's estimated cost per inference (nJ) on "
                        "--energy-target to the PPO loss (0: off)")
    p.add_argument("--energy-target", choices=energy_targets(), default=DEFAULT_ENERGY_TARGET,
                   help="the target whose event costs price the spikes")
    p.add_argument("--init", default=None,
                   help="start from this policy zip's parameters (e.g. a shipped policy)")
    p.add_argument("--target", choices=trainable_targets(), default=None,
                   help="snn: train for this chip, under its reset (loihi1: to zero), its "
                        "integer decay and its weight grid for layers 2 and 3 (fake-quantized, "
                        "straight-through gradients), so that compiling for it adds no "
                        "approximation; a resumed run keeps its own")
    p.add_argument("--timing", choices=["aligned", "hardware"], default=None,
                   help="with --target a mesh chip: train in its hardware timing too (a spike "
                        "reaches the next layer one timestep later, as `eval --backend chip "
                        "--timing hardware` flies it); default aligned; a resumed run keeps "
                        "its own")
    p.add_argument("--window", choices=["extend", "truncate"], default=None,
                   help="--timing hardware: C + 2 timesteps with the rate over the last C "
                        "(extend, the default) or C timesteps (truncate)")
    p.add_argument("--readout", choices=["rate", "li"], default=None,
                   help="stateful-snn: what feeds the action head, the last layer's spike rate "
                        "(default) or a leaky integrator of its spikes (r = 0.8 r + 0.2 s, "
                        "carried across steps; smoother actions at C = 1); a resumed run keeps "
                        "its own")
    p.add_argument("--json", action="store_true", help="print the run's summary as JSON")
    p.set_defaults(func=lambda a: _cmd_train(_as_int_steps(a)))


def _as_int_steps(args: argparse.Namespace) -> argparse.Namespace:
    args.timesteps = int(args.timesteps)
    return args


MAX_STEPS = 1e11  # far beyond any run (the paper trained 1.5e8): a typo, not a budget


def _positive_steps(text: str) -> float:
    """argparse type: a positive whole number of steps, written 20000000 or 2e7."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of steps, got {text!r}") from None
    if not math.isfinite(value) or value < 1 or value != int(value):
        raise argparse.ArgumentTypeError(f"must be a positive whole number, got {text}")
    if value > MAX_STEPS:
        raise argparse.ArgumentTypeError(f"{text} steps is beyond {MAX_STEPS:.0e} (the paper "
                                         "trained 1.5e8)")
    return value


def _positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (a rate, a budget)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _a(word: str) -> str:
    """The word with its indefinite article."""
    return ("an " if word[:1] in "aeiou" else "a ") + word


def _non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0 (a weight)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


SEED_HELP = "seed of the episodes (drawn from numpy's SeedSequence(seed))"


def _add_env_options(p, default: str = "the file's own task, else the quadcopter") -> None:
    p.add_argument("--env", default=None, metavar="ID",
                   help="a gymnasium env with Box observations and actions: a registered id "
                        "(Pendulum-v1), module:Class (importable), or quad for the quadcopter "
                        f"(default: {default})")
    p.add_argument("--env-kwargs", default=None, metavar="JSON",
                   help="keyword arguments for the env, a JSON object")


def _task(args: argparse.Namespace, path: str | None = None, graph=None):
    """The task of --env / --env-kwargs, else the one `path` records, else the quadcopter;
    its env made, reset and stepped once (a refusal names the file the task came from)."""
    from snncompile.api import task_of
    from snncompile.task import check_task, parse_task

    if path is None:
        task = parse_task(args.env, args.env_kwargs)
    else:
        task = task_of(path, args.env, args.env_kwargs, graph)
    try:
        check_task(task)
    except SnnCompileError as err:
        if path is None or args.env is not None:
            raise
        raise SnnCompileError(f"{path}: its recorded task: {err}") from None
    return task


def _quad_only(args: argparse.Namespace, task, *flags: str) -> None:
    """--dr and --start shape the quadcopter's episodes; other tasks refuse them."""
    given = [f for f in flags if getattr(args, f.lstrip("-").replace("-", "_"), None)]
    if given and not task.is_quad:
        raise SnnCompileError(f"{', '.join(given)} applies to the quadcopter, not {task.env}")


def _deterministic(args: argparse.Namespace) -> bool:
    """--deterministic (the default) or --stochastic; neither given leaves the attribute unset."""
    return getattr(args, "deterministic", True)


def _controller(args: argparse.Namespace, graph=None, task=None):
    """Torch policy (SB3 zip) or a compiled graph (`graph`, else loaded) on a backend, for
    `task` (else the file's)."""
    task = task if task is not None else _task(args, args.policy, graph)
    from snncompile.flight.evaluate import load_sb3_policy, torch_controller

    chip_options = {"timing": args.timing, "window": args.window,
                    "readout": getattr(args, "readout", None)}
    given = [f"--{k}" for k, v in chip_options.items() if v is not None]
    given += ["--energy-table"] if args.energy_table else []
    if args.window is not None and args.timing != "hardware":
        raise SnnCompileError("--window applies to --timing hardware")
    if args.backend in (None, "torch") and _file_kind(args.policy) == "policy":
        if given:
            raise SnnCompileError(f"{', '.join(given)} applies to --backend chip only")
        if not _deterministic(args):
            import torch

            torch.manual_seed(args.seed)
        return (torch_controller(load_sb3_policy(args.policy, task), _deterministic(args)),
                "torch")
    if args.backend == "torch":
        raise SnnCompileError(f"{args.policy}: --backend torch needs a policy zip")
    if not _deterministic(args):
        raise SnnCompileError("--stochastic needs the torch policy (graphs output mean actions)")
    from snncompile import backends

    graph = graph if graph is not None else _load_graph(args.policy)
    name = args.backend or "numpy"
    _check_sizes(args.policy, graph, task, "flying")
    if backends.canonical(name) != "chip":
        if given:
            raise SnnCompileError(f"{', '.join(given)} applies to --backend chip only")
        return backends.controller_factory(name)(graph), name
    options = {k: v for k, v in chip_options.items() if v is not None}
    from snncompile.integer.energy import DETAILED

    if args.energy_table == DETAILED:  # each message timed: the Python model runs
        options["detailed_timing"] = True
    controller = backends.controller_factory(name)(graph, **options)
    if args.energy_table:  # refused before flying, not after
        controller.report(args.energy_table)
    return controller, name


def _check_sizes(path: str, graph, task, doing: str, instead: str = "") -> None:
    """The graph maps the task's observations to its actions."""
    from snncompile.flight.evaluate import task_sizes

    sizes = (graph.op(graph.input_node()).size, graph.op(graph.output_node()).size)
    wanted = task_sizes(task)
    if sizes != wanted:
        raise SnnCompileError(f"{path}: graph maps {sizes[0]} inputs to {sizes[1]} outputs "
                              f"({graph.output_node()!r}); {doing} {task.env} needs "
                              f"{wanted[0]} -> {wanted[1]}{instead}")


def _file_kind(path: str) -> str:
    from snncompile.api import file_kind

    return file_kind(path)


def _load_graph(path: str):
    from snncompile.api import load_graph

    return load_graph(path)


def _output(path: str, *inputs: str):
    """The output path, refused before any work when it cannot be written as asked."""
    from pathlib import Path

    out = Path(path)
    if out.is_dir():
        raise SnnCompileError(f"-o {out}: is a directory; give a file name")
    if not out.parent.is_dir():
        raise SnnCompileError(f"-o {out}: folder {out.parent} does not exist")
    for given in inputs:
        if Path(given).resolve() == out.resolve():
            raise SnnCompileError(f"-o {out}: would overwrite the input {given}")
    return out


def _whole_number(text: str) -> int | None:
    """A whole number written 1000 or 1e3 (as --timesteps takes it), else None."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        number = float(text)
    except ValueError:
        return None
    return int(number) if math.isfinite(number) and number == int(number) else None


def _integer_at_least(minimum: int, label: str, maximum: int | None = None, why: str = ""):
    """argparse type: an integer >= minimum (1000 or 1e3), at most `maximum` (`why`); the
    message says `label`."""
    def parse(text: str) -> int:
        value = _whole_number(text)
        if value is None:
            raise argparse.ArgumentTypeError(f"must be a {label} integer, got {text!r}")
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be a {label} integer, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:,} ({why}), got {text}")
        return value

    return parse


_non_negative = _integer_at_least(0, "non-negative")
_positive = _integer_at_least(1, "positive")
_cycles = _integer_at_least(1, "positive", 4096, "cycles per control step")
_episodes = _integer_at_least(1, "positive", 1_000_000, "episodes")


def _fly(args: argparse.Namespace, controller, backend: str, task) -> dict:
    from snncompile.flight.evaluate import fly_episodes, summarize

    stats, _ = fly_episodes(controller, args.episodes, seed=args.seed, randomize=args.dr,
                            start=args.start or "paper", progress=not args.json, task=task)
    table = summarize(stats)
    table.update(policy=str(args.policy), backend=backend, seed=args.seed,
                 deterministic=_deterministic(args))
    if task.is_quad:
        table.update(domain_randomization=args.dr, start=args.start or "paper")
    else:
        table.update(env=task.env, env_kwargs=task.kwargs)
    if hasattr(controller, "report"):
        table["hardware"] = controller.report(args.energy_table)
    return table


def _cmd_eval(args: argparse.Namespace) -> None:
    task = _task(args, args.policy)
    _quad_only(args, task, "--dr", "--start")  # before any compile or flight
    controller, backend = _controller(args, task=task)
    table = _fly(args, controller, backend, task)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        _print_table(table)
        if "hardware" in table:
            print(_hardware_summary(table["hardware"]))


def _table_label(hw: dict) -> str:
    """", estimate" for an estimated table; for one measured on another chip, which."""
    e = hw["energy"]
    if hw["target"] not in e["describes"]:
        return f", measured for {', '.join(e['describes'])}: an estimate for {hw['target']}"
    return ", estimate" if e["estimate"] else ""


def _hardware_summary(hw: dict, unit: str = "inference") -> str:
    """One line of a chip run's figures, per `unit` (an inference, or a stream's timestep:
    then its C chip timesteps are said as such)."""
    e = hw["energy"]
    outputs = "outputs on chip" if hw["readout"] == "chip" else "outputs read by the host"
    if hw.get("event_inputs") == "chip":
        outputs += ", input events from generator cores"
    steps = f"{hw['timesteps_per_inference']} " + \
        ("timesteps" if unit == "inference" else "chip timestep(s) each")
    return (f"{hw['target']} ({hw['timing']} timing, {outputs}, "
            f"{hw['cores_used']} cores, {steps}): per {unit} "
            f"{hw['energy_per_inference_j'] * 1e9:.2f} nJ ({e['table']}{_table_label(hw)}), "
            f"{hw['latency_per_inference_s'] * 1e6:.2f} us, "
            f"{_count(hw['synops_per_inference'])} synops, "
            f"{_count(hw['spikes_per_inference'])} spikes, "
            f"{_count(hw['hops_per_inference'])} hops; Loihi 1 shortcut (synops x 23.6 pJ) "
            f"{e['shortcut_energy_j'] * 1e9:.2f} nJ")


def _count(x: float) -> str:
    """A mean count: whole above 10, else three significant digits (0.004 spikes, not 0)."""
    return f"{x:.0f}" if x >= 10 or x == 0 else f"{x:.3g}"


class _Lockstep:
    """Flies the chip's actions and checks each step against numpy-int, bit for bit."""

    def __init__(self, chip, reference):
        self.chip, self.reference = chip, reference
        self.steps, self.mismatched = 0, 0
        self.report = chip.report

    def reset(self) -> None:
        """New episodes: controllers that carry state start afresh, both."""
        for controller in (self.chip, self.reference):
            if hasattr(controller, "reset"):
                controller.reset()

    def set_active(self, mask) -> None:
        self.chip.set_active(mask)
        self.mask = mask

    def __call__(self, obs):
        import numpy as np

        actions = self.chip(obs)
        rows = self.mask if hasattr(self, "mask") else slice(None)
        if hasattr(self.reference, "reset"):  # carried state: every row steps, as the chip's
            expected = self.reference(obs)[rows]
        else:
            expected = self.reference(obs[rows])
        self.steps += expected.shape[0]
        # bit patterns, widened to float64 first (exact): a float32 head's actions compare too
        bits = lambda a: np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)  # noqa: E731
        self.mismatched += int((bits(actions[rows]) != bits(expected)).any(axis=1).sum())
        return actions


def _cmd_simulate(args: argparse.Namespace) -> int:
    from snncompile import backends

    args.backend = "chip"
    if args.input is not None:
        return _simulate_inputs(args)
    if args.event_inputs:
        raise SnnCompileError("--event-inputs applies to --input runs (streams of events)")
    args.episodes = 100 if args.episodes is None else args.episodes
    args.seed = 0 if args.seed is None else args.seed
    if args.verify and args.timing == "hardware":
        raise SnnCompileError("--verify compares aligned timing with numpy-int; hardware timing "
                              "delays every layer hop, so its actions differ by design")
    if args.window is not None and args.timing != "hardware":  # before any compile
        raise SnnCompileError("--window applies to --timing hardware")
    if _file_kind(args.policy) != "policy":  # a graph of another chip: said before the env
        from snncompile.backends.loihi import profile_of

        profile_of(_load_graph(args.policy))
    task = _task(args, args.policy)
    _quad_only(args, task, "--dr", "--start")
    graph = _simulated_graph(args, task)
    controller, _ = _controller(args, graph, task)
    if args.verify:
        controller = _Lockstep(controller, backends.controller_factory("numpy-int")(graph))
    table = _fly(args, controller, "chip", task)
    hw = table.pop("hardware")
    summary = {k: hw[k] for k in ("energy_per_inference_j", "latency_per_inference_s",
                                  "synops_per_inference", "spikes_per_inference",
                                  "neuron_updates_per_inference", "cores_used",
                                  "hops_per_inference")}
    summary.update(flight=table, hardware=hw)
    failed = False
    if args.verify:
        failed = controller.mismatched > 0
        summary["verify"] = {"against": "numpy-int", "steps": controller.steps,
                             "mismatched_steps": controller.mismatched,
                             "verdict": "FAIL" if failed else "PASS"}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_table(table)
        print(_hardware_summary(hw))
        if args.verify:
            v = summary["verify"]
            print(f"{v['verdict']}: {v['steps'] - v['mismatched_steps']} of {v['steps']} "
                  f"{'drone' if task.is_quad else 'env'}-steps bit-identical to numpy-int")
    return 1 if failed else 0


def _simulate_inputs(args: argparse.Namespace) -> int:
    """simulate --input: the graph on the chip model over given inputs, no env: (B, in)
    observations (one inference each) or (B, T, in) streams (one inference per timestep,
    the state carried); counters, energy and latency per inference and per stream."""
    from snncompile.api import load_array, result_cost
    from snncompile.backends import run
    from snncompile.backends.loihi import profile_of
    from snncompile.backends.loihi.chip import event_sources
    from snncompile.backends.loihi.sim import Simulator
    from snncompile.backends.result import check_inputs, input_warnings

    flight_only = {"--episodes": args.episodes is not None, "--seed": args.seed is not None,
                   "--dr": args.dr, "--start": args.start, "--env": args.env,
                   "--env-kwargs": args.env_kwargs, "--target": args.target}
    given = [name for name, value in flight_only.items() if value]
    if given:
        verb = "apply" if len(given) > 1 else "applies"
        raise SnnCompileError(f"{', '.join(given)} {verb} to flight; --input runs the graph on "
                              "the given inputs")
    if args.verify and args.timing == "hardware":
        raise SnnCompileError("--verify compares aligned timing with numpy-int; hardware timing "
                              "delays every layer hop, so its outputs differ by design")
    if _file_kind(args.policy) == "policy":
        raise SnnCompileError(f"{args.policy}: --input runs a compiled graph; compile the policy "
                              "first (snncompile compile POLICY --target CHIP -o G.snn)")
    graph = _load_graph(args.policy)
    if args.event_inputs and not event_sources(graph):
        raise SnnCompileError(f"{args.policy}: --event-inputs applies to a graph whose input "
                              "events feed a convolution")
    source = f"--input {args.input}"
    inputs = check_inputs(graph, load_array(args.input, "--input"), source)
    for message in input_warnings(graph, inputs):
        warnings.warn(f"{source}: {message}", stacklevel=2)
    if args.window is not None and (args.timing != "hardware" or inputs.ndim == 3):
        raise SnnCompileError("--window applies to --timing hardware on observations (B, in); "
                              "a stream runs C timesteps per input")
    from snncompile.integer.energy import DETAILED

    sim = Simulator(graph, profile_of(graph), args.timing or "aligned", args.window or "extend",
                    args.readout or "host", detailed_timing=args.energy_table == DETAILED,
                    event_inputs=args.event_inputs or "host")
    result = sim.run(inputs, ())
    hw = result_cost(graph, result, args.energy_table)
    steps = inputs.shape[1] if inputs.ndim == 3 else 1
    summary = {"inputs_shape": list(inputs.shape), "inferences": hw["inferences"],
               "energy_per_inference_j": hw["energy_per_inference_j"],
               "latency_per_inference_s": hw["latency_per_inference_s"],
               "energy_per_stream_j": hw["energy_per_inference_j"] * steps,
               "latency_per_stream_s": hw["latency_per_inference_s"] * steps, "hardware": hw}
    failed = False
    if args.verify:
        same = result.outputs == run("numpy-int", graph, inputs).outputs
        rows = same.reshape(len(inputs), -1).all(axis=1)
        failed = not rows.all()
        summary["verify"] = {"against": "numpy-int", "mismatched_inputs": int((~rows).sum()),
                             "verdict": "FAIL" if failed else "PASS"}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 1 if failed else 0
    unit = "timestep" if inputs.ndim == 3 else "input"
    print(f"{inputs.shape[0]} {'streams' if inputs.ndim == 3 else 'inputs'}"
          + (f" of {steps} timesteps (state carried)" if inputs.ndim == 3 else ""))
    print(_hardware_summary(hw, unit))
    if inputs.ndim == 3:
        print(f"per stream: {summary['energy_per_stream_j'] * 1e9:.2f} nJ, "
              f"{summary['latency_per_stream_s'] * 1e6:.2f} us")
    if args.verify:
        v = summary["verify"]
        print(f"{v['verdict']}: {len(inputs) - v['mismatched_inputs']} of {len(inputs)} "
              f"{unit.replace('timestep', 'stream')}s bit-identical to numpy-int")
    return 1 if failed else 0


def _print_table(table: dict) -> None:
    """The metrics the task has (return and length always; the quadcopter's speeds and gates;
    the groups and rates of the episodes' crashes or successes where they report them)."""
    keys = [k for k in ("episodes", "mean_reward", "sem_reward", "std_reward", "risk_reward",
                        "max_reward",
                        "mean_length", "mean_speed", "max_speed", "mean_gates") if k in table]
    groups = [g for g in ("crashed", "successful", "unsuccessful") if g in table]
    print(f"{'':>12} {'all':>10} " + " ".join(f"{g:>10}" for g in groups))
    for key in keys:
        row = [table.get(key)] + [table[g].get(key) for g in groups]
        print(f"{key:>12} " + " ".join(f"{v:>10.2f}" if v is not None else f"{'-':>10}"
                                         for v in row))
    for key, label in (("crash_rate", "crash rate"), ("success_rate", "success rate")):
        if key in table:
            print(f"{label:>12} {table[key]:>9.1f}% +- {table[key + '_se']:.1f} "
                  "(standard error, normal approximation; sem_reward: the mean reward's)")
    if "crash_rate" not in table and "success_rate" not in table:
        print(f"{'ended':>12} {table['end_reasons']} (the env reports no success or crash)")


def _add_eval(sub) -> None:
    p = sub.add_parser("eval", help="fly a policy N episodes, Table 1 metrics")
    p.add_argument("policy", help="SB3 .zip from `snncompile train`, or a compiled .snn graph")
    from snncompile.backends import BACKENDS

    p.add_argument("--backend", default=None, metavar="{torch," + ",".join(BACKENDS) + "}",
                   help="torch (zips only; their default) or a backend for graphs "
                        "(default for graphs: numpy; loihi: the old name of chip)")
    p.add_argument("--episodes", type=_episodes, default=1000, help="episodes to fly")
    p.add_argument("--seed", type=_non_negative, default=0, help=SEED_HELP)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--deterministic", dest="deterministic", action="store_true",
                       default=argparse.SUPPRESS, help="fly the policy's mean action (default)")
    group.add_argument("--stochastic", dest="deterministic", action="store_false",
                       default=argparse.SUPPRESS,
                       help="sample actions from the PPO policy's distribution")
    p.add_argument("--dr", action="store_true", help="quadcopter: domain randomization on")
    p.add_argument("--start", choices=["paper", "gate"], default=None,
                   help="quadcopter: episode start, the paper's wide box (default) or in front "
                        "of a gate")
    _add_env_options(p)
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    _add_chip_options(p)
    p.set_defaults(func=_cmd_eval)


def _add_chip_options(p) -> None:
    from snncompile.integer import energy

    p.add_argument("--timing", choices=["aligned", "hardware"], default=None,
                   help="chip: aligned (default, bit-exact to numpy-int) or hardware (a spike "
                        "takes one timestep per layer)")
    p.add_argument("--window", choices=["extend", "truncate"], default=None,
                   help="chip hardware timing: C + depth - 1 timesteps (extend, default) or C")
    p.add_argument("--energy-table", choices=list(energy.TABLES),
                   default=None, help="chip: per-event energy table (default: by target)")
    p.add_argument("--readout", choices=["host", "chip"], default=None,
                   help="chip: the host reads the last layer's spike counters (default) or "
                        "the outputs stay on chip as compartments (as SANA-FE counts them)")


def _simulated_graph(args: argparse.Namespace, task):
    """The graph to fly: a compiled .snn (its own target), or a policy zip compiled for
    --target in memory (calibrated on 50 episodes, as compile does)."""
    if _file_kind(args.policy) != "policy":
        if args.target is not None:
            raise SnnCompileError(f"--target applies to a policy zip; {args.policy} is compiled "
                                  "already (for its own target)")
        return _load_graph(args.policy)
    from snncompile.api import compile_graph
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import calibration_observations

    target = args.target or "loihi2"
    graph = _load_graph(args.policy)
    if graph.cycles == 1:
        raise SnnCompileError(f"{args.policy}: a non-spiking policy; the Loihi chip runs "
                              "spiking ones (the ANN's targets: cortex-m7, cortex-m7-float)")
    from snncompile.integer.targets import reset_approximation

    approx = reset_approximation(target)
    approximated = f", reset approximated by {approx['reset']}" if approx else ""
    print(f"note: compiling {args.policy} for {target} (50 calibration episodes{approximated})",
          file=sys.stderr)
    _check_sizes(args.policy, graph, task, "calibrating in")
    obs = calibration_observations(numpy_ref.make_controller(graph), 50, task=task)
    return compile_graph(graph, target, obs, approx)[0]


def _add_simulate(sub) -> None:
    from snncompile.integer.targets import in_words, mesh_chips

    p = sub.add_parser("simulate", help="fly an integer graph on the simulated many-core chip "
                                        "(Loihi-style): flight, counters, energy and latency "
                                        "per inference")
    p.add_argument("policy", help=f"integer .snn graph compiled for {in_words(mesh_chips())},"
                                  " or a policy zip (compiled in memory for --target)")
    p.add_argument("--target", choices=mesh_chips(), default=None,
                   help="for a policy zip: the chip to compile for (loihi2; a reset mode the "
                        "chip lacks is approximated by its own, e.g. zero on loihi1)")
    p.add_argument("--input", default=None, metavar="X.npy",
                   help="no flight: run the graph on these inputs, (B, in) observations or "
                        "(B, T, in) streams (one inference per timestep, state carried), and "
                        "price them")
    p.add_argument("--episodes", type=_episodes, default=None,
                   help="episodes to fly (default 100)")
    p.add_argument("--seed", type=_non_negative, default=None, help=SEED_HELP + " (0)")
    p.add_argument("--dr", action="store_true", help="quadcopter: domain randomization on")
    p.add_argument("--start", choices=["paper", "gate"], default=None,
                   help="quadcopter: episode start, the paper's wide box (default) or in front "
                        "of a gate")
    _add_env_options(p)
    p.add_argument("--verify", action="store_true",
                   help="check every step's actions against numpy-int, bit for bit (exit 1 on "
                        "a mismatch)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    _add_chip_options(p)
    p.add_argument("--event-inputs", choices=["host", "chip"], default=None,
                   help="--input with a convolution of input events: the host sends them to "
                        "the cores they reach (default) or spike generators on cores of their "
                        "own send them (as SANA-FE's Loihi preset has input neurons)")
    p.set_defaults(func=_cmd_simulate, deterministic=True)


def _parse_approx(items: list[str]) -> dict:
    from snncompile.ir.ops import RESET_MODES

    allowed = {}
    for item in items or []:
        key, _, value = item.partition("=")
        if key != "reset" or not value:
            raise SnnCompileError(f"--allow-approx {item!r}: expected reset=<mode>")
        if value not in RESET_MODES:
            raise SnnCompileError(f"--allow-approx {item!r}: unknown reset mode {value!r}; "
                                  f"modes: {', '.join(RESET_MODES)}")
        allowed[key] = value
    return allowed


def _written(args, paths: list) -> None:
    """Say what was written: on stdout, or on stderr when stdout carries JSON."""
    line = "wrote " + ", ".join(str(p) for p in paths)
    print(line, file=sys.stderr if args.json else sys.stdout)


def _refuse_unused_approx(graph, profile, approx: dict) -> None:
    """An --allow-approx that approximates nothing is a mistake to say, not to ignore (e.g.
    reset=zero on loihi2, which runs the subtract reset)."""
    from snncompile.ir.neurons import kind_of

    wanted = approx.get("reset")
    needs = [n for n in graph.neuron_nodes()
             if getattr(graph.op(n), "reset", None) not in profile.reset_modes]
    immediate = [n for n in graph.neuron_nodes()  # unless its kind's integer op resets so
                 if getattr(graph.op(n), "reset_timing", "delayed") == "immediate"
                 and kind_of(graph.op(n)).int_reset_timing != "immediate"]
    if immediate and graph.op(immediate[0]).reset == "subtract":
        raise SnnCompileError(f"node {immediate[0]!r}: subtracts its threshold in the spiking "
                              "step (an immediate reset); integer neurons subtract it one step "
                              "later, and no --allow-approx stands in for that (a NIR file "
                              "read with --reset zero, if its network ran so, compiles)")
    if wanted and not needs:
        resets = sorted({str(getattr(graph.op(n), "reset", None)) for n in graph.neuron_nodes()})
        raise SnnCompileError(f"--allow-approx reset={wanted}: {profile.name} runs this graph's "
                              f"own reset ({', '.join(resets)}) in every layer; nothing is "
                              "approximated, so leave it out")


def _calibration_file(path: str, graph):
    """Calibration observations from a .npy file (no pickles), shape (N, inputs), finite."""
    import numpy as np

    from snncompile.api import load_array
    from snncompile.integer.report import checked_calibration

    obs = load_array(path, "--calibration")
    with np.errstate(over="ignore"):  # 1e99 in a float32 file: refused as not finite below
        return checked_calibration(obs, graph.op(graph.input_node()).size,
                                   f"--calibration {path}")


def _compile_integer(graph, profile, args, out) -> None:
    from snncompile.api import report_path, write_pair
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import calibration_observations
    from snncompile.integer import report as quant_report
    from snncompile.integer.quantize import check_resets

    _output(str(report_path(out)), args.policy)
    approx = _parse_approx(args.allow_approx)
    check_resets(graph, profile, approx)  # before calibrating: a refusal takes no flight
    _refuse_unused_approx(graph, profile, approx)
    if args.calibration is not None:
        if args.calibrate_episodes:
            raise SnnCompileError("--calibration and --calibrate-episodes exclude each other: "
                                  "observations come from the file or from flight")
        obs = _calibration_file(args.calibration, graph)
    else:
        task = _task(args, args.policy, graph)
        _check_sizes(args.policy, graph, task, "calibrating in flight in",
                     ", or observations you give with --calibration FILE.npy")
        obs = calibration_observations(numpy_ref.make_controller(graph),
                                       args.calibrate_episodes or 50, task=task)
    int_graph, report = quant_report.compile_integer(graph, profile, obs, approx, numpy_ref.run)
    written = write_pair(int_graph, report, out)  # both or neither
    print(json.dumps(report, indent=2) if args.json else quant_report.format_report(report))
    _trained_for_note(graph, profile)
    _written(args, written)


def _trained_for_note(graph, profile) -> None:
    """Whether the policy was trained under this target's semantics (train --target)."""
    source = graph.attrs.get("source") or {}
    trained, timing = source.get("trained_for"), source.get("trained_timing")
    if trained is not None and trained != profile.name:
        print(f"note: trained for {trained}, compiled for {profile.name}: the training's "
              f"semantics are {trained}'s, not this target's", file=sys.stderr)
        return
    if trained == profile.name:
        print(f"note: trained for {profile.name} (its reset, decay and weight grid): compiled "
              "with no approximation of its neurons", file=sys.stderr)
    if trained == profile.name and timing:
        print(f"note: trained in {profile.name}'s hardware timing (window {timing['window']}); "
              f"the graph is the aligned network: fly it as trained with --backend chip "
              f"--timing hardware --window {timing['window']}", file=sys.stderr)


def _with_task(graph, args: argparse.Namespace):
    """The graph recording the task --env names (the flights of eval and simulate default to
    it); without --env, the graph as it is."""
    if args.env is None and args.env_kwargs is None:
        return graph
    task = _task(args, args.policy, graph)
    _check_sizes(args.policy, graph, task, "flying")  # before anything is written
    attrs = {k: v for k, v in graph.attrs.items() if k != "task"}
    if not task.is_quad:
        attrs["task"] = task.as_json()
    return graph.map_ops(lambda name, op: op, attrs)


def _float_only_options(args) -> None:
    given = [flag for flag, value in (("--calibrate-episodes", args.calibrate_episodes),
                                      ("--calibration", args.calibration),
                                      ("--allow-approx", args.allow_approx)) if value]
    if given:
        raise SnnCompileError(f"{', '.join(given)} applies to integer targets (loihi1, loihi2, "
                              f"cortex-m7), not {args.target}")


def _cmd_compile(args: argparse.Namespace) -> None:
    from snncompile.integer import targets
    from snncompile.integer.placement import place
    from snncompile.ir import serialize

    out = _output(args.output, args.policy, *([args.calibration] if args.calibration else []))
    if out.suffix != ".snn":
        print(f"note: -o {out}: graph files are zip archives, usually named .snn",
              file=sys.stderr)
    profile = None if args.target == "float" else targets.get_profile(args.target)
    integer = profile is not None and profile.integer
    if args.critic and (integer or _file_kind(args.policy) != "policy"):
        raise SnnCompileError("--critic needs a policy zip and a float target (the critic is "
                              "not flown, so it is not quantized)")
    critic_out = _output(str(out.with_name(out.stem + "_critic" + out.suffix)), args.policy) \
        if args.critic else None
    graph = _load_graph(args.policy)
    if graph.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError(f"{args.policy}: already an integer graph (target "
                              f"{graph.attrs.get('target')}); compile the float graph")
    graph = _with_task(graph, args)
    if integer:
        return _compile_integer(graph, profile, args, out)
    _float_only_options(args)
    attrs = {k: v for k, v in graph.attrs.items() if k not in ("placement", "target")}
    if profile is not None:  # a float target (cortex-m7-float) is recorded like an integer one
        attrs["target"] = profile.name
    graph = graph.map_ops(lambda name, op: op, attrs)
    serialize.save(graph if profile is None else place(graph, profile), out)
    written = [out]
    if critic_out is not None:
        from snncompile.lower import lower_sb3_zip

        serialize.save(lower_sb3_zip(args.policy, "critic"), critic_out)
        written.append(critic_out)
    if args.json:
        print(json.dumps({"wrote": [str(p) for p in written]}, indent=2))
    _written(args, written)


def _add_compile(sub) -> None:
    from snncompile.integer.targets import PROFILES

    p = sub.add_parser("compile", help="lower a policy zip (no code from the zip runs) or a "
                                       "float graph, quantize and place it for a target")
    p.add_argument("policy", help="SB3 .zip from `snncompile train`, or a float .snn graph")
    p.add_argument("-o", "--output", required=True, help="graph file to write (.snn)")
    p.add_argument("--target", default="float",
                   help="float, or a target profile: "
                        f"{', '.join(name for name in PROFILES if not PROFILES[name].integer)} "
                        f"(float32), {', '.join(n for n in PROFILES if PROFILES[n].integer)}")
    p.add_argument("--calibrate-episodes", type=_positive, default=None,
                   help="integer targets: episodes flown to calibrate current ranges (50)")
    p.add_argument("--calibration", default=None, metavar="FILE.npy",
                   help="integer targets: calibrate on these observations, an array "
                        "(observations, inputs), instead of flying (any network)")
    p.add_argument("--allow-approx", action="append", metavar="reset=zero",
                   help="approximate semantics the target lacks (e.g. Loihi 1's reset)")
    _add_env_options(p)
    p.add_argument("--json", action="store_true", help="print the quantization report as JSON")
    p.add_argument("--critic", action="store_true", help="also write the value network (_critic)")
    p.set_defaults(func=_cmd_compile)


def _cmd_show(args: argparse.Namespace) -> None:
    from snncompile.ir.schedule import schedule

    graph = _load_graph(args.file)
    plan = schedule(graph)
    if args.json:
        return print(json.dumps(_graph_summary(graph, plan), indent=2, default=str))
    print(graph.text())
    print(f"# schedule: held {', '.join(plan.held) or '-'}; every cycle (x{plan.loop_count}) "
          f"{', '.join(plan.cycle) or '-'}; once per step {', '.join(plan.step) or '-'}")


def _graph_summary(graph, plan) -> dict:
    """The graph as JSON: attributes, nodes (op, size, one-line form, inputs), schedule."""
    nodes = [{"name": n, "op": type(graph.op(n)).__name__, "size": graph.op(n).size,
              "line": graph.line(n),
              "inputs": [{"source": e.source, "delay": e.delay} for e in graph.input_edges(n)]}
             for n in graph.nodes()]
    return {"attrs": graph.attrs, "nodes": nodes,
            "schedule": {"held": list(plan.held), "cycle": list(plan.cycle),
                         "cycles": plan.loop_count, "step": list(plan.step)}}


def _add_show(sub) -> None:
    p = sub.add_parser("show", help="print a graph, one node per line")
    p.add_argument("file", help=".snn graph (or a policy .zip, lowered on the fly)")
    p.add_argument("--json", action="store_true", help="print the graph as JSON")
    p.set_defaults(func=_cmd_show)


def _cmd_check(args: argparse.Namespace) -> int:
    from snncompile import backends
    from snncompile.backends import numpy_ref
    from snncompile.flight import compare as check
    from snncompile.flight.evaluate import load_sb3_policy

    if _file_kind(args.against) != "policy":
        raise SnnCompileError(f"--against {args.against}: {_a(_file_kind(args.against))} file; "
                              "check compares a graph with the policy zip it came from")
    task = _task(args, args.against)
    graph, model = _load_graph(args.file), load_sb3_policy(args.against, task)
    _check_same_policy(args, graph)
    targets = _check_targets(args, graph)  # every refusal before anything flies
    if targets:
        from snncompile.demo import quantization_loss as ql

        trained = ql.trained_targets(args.trained or [])
        for target, (path, _) in trained.items():
            if target not in targets:
                raise SnnCompileError(f"--trained {path}: trained for {target}, which "
                                      f"--targets {args.targets} leaves out")
    dtype = {"numpy": "float64", "numpy-f32": "float32"}[args.backend]
    run = lambda g, o: numpy_ref.run(g, o, dtype, membranes=True)  # noqa: E731
    if check.is_stateful(model):  # whole episodes as streams, the state carried
        streams = check.recorded_streams(model, args.observations, args.seed, not args.json,
                                         task)
        open_loop = check.stream_open_loop(graph, model, run, streams)
    else:
        obs = check.recorded_observations(model, args.observations, args.seed, not args.json,
                                          task)
        open_loop = check.open_loop(graph, model, run, obs)
    report = {"file": args.file, "against": args.against, "backend": args.backend,
              "open_loop": open_loop}
    if args.episodes:
        controller = backends.controller_factory(args.backend)(graph)
        report["closed_loop"] = check.closed_loop(model, controller, args.episodes, args.seed,
                                                  not args.json, task)
    if targets:
        report["quantization"] = ql.target_losses(graph, targets, trained,
                                                  args.episodes or 100, args.seed, task,
                                                  progress=not args.json)
    lines = check.verdict(report)
    report["verdict"] = "PASS" if all(line.startswith("PASS") for line in lines) else "FAIL"
    report["verdict_lines"] = lines
    extra = ql.format_losses(report["quantization"], targets) if targets else []
    print(json.dumps(report, indent=2) if args.json else
          "\n".join([_check_summary(report), *extra, *lines]))
    return 0 if report["verdict"] == "PASS" else 1


def _check_targets(args, graph) -> list:
    """The integer targets --targets names (checked before anything flies); --trained needs
    them."""
    from snncompile.integer.targets import integer_targets

    if args.targets is None:
        if args.trained:
            raise SnnCompileError("--trained: give --targets too (the targets to compare on)")
        return []
    if graph.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError(f"--targets: {args.file} is an integer graph; give the float "
                              "policy (check compiles it for each target)")
    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    known = integer_targets()
    for target in targets:
        if target not in known:
            raise SnnCompileError(f"--targets: unknown integer target {target!r}; one of "
                                  f"{', '.join(known)}")
    if len(set(targets)) != len(targets) or not targets:
        raise SnnCompileError(f"--targets {args.targets!r}: name each target once")
    return targets


def _check_same_policy(args, graph) -> None:
    """check compares a float graph with the very policy it was lowered from."""
    from snncompile.api import check_provenance

    try:
        check_provenance(graph, args.against)
    except SnnCompileError as err:
        raise SnnCompileError(f"{args.file}: {err}") from None


def _check_summary(report: dict) -> str:
    ol = report["open_loop"]
    lines = [f"actions (clipped to [-1, 1], as flown): max diff {ol['max_action_diff']:.3g}, "
             f"{100 * ol['actions_within_1e-5']:.3f} % within 1e-5 (unclipped means: max diff "
             f"{ol['max_unclipped_action_diff']:.3g})"]
    if "spikes" in ol:
        sp = ol["spikes"]
        lines.append(f"spikes: agreement per layer {sp['per_layer_agreement']}, "
                     f"{sp['observations_with_flips']} observations with flips, "
                     f"{sp['first_flips_near_threshold']} of them explained (near threshold)")
    if "closed_loop" in report:
        cl = report["closed_loop"]
        crash = f"crash rate diff {cl['crash_rate_diff_points']:+.2f} points, " \
            if "crash_rate_diff_points" in cl else ""
        lines.append(f"closed loop: {crash}mean reward rel diff "
                     f"{100 * cl['mean_reward_rel_diff']:.2f} %")
    return "\n".join(lines)


def _add_check(sub) -> None:
    p = sub.add_parser("check", help="compare a graph on a backend with the torch policy (a "
                       "spiking one's snnTorch path; its fused kernels checked against it too)")
    p.add_argument("file", help="float .snn graph (or a policy .zip, lowered on the fly)")
    p.add_argument("--against", required=True,
                   help="the SB3 policy zip it came from (actions, spikes and flights of a "
                   "spiking policy from its snnTorch path)")
    p.add_argument("--backend", choices=["numpy", "numpy-f32"], default="numpy",
                   help="reference that runs the graph: float64 or float32")
    p.add_argument("--observations", type=_positive, default=10000,
                   help="in-flight observations compared action by action")
    p.add_argument("--episodes", type=_non_negative, default=0,
                   help="closed-loop episodes (0: skip)")
    p.add_argument("--seed", type=_non_negative, default=0, help=SEED_HELP)
    p.add_argument("--targets", default=None, metavar="T1,T2",
                   help="also compile the policy for these integer targets and fly each (the "
                        "closed-loop episodes, 100 if 0): the post-training quantization loss "
                        "against the float graph, beside the --trained policy's")
    p.add_argument("--trained", action="append", default=None, metavar="POLICY.zip",
                   help="a policy trained for one of --targets (train --target), flown "
                        "compiled for it beside the post-training graph; repeatable")
    p.add_argument("--json", action="store_true", help="print the verdict and figures as JSON")
    _add_env_options(p)
    p.set_defaults(func=_cmd_check)


def _cmd_nir(args: argparse.Namespace) -> None:
    from snncompile.ir import nir_io, serialize

    out = _output(args.output, args.file)
    _no_other_kind(out, "nir" if args.action == "export" else "graph")
    if args.action == "export":
        if args.cycles or args.reset or args.reset_timing or args.convention or args.dt or \
                args.discretization:
            raise SnnCompileError("--cycles, --reset, --reset-timing, --convention, --dt and "
                                  "--discretization apply to nir import")
        graph = _load_graph(args.file)
        nir_io.export_nir(graph, out, snntorch=args.snntorch)
        if args.snntorch:
            print(f"snncompile: warning: --snntorch writes what snnTorch reads and drops the "
                  f"rest: the reset (snnTorch imports reset to zero), cycles={graph.cycles}, "
                  "the rate readout (average the outputs over the C steps) and the action "
                  "mapping; a plain export round-trips exactly", file=sys.stderr)
    else:
        if args.snntorch:
            raise SnnCompileError("--snntorch applies to nir export")
        graph = nir_io.import_nir(args.file, cycles=args.cycles, reset=args.reset,
                                  reset_timing=args.reset_timing, convention=args.convention,
                                  dt=args.dt, discretization=args.discretization)
        serialize.save(graph, out)
    if args.json:
        return print(json.dumps({"wrote": str(out), "action": args.action,
                                 "nodes": len(graph.nodes()), "cycles": graph.cycles,
                                 "neuron_layers": graph.neuron_nodes()}, indent=2))
    print(f"wrote {out}")


def _no_other_kind(out, writes: str) -> None:
    """-o must not name (or replace) a file of another kind: nir export writes NIR, import a
    graph (issue 19: `nir export g.snn -o other.snn` overwrote a graph with NIR content)."""
    from snncompile.api import EXTENSIONS

    names = {"nir": "a NIR file (.nir)", "graph": "a graph (.snn)"}
    if EXTENSIONS.get(out.suffix.lower(), writes) != writes:
        raise SnnCompileError(f"-o {out}: this writes {names[writes]}; the name says "
                              f"{out.suffix}")
    if out.exists() and _file_kind(str(out)) not in (writes, "unknown"):
        raise SnnCompileError(f"-o {out}: an existing {_file_kind(str(out))} file; this writes "
                              f"{names[writes]}, so choose another name")


def _add_nir(sub) -> None:
    from snncompile.ir.nir_conventions import CONVENTIONS, DISCRETIZATIONS

    p = sub.add_parser("nir", help="NIR export / import (lossless for snncompile graphs)")
    p.add_argument("action", choices=["export", "import"],
                   help="export: graph -> NIR file; import: NIR file -> graph")
    p.add_argument("file", help="graph to export, or NIR file to import")
    p.add_argument("-o", "--output", required=True, help="file to write (.nir or .snn)")
    p.add_argument("--convention", choices=list(CONVENTIONS), default=None,
                   help="import without snncompile metadata: how the file's framework "
                        "discretizes NIR's neurons (default nir: NIR's ODEs, forward Euler, "
                        "reset to v_reset, one timestep per input; snntorch: snnTorch's "
                        "export, rate-decoded over --cycles)")
    p.add_argument("--dt", type=float, default=None,
                   help="import, stream conventions: the time step in seconds (defaults: nir "
                        "1e-4, the NIR paper's; norse 1e-3, Norse's from_nir; spinnaker2 1.0, "
                        "py-spinnaker2's)")
    p.add_argument("--discretization", choices=list(DISCRETIZATIONS), default=None,
                   help="import, stream conventions: euler (nir's and norse's default) or exact "
                        "(spinnaker2's)")
    p.add_argument("--cycles", type=_cycles, default=None,
                   help="import: cycles per control step (overrides the file's; required "
                        "for a spiking file in the snntorch convention)")
    p.add_argument("--reset", choices=["zero", "subtract", "none"], default=None,
                   help="import, snntorch convention: reset mode (default snnTorch "
                        "Leaky's: subtract); spinnaker2: subtract (its default) or zero")
    p.add_argument("--reset-timing", choices=["delayed", "immediate"], default=None,
                   help="import, snntorch convention: reset timing (delayed)")
    p.add_argument("--snntorch", action="store_true",
                   help="export: the subset snnTorch's import_from_nir reads (no readout "
                        "node, no metadata; average the outputs over the C steps)")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=_cmd_nir)


def _given_selftest(graph, path: str):
    """The self-test's inputs from a .npy file: (N, in) observations, or for a graph that
    reads streams one stream (T, in) or (1, T, in); with the reference's outputs."""
    import numpy as np

    from snncompile import backends
    from snncompile.api import load_array
    from snncompile.backends.c.host import reference_name
    from snncompile.ir.inputs import check_inputs

    source = f"--selftest-obs {path}"
    given = load_array(path, "--selftest-obs")
    stream = bool(graph.attrs.get("stream"))
    if stream and given.ndim == 2:
        given = given[None]
    x = check_inputs(graph, given, source)
    if stream != (x.ndim == 3) or (stream and x.shape[0] != 1):
        raise SnnCompileError(f"{source} of shape {given.shape}: the self-test is one stream "
                              f"(T, {x.shape[-1]}) for a graph reading streams, else (N, "
                              f"{x.shape[-1]}) observations")
    count = x.shape[1] if stream else x.shape[0]
    if count > MAX_SELFTEST:
        raise SnnCompileError(f"{source}: {count:,} cases, at most {MAX_SELFTEST:,}")
    obs = x.astype(np.float32)
    expected = backends.run(reference_name(graph), graph, obs.astype(np.float64)).outputs
    return (obs[0], expected[0]) if stream else (obs, expected)


def _cmd_emit_c(args: argparse.Namespace) -> None:
    from pathlib import Path

    from snncompile.backends.c.emit import emit_c
    from snncompile.backends.c.host import selftest_cases, write_sources
    from snncompile.integer.targets import family, in_words

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise SnnCompileError(f"-o {out}: is a file; give a folder")
    if not out.parent.is_dir():
        raise SnnCompileError(f"-o {out}: folder {out.parent} does not exist")
    if not args.prefix.isidentifier() or not args.prefix.isascii():
        raise SnnCompileError(f"--prefix {args.prefix!r}: not a C identifier")
    graph = _load_graph(args.file)
    if args.dense and graph.nodes_where(lambda op: op.traits.integer):
        raise SnnCompileError(f"--dense applies to float graphs; {args.file} is an integer "
                              "graph (its spike-fed layers are event-driven by design)")
    target = graph.attrs.get("target", "float")
    mcu = family("cortex-m")
    if target != "float" and target not in mcu:
        print(f"note: {args.file} was compiled for {target}; the C computes that graph exactly, "
              f"but the MCU targets are {in_words(mcu)}", file=sys.stderr)
    if args.selftest > MAX_SELFTEST:
        raise SnnCompileError(f"--selftest {args.selftest:,}: at most {MAX_SELFTEST:,} (the "
                              "cases lie in the MCU's flash with the network: 4,096 of a "
                              "20 -> 4 policy take 459 KB of the STM32H743's 2 MB)")
    if args.selftest_obs is None:
        obs, expected = selftest_cases(graph, args.selftest)
    else:
        obs, expected = _given_selftest(graph, args.selftest_obs)
    files = emit_c(graph, obs, expected, args.prefix, args.dense)
    written = write_sources(files, out)
    if args.json:
        return print(json.dumps({"wrote": [str(p) for p in written], "prefix": args.prefix,
                                 "selftest_cases": int(len(obs)), "target": target},
                                indent=2))
    print("wrote " + ", ".join(str(p) for p in written))


MAX_SELFTEST = 4096


def _add_emit_c(sub) -> None:
    p = sub.add_parser("emit-c", help="C99 for a graph: header, source, runtime header and an "
                                      "embedded self-test (integer graphs bit-exact to "
                                      "numpy-int, float graphs to numpy-f32-seq)")
    p.add_argument("file", help=".snn graph (integer, e.g. --target cortex-m7, or float), or "
                                "a policy zip (its float graph)")
    p.add_argument("-o", "--output", required=True, help="folder to write into")
    p.add_argument("--selftest", type=_positive, default=32,
                   help="observations embedded with their expected actions (in flight; at "
                        f"most {MAX_SELFTEST:,})")
    p.add_argument("--selftest-obs", metavar="OBS.npy",
                   help="the self-test's inputs instead: (N, inputs) observations, or one "
                        "stream (T, inputs) for a graph reading streams (e.g. event frames)")
    p.add_argument("--prefix", default="snn_policy",
                   help="C name prefix of the API (`snncompile mcu` needs the default)")
    p.add_argument("--dense", action="store_true",
                   help="float graphs: spike-fed layers dense over every input, every cycle "
                        "(the naive port, for comparison)")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=_cmd_emit_c)


def _cmd_verify(args: argparse.Namespace) -> int:

    from snncompile.api import load_array, verify_backends
    from snncompile.backends import BACKENDS, NAMES

    graph = _load_graph(args.file)
    names = [b.strip() for b in (args.backends or _verify_default(graph)).split(",")
             if b.strip()]
    unknown = [b for b in names if b not in NAMES]
    if unknown or len(set(names)) != len(names) or len(names) < 2:
        what = f"unknown {', '.join(map(repr, unknown))}; " if unknown else ""
        raise SnnCompileError(f"--backends {args.backends!r}: {what}give two or more distinct "
                              f"backends of {', '.join(BACKENDS)}")
    obs = load_array(args.obs, "--obs")
    n = graph.op(graph.input_node()).size
    if obs.ndim not in (2, 3) or obs.shape[-1] != n or 0 in obs.shape or \
            obs.dtype.kind not in "fiub":
        raise SnnCompileError(f"--obs {args.obs}: observations must be a numeric array "
                              f"(observations, {n}) or streams (streams, timesteps, {n}), got "
                              f"{obs.dtype} {obs.shape}")
    report = verify_backends(graph, obs, names)
    print(json.dumps(report, indent=2) if args.json else _verify_lines(report))
    return 0 if report["verdict"] == "PASS" else 1


def _verify_default(graph) -> str:
    """The backends that must agree bit for bit on this graph."""
    if not graph.nodes_where(lambda op: op.traits.integer):
        return "numpy-f32-seq,c"  # the C's float32 follows numpy-f32-seq's order
    from snncompile.integer.targets import mesh_chips

    return "numpy-int,chip,c" if graph.attrs.get("target") in mesh_chips() \
        else "numpy-int,c"


def _verify_lines(report: dict) -> str:
    lines = [f"{name} vs {report['reference']}: {c['mismatched_observations']} of "
             f"{report['observations']} {report['unit']} differ (max |diff| "
             f"{c['max_abs_diff']:.3g})"
             for name, c in report["backends"].items()]
    verdict = (f"PASS: every backend's outputs equal {report['reference']}'s bit for bit on "
               f"{report['observations']} {report['unit']}"
               if report["verdict"] == "PASS" else
               f"FAIL: outputs differ from {report['reference']}'s (above)")
    return "\n".join(lines + [verdict])


def _add_verify(sub) -> None:
    p = sub.add_parser("verify", help="open loop: a graph on several backends, outputs "
                                      "compared bit for bit (any network)")
    p.add_argument("file", help=".snn graph (or a policy zip, its float graph)")
    p.add_argument("--obs", required=True, metavar="FILE.npy",
                   help="observations (observations, inputs) or streams (streams, timesteps, "
                        "inputs; the state carried), an array saved with numpy.save")
    p.add_argument("--backends", default=None,
                   help="comma-separated, the first the reference (default: numpy-int,chip,c "
                        "for mesh-chip graphs, numpy-int,c for cortex-m7, numpy-f32-seq,c for "
                        "float)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.set_defaults(func=_cmd_verify)


def _cmd_run(args: argparse.Namespace) -> None:
    from pathlib import Path

    from snncompile.api import load_array, run_graph

    graph = _load_graph(args.file)
    out = Path(args.output)
    if out.suffix.lower() != ".npy":
        raise SnnCompileError(f"-o {out}: the outputs are written as a .npy array; name it .npy")
    if out.resolve() == Path(args.input).resolve():
        raise SnnCompileError(f"-o {out}: would overwrite the input {args.input}")
    inputs = load_array(args.input, "--input")
    result = run_graph(graph, inputs, args.backend, out, f"--input {args.input}")
    spikes = {n: int(a.spikes) for n, a in result.activity.items() if a.neuron_updates}
    summary = {"wrote": str(out), "outputs_shape": list(result.outputs.shape),
               "stream": inputs.ndim == 3, "spikes": spikes}
    print(json.dumps(summary, indent=2) if args.json else
          f"wrote {out}: outputs {tuple(result.outputs.shape)}"
          + (" (one row per timestep: state carried)" if inputs.ndim == 3 else ""))


def _add_run(sub) -> None:
    from snncompile.backends import NAMES

    p = sub.add_parser("run", help="any graph on one backend: observations (B, in) or "
                                   "streams (B, T, in), outputs saved as .npy")
    p.add_argument("file", help=".snn graph (or a policy zip, its float graph)")
    p.add_argument("--input", required=True, metavar="X.npy",
                   help="(B, in): one control step per row on fresh state; (B, T, in): "
                        "streams, every state carried from one timestep to the next")
    p.add_argument("-o", "--output", required=True, metavar="Y.npy",
                   help="the outputs, (B, out) or (B, T, out)")
    p.add_argument("--backend", choices=list(NAMES), default=None,
                   help="default: numpy-int for an integer graph, numpy otherwise (loihi: "
                        "the old name of chip)")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=_cmd_run)


def _cmd_lava(args: argparse.Namespace) -> None:
    from snncompile.backends.lava_export import export, load_observations

    graph = _load_graph(args.file)
    obs = load_observations(args.obs) if args.obs else None
    if args.float is not None and args.episodes:
        from snncompile.api import float_reference

        float_reference(args.float)  # refused before anything is written
    network = export(graph, args.output, obs)
    if obs is not None:
        from snncompile.ir.inputs import input_warnings

        for warning in input_warnings(graph, obs):
            print(f"warning: --obs: {warning}", file=sys.stderr)
    steps = f"{obs.shape[1] if obs is not None else 1} steps of {network.timesteps} timestep(s), " \
        "the state carried" if network.stream else \
        f"{network.timesteps} timesteps per control step"
    run = f"{args.output}/policy.py --obs OBS.npy (observations -> actions)" \
        if not network.stream else f"{args.output}/run_lava.py"
    print(f"wrote {args.output}: {len(network.layers)} LIF, {len(network.connections)} Dense "
          f"processes, {network.neurons} neurons, {steps}; run it in Lava: "
          f".venv-lava/bin/python {run} (any Python with lava-nc 0.10; "
          "`make .venv-lava/.installed` in the snncompile checkout makes one)")
    if not network.stream and args.episodes:
        _print_exported_flight(args, graph)


def _print_exported_flight(args: argparse.Namespace, graph) -> None:
    """The export's flight (the chip backend in hardware timing: what Lava computes) against
    the float policy's, on the same seeds; a graph that is no policy of its task is said so."""
    from snncompile.api import exported_flight, task_of

    try:
        _check_sizes(args.file, graph, task_of(args.file, graph=graph), "flying", " (no flight)")
    except SnnCompileError as err:
        print(f"note: {err}", file=sys.stderr)
        return
    flights = exported_flight(args.file, args.episodes, args.seed, args.float,
                              progress=not args.json)
    if args.json:
        print(json.dumps(flights, indent=2))
        return
    line = lambda s: f"{s['mean_reward']:.2f}" + (  # noqa: E731 (no SE of one episode)
        f" +- {s['sem_reward']:.2f}, " if s["sem_reward"] is not None else ", ")
    crashes = lambda s: f"{s['crash_rate']:.1f} % crashes"  # noqa: E731
    exported = flights["exported"]
    text = f"flight ({args.episodes} episodes, seed {args.seed}): the export (hardware " \
        f"timing) {line(exported)}{crashes(exported)}"
    if flights["float"] is None:
        print(text + "; no float policy to compare (give --float POLICY.zip)")
    else:
        other = "" if flights["float_is_source"] else ", not the policy the graph was " \
            "compiled from"
        print(text + f"; float policy ({flights['float_policy']}{other}) "
                     f"{line(flights['float'])}{crashes(flights['float'])}")


def _add_lava(sub) -> None:
    p = sub.add_parser("lava", help="an integer graph compiled for loihi1 (or loihi2 with zero "
                                    "resets) as a runnable Lava network: lava-nc 0.10 LIF and "
                                    "Dense, bit-exact with the chip backend's hardware timing")
    p.add_argument("file", help=".snn graph compiled with --target loihi1 or loihi2")
    p.add_argument("-o", "--output", required=True,
                   help="folder to write (new, empty, or an earlier export, which is replaced)")
    p.add_argument("--obs", metavar="FILE.npy", default=None,
                   help="observations (batch, inputs) whose layer-1 currents the host writes "
                        "into inputs.npz, or for a stream graph streams (batch, steps, inputs) "
                        "(default: one observation, or one step, of zeros)")
    p.add_argument("--episodes", type=_non_negative, default=20,
                   help="then fly the exported graph this many episodes in hardware timing "
                        "(what Lava computes) beside the float policy (default 20; 0: none)")
    p.add_argument("--seed", type=_non_negative, default=0, help="the flights' first seed")
    p.add_argument("--float", default=None, metavar="POLICY",
                   help="the float policy to compare (default: the graph's source file, "
                        "where it lies beside the graph with its recorded sha256)")
    p.add_argument("--json", action="store_true", help="print the flights as JSON")
    p.set_defaults(func=_cmd_lava)


def _cmd_mcu(args: argparse.Namespace) -> int:
    from snncompile.backends.c import mcu

    result = mcu.report(args.folder, args.control_hz, args.fpu)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        r = result
        print(f"self-test {r['selftest_mismatches']} mismatches; flash {r['flash_bytes']:,} B "
              f"of {r['flash_limit_bytes']:,}, RAM {r['ram_bytes']:,} B of "
              f"{r['ram_limit_bytes']:,} ({r['board_note']})")
        print(f"instructions per control step: mean {r['instructions_per_step']:,.0f} "
              f"(min {r['instructions_min']:,.0f}, max {r['instructions_max']:,.0f}), worst case "
              f"{r['instructions_worst_case']:,.0f} ({r['worst_case'].split(' (')[0]})")
        print(f"at 480 MHz, CPI {r['cpi_assumed']}: the mean step {r['est_latency_s'] * 1e6:.1f} "
              f"us (control up to {r['max_control_hz']:,.0f} Hz), the slowest measured step "
              f"{r['control_hz_at_max']:,.0f} Hz, the worst case "
              f"{r['worst_case_latency_s'] * 1e6:.1f} us (guaranteed "
              f"{r['guaranteed_control_hz']:,.0f} Hz); "
              f"{100 * r['worst_case_cpu_fraction_at_control_hz']:.2f} % CPU at "
              f"{r['control_hz']:.0f} Hz in the worst case; "
              f"{r['energy_per_inference_j'] * 1e6:.1f} uJ per mean inference")
        print(f"{r['verdict']}" + (": " + "; ".join(r["problems"]) if r["problems"] else ""))
    return 0 if result["verdict"] == "PASS" else 1


def _add_mcu(sub) -> None:
    p = sub.add_parser("mcu", help="cross-compile emitted C for the Cortex-M7 (STM32H743), "
                                   "run its self-test in QEMU, count instructions per step")
    p.add_argument("folder", help="folder written by emit-c")
    p.add_argument("--control-hz", type=_positive_float, default=100.0,
                   help="control rate for the CPU-time fraction")
    p.add_argument("--fpu", choices=mcu_fpus(), default=mcu_fpus()[0],
                   help="the Cortex-M7's FPU: fpv5-d16 (the STM32H743's, single and double) or "
                        "fpv5-sp-d16 (single precision only)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=_cmd_mcu)


def mcu_fpus() -> tuple:
    from snncompile.backends.c.mcu import FPUS

    return FPUS


def _cmd_demo(args: argparse.Namespace) -> None:
    from pathlib import Path

    from snncompile.demo.main import demo

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SnnCompileError(f"--out {out}: is a file; give a folder")
    written = demo(out, args.episodes)
    print((out / "report.md").read_text())
    print("wrote " + ", ".join(str(p) for p in written))


def _add_demo(sub) -> None:
    p = sub.add_parser("demo", help="every shipped policy on every backend and target: one "
                                    "table (report/report.md, .json) and pictures")
    p.add_argument("--episodes", type=_episodes, default=20, help="episodes per row")
    p.add_argument("--out", default="report", help="folder for the report and pictures")
    p.set_defaults(func=_cmd_demo)


def _cmd_sweep(args: argparse.Namespace) -> None:
    from pathlib import Path

    from snncompile.demo.sweep import estimate, sweep
    from snncompile.training.train import ppo_settings

    try:
        given = [int(c) for c in args.cycles.split(",")]
    except ValueError:
        raise SnnCompileError(f"--cycles {args.cycles!r}: expected integers like 2,5,10") \
            from None
    cycles = sorted(set(given))
    if len(cycles) != len(given):
        raise SnnCompileError(f"--cycles {args.cycles!r}: a cycle count is given twice")
    if min(cycles) < 1 or max(cycles) > 256:
        raise SnnCompileError(f"--cycles {args.cycles!r}: cycle counts must be 1 to 256 (what "
                              "the fused training kernels run)")
    task = _task(args)  # the env made and stepped once: a bad --env fails before training
    settings = ppo_settings(task)  # the sweep trains with the task's default PPO settings
    cost = estimate(cycles, args.seeds, int(args.timesteps), Path(args.out),
                    settings.n_envs * settings.n_steps)
    hours = cost["hours_on_2_cores"]
    took = f"{hours:.1f} h" if hours >= 1 else f"{hours * 60:.0f} min" if hours >= 1 / 60 \
        else "under a minute"
    runs = f"{cost['runs']} run{'s' if cost['runs'] != 1 else ''}"
    took = f": about {took} on a 2-core machine (plus the flights)" if task.is_quad else \
        " (no time estimate: the fitted rates are the quadcopter's)"
    print(f"sweep: {runs}, {cost['steps_to_train']:,} training steps to do{took}; Ctrl-C "
          "stops at a checkpoint and the same command resumes", file=sys.stderr)
    written = sweep(cycles, args.seeds, int(args.timesteps), Path(args.out), args.episodes,
                    args.ray, args.tau, args.common_hz, not args.no_hardware, task)
    print(written[1].read_text())
    print("wrote " + ", ".join(str(p) for p in written))


def _add_sweep(sub) -> None:
    from snncompile.demo.sweep import PAPER_TAU

    p = sub.add_parser("sweep", help="the cycle study: train (or reuse) one SNN per cycle count "
                                     "and seed, fly each at 100 Hz, at the paper's budget tau / C,"
                                     " at the rates the targets allow and at --common-hz; "
                                     "resumable")
    p.add_argument("--cycles", default="2,3,4,5,8,10", help="cycle counts, comma-separated")
    p.add_argument("--seeds", type=_positive, default=2,
                   help="training seeds per cycle count (0 .. N-1)")
    p.add_argument("--timesteps", type=_positive_steps, default=2e7,
                   help="training steps per run")
    p.add_argument("--episodes", type=_episodes, default=100, help="episodes per condition")
    p.add_argument("--out", default="runs/sweep", help="folder of the runs and the table")
    p.add_argument("--tau", type=_positive_float, default=PAPER_TAU,
                   help="inference-constrained: network cycles per second (paper: 806-852)")
    p.add_argument("--common-hz", type=_positive_float, default=333.0,
                   help="frequency-constrained: the common control rate (paper: 333, 500)")
    p.add_argument("--no-hardware", action="store_true",
                   help="skip the Cortex-M7 (QEMU) and Loihi 2 figures")
    _add_env_options(p, "the quadcopter; another env trains with its PPO settings and flies at "
                        "its own rate only")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the tasks on a Ray cluster (or 'local'); pip install "
                        "snncompile[ray]")
    p.set_defaults(func=_cmd_sweep)


def _cmd_frontier(args: argparse.Namespace) -> None:
    from pathlib import Path

    from snncompile.demo.frontier import Point, frontier
    from snncompile.training.train import check_init

    try:
        weights = [float(w) for w in args.energy_weights.split(",")]
    except ValueError:
        raise SnnCompileError(f"--energy-weights {args.energy_weights!r}: expected numbers "
                              "like 0,3e-5,1e-4") from None
    if len(set(weights)) != len(weights) or min(weights) < 0 or not all(
            w == w and w != float("inf") for w in weights):
        raise SnnCompileError(f"--energy-weights {args.energy_weights!r}: distinct finite "
                              "weights >= 0")
    for path, flag in ((args.init, "--init"), (args.ann, "--ann")):
        if _file_kind(path) != "policy":
            raise SnnCompileError(f"{flag} {path}: not a policy zip")
    check_init(args.init, "snn", args.cycles)
    try:
        check_init(args.ann, "ann", 1)
    except SnnCompileError as err:
        raise SnnCompileError(str(err).replace("--init", "--ann", 1)) from None
    out = Path(args.out)
    if out.exists() and not out.is_dir() or not out.resolve().parent.is_dir():
        raise SnnCompileError(f"--out {out}: give a folder (it or its parent must exist)")
    points = [Point(w, args.cycles, args.init, int(args.timesteps), args.out, args.episodes,
                    args.energy_target, not args.no_train) for w in sorted(weights)]
    if args.no_train:
        missing = [p for p in points if p.weight and not (p.folder / "last.zip").is_file()]
        for point in missing:
            print(f"note: {point.folder}: no last.zip; W = {point.weight:g} left out "
                  "(--no-train)", file=sys.stderr)
        points = [p for p in points if p not in missing]
    written = frontier(points, Path(args.ann), Path(args.out) / "frontier", args.ray)
    print(written[1].read_text())
    print("wrote " + ", ".join(str(p) for p in written))


def _add_frontier(sub) -> None:
    from snncompile.training.energy_cost import DEFAULT_ENERGY_TARGET, energy_targets

    p = sub.add_parser("frontier", help="energy-aware training over energy weights: reward "
                                        "against loihi2 energy and Cortex-M7 instructions, "
                                        "beside the int8 ANN; resumable")
    p.add_argument("--energy-weights", default="0,3e-5,1e-4,3e-4",
                   help="W per nJ, comma-separated (0: the --init policy itself)")
    p.add_argument("--energy-target", choices=energy_targets(), default=DEFAULT_ENERGY_TARGET,
                   help="the cost the training term estimates")
    p.add_argument("--cycles", type=_cycles, default=10, help="cycles of the --init policy")
    p.add_argument("--init", default="examples/policies/snn_c10.zip",
                   help="the policy every run fine-tunes")
    p.add_argument("--ann", default="examples/policies/ann.zip",
                   help="the ANN whose int8 form on the Cortex-M7 is the baseline")
    p.add_argument("--timesteps", type=_positive_steps, default=2e7,
                   help="training steps per run (runs resume up to it)")
    p.add_argument("--no-train", action="store_true",
                   help="measure each run's last.zip as it stands (steps reported)")
    p.add_argument("--episodes", type=_episodes, default=100, help="episodes per point")
    p.add_argument("--out", default="runs", help="folder of the runs; results in OUT/frontier")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="measure the points as Ray tasks (a cluster's address, or 'local')")
    p.set_defaults(func=_cmd_frontier)


def _add_all(sub) -> None:
    """Register every subcommand on the argparse sub-parser collection."""
    _add_bench(sub)
    _add_train(sub)
    _add_eval(sub)
    _add_compile(sub)
    _add_show(sub)
    _add_check(sub)
    _add_nir(sub)
    _add_simulate(sub)
    _add_emit_c(sub)
    _add_verify(sub)
    _add_run(sub)
    _add_lava(sub)
    _add_mcu(sub)
    _add_demo(sub)
    _add_sweep(sub)
    _add_frontier(sub)


DESCRIPTION = ("Compile spiking control policies from PPO training to neuromorphic chips and "
               "microcontrollers, and check at every step that they still fly.")


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Shows defaults, except None (options whose default the help text states itself)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """Errors in one line (the usage is one --help away), exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Subcommands(argparse._SubParsersAction):
    """Every subcommand shows its defaults in --help."""

    def add_parser(self, name, **kwargs):
        kwargs.setdefault("formatter_class", _DefaultsHelp)
        kwargs.setdefault("description", kwargs.get("help"))
        return super().add_parser(name, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    """All subcommands; each module adds its own."""
    from snncompile import __version__

    parser = _Parser(prog="snncompile", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"snncompile {__version__}")
    parser.register("action", "parsers", _Subcommands)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_all(sub)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"snncompile: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point; user errors print one line and exit with status 2."""
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            code = args.func(args)
    except SnnCompileError as err:
        print(f"snncompile: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader stopped (`| head`): no message, the shell's status
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as err:  # a path the user gave: exists, is a file, cannot be written, ...
        where = f"{err.filename}: " if err.filename else ""
        print(f"snncompile: error: {where}{err.strerror or err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nsnncompile: interrupted", file=sys.stderr)  # after any progress bar
        return 130
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
