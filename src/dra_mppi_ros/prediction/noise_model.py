"""Covariances of the paper's pedestrian noise model and of the tracker's estimate over the horizon.

Model: ``δ_{t+1} = δ_t + (v + w_t) dt`` with ``w_t ~ N(0, Σ_w)``, ``Σ_w = s² I``. Step i (0-based,
the position at ``(i + 1) dt``) has accumulated ``i + 1`` independent noise terms, so
``Σ_i = (i + 1) dt² Σ_w``. An uncertain start (tracker estimate) adds, with position and velocity
treated as independent, ``P_p + (i + 1)² dt² P_v``.
"""

from __future__ import annotations

import numpy as np


def step_counts(horizon: int) -> np.ndarray:
    """``[1, 2, ..., T]`` [T]: the number of dt steps from the prediction stamp to each horizon step."""
    return np.arange(1, horizon + 1, dtype=float)


def motion_noise_covariances(horizon: int, dt: float, noise_std: float) -> np.ndarray:
    """``Σ_i = (i + 1) dt² s² I`` [T, 2, 2]."""
    return step_counts(horizon)[:, None, None] * (dt * noise_std) ** 2 * np.eye(2)


def tracker_covariances(position_covariances: np.ndarray, velocity_covariances: np.ndarray,
                        horizon: int, dt: float) -> np.ndarray:
    """``P_p + (i + 1)² dt² P_v`` [N, T, 2, 2] from ``P_p``, ``P_v`` [N, 2, 2]."""
    scale = (step_counts(horizon) * dt) ** 2
    return position_covariances[:, None] + scale[None, :, None, None] * velocity_covariances[:, None]
