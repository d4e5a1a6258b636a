"""Environment demo: fly a hover-command-plus-noise baseline for a few episodes and print stats.

Run with `make demo`. Later issues replace this with the full train -> compile -> fly pipeline.
"""

from __future__ import annotations

import numpy as np

from snncompile.quad.vecenv import QuadVecEnv

HOVER_ACTION = -0.544  # facts file: hover needs U = 0.228, a = 2 U - 1


def main(episodes: int = 8, seed: int = 0) -> None:
    """Fly `episodes` episodes in parallel drones, one table row per finished episode."""
    env = QuadVecEnv(episodes, seed=seed, randomize_params=False, start="gate")
    env.reset()
    rng = np.random.default_rng(seed)
    done_once = np.zeros(episodes, dtype=bool)
    print(f"{'drone':>5} {'return':>8} {'steps':>6} {'gates':>5} {'mean v':>7} {'max v':>6}  end")
    while not done_once.all():
        actions = HOVER_ACTION + 0.05 * rng.standard_normal((episodes, 4))
        _, _, dones, infos = env.step(actions)
        for k in np.flatnonzero(dones & ~done_once):
            s = infos[k]["episode_stats"]
            print(f"{k:>5} {s['episode_return']:>8.2f} {s['length']:>6} {s['gates_passed']:>5} "
                  f"{s['mean_speed']:>7.2f} {s['max_speed']:>6.2f}  {s['end_reason']}")
            done_once[k] = True


if __name__ == "__main__":
    main()
