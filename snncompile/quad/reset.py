"""Episode starts: initial state, first target gate and randomized parameters from uniforms.

Each drone draws its episodes' random numbers in blocks of uniforms from its own generator (one
row per episode), and a compiled kernel turns the rows of all finished drones into new episodes.
Drawing per drone keeps drone i of a VecEnv identical to a single env with the same seed;
drawing in blocks keeps resets cheap when 100 drones crash at different times.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from snncompile.quad import dynamics as dyn
from snncompile.quad.params import K_L, N_PARAMS, RANDOMIZATION_RANGE

_PI = math.pi
# Paper Sec. 2.6 initial-state box: x, y, z, v (3), roll, pitch, yaw, rates (3), motors (4,
# normalized to [-1, 1], i.e. 0..3000 rad/s).
PAPER_LOW = np.array([-5, -5, -3, -.5, -.5, -.5, -_PI / 9, -_PI / 9, -_PI, -.1, -.1, -.1,
                      -1, -1, -1, -1], dtype=np.float64)
PAPER_HIGH = np.array([5, 5, 0, .5, .5, .5, _PI / 9, _PI / 9, _PI, .1, .1, .1,
                       1, 1, 1, 1], dtype=np.float64)
START_DISTANCE_GATE_MODE = 1.0  # m in front of the gate (public code of Ferede et al.)
START_MODES = ("paper", "gate")
# Row layout: [target, 16 state values, 23 parameter scales]
ROW_SIZE = 1 + dyn.STATE_SIZE + N_PARAMS
BLOCK_EPISODES = 32


@njit(cache=True)
def start_episode(row, gate_mode, randomize, nominal, gates, state, params):
    """Fill state and params of one drone from one row of uniforms; returns the target gate.

    "paper" start: the paper's box, first target uniform over the 8 passages. "gate" start (the
    public code's): 1 m in front of the drawn gate; velocity, attitude (yaw included), rate and
    motor draws as in the paper box."""
    target = min(int(row[0] * gates.shape[0]), gates.shape[0] - 1)
    for i in range(dyn.STATE_SIZE):
        state[i] = PAPER_LOW[i] + (PAPER_HIGH[i] - PAPER_LOW[i]) * row[1 + i]
    for i in range(4):
        state[12 + i] = (state[12 + i] + 1.0) * dyn.MOTOR_OBS_SCALE / 2.0
    if gate_mode:
        yaw = gates[target, 3]
        state[0] = gates[target, 0] - START_DISTANCE_GATE_MODE * math.cos(yaw)
        state[1] = gates[target, 1] - START_DISTANCE_GATE_MODE * math.sin(yaw)
        state[2] = gates[target, 2]
    low, high = RANDOMIZATION_RANGE
    for i in range(N_PARAMS):
        scale = low + (high - low) * row[1 + dyn.STATE_SIZE + i] if randomize else 1.0
        params[i] = nominal[i] * scale
    params[K_L] = min(params[K_L], 1.0)
    return target


@njit(cache=True)
def start_episodes(indices, rows, gate_mode, randomize, nominal, gates, states, params, targets,
                   steps, stats, obs):
    """start_episode for drones `indices` (rows[j] belongs to indices[j]); clears their counters."""
    for j in range(indices.shape[0]):
        k = indices[j]
        targets[k] = start_episode(rows[j], gate_mode, randomize, nominal, gates, states[k],
                                   params[k])
        steps[k] = 0
        stats[k, :] = 0.0
        dyn.observe_one(states[k], targets[k], gates, obs[k])
