"""Closed-loop evaluation: independent episode streams per seed, and their error bars."""

import math
import statistics
from pathlib import Path

import numpy as np
import pytest

from snncompile.flight.evaluate import episode_seeds, fly_episodes, fly_trajectory, summarize
from snncompile.quad.env import QuadGatesEnv
from tests.graphs import hover_command


def _hover(obs: np.ndarray) -> np.ndarray:
    return np.full((len(obs), 4), hover_command())


def _starts(seed: int, episodes: int) -> np.ndarray:
    """The first observation of every episode of a seed."""
    _, seen = fly_episodes(_hover, episodes, seed=seed, record_obs=episodes)
    return seen


def test_seeds_give_unrelated_episodes_not_shifted_copies():
    """Seeds s .. s+N-1 once made seeds 1, 2 and 3 share 999 of 1000 episodes."""
    starts = {seed: {tuple(row) for row in _starts(seed, 50)} for seed in (1, 2, 3)}
    assert not starts[1] & starts[2] and not starts[2] & starts[3]
    assert len(set(episode_seeds(1, 1000)) & set(episode_seeds(2, 1000))) == 0


def test_a_short_run_is_the_first_episodes_of_a_long_one():
    short, long = fly_episodes(_hover, 3, seed=9)[0], fly_episodes(_hover, 8, seed=9)[0]
    assert [s.episode_return for s in short] == [s.episode_return for s in long[:3]]


def test_episode_i_is_a_single_env_reset_with_its_seed():
    starts = _starts(4, 5)
    env = QuadGatesEnv()
    for i, env_seed in enumerate(episode_seeds(4, 5)):
        obs, _ = env.reset(seed=env_seed)
        assert np.array_equal(obs, starts[i].astype(obs.dtype))
    positions = fly_trajectory(_hover, seed=4)[0]
    assert positions.shape[1] == 3  # episode 0 of seed 4, as fly_episodes flies it
    assert fly_trajectory(_hover, seed=4)[3].episode_return == \
        fly_episodes(_hover, 1, seed=4)[0][0].episode_return


POLICIES = Path(__file__).parent.parent / "examples" / "policies"


def _shipped_ann_with_motors_off_for_the_first(drones: int):
    """The shipped ANN (9 % crashes over 1000 episodes) flying every drone but the first
    `drones`, whose motors it cuts (action -1: U = 0), so that they fall to the ground."""
    from snncompile.backends import numpy_ref
    from snncompile.lower import lower_sb3_zip

    ann = numpy_ref.make_controller(lower_sb3_zip(POLICIES / "ann.zip"))

    def act(obs: np.ndarray) -> np.ndarray:
        actions = ann(obs)
        actions[:drones] = -1.0
        return actions

    return act


def test_summary_carries_standard_errors():
    """Oracle: the standard library's statistics.stdev of the per-episode returns over
    sqrt(n), and a binomial proportion's sqrt(p (1 - p) / n) of the crash flags, where a crash
    is any end but the time limit; the policy crashes some of the episodes, not all."""
    episodes = 10
    stats = fly_episodes(_shipped_ann_with_motors_off_for_the_first(3), episodes, seed=0)[0]
    crashed = [s.end_reason != "time_limit" for s in stats]
    assert [s.end_reason for s in stats[:3]] == ["ground"] * 3
    assert 3 <= sum(crashed) <= episodes - 2  # two episodes or more in each group: every
    # standard error below is defined and nonzero (no 0 == 0 check)
    table = summarize(stats)

    rate = sum(crashed) / episodes
    assert table["crash_rate"] == pytest.approx(100 * rate, rel=1e-12)
    assert table["crash_rate_se"] == pytest.approx(100 * math.sqrt(rate * (1 - rate) / episodes),
                                                   rel=1e-12)
    groups = {"all": [True] * episodes, "crashed": crashed,
              "successful": [not c for c in crashed]}
    for group, member in groups.items():
        returns = [s.episode_return for s, m in zip(stats, member) if m]
        row = table if group == "all" else table[group]
        assert row["episodes"] == len(returns), group
        sem = statistics.stdev(returns) / math.sqrt(len(returns))
        assert sem > 0 and row["sem_reward"] == pytest.approx(sem, rel=1e-9), group


def test_check_compares_actions_as_the_env_applies_them(monkeypatch):
    """A float32 torch mean of 130.00003 and a float64 one of 130.0 both fly as 1.0."""
    from snncompile.backends.result import Result
    from snncompile.flight import compare
    from snncompile.ir import ops
    from snncompile.ir.graph import Graph

    graph = Graph({"cycles": 1})  # an ANN-like actor: no neurons, no spike flips to explain
    graph.add("obs", ops.Input(2))
    graph.add("fc", ops.Dense(np.ones((4, 2)), np.zeros(4)), "obs")
    graph.add("action", ops.Output(4), "fc")
    obs = np.zeros((2, 2))
    ours = np.array([[130.0, 0.25, -0.5, 0.0], [0.1, 0.2, 0.3, 0.4]])
    theirs = ours + np.array([[3e-5, 0, 0, 0], [0, 0, 2e-5, 0]])
    monkeypatch.setattr(compare, "torch_actions", lambda model, o: theirs)
    report = compare.open_loop(graph, None, lambda g, o: Result(outputs=ours), obs)
    assert report["max_unclipped_action_diff"] == np.abs(ours - theirs).max()
    assert report["max_action_diff"] == np.abs(ours[1, 2] - theirs[1, 2])
    assert report["unexplained_action_mismatches"] == 1  # the 2e-5 inside [-1, 1] still counts


def test_returns_carry_neurobenchs_closed_loop_risk():
    """NeuroBench's closed-loop figures: mean, standard deviation and risk, the mean of the
    worst 5 % of episode returns. By hand: returns 0..99 -> the worst 5 are 0..4, risk 2.0;
    ten episodes -> the worst one; one episode -> itself."""
    from types import SimpleNamespace

    from snncompile.flight.evaluate import group_returns, risk

    episodes = [SimpleNamespace(episode_return=float(r), length=10) for r in range(100)]
    table = group_returns(episodes)
    assert table["risk_reward"] == 2.0 and table["mean_reward"] == 49.5
    assert table["std_reward"] == pytest.approx(np.std(np.arange(100.0)))
    assert risk(np.arange(10.0)[::-1]) == 0.0 and risk(np.array([3.0])) == 3.0


def test_a_recording_flight_counts_observations_not_the_episodes_it_never_finishes(capsys):
    """Recording stops once enough observations are in, long before its 200 episodes end: its
    bar counts those observations (a bar of 200 episodes estimated an hour for a minute's
    work)."""
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import fly_episodes
    from snncompile.lower import lower_sb3_zip

    controller = numpy_ref.make_controller(lower_sb3_zip("examples/policies/snn_c10.zip"))
    _, obs = fly_episodes(controller, 200, record_obs=1000, progress=True, until_recorded=True)
    bar = capsys.readouterr().err.replace("\r", "\n")
    assert obs.shape == (1000, 20)
    assert "recording" in bar and "/1000" in bar and "observation" in bar
    assert "/200" not in bar and "episode" not in bar
