"""Rigid-body quadcopter dynamics (paper eq. 2-7) and the per-step task logic, as numba kernels.

One kernel steps every drone of a batch in one call: numpy at N = 100 is bound by per-call
overhead, not arithmetic (a drone-step is a few hundred flops), so the loop over drones is
compiled. The gymnasium env (N = 1) and the VecEnv call the same kernel, which is why they give
bit-identical trajectories.

State layout (16 floats): 0-2 position NED, 3-5 world velocity, 6-8 roll, pitch, yaw (ZYX),
9-11 body rates p, q, r, 12-15 motor speeds (rad/s). Integration is forward Euler: every
derivative is evaluated on the old state, then all states advance together.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from snncompile.quad.params import (
    GRAVITY,
    K_L,
    K_P,
    K_Q,
    K_R,
    K_RD,
    K_W,
    K_X,
    K_Y,
    TAU,
    W_MAX,
    W_MIN,
)
from snncompile.quad.track import GATE_HALF_SIZE

STATE_SIZE = 16
OBS_SIZE = 20
ACTION_SIZE = 4
MOTOR_OBS_SCALE = 3000.0  # obs 12-15 = 2 W / 3000 - 1 (fixed scale, may exceed 1)
BOX_HALF_XY = 5.0  # m: the 10 m x 10 m x 7 m flight arena
BOX_MIN_Z = -7.0
RATE_LIMIT = 1000.0  # rad/s, numerical guard
CRASH_REWARD = -10.0
RATE_PENALTY = 0.001
PAPER_DT = 0.01  # the paper's control period: the rate penalty above is per 10 ms step

# End reasons (codes in the kernel, names in the statistics).
RUNNING, GROUND, OUT_OF_BOX, MISSED_GATE, RATE_LIMIT_HIT, TIME_LIMIT = 0, 1, 2, 3, 4, 5
END_REASONS = ("running", "ground", "out_of_box", "missed_gate", "rate_limit", "time_limit")


@njit(cache=True)
def derivatives(s: np.ndarray, prm: np.ndarray, u: np.ndarray, ds: np.ndarray) -> None:
    """Write d(state)/dt into ds for one drone with normalized commands u in [0, 1]^4."""
    phi, theta, psi = s[6], s[7], s[8]
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    # R = Rz(psi) Ry(theta) Rx(phi), body (FRD) to world (NED)
    r00, r01, r02 = cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps
    r10, r11, r12 = cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps
    r20, r21, r22 = -sth, sph * cth, cph * cth
    vx, vy, vz = s[3], s[4], s[5]
    w1, w2, w3, w4 = s[12], s[13], s[14], s[15]
    w_sum = w1 + w2 + w3 + w4
    q1, q2, q3, q4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    fx = -prm[K_X] * (r00 * vx + r10 * vy + r20 * vz) * w_sum  # drag on body-x velocity
    fy = -prm[K_Y] * (r01 * vx + r11 * vy + r21 * vz) * w_sum
    fz = -prm[K_W] * (q1 + q2 + q3 + q4)
    ds[0], ds[1], ds[2] = vx, vy, vz
    ds[3] = r00 * fx + r01 * fy + r02 * fz
    ds[4] = r10 * fx + r11 * fy + r12 * fz
    ds[5] = GRAVITY + r20 * fx + r21 * fy + r22 * fz
    p, q, r = s[9], s[10], s[11]
    tth = sth / cth
    ds[6] = p + q * sph * tth + r * cph * tth
    ds[7] = q * cph - r * sph
    ds[8] = (q * sph + r * cph) / cth
    span, kl = prm[W_MAX] - prm[W_MIN], prm[K_L]
    for i in range(4):
        wc = span * math.sqrt(kl * u[i] * u[i] + (1.0 - kl) * u[i]) + prm[W_MIN]
        ds[12 + i] = (wc - s[12 + i]) / prm[TAU]
    ds[9] = -prm[K_P] * q1 - prm[K_P + 1] * q2 + prm[K_P + 2] * q3 + prm[K_P + 3] * q4
    ds[10] = -prm[K_Q] * q1 + prm[K_Q + 1] * q2 - prm[K_Q + 2] * q3 + prm[K_Q + 3] * q4
    ds[11] = (
        -prm[K_R] * w1 + prm[K_R + 1] * w2 + prm[K_R + 2] * w3 - prm[K_R + 3] * w4
        - prm[K_RD] * ds[12] + prm[K_RD + 1] * ds[13] + prm[K_RD + 2] * ds[14]
        - prm[K_RD + 3] * ds[15]
    )


@njit(cache=True)
def _wrap_angle(a: float) -> float:
    """Wrap to [-pi, pi]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def observe_one(s: np.ndarray, target: int, gates: np.ndarray, out: np.ndarray) -> None:
    """The 20 observations in the frame of the target gate (the paper's observation vector)."""
    gx, gy, gz, gyaw = gates[target, 0], gates[target, 1], gates[target, 2], gates[target, 3]
    c, sn = math.cos(gyaw), math.sin(gyaw)
    dx, dy = s[0] - gx, s[1] - gy
    out[0], out[1], out[2] = c * dx + sn * dy, -sn * dx + c * dy, s[2] - gz
    out[3], out[4], out[5] = c * s[3] + sn * s[4], -sn * s[3] + c * s[4], s[5]
    out[6], out[7], out[8] = s[6], s[7], _wrap_angle(s[8] - gyaw)
    out[9], out[10], out[11] = s[9], s[10], s[11]
    for i in range(4):
        out[12 + i] = 2.0 * s[12 + i] / MOTOR_OBS_SCALE - 1.0
    nxt = (target + 1) % gates.shape[0]
    ndx, ndy = gates[nxt, 0] - gx, gates[nxt, 1] - gy
    out[16], out[17], out[18] = c * ndx + sn * ndy, -sn * ndx + c * ndy, gates[nxt, 2] - gz
    out[19] = _wrap_angle(gates[nxt, 3] - gyaw)


@njit(cache=True)
def observe_batch(states: np.ndarray, targets: np.ndarray, gates: np.ndarray, out: np.ndarray):
    """observe_one for every drone."""
    for k in range(states.shape[0]):
        observe_one(states[k], targets[k], gates, out[k])


@njit(cache=True)
def gate_event(old: np.ndarray, new: np.ndarray, gate: np.ndarray) -> int:
    """+1 pass, -1 miss, 0 no crossing of the gate plane (only the plane's positive side counts).

    The opening is tested at the point where the straight Euler step crosses the plane."""
    nx, ny = math.cos(gate[3]), math.sin(gate[3])
    before = (old[0] - gate[0]) * nx + (old[1] - gate[1]) * ny
    after = (new[0] - gate[0]) * nx + (new[1] - gate[1]) * ny
    if not (before < 0.0 < after):
        return 0
    frac = -before / (after - before)
    for i in range(3):
        crossing = old[i] + frac * (new[i] - old[i])
        if abs(crossing - gate[i]) >= GATE_HALF_SIZE:
            return -1
    return 1


@njit(cache=True)
def crash_reason(s: np.ndarray) -> int:
    """Ground, arena box or body-rate guard; RUNNING when none applies."""
    if s[2] > 0.0:
        return GROUND
    if abs(s[0]) > BOX_HALF_XY or abs(s[1]) > BOX_HALF_XY or s[2] < BOX_MIN_Z:
        return OUT_OF_BOX
    if abs(s[9]) > RATE_LIMIT or abs(s[10]) > RATE_LIMIT or abs(s[11]) > RATE_LIMIT:
        return RATE_LIMIT_HIT
    return RUNNING


# Columns of the per-episode statistics array kept by step_batch.
STAT_RETURN, STAT_LENGTH, STAT_GATES, STAT_SPEED_SUM, STAT_SPEED_MAX = range(5)
N_STATS = 5


@njit(cache=True)
def first_invalid_action(actions: np.ndarray) -> int:
    """Index of the first drone whose action holds a NaN or infinity, else -1."""
    for k in range(actions.shape[0]):
        for i in range(actions.shape[1]):
            if not math.isfinite(actions[k, i]):
                return k
    return -1


@njit(cache=True)
def _advance_one(s, prm, u, target, gates, h, substeps, ds):
    """Integrate one control step; returns (end reason, new target, gates passed)."""
    passed = 0
    old = np.empty(3)
    for _ in range(substeps):
        old[:] = s[:3]
        derivatives(s, prm, u, ds)
        for i in range(STATE_SIZE):
            s[i] += h * ds[i]
        event = gate_event(old, s, gates[target])
        reason = crash_reason(s)
        if reason != RUNNING:
            return reason, target, passed
        if event < 0:
            return MISSED_GATE, target, passed
        if event > 0:
            target = (target + 1) % gates.shape[0]
            passed += 1
    return RUNNING, target, passed


@njit(cache=True)
def step_batch(states, params, actions, targets, steps, gates, dt, substeps, max_steps,
               rewards, reasons, obs, stats):
    """One control step for every drone: dynamics, gate logic, reward, end reason, observation.

    Reward (paper Sec. 2.2): |p_old - g| - |p_new - g| - 0.001 |Omega_new| with g the target gate
    at the start of the step; a crash replaces it by -10. The rate penalty is the paper's per
    10 ms step, charged per unit time (times dt / 0.01), so that an episode's reward does not
    grow with the control rate; at the paper's 100 Hz it is the paper's reward exactly. A miss
    ends the episode without penalty;
    reaching max_steps is a time limit (truncation). Actions are clipped to [-1, 1] here."""
    ds = np.empty(STATE_SIZE)
    u = np.empty(4)
    for k in range(states.shape[0]):
        s = states[k]
        for i in range(4):
            u[i] = (min(max(actions[k, i], -1.0), 1.0) + 1.0) * 0.5
        g = gates[targets[k]]
        dist_old = math.sqrt((s[0] - g[0]) ** 2 + (s[1] - g[1]) ** 2 + (s[2] - g[2]) ** 2)
        reason, targets[k], passed = _advance_one(
            s, params[k], u, targets[k], gates, dt / substeps, substeps, ds)
        if reason == GROUND or reason == OUT_OF_BOX or reason == RATE_LIMIT_HIT:
            rewards[k] = CRASH_REWARD
        else:
            dist_new = math.sqrt((s[0] - g[0]) ** 2 + (s[1] - g[1]) ** 2 + (s[2] - g[2]) ** 2)
            rates = math.sqrt(s[9] * s[9] + s[10] * s[10] + s[11] * s[11])
            rewards[k] = dist_old - dist_new - RATE_PENALTY * rates * (dt / PAPER_DT)
        steps[k] += 1
        if reason == RUNNING and steps[k] >= max_steps:
            reason = TIME_LIMIT
        reasons[k] = reason
        speed = math.sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5])
        stats[k, STAT_RETURN] += rewards[k]
        stats[k, STAT_LENGTH] += 1.0
        stats[k, STAT_GATES] += passed
        stats[k, STAT_SPEED_SUM] += speed
        stats[k, STAT_SPEED_MAX] = max(stats[k, STAT_SPEED_MAX], speed)
        observe_one(s, targets[k], gates, obs[k])
