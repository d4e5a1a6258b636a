"""Summarize training runs by the measures quoted in the notes, as JSON, with a comparison plot.

    python examples/training_runs.py examples/training/ann examples/training/ann_seed*  \\
        --png examples/training/ann_runs.png --title "ANN from the paper's box"

For each run folder (progress.csv + train_state.json): policy, start mode and the
figures from snncompile.report.run_summary (best rollout, converged = mean of the last 10 % of
steps, 2M-step mean at 20M, 30M and 50M steps, first step where the 2M-step mean reaches the
paper's Fig. 3 value for that policy: ANN 36.4, SNN C=10 31.5; none for other cycle counts).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from snncompile.training.curves import PAPER_CONVERGED, plot_runs, run_summary

AT_STEPS = (2e7, 3e7, 5e7)


def paper_value(run: dict) -> float | None:
    """The paper's Fig. 3 reward for this kind of policy (None for cycle counts it does not
    report at 20M)."""
    if run["policy"] == "ann":
        return PAPER_CONVERGED["ann"]
    return PAPER_CONVERGED.get(f"snn_c{run['cycles']}")


def summarize_run(folder: Path) -> dict:
    """run_summary of one folder, with what train_state.json says the run was."""
    state_path = folder / "train_state.json"
    if not state_path.is_file():
        raise SystemExit(f"{folder}: no train_state.json (not a `snncompile train` folder)")
    run = json.loads(state_path.read_text())["run"]
    summary = run_summary(folder / "progress.csv", paper_value(run), at_steps=AT_STEPS)
    return {"run": folder.name, **run, **summary}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="training output folders")
    parser.add_argument("--png", type=Path, help="plot the runs' 2M-step mean reward here")
    parser.add_argument("--title", default="training runs")
    args = parser.parse_args()
    summaries = [summarize_run(folder) for folder in args.runs]
    print(json.dumps(summaries, indent=2))
    if args.png:
        thresholds = {paper_value(s) for s in summaries}
        plot_runs({s["run"]: folder / "progress.csv" for s, folder in zip(summaries, args.runs)},
                  args.png, args.title, thresholds.pop() if len(thresholds) == 1 else None)


if __name__ == "__main__":
    main()
