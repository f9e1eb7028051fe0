"""Perception in the headless loop: the simulated detector and the tracker + predictor pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.simulation.perception import Perception, SimulatedDetector
from dra_mppi_ros.task import Scenario


def perception_section(**changes):
    """A scenario whose perception section has ``changes``."""
    return Scenario.from_dict({"perception": changes})


def walking_crowd():
    return Crowd([[0.0, -1.5], [5.0, 1.5]], [[1.2, 0.0], [-1.0, 0.0]], [[40.0, -1.5], [-5.0, 1.5]], [1.2, 1.0])


def test_detector_adds_the_configured_noise_and_hides_the_order():
    crowd = Crowd(np.zeros((2000, 2)), np.zeros((2000, 2)), np.ones((2000, 2)), np.ones(2000))
    truth = crowd.snapshot()
    detections = SimulatedDetector(0.05, labelled=False, rng=np.random.default_rng(0)).detect(truth)
    assert detections.ids is None and detections.positions.shape == (2000, 2)
    assert abs(detections.positions.std() / 0.05 - 1.0) < 0.05
    small = walking_crowd().snapshot()
    orders = {tuple(np.argsort(SimulatedDetector(0.0, False, np.random.default_rng(s)).detect(small).positions[:, 0]))
              for s in range(20)}
    assert len(orders) == 2  # both orders occur
    labelled = SimulatedDetector(0.0, True, np.random.default_rng(0)).detect(small)
    np.testing.assert_array_equal(labelled.ids, [0, 1])


@pytest.mark.parametrize("labelled", [False, True])
def test_tracker_pipeline_recovers_positions_and_velocities(labelled):
    crowd = walking_crowd()
    detector = SimulatedDetector(0.05, labelled, np.random.default_rng(1))
    perception = Perception(perception_section(labelled=labelled))
    for _ in range(40):  # 2 s at 20 Hz
        truth = crowd.snapshot()
        tracked = perception.update(detector.detect(truth), truth)
        crowd.step()
    assert len(tracked.agents) == 2 and tracked.stamp == pytest.approx(truth.stamp)
    by_x = sorted(tracked.agents, key=lambda a: a.position[1])
    for agent, true_velocity in zip(by_x, ([1.2, 0.0], [-1.0, 0.0])):
        np.testing.assert_allclose(agent.velocity, true_velocity, atol=0.2)
    prediction = perception.predict()
    assert prediction.num_agents == 2 and prediction.stamp == tracked.stamp and prediction.horizon == 20


def test_ground_truth_pipeline_and_markov_chain_predictor():
    crowd = walking_crowd()
    perception = Perception(perception_section(use_tracker=False, predictor="markov_chain"))
    truth = crowd.snapshot()
    assert perception.update(SimulatedDetector(0.05, False, np.random.default_rng(0)).detect(truth), truth) is truth
    prediction = perception.predict()
    assert prediction.num_modes == 4
    np.testing.assert_allclose(prediction.weights.sum(axis=1), 1.0)


def test_overrides_reach_tracker_and_predictor_and_are_validated():
    perception = Perception(perception_section(tracker_overrides={"confirmation_hits": 5},
                                               predictor_overrides={"noise_std": 0.1}))
    assert perception.tracker.config["confirmation_hits"] == 5 and perception.predictor.noise_std == 0.1
    with pytest.raises(ConfigError, match="confirmaton_hits"):
        Perception(perception_section(tracker_overrides={"confirmaton_hits": 5}))
