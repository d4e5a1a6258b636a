"""Any gymnasium task (snncompile/task.py, flight/gym_flight.py): flights against episodes
computed by hand on a toy env (tests/toy_envs.py), its vector form against its single form,
the action mapping by hand, and the CLI on Pendulum-v1 and MountainCarContinuous-v0 end to end
(train a few hundred steps, eval, compile for loihi2 and cortex-m7, fly every backend, check)."""

import json
import zipfile

import numpy as np
import pytest

from snncompile.cli import main
from snncompile.errors import SnnCompileError
from snncompile.flight.evaluate import episode_seeds, fly_episodes, summarize
from snncompile.task import QUAD, env_actions, make_env, parse_task
from tests import toy_envs

SINGLE = parse_task("tests.toy_envs:IntegratorEnv")
VECTOR = parse_task("snncompile-test/Integrator-v0")


def constant(action: float):
    return lambda obs: np.full((obs.shape[0], 1), action)


def by_hand(seed: int, policy_action: float, limit: float = 10.0):
    """(return, length, success) of the toy episode: x0 from the env's own seeded reset, then
    the update of the docstring, u = 3 a for a policy action a in [-1, 1]."""
    x = float(toy_envs.IntegratorEnv().reset(seed=seed)[0][0])
    total, u = 0.0, 3.0 * policy_action
    for step in range(1, toy_envs.MAX_STEPS + 1):
        x += u
        total -= abs(x)
        if abs(x) > limit:
            return total, step, True
    return total, toy_envs.MAX_STEPS, None


@pytest.mark.parametrize("task", [SINGLE, VECTOR], ids=["single envs", "vector form"])
@pytest.mark.parametrize("action", [0.5, 1.0, -1.7])
def test_toy_flights_match_episodes_computed_by_hand(task, action):
    toy_envs.register()
    episodes, seen = fly_episodes(constant(action), 7, seed=3, record_obs=3, task=task)
    seeds = episode_seeds(3, 7)
    for episode, seed in zip(episodes, seeds):
        total, length, success = by_hand(seed, max(-1.0, min(1.0, action)))
        assert episode.episode_return == pytest.approx(total, abs=1e-5)
        assert (episode.length, episode.success) == (length, success)
        assert episode.end_reason == ("terminated" if success else "time_limit")
    first_x = [toy_envs.IntegratorEnv().reset(seed=s)[0][0] for s in seeds[:3]]
    np.testing.assert_array_equal(seen, np.array([[x, 0.0] for x in first_x], np.float32))


def test_env_kwargs_reach_the_env_and_rates_come_from_its_info():
    task = parse_task("tests.toy_envs:IntegratorEnv", '{"limit": 5}')
    episodes, _ = fly_episodes(constant(0.3), 40, seed=0, task=task)
    expected = [by_hand(s, 0.3, limit=5.0) for s in episode_seeds(0, 40)]
    assert [e.length for e in episodes] == [length for _, length, _ in expected]
    table = summarize(episodes)
    successes = sum(bool(s) for _, _, s in expected)
    assert 0 < successes < 40  # both kinds of episode occur: the columns are exercised
    assert table["success_rate"] == pytest.approx(100 * successes / 40)
    assert table["successful"]["episodes"] == successes
    assert table["unsuccessful"]["episodes"] == 40 - successes
    assert table["mean_reward"] == pytest.approx(np.mean([r for r, _, _ in expected]))
    assert "mean_gates" not in table and "crash_rate" not in table


def test_first_episodes_are_those_of_a_shorter_run():
    long_run, _ = fly_episodes(constant(0.3), 300, seed=5, task=SINGLE)  # two chunks of 256
    short_run, _ = fly_episodes(constant(0.3), 10, seed=5, task=SINGLE)
    assert long_run[:10] == short_run


def test_actions_are_mapped_onto_the_env_bounds_by_hand():
    low, high = np.array([-2.0, 0.0, -np.inf]), np.array([2.0, 10.0, np.inf])
    mapped = env_actions(np.array([[0.5, -1.0, 7.0], [3.0, 0.0, -7.0]]), low, high)
    np.testing.assert_array_equal(mapped, [[1.0, 0.0, 7.0], [2.0, 5.0, -7.0]])


@pytest.mark.parametrize("env, kwargs, message", [
    ("CartPole-v1", None, "its action space is Discrete(2); snncompile trains and flies flat "
                          "Box observations and Box actions"),
    ("NoSuchEnv-v0", None, "env NoSuchEnv-v0: Environment `NoSuchEnv` doesn't exist."),
    ("tests.toy_envs:Missing", None, "module tests.toy_envs has no Missing"),
    ("no_such_module:Env", None, "cannot import no_such_module"),
    ("Pendulum-v1", '{"gravity": 1}', "cannot make the env (TypeError:"),
])
def test_an_env_that_cannot_be_flown_is_refused_in_one_line(env, kwargs, message):
    with pytest.raises(SnnCompileError, match=None) as err:
        make_env(parse_task(env, kwargs))
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("env, kwargs, message", [
    (None, '{"g": 1}', "--env-kwargs needs --env"),
    ("Pendulum-v1", "{g: 1}", "not JSON"),
    ("Pendulum-v1", "[1]", "expected a JSON object"),
    ("quad", '{"g": 1}', "the quadcopter (snncompile/QuadGates-v0) takes none")])
def test_env_options_are_checked(env, kwargs, message):
    with pytest.raises(SnnCompileError) as err:
        parse_task(env, kwargs)
    assert message in str(err.value)
    assert parse_task("quad") == QUAD and parse_task(None) == QUAD


TINY_PPO = '{"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}'


@pytest.fixture(scope="module")
def pendulum_run(tmp_path_factory):
    """A tiny SNN trained on Pendulum-v1 (two rollouts of 2 x 64 steps)."""
    out = tmp_path_factory.mktemp("pendulum") / "run"
    assert main(["train", "--policy", "snn", "--cycles", "4", "--timesteps", "256", "--env",
                 "Pendulum-v1", "--ppo", TINY_PPO, "--out", str(out)]) == 0
    return out


def test_a_policy_zip_records_its_task_and_eval_flies_it(pendulum_run, capsys):
    with zipfile.ZipFile(pendulum_run / "last.zip") as zf:
        record = json.loads(zf.read("snncompile_task.json"))
    assert (record["env"], record["obs_size"], record["action_size"]) == ("Pendulum-v1", 3, 1)
    assert (record["action_low"], record["control_period_s"]) == ([-2.0], 0.05)
    capsys.readouterr()
    assert main(["eval", str(pendulum_run / "last.zip"), "--episodes", "3", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table["env"] == "Pendulum-v1" and table["mean_length"] == 200.0  # its time limit
    assert "mean_gates" not in table


def test_pendulum_compiles_and_flies_on_every_backend(pendulum_run, tmp_path, capsys):
    """The loihi2 and cortex-m7 compiles calibrate in Pendulum flights; every backend flies
    the same seeded episodes; the chip steps bit for bit with numpy-int."""
    zip_path = str(pendulum_run / "last.zip")
    for target in ("loihi2", "cortex-m7"):
        assert main(["compile", zip_path, "--target", target, "--calibrate-episodes", "2",
                     "-o", str(tmp_path / f"{target}.snn")]) == 0
    capsys.readouterr()
    returns = {}
    for graph, backend in (("loihi2", "numpy-int"), ("loihi2", "loihi"),
                           ("cortex-m7", "numpy-int"), ("cortex-m7", "c")):
        assert main(["eval", str(tmp_path / f"{graph}.snn"), "--backend", backend,
                     "--episodes", "3", "--json"]) == 0
        table = json.loads(capsys.readouterr().out)
        assert table["env"] == "Pendulum-v1"
        returns[graph, backend] = table["mean_reward"]
    assert returns["loihi2", "numpy-int"] == returns["loihi2", "loihi"]
    assert returns["cortex-m7", "numpy-int"] == returns["cortex-m7", "c"]
    assert main(["simulate", str(tmp_path / "loihi2.snn"), "--episodes", "2", "--verify",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["verify"]["verdict"] == "PASS" and summary["verify"]["steps"] == 400
    assert summary["energy_per_inference_j"] > 0


def test_check_compares_the_graph_with_the_pendulum_policy(pendulum_run, capsys):
    zip_path = str(pendulum_run / "last.zip")
    assert main(["check", zip_path, "--against", zip_path, "--observations", "300",
                 "--episodes", "3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["verdict"] == "PASS" and "crash_rate_diff_points" not in report["closed_loop"]


def test_mountain_car_trains_evals_and_checks(tmp_path, capsys):
    """Episodes cut to 200 steps (gymnasium's max_episode_steps; its own limit is 999): every
    path of train, eval and check runs, in a fifth of the flying."""
    out = tmp_path / "car"
    short = ["--env-kwargs", '{"max_episode_steps": 200}']
    assert main(["train", "--policy", "snn", "--cycles", "3", "--timesteps", "128", "--env",
                 "MountainCarContinuous-v0", "--ppo", TINY_PPO, "--out", str(out)]) == 0
    policy = str(out / "last.zip")
    capsys.readouterr()
    assert main(["eval", policy, "--episodes", "2", "--json", *short]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["env"] == "MountainCarContinuous-v0" and report["mean_length"] <= 200
    assert main(["check", policy, "--against", policy, "--observations", "200",
                 "--episodes", "2", *short]) == 0
    assert "PASS: closed loop, mean reward rel diff" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["train", "--policy", "snn", "--timesteps", "100", "--out", "x", "--env", "Pendulum-v1",
      "--start", "gate"], "--start applies to the quadcopter, not Pendulum-v1"),
    (["train", "--policy", "snn", "--timesteps", "100", "--out", "x", "--ppo",
      '{"n_stepz": 5}'], "--ppo: unknown setting 'n_stepz'"),
    (["train", "--policy", "snn", "--timesteps", "100", "--out", "x", "--ppo",
      '{"n_steps": 0}'], "--ppo: n_steps must be a positive integer, got 0"),
    (["eval", "examples/policies/snn_c10.zip", "--env", "Pendulum-v1"],
     "examples/policies/snn_c10.zip: policy expects observations (20,) and actions (4,), the "
     "env Pendulum-v1 has (3,) and (1,)"),
    (["eval", "examples/policies/snn_c10.zip", "--env", "Pendulum-v1", "--dr"],
     "--dr applies to the quadcopter, not Pendulum-v1"),
])
def test_task_options_are_refused_in_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path) if argv[0] == "train" else None
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not (tmp_path / "x").exists()


def test_sweep_trains_and_flies_another_task_at_its_own_rate(tmp_path, capsys):
    """One C on Pendulum-v1: one PPO rollout (4 envs x 1024 steps, its default settings), then
    the float graph flown at the env's rate, 1 / dt = 20 Hz."""
    out = tmp_path / "sweep"
    assert main(["sweep", "--cycles", "2", "--seeds", "1", "--timesteps", "4096", "--episodes",
                 "2", "--no-hardware", "--env", "Pendulum-v1", "--out", str(out)]) == 0
    row = json.loads((out / "sweep.json").read_text())["2"]["conditions"]["env rate"]
    assert row["control_hz"] == pytest.approx(20.0) and row["mean_length"] == [200.0, 0.0]
    assert "length 200 at 20 Hz" in (out / "sweep.md").read_text()
    assert "no time estimate" in capsys.readouterr().err


# What a new-user trial of the --env commands found (each refused in one line, exit 2, with
# nothing written; or now working as a user expects)

def test_an_env_without_a_time_limit_ends_its_episodes_after_the_default_steps():
    from snncompile.task import DEFAULT_EPISODE_STEPS

    task = parse_task("gymnasium.envs.classic_control.pendulum:PendulumEnv")  # no TimeLimit
    episodes, _ = fly_episodes(constant(0.0), 1, task=task)
    assert episodes[0].length == DEFAULT_EPISODE_STEPS and episodes[0].end_reason == "time_limit"


@pytest.mark.parametrize("argv, message", [
    (["train", "--policy", "snn", "--timesteps", "256", "--out", "run", "--env", "CartPole-v1"],
     "env CartPole-v1: its action space is Discrete(2)"),
    (["train", "--policy", "snn", "--timesteps", "256", "--out", "run", "--env", "Pendulum-v1",
      "--init", "INIT"], "--init INIT: a policy of 20 observations and 4 actions; the task "
                         "has 3 and 1"),
    (["train", "--policy", "snn", "--timesteps", "256", "--out", "run", "--env", "Pendulum-v1",
      "--ppo", '{"learning_rate": -1}'], "--ppo: learning_rate must be a finite number above 0"),
    (["train", "--policy", "snn", "--timesteps", "256", "--out", "run", "--env", "Pendulum-v1",
      "--ppo", '{"gamma": 1.5}'], "--ppo: gamma must be a finite number in [0, 1], got 1.5"),
    (["train", "--policy", "snn", "--timesteps", "256", "--out", "run", "--env", "Pendulum-v1",
      "--env-kwargs", '{"g": "x"}'], "env Pendulum-v1 {\"g\": \"x\"}: cannot reset and step it"),
    (["eval", "INIT", "--env", "os:getcwd"], "env os:getcwd: made a str, not a gymnasium Env"),
    (["eval", "INIT", "--env", "Pendulum-v1", "--env-kwargs", '{"g": NaN}'],
     "NaN is not a number an env can take"),
])
def test_trial_refusals(argv, message, tmp_path, monkeypatch, capsys):
    init = str(__import__("pathlib").Path("examples/policies/snn_c10.zip").resolve())
    monkeypatch.chdir(tmp_path)
    assert main([init if a == "INIT" else a for a in argv]) == 2
    err = capsys.readouterr().err
    assert message.replace("INIT", init) in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []  # no run folder, nothing half-written


def test_compile_refuses_an_env_the_graph_cannot_fly(pendulum_run, tmp_path, capsys):
    out = tmp_path / "o.snn"
    assert main(["compile", str(pendulum_run / "last.zip"), "--target", "float", "--env",
                 "MountainCarContinuous-v0", "-o", str(out)]) == 2
    assert "graph maps 3 inputs to 1 outputs" in capsys.readouterr().err and not out.exists()


def test_a_sweep_refuses_a_run_folder_trained_on_another_env(tmp_path, capsys):
    run = tmp_path / "sweep" / "c2_s0"
    run.mkdir(parents=True)
    (run / "train_state.json").write_text(json.dumps({"num_timesteps": 4096, "run": {
        "policy": "snn", "cycles": 2, "task": {"env": "Pendulum-v1", "env_kwargs": {}}}}))
    assert main(["sweep", "--cycles", "2", "--seeds", "1", "--timesteps", "4096", "--episodes",
                 "1", "--no-hardware", "--out", str(tmp_path / "sweep")]) == 2
    assert "a run trained on Pendulum-v1, not snncompile/QuadGates-v0; give another --out" in \
        capsys.readouterr().err
    assert sorted(p.name for p in run.iterdir()) == ["train_state.json"]


def test_env_kwargs_alone_apply_to_the_files_env_and_resume_keeps_the_runs_env(
        pendulum_run, capsys):
    capsys.readouterr()
    assert main(["eval", str(pendulum_run / "last.zip"), "--env-kwargs", '{"g": 5.0}',
                 "--episodes", "1", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert (table["env"], table["env_kwargs"]) == ("Pendulum-v1", {"g": 5.0})
    assert main(["train", "--policy", "snn", "--cycles", "4", "--timesteps", "300", "--ppo",
                 TINY_PPO, "--out", str(pendulum_run), "--resume"]) == 0  # no --env given
    assert "so --timesteps 300 trains to 384" in capsys.readouterr().err  # 256 + one rollout
    state = json.loads((pendulum_run / "train_state.json").read_text())
    assert state["num_timesteps"] == 384 and state["run"]["task"]["env"] == "Pendulum-v1"
