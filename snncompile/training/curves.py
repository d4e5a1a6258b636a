"""Pictures people would rather look at than read: training curves (more in later issues)."""

from __future__ import annotations

import csv
from pathlib import Path

PAPER_CONVERGED = {"ann": 36.4, "snn_c10": 31.5}  # paper Fig. 3, reward after 20M steps
WINDOW_STEPS = 2_000_000  # smoothing window of run_summary (20 PPO rollouts of 100 x 1000 steps)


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
    steps, rewards = read_training_csv(csv_path)
    return _plot_curves({"rollout/ep_rew_mean": (steps, rewards)}, png_path, title,
                        "mean episode reward", paper_value)


def _plot_curves(curves: dict[str, tuple[list, list]], png_path: str | Path, title: str,
                 ylabel: str, paper_value: float | None) -> Path:
    """One PNG of reward curves (label -> (steps, values)), with the paper's value if given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for label, (steps, values) in curves.items():
        ax.plot([s / 1e6 for s in steps], values, label=label)
    if paper_value is not None:
        ax.axhline(paper_value, color="gray", ls="--", label=f"paper at 20M: {paper_value}")
    ax.set(xlabel="environment steps (millions)", ylabel=ylabel, title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8 if len(curves) > 1 else None)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
    return Path(png_path)


def _window_means(steps: list[float], rewards: list[float], window: float) -> list[float]:
    """Mean reward over the rows in (step - window, step], for every row."""
    means, start, total = [], 0, 0.0
    for end, reward in enumerate(rewards):
        total += reward
        while steps[start] <= steps[end] - window:
            total -= rewards[start]
            start += 1
        means.append(total / (end - start + 1))
    return means


def run_summary(csv_path: str | Path, threshold: float | None, at_steps: tuple = (2e7,),
                window: float = WINDOW_STEPS) -> dict:
    """One training run by the measures the paper and this project quote.

    best (single rollout), converged (mean of the last 10 % of the steps, the paper's measure),
    the mean over `window` steps ending at each of `at_steps`, and the first step where that
    windowed mean reaches `threshold` (None if never, or if no threshold is given)."""
    steps, rewards = read_training_csv(csv_path)
    if not steps:
        raise ValueError(f"{csv_path}: no rollout/ep_rew_mean rows")
    means = _window_means(steps, rewards, window)
    best = max(range(len(rewards)), key=rewards.__getitem__)
    tail = [r for s, r in zip(steps, rewards) if s > 0.9 * steps[-1]]
    reached = None if threshold is None else next(
        (s for s, m in zip(steps, means) if m >= threshold), None)
    windowed = {f"{a / 1e6:g}M": _mean_at(steps, means, a) for a in at_steps}
    return {"steps": steps[-1], "best": rewards[best], "best_at": steps[best],
            "converged": sum(tail) / len(tail), "window_mean_at": windowed,
            "threshold": threshold, "window_mean_reaches_threshold_at": reached}


def _mean_at(steps: list[float], means: list[float], at: float) -> float | None:
    """Windowed mean at the last row not after `at` (None if the run stops earlier)."""
    if steps[-1] < at:
        return None
    return next(m for s, m in zip(reversed(steps), reversed(means)) if s <= at)


def plot_runs(runs: dict[str, str | Path], png_path: str | Path, title: str,
              paper_value: float | None = None, window: float = WINDOW_STEPS) -> Path:
    """Windowed mean reward of several runs (name -> progress.csv) on one axis."""
    curves = {}
    for name, csv_path in runs.items():
        steps, rewards = read_training_csv(csv_path)
        curves[name] = (steps, _window_means(steps, rewards, window))
    return _plot_curves(curves, png_path, title,
                        f"mean episode reward ({window / 1e6:g}M-step mean)", paper_value)
