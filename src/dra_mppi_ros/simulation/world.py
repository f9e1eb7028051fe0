"""The simulated world of one run: the crowd, the simulated detector and the robot, stepped together.

Used by the headless closed loop (:func:`dra_mppi_ros.simulation.closed_loop.run_episode`) and by the ROS
simulator node, so a run through ROS and a headless run with the same seed are the same world.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from dra_mppi_ros.dynamics import UnicycleLimits, UnicycleModel
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.simulation.perception import SimulatedDetector
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import STATE_PSI, STATE_V


class SimulatedWorld:
    """Crowd, detector and robot of one run.

    ``state`` [5] ``[x, y, psi, v, omega]`` of the robot; :meth:`observe` gives the ground truth and the
    detections at time ``t``; :meth:`check` updates the collision record (a collision is a centre distance
    below r_robot + r_ped); :meth:`advance` steps the crowd (feeling the robot) and the robot (following
    the velocity command (v, omega) within its acceleration limits) by one simulator step.

    Randomness: ``seed`` seeds the crowd and the detector (independent numpy streams) and torch's global
    generator, in that order.
    """

    def __init__(self, scenario: Scenario, sim_config: Dict[str, Any], model: UnicycleModel, seed: int) -> None:
        import torch

        self.scenario = scenario
        self.dt = scenario.sim_dt
        crowd_seed, detector_seed = np.random.SeedSequence(seed).spawn(2)
        torch.manual_seed(seed)
        self.crowd = Crowd.from_scenario(scenario, sim_config, np.random.default_rng(crowd_seed))
        perception = scenario.perception
        self.labelled = bool(perception.labelled)
        self.detector = SimulatedDetector(perception.detection_noise_std, self.labelled,
                                          np.random.default_rng(detector_seed))
        self.model = model
        start = scenario.start
        self.state = np.array([start[0], start[1], start[2], 0.0, 0.0])
        self.hit_distance = scenario.collision_distance
        self.collided_ids: List[int] = []
        self.first_collision: Optional[Tuple[float, int]] = None
        self.min_clearance = math.inf

    @classmethod
    def from_planner_config(cls, scenario: Scenario, sim_config: Dict[str, Any],
                            planner_config: Mapping[str, Any], seed: int) -> SimulatedWorld:
        """The world whose robot has the limits of ``planner_config['robot']`` (the planner's own model)."""
        robot = dict(planner_config["robot"])
        robot.pop("radius", None)
        return cls(scenario, sim_config, UnicycleModel(UnicycleLimits.from_config(robot)), seed)

    def observe(self, t: float):
        """Ground truth (AgentSnapshot stamped ``t``) and the detector's frame of it."""
        truth = self.crowd.snapshot()
        truth.stamp = t
        return truth, self.detector.detect(truth)

    @property
    def collided(self) -> bool:
        return self.first_collision is not None

    def check(self, t: float) -> List[int]:
        """Ids of pedestrians hit at ``t`` for the first time (the run's collision record is updated)."""
        if not self.crowd.count:
            return []
        distances = np.linalg.norm(self.crowd.positions - self.state[:2], axis=1)
        self.min_clearance = min(self.min_clearance, float(distances.min()) - self.hit_distance)
        hits = distances < self.hit_distance
        if not hits.any():
            return []
        if self.first_collision is None:
            self.first_collision = (t, int(self.crowd.ids[int(np.argmin(distances))]))
        new = [int(pid) for pid in self.crowd.ids[hits].tolist() if int(pid) not in self.collided_ids]
        self.collided_ids.extend(new)
        return new

    def goal_reached(self) -> bool:
        return bool(self.scenario.goal_reached(self.state[:2]))

    def advance(self, command: Tuple[float, float]) -> None:
        state = self.state
        velocity = state[STATE_V] * np.array([math.cos(state[STATE_PSI]), math.sin(state[STATE_PSI])])
        self.crowd.step(state[:2].copy(), velocity)
        self.state = self.model.track_velocity_command(state, command[0], command[1], self.dt)
