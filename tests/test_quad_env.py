"""The gymnasium env and the SB3 VecEnv: API checks, equality, seeding, info dicts, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import snncompile.quad as quad
from snncompile.quad.env import QuadGatesEnv
from snncompile.quad.vecenv import QuadVecEnv


def test_gymnasium_check_env_on_the_registered_env():
    env = gym.make(quad.ENV_ID)
    check_env(env.unwrapped)
    sb3_check_env(QuadGatesEnv(), warn=False)


def _actions(steps: int, n: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (-0.5 + 0.4 * rng.standard_normal((steps, n, 4))).astype(np.float32)


def _fly_single(seed: int, actions: np.ndarray):
    env = QuadGatesEnv()
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        trace.append(np.append(obs, [reward, terminated, truncated]))
        if terminated or truncated:
            trace.append(env.reset()[0])
    return trace


def test_vecenv_drones_equal_single_envs_with_the_same_seeds():
    n, steps, seed = 5, 400, 11
    actions = _actions(steps, n)
    vec = QuadVecEnv(n, seed=seed)
    obs = vec.reset()
    vec_traces = [[obs[k]] for k in range(n)]
    for a in actions:
        obs, rewards, dones, infos = vec.step(a)
        for k in range(n):
            if dones[k]:
                final = infos[k]["terminal_observation"]
                truncated = infos[k]["TimeLimit.truncated"]
                vec_traces[k].append(np.append(final, [rewards[k], not truncated, truncated]))
                vec_traces[k].append(obs[k])
            else:
                vec_traces[k].append(np.append(obs[k], [rewards[k], False, False]))
    for k in range(n):
        single = _fly_single(seed + k, actions[:, k])
        assert len(single) == len(vec_traces[k])
        for a, b in zip(single, vec_traces[k]):
            np.testing.assert_array_equal(np.asarray(a, np.float32), np.asarray(b, np.float32))


def test_seeded_resets_are_deterministic():
    a, b = QuadGatesEnv(), QuadGatesEnv()
    assert np.array_equal(a.reset(seed=3)[0], b.reset(seed=3)[0])
    assert not np.array_equal(a.reset(seed=3)[0], a.reset(seed=4)[0])
    actions = _actions(100, 1)[:, 0]
    assert all(np.array_equal(x, y) for x, y in zip(_fly_single(9, actions),
                                                    _fly_single(9, actions)))


def test_each_env_gets_its_own_info_dict_with_episode_statistics():
    vec = QuadVecEnv(20, seed=0)
    vec.reset()
    finished = []
    for a in _actions(300, 20, seed=1):
        _, _, dones, infos = vec.step(a)
        assert len({id(i) for i in infos}) == 20
        finished += [(infos[k], vec.core.obs[k]) for k in np.flatnonzero(dones)]
    assert finished
    for info, _ in finished:
        assert set(info["episode"]) == {"r", "l", "t"}
        assert info["episode_stats"]["end_reason"] in {"ground", "out_of_box", "missed_gate",
                                                       "rate_limit", "time_limit"}
        assert info["TimeLimit.truncated"] == (info["episode_stats"]["end_reason"] == "time_limit")
        assert info["episode"]["r"] == pytest.approx(info["episode_stats"]["episode_return"])
    info, new_obs = finished[0]
    assert not np.array_equal(info["terminal_observation"], new_obs)  # reset happened after


def test_single_env_truncates_at_the_time_limit_only():
    env = QuadGatesEnv(start="gate", randomize_params=False)
    env.reset(seed=0)
    env.core.steps[0] = 1199  # last step of the 12 s episode
    env.core.states[0, 3:12] = 0.0
    _, _, terminated, truncated, info = env.step(np.full(4, -0.544, np.float32))
    assert truncated and not terminated
    assert info["episode_stats"]["end_reason"] == "time_limit"


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((1, 4)), [0.0, np.nan, 0.0, 0.0],
                                 [np.inf, 0, 0, 0]])
def test_bad_actions_raise_value_error_and_change_nothing(bad):
    env = QuadGatesEnv()
    env.reset(seed=0)
    before = env.core.states.copy()
    with pytest.raises(ValueError, match="action"):
        env.step(np.asarray(bad, dtype=np.float64))
    assert np.array_equal(before, env.core.states)


def test_vecenv_rejects_wrong_batch_shape():
    vec = QuadVecEnv(4, seed=0)
    vec.reset()
    with pytest.raises(ValueError, match=r"shape \(4, 4\)"):
        vec.step(np.zeros((3, 4)))


def test_out_of_range_actions_are_clipped():
    a, b = QuadGatesEnv(), QuadGatesEnv()
    a.reset(seed=5)
    b.reset(seed=5)
    oa = a.step(np.array([5.0, -7.0, 1.0, -1.0]))[0]
    ob = b.step(np.array([1.0, -1.0, 1.0, -1.0]))[0]
    assert np.array_equal(oa, ob)


def test_step_after_episode_end_asks_for_reset():
    env = QuadGatesEnv()
    env.reset(seed=0)
    env.core.states[0, 2] = -0.001
    env.core.states[0, 5] = 5.0
    assert env.step(np.zeros(4))[2]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))


def test_lower_control_rate_scales_the_time_limit():
    core = quad.QuadBatch(1, dt=0.02)
    assert core.max_steps == 600


def test_import_snncompile_registers_the_env_without_loading_it():
    import subprocess
    import sys

    code = ("import sys, snncompile, gymnasium as gym; assert 'numba' not in sys.modules; "
            "env = gym.make('snncompile/QuadGates-v0'); obs, _ = env.reset(seed=0); "
            "print(obs.shape)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(20,)"
