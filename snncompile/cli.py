"""Command-line interface: a thin layer of argument parsing over the Python API."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

from snncompile.errors import SnnCompileError


def _progress() -> bool:
    """Progress bars go to stderr, shown where a person watches it (with --json too: stdout
    keeps the JSON alone)."""
    return sys.stderr.isatty()


def _print_json(data) -> None:
    print(json.dumps(data, indent=2, sort_keys=True))


def _cmd_bench(args: argparse.Namespace) -> None:
    from snncompile import api

    result = api.bench(args.what, num_envs=args.num_envs, seconds=args.seconds,
                       iterations=args.iterations, repeats=args.repeats,
                       rollout_steps=args.rollout_steps, no_large=args.no_large,
                       no_sanafe=args.no_sanafe)
    if args.json:
        return _print_json(result)
    for row in result.get("sanafe", {}).get("networks", ()):
        print(f"{row['network']:>44}: ours {row['ours_synops_per_s'] / 1e6:,.1f} M synaptic "
              f"events/s, SANA-FE {row['sanafe_synops_per_s'] / 1e6:,.2f} M "
              f"({row['speedup_vs_sanafe']:,.0f}x)")
    for key, value in result.items():
        if key not in ("samples", "shipped", "large_network", "sanafe"):
            print(f"{key:>28}: {value:,.1f}" if isinstance(value, float) else
                  f"{key:>28}: {value}")


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks with JSON output")
    p.add_argument("what", choices=["env", "train", "sim"],
                   help="env: VecEnv steps/s; train: PPO steps/s; sim: the chip model's synops/s")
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

def _cmd_train(args: argparse.Namespace) -> int:
    from snncompile import api
    from snncompile.task import json_object

    ppo = json_object(args.ppo, "--ppo") if args.ppo is not None else None
    summary = api.train(args.policy, args.timesteps, args.out, cycles=args.cycles,
                        seed=args.seed, resume=args.resume, impl=args.impl, start=args.start,
                        env=args.env, env_kwargs=args.env_kwargs, ppo=ppo,
                        energy_weight=args.energy_weight, energy_target=args.energy_target,
                        init=args.init, target=args.target, timing=args.timing,
                        window=args.window, readout=args.readout)
    return _print_train_summary(summary, args.json)


def _print_train_summary(summary: dict, as_json: bool) -> int:
    """Where best.zip is and its reward; 130 when the run was stopped."""
    if as_json:
        _print_json(summary)
    best = summary["best_rollout_reward"]
    best_text = f"best rollout reward {best:.2f} in {summary['best']}" if best is not None \
        else "no episode finished yet (no best.zip)"
    if summary["stopped"]:
        print(f"stopped at {summary['steps']:,} of {summary['steps_asked']:,} steps; "
              f"{best_text}; checkpoint {summary['last']}: run the same command with --resume "
              "to continue", file=sys.stderr)
        return 130
    if not as_json:
        print(f"trained to {summary['steps']:,} steps ({summary['minutes_this_run']:.1f} min "
              f"this run); {best_text}")
    return 0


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


def _finite_float(zero_allowed: bool):
    """argparse type: a finite number > 0 (a rate, a budget), or >= 0 (a weight)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not (0 <= value if zero_allowed else 0 < value) or value == float("inf"):
            raise argparse.ArgumentTypeError(
                f"must be {'a number >= 0' if zero_allowed else 'a positive number'}, got {text}")
        return value

    return parse


_positive_float, _non_negative_float = _finite_float(False), _finite_float(True)


SEED_HELP = "seed of the episodes (drawn from numpy's SeedSequence(seed))"


def _add_env_options(p, default: str = "the file's own task, else the quadcopter") -> None:
    p.add_argument("--env", default=None, metavar="ID",
                   help="a gymnasium env with Box observations and actions: a registered id "
                        "(Pendulum-v1), module:Class (importable), or quad for the quadcopter "
                        f"(default: {default})")
    p.add_argument("--env-kwargs", default=None, metavar="JSON",
                   help="keyword arguments for the env, a JSON object")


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


def _chip_kwargs(args: argparse.Namespace) -> dict:
    return {"timing": args.timing, "window": args.window, "readout": args.readout,
            "energy_table": args.energy_table}


def _cmd_eval(args: argparse.Namespace) -> None:
    from snncompile import api

    table = api.evaluate(args.policy, args.episodes, backend=args.backend, seed=args.seed,
                         deterministic=getattr(args, "deterministic", True), dr=args.dr,
                         start=args.start, env=args.env, env_kwargs=args.env_kwargs,
                         progress=_progress(), **_chip_kwargs(args))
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


def _cmd_simulate(args: argparse.Namespace) -> int:
    from snncompile import api

    if args.input is not None:
        return _simulate_inputs(args)
    if args.event_inputs:
        raise SnnCompileError("--event-inputs applies to --input runs (streams of events)")
    summary = api.simulate(args.policy, 100 if args.episodes is None else args.episodes,
                           target=args.target, seed=args.seed or 0, dr=args.dr,
                           start=args.start, env=args.env, env_kwargs=args.env_kwargs,
                           verify=args.verify, progress=_progress(), **_chip_kwargs(args))
    failed = summary.get("verify", {}).get("verdict") == "FAIL"
    if args.json:
        print(json.dumps(summary, indent=2))
        return 1 if failed else 0
    _print_table(summary["flight"])
    print(_hardware_summary(summary["hardware"]))
    if "verify" in summary:
        v, task_env = summary["verify"], summary["flight"].get("env")
        print(f"{v['verdict']}: {v['steps'] - v['mismatched_steps']} of {v['steps']} "
              f"{'env' if task_env else 'drone'}-steps bit-identical to numpy-int")
    return 1 if failed else 0


def _simulate_inputs(args: argparse.Namespace) -> int:
    """simulate --input: no env; the options of flight are refused."""
    from snncompile import api

    flight_only = {"--episodes": args.episodes is not None, "--seed": args.seed is not None,
                   "--dr": args.dr, "--start": args.start, "--env": args.env,
                   "--env-kwargs": args.env_kwargs, "--target": args.target}
    given = [name for name, value in flight_only.items() if value]
    if given:
        verb = "apply" if len(given) > 1 else "applies"
        raise SnnCompileError(f"{', '.join(given)} {verb} to flight; --input runs the graph on "
                              "the given inputs")
    summary = api.simulate_inputs(args.policy, args.input, verify=args.verify,
                                  event_inputs=args.event_inputs, **_chip_kwargs(args))
    failed = summary.get("verify", {}).get("verdict") == "FAIL"
    if args.json:
        print(json.dumps(summary, indent=2))
        return 1 if failed else 0
    _print_input_run(summary)
    return 1 if failed else 0


def _print_input_run(summary: dict) -> None:
    shape = summary["inputs_shape"]
    stream = len(shape) == 3
    unit = "timestep" if stream else "input"
    print(f"{shape[0]} {'streams' if stream else 'inputs'}"
          + (f" of {shape[1]} timesteps (state carried)" if stream else ""))
    print(_hardware_summary(summary["hardware"], unit))
    if stream:
        print(f"per stream: {summary['energy_per_stream_j'] * 1e9:.2f} nJ, "
              f"{summary['latency_per_stream_s'] * 1e6:.2f} us")
    if "verify" in summary:
        v = summary["verify"]
        print(f"{v['verdict']}: {shape[0] - v['mismatched_inputs']} of {shape[0]} "
              f"{unit.replace('timestep', 'stream')}s bit-identical to numpy-int")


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


def _cmd_compile(args: argparse.Namespace) -> None:
    from snncompile import api
    from snncompile.integer.report import format_report

    done = api.compile_file(args.policy, args.output, args.target,
                            calibration=args.calibration,
                            calibrate_episodes=args.calibrate_episodes,
                            allow_approx=_parse_approx(args.allow_approx), env=args.env,
                            env_kwargs=args.env_kwargs, critic=args.critic,
                            progress=_progress())
    if done["report"] is not None:
        print(json.dumps(done["report"], indent=2) if args.json else
              format_report(done["report"]))
    elif args.json:
        print(json.dumps({"wrote": [str(p) for p in done["wrote"]]}, indent=2))
    _notes(done["notes"])
    _written(args, done["wrote"])


def _notes(notes: list, prefix: str = "note") -> None:
    for line in notes:
        print(f"{prefix}: {line}", file=sys.stderr)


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
    from snncompile.api import load_graph
    from snncompile.ir.schedule import schedule

    graph = load_graph(args.file)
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
    from snncompile import api

    targets = [t.strip() for t in args.targets.split(",") if t.strip()] \
        if args.targets is not None else None
    report = api.check(args.file, args.against, backend=args.backend,
                       observations=args.observations, episodes=args.episodes, seed=args.seed,
                       targets=targets, trained=args.trained, env=args.env,
                       env_kwargs=args.env_kwargs, progress=_progress())
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        from snncompile.demo.quantization_loss import format_losses

        extra = format_losses(report["quantization"], targets) if targets else []
        print("\n".join([_check_summary(report), *extra, *report["verdict_lines"]]))
    return 0 if report["verdict"] == "PASS" else 1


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
    from snncompile import api

    if args.action == "export":
        if args.cycles or args.reset or args.reset_timing or args.convention or args.dt or \
                args.discretization:
            raise SnnCompileError("--cycles, --reset, --reset-timing, --convention, --dt and "
                                  "--discretization apply to nir import")
        done = api.nir_export(args.file, args.output, snntorch=args.snntorch)
    else:
        if args.snntorch:
            raise SnnCompileError("--snntorch applies to nir export")
        done = api.nir_import(args.file, args.output, cycles=args.cycles, reset=args.reset,
                              reset_timing=args.reset_timing, convention=args.convention,
                              dt=args.dt, discretization=args.discretization)
    _notes(done.pop("notes"), "snncompile: warning")
    if args.json:
        return print(json.dumps(done, indent=2))
    print(f"wrote {done['wrote']}")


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


def _cmd_emit_c(args: argparse.Namespace) -> None:
    from snncompile import api

    done = api.emit_c(args.file, args.output, selftest=args.selftest,
                      selftest_obs=args.selftest_obs, prefix=args.prefix, dense=args.dense)
    _notes(done.pop("notes"))
    if args.json:
        return print(json.dumps(done, indent=2))
    print("wrote " + ", ".join(done["wrote"]))


def _add_emit_c(sub) -> None:
    from snncompile.api.exporting import MAX_SELFTEST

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
    from snncompile import api

    report = api.verify(args.file, args.obs, args.backends)  # None: the graph's defaults
    print(json.dumps(report, indent=2) if args.json else _verify_lines(report))
    return 0 if report["verdict"] == "PASS" else 1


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
    from snncompile import api

    summary = api.run_file(args.file, args.input, args.output, args.backend)
    stream = " (one row per timestep: state carried)" if summary["stream"] else ""
    print(json.dumps(summary, indent=2) if args.json else
          f"wrote {summary['wrote']}: outputs {tuple(summary['outputs_shape'])}{stream}")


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
    from snncompile import api

    done = api.lava(args.file, args.output, obs=args.obs, episodes=args.episodes,
                    seed=args.seed, float_policy=args.float, progress=_progress())
    for warning in (n for n in done["notes"] if n.startswith("--obs")):
        print(f"warning: {warning}", file=sys.stderr)
    print(f"wrote {done['wrote']}: {done['lif_processes']} LIF, {done['dense_processes']} "
          f"Dense processes, {done['neurons']} neurons, {done['steps']}; run it in Lava: "
          f"{done['run']} (any Python with lava-nc 0.10; `make .venv-lava/.installed` in the "
          "snncompile checkout makes one)", file=sys.stderr if args.json else sys.stdout)
    _notes([n for n in done["notes"] if not n.startswith("--obs")])
    if args.json:  # stdout: the JSON alone
        return _print_json(done)
    if done["flights"] is not None:
        _print_flights(done["flights"])


def _print_flights(flights: dict) -> None:
    """The export's flight against the float policy's, on the same seeds."""
    line = lambda s: f"{s['mean_reward']:.2f}" + (  # noqa: E731 (no SE of one episode)
        f" +- {s['sem_reward']:.2f}, " if s["sem_reward"] is not None else ", ")
    crashes = lambda s: f"{s['crash_rate']:.1f} % crashes"  # noqa: E731
    exported = flights["exported"]
    text = f"flight ({exported['episodes']} episodes, seed {flights['seed']}): the export " \
        f"(hardware timing) {line(exported)}{crashes(exported)}"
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
    from snncompile import api

    result = api.mcu(args.folder, args.control_hz, args.fpu)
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

    from snncompile import api

    written = api.demo(args.out, args.episodes)
    print((Path(args.out) / "report.md").read_text())
    print("wrote " + ", ".join(str(p) for p in written))


def _add_demo(sub) -> None:
    p = sub.add_parser("demo", help="every shipped policy on every backend, compiled for "
                                    "loihi1, loihi2 and cortex-m7: one table "
                                    "(report/report.md, .json) and pictures")
    p.add_argument("--episodes", type=_episodes, default=20, help="episodes per row")
    p.add_argument("--out", default="report", help="folder for the report and pictures")
    p.set_defaults(func=_cmd_demo)


def _cmd_sweep(args: argparse.Namespace) -> None:
    from snncompile import api

    try:
        cycles = [int(c) for c in args.cycles.split(",")]
    except ValueError:
        raise SnnCompileError(f"--cycles {args.cycles!r}: expected integers like 2,5,10") \
            from None
    written = api.sweep(cycles, args.seeds, int(args.timesteps), args.out, args.episodes,
                        ray=args.ray, tau=args.tau, common_hz=args.common_hz,
                        hardware=not args.no_hardware, env=args.env, env_kwargs=args.env_kwargs)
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
    from snncompile import api

    try:
        weights = [float(w) for w in args.energy_weights.split(",")]
    except ValueError:
        raise SnnCompileError(f"--energy-weights {args.energy_weights!r}: expected numbers "
                              "like 0,3e-5,1e-4") from None
    written = api.frontier(weights, init=args.init, ann=args.ann, cycles=args.cycles,
                           timesteps=int(args.timesteps), out=args.out, episodes=args.episodes,
                           energy_target=args.energy_target, train=not args.no_train,
                           ray=args.ray)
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
