"""Common part of the predictors: configuration, snapshot → arrays, noise covariances."""

from __future__ import annotations

import abc
import logging
from dataclasses import dataclass
from typing import Any, Mapping, Optional

import numpy as np

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.prediction.calibration import ResidualCalibrator
from dra_mppi_ros.prediction.config import PREDICTOR_SCHEMA
from dra_mppi_ros.prediction.noise_model import motion_noise_covariances, tracker_covariances
from dra_mppi_ros.types import AgentSnapshot, MixturePrediction

LOGGER = logging.getLogger("dra_mppi_ros.prediction")


@dataclass
class AgentArrays:
    """The agents of a snapshot stacked: ``ids`` [N], ``radii`` [N], ``positions`` [N, 2],
    ``velocities`` [N, 2], ``position_covariances`` and ``velocity_covariances`` [N, 2, 2] (zeros where
    the snapshot has none)."""

    ids: np.ndarray
    radii: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    position_covariances: np.ndarray
    velocity_covariances: np.ndarray

    @classmethod
    def from_snapshot(cls, snapshot: AgentSnapshot) -> AgentArrays:
        """Stack the agents; agents with a non-finite value are dropped with a warning."""
        agents = snapshot.agents
        if not agents:
            return cls(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)),
                       np.zeros((0, 2, 2)), np.zeros((0, 2, 2)))
        zero = np.zeros((2, 2))
        radii = np.array([agent.radius for agent in agents], dtype=float)
        positions = np.array([agent.position for agent in agents])
        velocities = np.array([agent.velocity for agent in agents])
        pos_covs = np.array([zero if a.position_covariance is None else a.position_covariance for a in agents])
        vel_covs = np.array([zero if a.velocity_covariance is None else a.velocity_covariance for a in agents])
        finite = (np.isfinite(radii) & np.all(np.isfinite(positions), axis=1) & np.all(np.isfinite(velocities), axis=1)
                  & np.all(np.isfinite(pos_covs), axis=(1, 2)) & np.all(np.isfinite(vel_covs), axis=(1, 2)))
        ids = [agent.id for agent in agents]
        if not np.all(finite):
            for i in np.flatnonzero(~finite).tolist():
                LOGGER.warning("predictor: dropped agent %s with a non-finite state", ids[i])
            ids = [i for i, keep in zip(ids, finite.tolist()) if keep]
            radii, positions, velocities = radii[finite], positions[finite], velocities[finite]
            pos_covs, vel_covs = pos_covs[finite], vel_covs[finite]
        return cls(np.array(ids, dtype=np.int64).reshape(-1), radii, positions, velocities, pos_covs, vel_covs)

    def __len__(self) -> int:
        return int(self.ids.shape[0])


class Predictor(abc.ABC):
    """Base of the predictors: ``predict(snapshot) -> MixturePrediction`` over ``horizon`` steps of ``dt``.

    ``config`` is validated by :data:`PREDICTOR_SCHEMA` (None: defaults); a ``name`` given in it must be
    this predictor's. Subclasses set :attr:`name` and implement :meth:`_predict_arrays`.
    """

    name = ""

    def __init__(self, config: Optional[Mapping[str, Any]] = None) -> None:
        if config is not None and "name" in config and config["name"] != self.name:
            raise ConfigError("predictor.name: %r configured for the %s predictor" % (config["name"], self.name))
        data = dict(config or {})
        data["name"] = self.name
        self.config = PREDICTOR_SCHEMA.validate(data, where="predictor")
        self.horizon = int(self.config["horizon"])
        self.dt = float(self.config["dt"])
        self.noise_std = float(self.config["noise_std"])
        self.include_tracker_covariance = bool(self.config["include_tracker_covariance"])
        #: Σ_i of the noise model, [T, 2, 2].
        self.motion_covariances = motion_noise_covariances(self.horizon, self.dt, self.noise_std)
        self.uncertainty = str(self.config["uncertainty"])
        #: The online calibration of ``uncertainty: calibrated`` (None for the paper's model).
        self.calibrator: Optional[ResidualCalibrator] = None
        if self.uncertainty == "calibrated":
            self.calibrator = ResidualCalibrator(self.horizon, self.dt, self.noise_std, self.config["calibration"],
                                                 predictor=self.name)

    @property
    @abc.abstractmethod
    def num_modes(self) -> int:
        """N_m of every prediction this predictor makes."""

    def predict(self, snapshot: AgentSnapshot) -> MixturePrediction:
        """Forecast every agent of ``snapshot`` from ``snapshot.stamp`` on; step i is at stamp + (i+1) dt.

        With ``uncertainty: calibrated`` the snapshot also updates the calibration (its tracked positions check
        the earlier forecasts), and the forecast is stored to be checked in turn."""
        agents = AgentArrays.from_snapshot(snapshot)
        n, m, t = len(agents), self.num_modes, self.horizon
        if self.calibrator is not None:
            self.calibrator.observe(float(snapshot.stamp), agents.ids, agents.positions)
        if n == 0:
            means, covariances, weights = np.zeros((0, m, t, 2)), np.zeros((0, m, t, 2, 2)), np.zeros((0, m))
        else:
            means, covariances, weights = self._predict_arrays(agents)
            if self.calibrator is not None:
                self.calibrator.record(float(snapshot.stamp), agents.ids, means, weights)
        return MixturePrediction(
            ids=agents.ids, radii=agents.radii, means=means, covariances=covariances, weights=weights,
            dt=self.dt, stamp=float(snapshot.stamp), frame_id=snapshot.frame_id,
        )

    def base_covariances(self, agents: AgentArrays) -> np.ndarray:
        """Motion covariances [N, T, 2, 2]: the paper's noise model, plus the tracker's uncertainty when configured
        (``include_tracker_covariance``); or the calibrated ones in each agent's heading frame plus the tracker's
        position covariance (the velocity's error is in the calibrated residuals already) and, with
        ``calibration.add_noise_model``, the paper's noise model."""
        if self.calibrator is not None:
            # the residuals are measured against the tracker's estimates; the true position differs from those by
            # the tracker's error, whose covariance the tracker reports (zero for ground truth)
            covariances = self.calibrator.covariances(agents.positions, agents.velocities) \
                + agents.position_covariances[:, None]
            if self.config["calibration"]["add_noise_model"]:  # the jitter the tracked positions smooth out
                covariances = covariances + self.motion_covariances[None]
            return np.array(covariances)
        else:
            covariances = np.broadcast_to(self.motion_covariances, (len(agents), self.horizon, 2, 2))
        if self.include_tracker_covariance:
            covariances = covariances + tracker_covariances(
                agents.position_covariances, agents.velocity_covariances, self.horizon, self.dt
            )
        return np.array(covariances)

    @abc.abstractmethod
    def _predict_arrays(self, agents: AgentArrays):
        """``(means [N, N_m, T, 2], covariances [N, N_m, T, 2, 2], weights [N, N_m])`` for N ≥ 1 agents."""
