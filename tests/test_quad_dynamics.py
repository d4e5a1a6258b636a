"""Dynamics of paper eq. 2-7 against hand-derived values."""

import math

import numpy as np
import pytest

from snncompile.quad import dynamics as dyn
from snncompile.quad.params import GRAVITY, NOMINAL
from tests.graphs import HOVER_W, hover_command, steady_command

P = NOMINAL.to_vector()
def state_with(motors=(0, 0, 0, 0), z=-1.5, **angles) -> np.ndarray:
    s = np.zeros(dyn.STATE_SIZE)
    s[2] = z
    s[6], s[7], s[8] = angles.get("phi", 0.0), angles.get("theta", 0.0), angles.get("psi", 0.0)
    s[12:16] = motors
    return s


def deriv(s, u) -> np.ndarray:
    ds = np.zeros(dyn.STATE_SIZE)
    dyn.derivatives(s, P, np.asarray(u, dtype=np.float64), ds)
    return ds


def test_hover_numbers_match_the_facts_file():
    u = hover_command()
    assert HOVER_W == pytest.approx(992, abs=1)
    assert u == pytest.approx(0.228, abs=1e-3)
    assert 2 * u - 1 == pytest.approx(-0.544, abs=2e-3)


def test_hover_equilibrium_has_zero_acceleration():
    u = hover_command()
    ds = deriv(state_with([HOVER_W] * 4), [u] * 4)
    assert np.abs(ds[3:6]).max() < 1e-9  # no linear acceleration
    assert np.abs(ds[12:16]).max() < 1e-6  # motors at steady state
    # the slightly unequal k_p, k_q leave a small residual moment; nothing else
    assert abs(ds[9]) < 0.05 * NOMINAL.k_p1 * HOVER_W**2


def test_free_fall_with_motors_at_minimum():
    w = NOMINAL.w_min
    ds = deriv(state_with([w] * 4), [0.0] * 4)
    assert ds[5] == pytest.approx(GRAVITY - 4 * NOMINAL.k_w * w * w, rel=1e-12)
    assert np.abs(ds[12:16]).max() < 1e-9


def test_motor_lag_time_constant():
    """Small-step integration of W' = (Wc - W) / tau reaches 1 - 1/e of a step after tau."""
    s = state_with([NOMINAL.w_min] * 4)
    u = np.ones(4)
    h = NOMINAL.tau / 1000
    for _ in range(1000):
        s += h * deriv(s, u)
    expected = NOMINAL.w_max - (NOMINAL.w_max - NOMINAL.w_min) * math.exp(-1)
    assert s[12] == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("motors,axis,sign", [
    ((1, 2), 9, -1),   # right motors (1 RR, 2 FR) faster: roll left (negative p')
    ((3, 4), 9, +1),
    ((2, 4), 10, +1),  # front motors (2 FR, 4 FL) faster: pitch up (positive q')
    ((1, 3), 10, -1),
    ((2, 3), 11, +1),  # motors 2 and 3 faster: positive yaw acceleration
    ((1, 4), 11, -1),
])
def test_moment_signs_for_the_betaflight_layout(motors, axis, sign):
    w = np.full(4, HOVER_W)
    for m in motors:
        w[m - 1] += 200.0
    u = [steady_command(x) for x in w]  # motors at steady state: no rotor-acceleration term
    ds = deriv(state_with(w), u)
    assert np.abs(ds[12:16]).max() < 1e-6
    assert np.sign(ds[axis]) == sign


def test_rotor_acceleration_yaw_term_is_per_motor():
    """Spinning up motor 2 alone gives +k_r6 * W2' (the per-motor form of eq. 7)."""
    w = np.full(4, HOVER_W)
    u = np.full(4, hover_command())
    u_up = u.copy()
    u_up[1] = 0.5
    base = deriv(state_with(w), u)
    ds = deriv(state_with(w), u_up)
    assert ds[11] - base[11] == pytest.approx(NOMINAL.k_r6 * (ds[13] - base[13]), rel=1e-9)


def test_thrust_points_along_body_z():
    """Rolled by phi, the thrust's horizontal component is g tan(phi)-like: v_y' = -Fz sin(phi)."""
    phi = 0.3
    w = np.full(4, HOVER_W)
    ds = deriv(state_with(w, phi=phi), np.full(4, hover_command()))
    thrust = 4 * NOMINAL.k_w * HOVER_W**2
    assert ds[4] == pytest.approx(thrust * math.sin(phi), rel=1e-9)  # rolled right -> east
    assert ds[5] == pytest.approx(GRAVITY - thrust * math.cos(phi), rel=1e-9)


def test_euler_kinematics_at_level_attitude_equal_body_rates():
    s = state_with([HOVER_W] * 4)
    s[9:12] = 0.1, -0.2, 0.3
    ds = deriv(s, np.full(4, hover_command()))
    assert ds[6:9] == pytest.approx([0.1, -0.2, 0.3])
