"""Command-line interface: a thin layer of argument parsing over the Python API."""

from __future__ import annotations

import argparse
import json
import sys

from snncompile.errors import SnnCompileError


def _print_json(data) -> None:
    print(json.dumps(data, indent=2, sort_keys=True))


def _cmd_bench(args: argparse.Namespace) -> None:
    from snncompile import bench

    if args.what == "env":
        result = bench.bench_env(num_envs=args.num_envs, seconds=args.seconds)
    else:
        from snncompile import bench_train

        result = bench_train.bench_train(iterations=args.iterations, repeats=args.repeats)
    if args.json:
        _print_json(result)
    else:
        for key, value in result.items():
            if key != "samples":
                print(f"{key:>28}: {value:,.1f}" if isinstance(value, float) else
                      f"{key:>28}: {value}")


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks with JSON output")
    p.add_argument("what", choices=["env", "train"])
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--num-envs", type=int, default=100)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--iterations", type=int, default=2, help="PPO iterations per policy (train)")
    p.add_argument("--repeats", type=int, default=2,
                   help="interleaved runs per policy, best kept (train)")
    p.set_defaults(func=_cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    """All subcommands; each module adds its own."""
    parser = argparse.ArgumentParser(prog="snncompile", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_bench(sub)
    from snncompile import cli_commands

    cli_commands.add_all(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; user errors print one line and exit with status 2."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except SnnCompileError as err:
        print(f"snncompile: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("snncompile: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
