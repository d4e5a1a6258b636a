"""Pictures people would rather look at than read: training curves (more in later issues)."""

from __future__ import annotations

import csv
from pathlib import Path

PAPER_CONVERGED = {"ann": 36.4, "snn_c10": 31.5}  # paper Fig. 3, reward after 20M steps


def read_training_csv(path: str | Path) -> tuple[list[float], list[float]]:
    """(timesteps, rollout mean episode reward) from an SB3 progress.csv, together with the
    progress_<steps>.csv parts that earlier (resumed) sessions of the same run left beside it."""
    path = Path(path)
    rows = {}
    for part in sorted(path.parent.glob("progress_*.csv")) + [path]:
        with open(part, newline="") as f:
            for row in csv.DictReader(f):
                if row.get("rollout/ep_rew_mean"):
                    rows[float(row["time/total_timesteps"])] = float(row["rollout/ep_rew_mean"])
    steps = sorted(rows)
    return steps, [rows[s] for s in steps]


def plot_training(csv_path: str | Path, png_path: str | Path, title: str,
                  paper_value: float | None = None) -> Path:
    """Training curve PNG (mean episode reward vs steps), with the paper's value if given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, rewards = read_training_csv(csv_path)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot([s / 1e6 for s in steps], rewards, label="rollout/ep_rew_mean")
    if paper_value is not None:
        ax.axhline(paper_value, color="gray", ls="--", label=f"paper at 20M: {paper_value}")
    ax.set(xlabel="environment steps (millions)", ylabel="mean episode reward", title=title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
    return Path(png_path)
