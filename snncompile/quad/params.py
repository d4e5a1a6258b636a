"""Quadcopter model parameters (5-inch racing drone) and their domain randomization.

Nominal values from the public code of Ferede et al. (tudelft/optimal_quad_control_RL:
the quadcopter model and its randomization ranges) and the paper (van Breukelen Castillo
et al., Sec. 2.1, 2.6).
"""

from __future__ import annotations

from dataclasses import astuple, dataclass, fields

import numpy as np

GRAVITY = 9.81  # m/s^2, +z in the NED world frame
N_PARAMS = 23
# Index of each parameter in the flat vector the dynamics kernel reads.
K_W, K_X, K_Y = 0, 1, 2
K_P, K_Q, K_R, K_RD = 3, 7, 11, 15  # first index of the four-motor blocks
W_MIN, W_MAX, K_L, TAU = 19, 20, 21, 22
RANDOMIZATION_RANGE = (0.7, 1.3)  # paper Sec. 2.6: U(0.7 p, 1.3 p) per parameter and episode


@dataclass(frozen=True)
class QuadParams:
    """The 23 identified parameters of the paper's eq. 5-7 (motor order: Betaflight 1 RR, 2 FR,
    3 RL, 4 FL). Moment coefficients already contain the inertia: Omega' = M."""

    k_w: float = 2.49e-6
    k_x: float = 4.85e-5
    k_y: float = 7.28e-5
    k_p1: float = 6.55e-5
    k_p2: float = 6.61e-5
    k_p3: float = 6.36e-5
    k_p4: float = 6.67e-5
    k_q1: float = 5.28e-5
    k_q2: float = 5.86e-5
    k_q3: float = 5.05e-5
    k_q4: float = 5.89e-5
    k_r1: float = 1.07e-2
    k_r2: float = 1.07e-2
    k_r3: float = 1.07e-2
    k_r4: float = 1.07e-2
    k_r5: float = 1.97e-3
    k_r6: float = 1.97e-3
    k_r7: float = 1.97e-3
    k_r8: float = 1.97e-3
    w_min: float = 238.49  # rad/s
    w_max: float = 3295.5  # rad/s
    k_l: float = 0.95
    tau: float = 0.04  # s, first-order motor lag

    def to_vector(self) -> np.ndarray:
        """Flat float64 vector in the kernel's layout (see the index constants above)."""
        return np.array(astuple(self), dtype=np.float64)

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> "QuadParams":
        """Inverse of to_vector; raises ValueError on a wrong length."""
        vector = np.asarray(vector, dtype=np.float64)
        if vector.shape != (N_PARAMS,):
            raise ValueError(f"parameter vector must have shape ({N_PARAMS},), got {vector.shape}")
        return cls(*(float(v) for v in vector))

    @staticmethod
    def names() -> list[str]:
        """Parameter names in vector order."""
        return [f.name for f in fields(QuadParams)]


NOMINAL = QuadParams()

