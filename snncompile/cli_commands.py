"""Subcommands beyond bench: train, eval, ..."""

from __future__ import annotations

import argparse


def _cmd_train(args: argparse.Namespace) -> None:
    from snncompile.train import train

    train(args.policy, args.cycles, args.timesteps, args.out, seed=args.seed, resume=args.resume,
          implementation=args.impl, start=args.start)


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="PPO training with the paper's settings")
    p.add_argument("--policy", choices=["snn", "ann"], required=True)
    p.add_argument("--cycles", type=int, default=10, help="SNN cycles per control step")
    p.add_argument("--timesteps", type=float, required=True, help="total env steps, e.g. 2e7")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.zip")
    p.add_argument("--impl", choices=["fused", "snntorch"], default="fused")
    p.add_argument("--start", choices=["paper", "gate"], default="paper",
                   help="episode start mode (paper: the paper's wide box)")
    p.set_defaults(func=lambda a: _cmd_train(_as_int_steps(a)))


def _as_int_steps(args: argparse.Namespace) -> argparse.Namespace:
    args.timesteps = int(args.timesteps)
    return args


def _cmd_eval(args: argparse.Namespace) -> None:
    import json

    from snncompile.evaluate import fly_episodes, load_sb3_policy, summarize, torch_controller

    if not args.deterministic:
        import torch

        torch.manual_seed(args.seed)
    controller = torch_controller(load_sb3_policy(args.policy), args.deterministic)
    stats, _ = fly_episodes(controller, args.episodes, seed=args.seed, randomize=args.dr,
                            start=args.start)
    table = summarize(stats)
    table.update(policy=str(args.policy), seed=args.seed, deterministic=args.deterministic,
                 domain_randomization=args.dr, start=args.start)
    if args.json:
        print(json.dumps(table, indent=2))
    else:
        _print_table(table)


def _print_table(table: dict) -> None:
    keys = ("episodes", "mean_reward", "std_reward", "max_reward", "mean_length", "mean_speed",
            "max_speed", "mean_gates")
    print(f"{'':>12} {'all':>10} {'crashed':>10} {'successful':>10}")
    for key in keys:
        row = [table.get(key), table["crashed"].get(key), table["successful"].get(key)]
        print(f"{key:>12} " + " ".join(f"{v:>10.2f}" if v is not None else f"{'-':>10}"
                                         for v in row))
    print(f"{'crash rate':>12} {table['crash_rate']:>9.1f}%")


def _add_eval(sub) -> None:
    p = sub.add_parser("eval", help="fly a policy N episodes, Table 1 metrics")
    p.add_argument("policy", help="SB3 .zip from `snncompile train`")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    group = p.add_mutually_exclusive_group()
    group.add_argument("--deterministic", dest="deterministic", action="store_true", default=True)
    group.add_argument("--stochastic", dest="deterministic", action="store_false")
    p.add_argument("--dr", action="store_true", help="domain randomization on")
    p.add_argument("--start", choices=["paper", "gate"], default="paper")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_eval)


def add_all(sub) -> None:
    """Register every subcommand on the argparse sub-parser collection."""
    _add_train(sub)
    _add_eval(sub)
