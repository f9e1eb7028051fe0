"""Constant-velocity Kalman filters of pedestrians: filterpy's ``KalmanFilter`` equations on a stack of filters.

State ``x`` [4, 1] = ``[x, y, vx, vy]`` (m, m/s), covariance ``P`` [4, 4]; measurement ``z`` [2] = the
detected position. A stack of N filters is ``x`` [N, 4, 1], ``P`` [N, 4, 4] (``z`` [N, 2]). Time steps vary:
:func:`transition` and :func:`process_noise` give ``F`` and ``Q`` for the elapsed ``dt``.

:func:`predict` and :func:`update` are ``KalmanFilter.predict(F=F, Q=Q)`` and ``KalmanFilter.update(z)`` of
filterpy for every filter of the stack at once: the same matrix products in the same order (each a BLAS call
per filter, as filterpy's ``dot``), so the same float64 results bit for bit (``test_tracking_kalman`` checks
it against filterpy), without filterpy's per-filter Python overhead.
"""

from __future__ import annotations

import functools
from typing import Tuple

import numpy as np
from filterpy.common import Q_discrete_white_noise

#: Measurement matrix [2, 4]: the filter observes the position.
MEASUREMENT_MATRIX = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])

_IDENTITY = np.eye(4)


# F and Q are cached per dt (read-only arrays): a run's messages come at a handful of distinct float intervals.
@functools.lru_cache(maxsize=64)
def transition(dt: float) -> np.ndarray:
    """State transition ``F`` [4, 4] of the constant-velocity model over ``dt`` seconds (read-only)."""
    matrix = np.eye(4)
    matrix[0, 2] = matrix[1, 3] = dt
    matrix.flags.writeable = False
    return matrix


@functools.lru_cache(maxsize=64)
def process_noise(dt: float, acceleration_std: float) -> np.ndarray:
    """Process noise ``Q`` [4, 4] (discrete white-noise acceleration) in ``[x, y, vx, vy]`` order (read-only)."""
    matrix = Q_discrete_white_noise(dim=2, dt=dt, var=acceleration_std ** 2, block_size=2, order_by_dim=False)
    matrix.flags.writeable = False
    return matrix


def measurement_noise(measurement_std: float) -> np.ndarray:
    """``R = σ_m² I`` [2, 2]."""
    return np.eye(2) * measurement_std ** 2


def initial_state(position: np.ndarray, measurement_std: float, velocity_std: float) -> Tuple[np.ndarray, np.ndarray]:
    """``(x, P)`` of a filter started at a detected ``position`` [2] with zero velocity; initial covariance
    ``diag(σ_m², σ_m², σ_v², σ_v²)``."""
    x = np.array([[position[0]], [position[1]], [0.0], [0.0]])
    p = np.diag([measurement_std ** 2, measurement_std ** 2, velocity_std ** 2, velocity_std ** 2])
    return x, p


def predict(x: np.ndarray, p: np.ndarray, transition_matrix: np.ndarray,
            noise: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Prior ``(x, P)`` of a stack of filters [N, 4, 1], [N, 4, 4]: ``x = F x``, ``P = F P Fᵀ + Q``
    (filterpy's ``predict`` without control input; its fading factor ``alpha² = 1`` multiplies exactly)."""
    return transition_matrix @ x, (transition_matrix @ p) @ transition_matrix.T + noise


def update(x: np.ndarray, p: np.ndarray, z: np.ndarray, noise: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Posterior ``(x, P)`` of a stack of filters [N, 4, 1], [N, 4, 4] given their measurements ``z`` [N, 2] and
    ``R`` [2, 2]: filterpy's ``update``, with the Joseph form ``P = (I - K H) P (I - K H)ᵀ + K R Kᵀ``."""
    h = MEASUREMENT_MATRIX
    residual = z[:, :, None] - h @ x  # y = z - H x
    pht = p @ h.T
    gain = pht @ np.linalg.inv(h @ pht + noise)  # K = P Hᵀ S⁻¹, S = H P Hᵀ + R
    x = x + gain @ residual
    i_kh = _IDENTITY - gain @ h
    gain_t = np.swapaxes(gain, -1, -2)
    p = (i_kh @ p) @ np.swapaxes(i_kh, -1, -2) + (gain @ noise) @ gain_t
    return x, p
