"""Copy a training run's best policy into examples/policies with its curve and eval table.

    python examples/ship_policy.py runs/snn_c10 snn_c10 [--episodes 1000]
    python examples/ship_policy.py --reevaluate snn_c10 [--gate-start-eval]
    [--policies DIR]

Writes NAME.zip (best.zip of the run), NAME_training.csv (steps, rollout mean episode reward)
and .png, and NAME_eval.json (`snncompile eval --episodes N --json`: deterministic, nominal
parameters, seed 0, the paper's start box); with --gate-start-eval also NAME_eval_gate.json
(`--start gate`: 1 m in front of a random gate, the public code's start). --reevaluate
rewrites only the eval tables of a shipped NAME.zip (its training run as recorded there).
--policies DIR reads and writes DIR instead of examples/policies (the tests use it).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from snncompile.flight.evaluate import fly_episodes, load_sb3_policy, summarize, torch_controller
from snncompile.training.curves import PAPER_CONVERGED, plot_training, read_training_csv

POLICIES = Path(__file__).parent / "policies"


def _evaluate(model, episodes: int, start: str, target: Path, run: Path,
              trained_from: str) -> dict:
    table = summarize(fly_episodes(torch_controller(model), episodes, seed=0, start=start)[0])
    table.update(policy=target.name, num_timesteps=int(model.num_timesteps), seed=0,
                 deterministic=True, domain_randomization=False, start=start,
                 training_run=run.as_posix(), trained_from_start=trained_from)
    return table


def ship(run: Path, name: str, episodes: int, gate_start_eval: bool,
         policies: Path = POLICIES, checkpoint: str = "best") -> None:
    """Copy, plot and evaluate one run's checkpoint (best.zip, or last.zip: an energy-aware
    run's measured frontier point is its last), from the paper's start box; with
    gate_start_eval also from the public code's gate start, into NAME_eval_gate.json."""
    policies.mkdir(parents=True, exist_ok=True)
    target = policies / f"{name}.zip"
    shutil.copyfile(run / f"{checkpoint}.zip", target)
    steps, rewards = read_training_csv(run / "progress.csv")
    (policies / f"{name}_training.csv").write_text(
        "timesteps,ep_rew_mean\n" + "".join(f"{s:.0f},{r}\n" for s, r in zip(steps, rewards)))
    state = json.loads((run / "train_state.json").read_text())
    trained_from = state.get("run", {}).get("start", "paper")
    plot_training(run / "progress.csv", policies / f"{name}_training.png",
                  f"{name}: PPO training (domain randomization, stochastic, {trained_from} start)",
                  PAPER_CONVERGED.get(name.removesuffix("_gate")))
    _write_evals(name, episodes, gate_start_eval, run, trained_from, policies)


def _write_evals(name: str, episodes: int, gate_start_eval: bool, run: Path,
                 trained_from: str, policies: Path = POLICIES) -> None:
    target = policies / f"{name}.zip"
    model = load_sb3_policy(target)
    for start in ("paper", "gate") if gate_start_eval else ("paper",):
        table = _evaluate(model, episodes, start, target, run, trained_from)
        suffix = "_gate" if start == "gate" else ""
        (policies / f"{name}_eval{suffix}.json").write_text(json.dumps(table, indent=2) + "\n")
        print(name, start, json.dumps({k: table[k] for k in ("mean_reward", "crash_rate",
                                                              "crash_rate_se", "mean_gates")}))


def reevaluate(name: str, episodes: int, gate_start_eval: bool,
               policies: Path = POLICIES) -> None:
    """New eval tables for a shipped policy, keeping the training run it records."""
    shipped = json.loads((policies / f"{name}_eval.json").read_text())
    run = Path(shipped.get("training_run") or f"examples/training/{name}")
    state = run / "train_state.json"
    recorded = json.loads(state.read_text()).get("run", {}) if state.exists() else {}
    _write_evals(name, episodes, gate_start_eval, run,
                 recorded.get("start", shipped["trained_from_start"]), policies)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, nargs="?", help="training run folder (best.zip)")
    parser.add_argument("name", help="name in examples/policies")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--checkpoint", choices=["best", "last"], default="best",
                        help="the run's best.zip (best rollout) or last.zip")
    parser.add_argument("--gate-start-eval", action="store_true",
                        help="also evaluate from gate starts (NAME_eval_gate.json)")
    parser.add_argument("--reevaluate", action="store_true",
                        help="only rewrite the eval tables of the shipped NAME.zip")
    parser.add_argument("--policies", type=Path, default=POLICIES,
                        help="policies folder to read and write (default: examples/policies)")
    args = parser.parse_args()
    if args.reevaluate:
        reevaluate(args.name, args.episodes, args.gate_start_eval, args.policies)
    else:
        ship(args.run, args.name, args.episodes, args.gate_start_eval, args.policies,
             args.checkpoint)
