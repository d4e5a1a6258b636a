"""Track, gate logic, reward, observation, termination and randomization."""

import math

import numpy as np
import pytest

from snncompile.quad import dynamics as dyn
from snncompile.quad.core import QuadBatch
from snncompile.quad.params import K_L, NOMINAL
from snncompile.quad.track import FIGURE_EIGHT, physical_gate_count
from tests.graphs import HOVER_W, hover_command


def test_track_has_eight_passages_over_seven_gates():
    assert FIGURE_EIGHT.shape == (8, 4)
    assert physical_gate_count() == 7


def test_gate_event_pass_miss_and_no_crossing():
    gate = FIGURE_EIGHT[3]  # at (0, 3, -1.5), normal +x
    at = lambda x, y, z: np.array([x, y, z])  # noqa: E731
    assert dyn.gate_event(at(-0.05, 3.2, -1.4), at(0.05, 3.2, -1.4), gate) == 1
    assert dyn.gate_event(at(-0.05, 3.8, -1.5), at(0.05, 3.8, -1.5), gate) == -1  # 0.8 m right
    assert dyn.gate_event(at(-0.05, 3.0, -0.7), at(0.05, 3.0, -0.7), gate) == -1  # 0.8 m low
    assert dyn.gate_event(at(0.05, 3.0, -1.5), at(-0.05, 3.0, -1.5), gate) == 0  # wrong way
    assert dyn.gate_event(at(-0.3, 3.0, -1.5), at(-0.1, 3.0, -1.5), gate) == 0  # not yet


def _single(start="gate") -> QuadBatch:
    core = QuadBatch(1, randomize_params=False, start=start)
    core.seed([0])
    core.reset_all()
    return core


def _place(core, pos, vel=(0, 0, 0), yaw=0.0, target=0, motors=HOVER_W):
    core.states[0] = 0.0
    core.states[0, 0:3], core.states[0, 3:6], core.states[0, 8] = pos, vel, yaw
    core.states[0, 12:16] = motors
    core.targets[0] = target
    core.steps[0] = 0


HOVER_ACTION = np.array([[2 * hover_command() - 1] * 4])


def test_passing_the_target_gate_advances_the_target():
    core = _single()
    _place(core, (1.5, -1.55, -1.5), vel=(0, 10, 0), target=0)  # gate 0 normal is +y
    assert core.step(HOVER_ACTION)[0] == dyn.RUNNING
    assert core.targets[0] == 1 and core.stats[0, dyn.STAT_GATES] == 1


def test_missing_the_target_gate_ends_without_penalty():
    core = _single()
    _place(core, (2.5, -1.55, -1.5), vel=(0, 10, 0), target=0)  # 1 m beside the opening
    assert core.step(HOVER_ACTION)[0] == dyn.MISSED_GATE
    assert core.rewards[0] > -1.0  # ordinary progress reward, no -10


def test_other_gates_are_ignored():
    core = _single()
    _place(core, (1.5, -1.55, -1.5), vel=(0, 10, 0), target=3)  # crosses gate 0, targets 3
    assert core.step(HOVER_ACTION)[0] == dyn.RUNNING
    assert core.targets[0] == 3


@pytest.mark.parametrize("pos,vel,reason", [
    ((0, 0, -0.01), (0, 0, 5), dyn.GROUND),
    ((4.99, 0, -1), (5, 0, 0), dyn.OUT_OF_BOX),
    ((0, -4.99, -1), (0, -5, 0), dyn.OUT_OF_BOX),
    ((0, 0, -6.99), (0, 0, -5), dyn.OUT_OF_BOX),
])
def test_crash_geometry_replaces_reward(pos, vel, reason):
    core = _single()
    _place(core, pos, vel=vel, target=3)
    assert core.step(HOVER_ACTION)[0] == reason
    assert core.rewards[0] == -10.0


def test_rate_guard_is_a_crash():
    core = _single()
    _place(core, (0, 1, -1.5), target=3)
    core.states[0, 11] = 1500.0
    assert core.step(HOVER_ACTION)[0] == dyn.RATE_LIMIT_HIT
    assert core.rewards[0] == -10.0


@pytest.mark.parametrize("gate", range(8))
def test_observation_one_metre_before_each_gate(gate):
    core = _single()
    gx, gy, gz, yaw = FIGURE_EIGHT[gate]
    _place(core, (gx - math.cos(yaw), gy - math.sin(yaw), gz), yaw=yaw, target=gate)
    obs = np.zeros(dyn.OBS_SIZE)
    dyn.observe_one(core.states[0], gate, FIGURE_EIGHT, obs)
    assert obs[0:3] == pytest.approx([-1, 0, 0], abs=1e-12)
    assert obs[8] == pytest.approx(0, abs=1e-12)
    assert obs[12:16] == pytest.approx([2 * HOVER_W / 3000 - 1] * 4)
    nxt = FIGURE_EIGHT[(gate + 1) % 8]
    assert np.hypot(obs[16], obs[17]) == pytest.approx(np.hypot(nxt[0] - gx, nxt[1] - gy))


def test_observation_rotates_velocity_into_the_gate_frame():
    core = _single()
    _place(core, (1.5, -2.5, -1.5), vel=(0, 3, 0), yaw=math.pi / 2, target=0)  # gate 0 faces +y
    obs = np.zeros(dyn.OBS_SIZE)
    dyn.observe_one(core.states[0], 0, FIGURE_EIGHT, obs)
    assert obs[3:5] == pytest.approx([3, 0], abs=1e-12)


def test_rewards_sum_to_distance_progress_minus_rate_penalty():
    core = _single()
    _place(core, (0.0, 1.5, -1.5), vel=(0, 0, 0), target=3)
    gate = FIGURE_EIGHT[3, :3]
    start = np.linalg.norm(core.states[0, :3] - gate)
    total, penalty = 0.0, 0.0
    action = HOVER_ACTION + np.array([[0.05, 0.0, 0.05, 0.0]])  # a slow rotation, no gate
    for _ in range(50):
        assert core.step(action)[0] == dyn.RUNNING
        total += core.rewards[0]
        penalty += 0.001 * np.linalg.norm(core.states[0, 9:12])
    end = np.linalg.norm(core.states[0, :3] - gate)
    assert total == pytest.approx(start - end - penalty, abs=1e-9)


def test_the_rate_penalty_is_charged_per_second_at_any_control_rate():
    """Flown at 500 Hz the penalty per step is a fifth of the paper's 10 ms one, so an episode's
    reward does not grow with the control rate."""
    totals = {}
    for dt in (0.01, 0.002):
        core = QuadBatch(1, randomize_params=False, start="gate", dt=dt)
        core.seed([0])
        core.reset_all()
        _place(core, (0.0, 1.5, -1.5), vel=(0, 0, 0), target=3)
        core.states[0, 9:12] = (0.0, 0.0, 2.0)  # a steady yaw rate, hovering in place
        penalty, steps = 0.0, int(round(0.2 / dt))
        for _ in range(steps):
            assert core.step(HOVER_ACTION)[0] == dyn.RUNNING
            penalty += 0.001 * np.linalg.norm(core.states[0, 9:12]) * dt / 0.01
            totals[dt] = totals.get(dt, 0.0) + core.rewards[0]
        progress = totals[dt] + penalty
        assert abs(progress) < 0.05  # hovering: next to no progress, the penalty dominates
    assert totals[0.002] == pytest.approx(totals[0.01], rel=0.05)


def test_time_limit_truncates_and_does_not_crash():
    core = _single()
    _place(core, (0.0, 1.5, -1.5), target=3)
    core.params[0, 3:11] = NOMINAL.k_p1  # equal moment arms: a perfect hover stays put
    for step in range(1199):
        assert core.step(HOVER_ACTION)[0] == dyn.RUNNING, step
    assert core.step(HOVER_ACTION)[0] == dyn.TIME_LIMIT
    assert core.rewards[0] != -10.0


def test_randomization_bounds_and_kl_cap():
    core = QuadBatch(500, randomize_params=True)
    core.seed(range(500))
    core.reset_all()
    ratio = core.params / NOMINAL.to_vector()
    uncapped = np.delete(ratio, K_L, axis=1)
    assert uncapped.min() >= 0.7 and uncapped.max() <= 1.3
    assert uncapped.min() < 0.72 and uncapped.max() > 1.28  # the whole range is used
    assert core.params[:, K_L].max() <= 1.0
    assert np.unique(core.params[:, 0]).size == 500  # independent per drone


def test_nominal_parameters_without_randomization():
    core = QuadBatch(3, randomize_params=False)
    core.reset_all()
    assert np.array_equal(core.params, np.tile(NOMINAL.to_vector(), (3, 1)))


def test_paper_start_box():
    core = QuadBatch(2000, randomize_params=False)
    core.seed(range(2000))
    core.reset_all()
    s = core.states
    assert np.abs(s[:, 0:2]).max() <= 5 and s[:, 2].min() >= -3 and s[:, 2].max() <= 0
    assert np.abs(s[:, 6:8]).max() <= math.pi / 9 and s[:, 12:16].max() <= 3000
    assert set(core.targets.tolist()) == set(range(8))
