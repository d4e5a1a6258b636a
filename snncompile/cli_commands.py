"""Subcommands beyond bench: train, eval, ..."""

from __future__ import annotations

import argparse


def _cmd_train(args: argparse.Namespace) -> None:
    from snncompile.train import train

    train(args.policy, args.cycles, args.timesteps, args.out, seed=args.seed, resume=args.resume,
          implementation=args.impl)


def _add_train(sub) -> None:
    p = sub.add_parser("train", help="PPO training with the paper's settings")
    p.add_argument("--policy", choices=["snn", "ann"], required=True)
    p.add_argument("--cycles", type=int, default=10, help="SNN cycles per control step")
    p.add_argument("--timesteps", type=float, required=True, help="total env steps, e.g. 2e7")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.zip")
    p.add_argument("--impl", choices=["fused", "snntorch"], default="fused")
    p.set_defaults(func=lambda a: _cmd_train(_as_int_steps(a)))


def _as_int_steps(args: argparse.Namespace) -> argparse.Namespace:
    args.timesteps = int(args.timesteps)
    return args


def add_all(sub) -> None:
    """Register every subcommand on the argparse sub-parser collection."""
    _add_train(sub)
