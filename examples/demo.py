"""`make demo`: the pipeline on the shipped policies, printed episode by episode.

1. The environment with a hover-command-plus-noise baseline (no learning).
2. Each shipped policy lowered to the graph IR and flown by the numpy reference backend, next
   to the torch policy it came from, on the same seeded episodes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snncompile.flight.evaluate import (
    EpisodeStats,
    fly_episodes,
    load_sb3_policy,
    summarize,
    torch_controller,
)

HOVER_ACTION = -0.544  # hover: U = 0.228 with the nominal parameters (params.py), a = 2 U - 1
POLICIES = Path(__file__).parent / "policies"
EPISODES = 8


def print_episodes(title: str, stats: list[EpisodeStats]) -> None:
    """One row per episode, then the crash rate."""
    print(f"\n{title}")
    print(f"{'ep':>3} {'return':>8} {'steps':>6} {'gates':>5} {'mean v':>7} {'max v':>6}  end")
    for k, s in enumerate(stats):
        print(f"{k:>3} {s.episode_return:>8.2f} {s.length:>6} {s.gates_passed:>5} "
              f"{s.mean_speed:>7.2f} {s.max_speed:>6.2f}  {s.end_reason}")
    print(f"    crash rate {summarize(stats)['crash_rate']:.0f} %")


def hover_baseline(seed: int = 0) -> None:
    """A policy that only knows the hover command."""
    rng = np.random.default_rng(seed)
    stats, _ = fly_episodes(lambda o: HOVER_ACTION + 0.05 * rng.standard_normal((len(o), 4)),
                            EPISODES, seed=seed, start="gate")
    print_episodes("hover command + noise, start 1 m before a gate (no learning)", stats)


def shipped_policies() -> None:
    """Torch policy vs its compiled graph on the numpy reference, same episodes."""
    from snncompile.backends import numpy_ref
    from snncompile.lower import lower_sb3_zip

    for path in sorted(POLICIES.glob("*.zip")):
        graph = lower_sb3_zip(path)
        model = load_sb3_policy(path)
        print_episodes(f"{path.name} (torch, {model.num_timesteps / 1e6:.1f}M training steps)",
                       fly_episodes(torch_controller(model), EPISODES)[0])
        print_episodes(f"{path.name} compiled, C = {graph.cycles}, numpy reference backend",
                       fly_episodes(numpy_ref.make_controller(graph), EPISODES)[0])


if __name__ == "__main__":
    hover_baseline()
    shipped_policies()
