"""Constant-velocity Kalman filter of one pedestrian, built on filterpy.

State ``x`` [4, 1] = ``[x, y, vx, vy]`` (m, m/s), covariance ``P`` [4, 4]; measurement ``z`` [2] = the
detected position. Time steps vary: :func:`transition` and :func:`process_noise` give ``F`` and ``Q``
for the elapsed ``dt`` and are passed to ``KalmanFilter.predict(F=..., Q=...)``.
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

#: Measurement matrix [2, 4]: the filter observes the position.
MEASUREMENT_MATRIX = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


def transition(dt: float) -> np.ndarray:
    """State transition ``F`` [4, 4] of the constant-velocity model over ``dt`` seconds."""
    matrix = np.eye(4)
    matrix[0, 2] = matrix[1, 3] = dt
    return matrix


def process_noise(dt: float, acceleration_std: float) -> np.ndarray:
    """Process noise ``Q`` [4, 4] (discrete white-noise acceleration) in ``[x, y, vx, vy]`` order."""
    return Q_discrete_white_noise(dim=2, dt=dt, var=acceleration_std ** 2, block_size=2, order_by_dim=False)


def new_filter(position: np.ndarray, measurement_std: float, velocity_std: float) -> KalmanFilter:
    """A filter started at a detected ``position`` [2] with zero velocity.

    Initial covariance ``diag(σ_m², σ_m², σ_v², σ_v²)``; ``R = σ_m² I``.
    """
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x = np.array([[position[0]], [position[1]], [0.0], [0.0]])
    kf.P = np.diag([measurement_std ** 2, measurement_std ** 2, velocity_std ** 2, velocity_std ** 2])
    kf.H = MEASUREMENT_MATRIX.copy()
    kf.R = np.eye(2) * measurement_std ** 2
    kf.F = transition(0.0)
    kf.Q = np.zeros((4, 4))
    return kf
