"""The robot's perception in the headless loop: a simulated detector, then tracker + predictor.

- :class:`SimulatedDetector`: ground-truth positions plus N(0, s² I) noise (scenario
  ``perception.detection_noise_std``). Unlabelled detections come in a random order every frame
  (a people detector has no identities; the ``PoseArray`` order means nothing); labelled ones keep
  the simulator's ids (motion capture).
- :class:`Perception`: the pipeline chosen by the scenario's ``perception`` section: detections →
  :class:`~dra_mppi_ros.tracking.MultiTargetTracker` (``use_tracker: true``, the default) or the
  ground truth itself (``use_tracker: false``: true positions and velocities), then the predictor
  named by ``perception.predictor``. Tracker and predictor configs are the run's effective ones
  (:func:`dra_mppi_ros.task.tracker_config_for` / :func:`~dra_mppi_ros.task.predictor_config_for`: the
  package's files with the scenario's ``tracker_overrides`` / ``predictor_overrides``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from dra_mppi_ros.prediction import make_predictor
from dra_mppi_ros.task import ConfigSource, Scenario, predictor_config_for, tracker_config_for
from dra_mppi_ros.tracking import MultiTargetTracker
from dra_mppi_ros.types import AgentSnapshot, MixturePrediction


@dataclass
class Detections:
    """One detector frame at ``stamp``: ``positions`` [N, 2] m, ``ids`` [N] (labelled) or None."""

    stamp: float
    positions: np.ndarray
    ids: Optional[np.ndarray] = None


class SimulatedDetector:
    """Noisy detections of the ground truth; deterministic given its ``rng``."""

    def __init__(self, noise_std: float, labelled: bool, rng: np.random.Generator) -> None:
        self.noise_std = float(noise_std)
        self.labelled = bool(labelled)
        self.rng = rng

    def detect(self, truth: AgentSnapshot) -> Detections:
        n = len(truth.agents)
        positions = np.array([a.position for a in truth.agents], dtype=float).reshape(n, 2)
        ids = np.array([a.id for a in truth.agents], dtype=np.int64)
        if self.noise_std > 0.0 and n:
            positions = positions + self.rng.normal(0.0, self.noise_std, size=(n, 2))
        if self.labelled:
            return Detections(truth.stamp, positions, ids)
        order = self.rng.permutation(n)
        return Detections(truth.stamp, positions[order], None)


class Perception:
    """Tracker (or ground truth) and predictor of a run of ``scenario``: its ``perception`` section says which
    (``use_tracker``, ``labelled``); ``tracker_config`` / ``predictor_config`` are the base configs (None: the
    package's files), the scenario's layers applied on top (:mod:`dra_mppi_ros.task.components`)."""

    def __init__(self, scenario: Scenario, tracker_config: ConfigSource = None,
                 predictor_config: ConfigSource = None) -> None:
        perception = scenario.perception
        self.use_tracker = bool(perception.use_tracker)
        self.labelled = bool(perception.labelled)
        self.tracker_config = tracker_config_for(scenario, tracker_config)
        self.tracker = MultiTargetTracker(self.tracker_config) if self.use_tracker else None
        self.predictor = make_predictor(predictor_config_for(scenario, predictor_config))
        self.tracked = AgentSnapshot(stamp=0.0)

    def update(self, detections: Detections, truth: AgentSnapshot) -> AgentSnapshot:
        """Feed one frame; returns the agents the predictor will see (``/pedestrians/tracked``)."""
        if self.tracker is None:
            self.tracked = truth
        elif self.labelled:
            self.tracked = self.tracker.update_labelled(detections.stamp, detections.ids, detections.positions,
                                                        frame_id=truth.frame_id)
        else:
            self.tracked = self.tracker.update_unlabelled(detections.stamp, detections.positions,
                                                          frame_id=truth.frame_id)
        return self.tracked

    def predict(self) -> MixturePrediction:
        """Forecast of the last tracked agents, stamped with their stamp."""
        return self.predictor.predict(self.tracked)
