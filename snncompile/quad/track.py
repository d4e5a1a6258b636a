"""The figure-eight track: 8 gate passages over 7 physical gates (passages 1 and 5 share a gate).

Gate table from the public code of Ferede et al. (tudelft/optimal_quad_control_RL, the
figure-eight track of its gate-racing env). All gates are
1.5 m squares at z = -1.5 m (NED, so 1.5 m above ground); the normal [cos yaw, sin yaw, 0] is the
direction of passage.
"""

from __future__ import annotations

import numpy as np

GATE_HALF_SIZE = 0.75  # m: the opening is 1.5 m x 1.5 m
GATE_HEIGHT_Z = -1.5  # m, NED

_PI = np.pi
# columns: x, y, z, yaw
FIGURE_EIGHT = np.array(
    [
        [1.5, -1.5, GATE_HEIGHT_Z, +_PI / 2],
        [0.0, 0.0, GATE_HEIGHT_Z, +_PI],
        [-1.5, 1.5, GATE_HEIGHT_Z, +_PI / 2],
        [0.0, 3.0, GATE_HEIGHT_Z, 0.0],
        [1.5, 1.5, GATE_HEIGHT_Z, -_PI / 2],
        [0.0, 0.0, GATE_HEIGHT_Z, -_PI],
        [-1.5, -1.5, GATE_HEIGHT_Z, -_PI / 2],
        [0.0, -3.0, GATE_HEIGHT_Z, 0.0],
    ],
    dtype=np.float64,
)


def physical_gate_count(gates: np.ndarray = FIGURE_EIGHT) -> int:
    """Distinct gate positions (passages through the same frame count once)."""
    return len({(round(x, 6), round(y, 6), round(z, 6)) for x, y, z, _ in gates})


def gate_normal(gates: np.ndarray, index: int) -> np.ndarray:
    """Unit vector of the direction of passage of gate `index`."""
    yaw = gates[index, 3]
    return np.array([np.cos(yaw), np.sin(yaw), 0.0])
