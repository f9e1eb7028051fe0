"""Constant-velocity unimodal Gaussian predictor (paper: Pedestrians with Gaussian noise).

Mean ``p + v (i + 1) dt``; covariance ``(i + 1) dt² Σ_w`` (+ the tracker's uncertainty when configured), or with
``uncertainty: calibrated`` the per-step covariances learnt from the forecast errors (:mod:`.calibration`).
"""

from __future__ import annotations

import numpy as np

from dra_mppi_ros.prediction.base import AgentArrays, Predictor
from dra_mppi_ros.prediction.noise_model import step_counts


class ConstantVelocityPredictor(Predictor):
    """One mode per agent: ``means`` [N, 1, T, 2], ``covariances`` [N, 1, T, 2, 2], ``weights`` ones [N, 1]."""

    name = "constant_velocity"

    @property
    def num_modes(self) -> int:
        return 1

    def _predict_arrays(self, agents: AgentArrays):
        elapsed = step_counts(self.horizon) * self.dt  # [T]
        means = agents.positions[:, None, :] + elapsed[None, :, None] * agents.velocities[:, None, :]
        covariances = self.base_covariances(agents)
        return means[:, None], covariances[:, None], np.ones((len(agents), 1))
