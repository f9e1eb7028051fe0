"""Interaction-aware unimodal predictor: the pedestrians' means rolled out together with the social force model.

Why. A constant-velocity forecast ignores that pedestrians avoid each other. Where they meet -- a circle crossing,
where every path runs through the centre, or two streams in a corridor -- the forecast is wrong exactly where it
matters, and the calibrated covariance (:mod:`.calibration`) can only widen the region around the wrong mean: the
coverage of the 95 % region of CV forecasts in the 15-human circle crossing was 76-87 % at steps 10 and 20
(RESULTS.md). Rolling the tracked crowd forward with a pedestrian model is the classic interaction-aware predictor
(Helbing & Molnar 1995 as a forecaster: e.g. Luber et al., "People tracking with human motion predictions from
social forces", ICRA 2010; the social-force baseline of the trajectory-forecasting benchmarks, Rudenko et al.,
"Human motion trajectory prediction: a survey", IJRR 2020).

What (``name: social_force``). From the tracked positions and velocities, every agent is given a goal
``goal_distance`` ahead along its current velocity and its current speed as its preferred speed (an agent slower
than ``min_speed``: its own position and speed 0, so it is forecast standing); then the crowd is stepped with
:func:`dra_mppi_ros.simulation.social_force.velocity_update` (desired force towards the goal, the pedsim social
force between the agents, the speed cap; no walls and no robot: the predictor sees neither) ``substeps`` times per
forecast step of ``dt``. Step i's mean is the positions after ``(i + 1) * substeps`` substeps. Without interactions
(agents far apart, walking at their speed) this is the constant-velocity forecast. Covariances as the CV
predictor's (:meth:`~.base.Predictor.base_covariances`): the paper's model, or the calibrated one, which then
learns the residuals of these forecasts.

The social-force parameters are pedsim's defaults (:class:`~dra_mppi_ros.simulation.social_force.
SocialForceParameters`, the simulator's defaults). The simulated pedestrians follow that model plus noise, so in
this project's simulator the predictor's model is the true one up to the noise, the goals and the robot; on real
crowds it is one hypothesis among others -- that is why the calibrated covariance, not the model, sets the spread.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional

import numpy as np

from dra_mppi_ros.prediction.base import AgentArrays, Predictor
from dra_mppi_ros.simulation.social_force import SocialForceParameters, velocity_update


class SocialForcePredictor(Predictor):
    """One mode per agent: ``means`` [N, 1, T, 2] rolled out with the social force model, ``covariances`` [N, 1, T,
    2, 2] as the constant-velocity predictor's, ``weights`` ones [N, 1]."""

    name = "social_force"

    def __init__(self, config: Optional[Mapping[str, Any]] = None) -> None:
        super().__init__(config)
        section = self.config["social_force"]
        self.substeps = int(section["substeps"])
        self.goal_distance = float(section["goal_distance"])
        self.min_speed = float(section["min_speed"])
        self.params = SocialForceParameters.from_config({"robot_force_factor": 0.0}, source="predictor")

    @property
    def num_modes(self) -> int:
        return 1

    def _predict_arrays(self, agents: AgentArrays):
        positions = np.array(agents.positions, dtype=float)
        velocities = np.array(agents.velocities, dtype=float)
        speeds = np.linalg.norm(velocities, axis=1)
        moving = speeds > self.min_speed
        heading = np.divide(velocities, speeds[:, None], out=np.zeros_like(velocities), where=moving[:, None])
        goals = positions + self.goal_distance * heading
        preferred = np.where(moving, speeds, 0.0)
        step = self.dt / self.substeps
        means = np.empty((len(agents), self.horizon, 2))
        for i in range(self.horizon):
            for _ in range(self.substeps):
                velocities = velocity_update(positions, velocities, goals, preferred, self.params, step)
                positions = positions + velocities * step
            means[:, i] = positions
        return means[:, None], self.base_covariances(agents)[:, None], np.ones((len(agents), 1))
