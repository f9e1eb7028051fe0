"""Calibrated forecast uncertainty (uncertainty: calibrated): learnt online from the predictor's own errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.prediction import make_predictor
from dra_mppi_ros.prediction.noise_model import motion_noise_covariances
from dra_mppi_ros.types import AgentSnapshot, AgentState

CHI2_95 = -2.0 * math.log(0.05)


def walkers(rng, count, steps, along_std, across_std=None, heading=(1.0, 0.0), dt=0.2, spacing=4.0):
    """Agents whose velocity is a random walk (per step ``along_std`` / ``across_std`` m/s along / across
    ``heading``, pulled back to 1 m/s): positions and velocities [steps, count, 2]."""
    across_std = along_std if across_std is None else across_std
    h = np.asarray(heading, dtype=float) / np.linalg.norm(heading)
    n = np.array([-h[1], h[0]])
    pos = np.stack([np.zeros(count), spacing * np.arange(count)], 1) @ np.array([h, n])
    vel = np.tile(h, (count, 1))
    positions, velocities = [], []
    for _ in range(steps):
        kick = rng.normal(0, along_std, (count, 1)) * h + rng.normal(0, across_std, (count, 1)) * n
        vel = h + 0.8 * (vel - h) + kick
        pos = pos + vel * dt
        positions.append(pos.copy())
        velocities.append(vel.copy())
    return np.array(positions), np.array(velocities)


def snapshot(stamp, positions, velocities, ids=None):
    ids = range(len(positions)) if ids is None else ids
    return AgentSnapshot(stamp=stamp, agents=[AgentState(int(i), p, v) for i, p, v in zip(ids, positions, velocities)])


def coverage(predictor, positions, velocities, start, steps=(0, 4, 9)):
    """Feed every snapshot; from ``start`` on, the fraction of actual positions inside each forecast's 95 %
    ellipse (of its heaviest mode: the CV predictor has one) at ``steps``."""
    inside = {k: [] for k in steps}
    forecasts = []
    for j in range(positions.shape[0]):
        forecasts.append(predictor.predict(snapshot(0.2 * j, positions[j], velocities[j])))
        for k in steps:
            i = j - (k + 1)
            if i >= start:
                p = forecasts[i]
                rows, mode = np.arange(p.ids.shape[0]), np.argmax(p.weights, axis=1)
                diff = positions[j] - p.means[rows, mode, k]
                d2 = np.einsum("ni,nij,nj->n", diff, np.linalg.inv(p.covariances[rows, mode, k]), diff)
                inside[k].extend((d2 <= CHI2_95).tolist())
    return {k: float(np.mean(v)) for k, v in inside.items()}


def test_without_history_the_calibrated_model_is_the_paper_model():
    """Before any forecast was checked the learnt part is its prior, the paper's model; the paper's noise model
    is added once more for the jitter tracked data cannot show (add_noise_model), and the tracker's position
    covariance."""
    agents = snapshot(1.0, np.array([[0.0, 0.0], [3.0, 1.0]]), np.array([[1.2, 0.1], [-0.5, 0.0]]))
    tracked = AgentSnapshot(stamp=1.0, agents=[AgentState(0, np.zeros(2), np.ones(2), position_covariance=np.diag(
        [0.01, 0.02]), velocity_covariance=np.eye(2) * 0.1)])
    for name in ("constant_velocity", "markov_chain"):
        paper = make_predictor({"name": name, "uncertainty": "paper"})
        alone = make_predictor({"name": name, "uncertainty": "calibrated", "calibration": {"add_noise_model": False}})
        calibrated = make_predictor({"name": name, "uncertainty": "calibrated"})
        a, b, c = paper.predict(agents), alone.predict(agents), calibrated.predict(agents)
        np.testing.assert_allclose(b.covariances, a.covariances, atol=1e-12)
        added = np.broadcast_to(paper.motion_covariances, a.covariances.shape)  # in every mode of every agent
        np.testing.assert_allclose(c.covariances - a.covariances, added, atol=1e-12)
        np.testing.assert_array_equal(a.means, c.means)
        with_tracker = make_predictor({"name": name, "uncertainty": "calibrated"}).predict(tracked)
        expected = 2 * paper.motion_covariances + np.diag([0.01, 0.02])
        np.testing.assert_allclose(with_tracker.covariances[0, np.argmax(with_tracker.weights[0])], expected,
                                   atol=1e-12)
    np.testing.assert_allclose(make_predictor().motion_covariances, motion_noise_covariances(20, 0.2, 0.3))
    with pytest.raises(ConfigError, match="uncertainty"):
        make_predictor({"uncertainty": "wide"})
    with pytest.raises(ConfigError, match="calibration.coverage"):
        make_predictor({"calibration": {"coverage": 1.5}})


@pytest.mark.parametrize("name", ["constant_velocity", "markov_chain"])
def test_calibrated_forecasts_cover_what_the_paper_model_misses(name):
    """Velocity kicks of 0.25 m/s per step (the paper's model assumes 0.3 m/s white noise, i.e. 0.06 m one step
    ahead): the paper's 95 % ellipse is far too small beyond step 1, the calibrated one holds about 95 % of the
    positions of agents it has not been fitted on (the last 150 of 300 steps, forecasts checked later)."""
    rng = np.random.default_rng(3)
    positions, velocities = walkers(rng, 10, 300, 0.25)
    config = {"name": name, "markov_chain": {"infer_state_from_heading": False, "switch_probability": 0.0}}
    paper = coverage(make_predictor(dict(config, uncertainty="paper")), positions, velocities, 150)
    # the snapshots are the true positions: no jitter hidden by a tracker, so the learnt part alone is tested
    learnt = dict(config, uncertainty="calibrated", calibration={"add_noise_model": False})
    calibrated = coverage(make_predictor(learnt), positions, velocities, 150)
    assert paper[4] < 0.8 and paper[9] < 0.7
    for k in (0, 4, 9):
        assert 0.90 <= calibrated[k] <= 0.985, (k, calibrated)


def test_heading_frame_and_interaction_context():
    """Errors only along the walking direction (+y) give a covariance long in y; agents walking side by side
    (0.8 m apart, 'close') with larger errors get wider forecasts than lone ones."""
    rng = np.random.default_rng(5)
    predictor = make_predictor({"uncertainty": "calibrated", "calibration": {"add_noise_model": False}})
    lone_pos, lone_vel = walkers(rng, 6, 200, 0.3, 0.02, heading=(0.0, 1.0), spacing=5.0)
    pair_pos, pair_vel = walkers(rng, 3, 200, 0.6, 0.02, heading=(0.0, 1.0), spacing=5.0)
    close_pos = np.concatenate([pair_pos, pair_pos + np.array([0.8, 0.0])], axis=1) + np.array([100.0, 0.0])
    close_vel = np.concatenate([pair_vel, pair_vel], axis=1)  # pairs walking side by side, 0.8 m apart
    for j in range(200):
        predictor.predict(snapshot(0.2 * j, np.concatenate([lone_pos[j], close_pos[j]]),
                                   np.concatenate([lone_vel[j], close_vel[j]])))
    counts = predictor.calibrator.residual_counts()
    assert counts[0, 9] == counts[1, 9] == 300  # both contexts full
    local = predictor.calibrator.step_covariances()  # [context, T, along/across]
    assert local[0, 9, 0, 0] > 10 * local[0, 9, 1, 1]  # along-track errors dominate
    assert local[1, 9, 0, 0] > 2 * local[0, 9, 0, 0]  # the close context is wider
    prediction = predictor.predict(snapshot(40.0, np.array([[0.0, 0.0], [50.0, 0.0], [50.8, 0.0]]),
                                            np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])))
    lone, close = prediction.covariances[0, 0, 9], prediction.covariances[1, 0, 9]
    assert lone[1, 1] > 10 * lone[0, 0]  # walking along +y: long in y
    assert close[0, 0] > 4 * close[1, 1]  # walking along +x: long in x
    assert close[0, 0] > 2 * lone[1, 1]


def test_repeated_snapshots_clock_jumps_and_vanishing_agents():
    rng = np.random.default_rng(7)
    positions, velocities = walkers(rng, 4, 60, 0.2)
    predictor = make_predictor({"uncertainty": "calibrated", "calibration": {"interaction_distance": 0.0}})
    for j in range(30):
        for _ in range(3):  # the ROS node forecasts the same snapshot again when tracking pauses
            predictor.predict(snapshot(0.2 * j, positions[j], velocities[j]))
    counts = predictor.calibrator.residual_counts()
    assert counts.shape == (1, 20) and counts[0, 0] == 4 * 29 and counts[0, 19] == 4 * 10
    predictor.predict(snapshot(1.0, positions[30], velocities[30]))  # the clock went back: tracks restart
    np.testing.assert_array_equal(predictor.calibrator.residual_counts(), counts)  # what was learnt stays
    for j in range(31, 60):  # new ids; the old tracks and their forecasts are let go
        predictor.predict(snapshot(1.0 + 0.2 * (j - 30), positions[j], velocities[j], ids=range(10, 14)))
    assert len(predictor.calibrator._columns) == 4
    prediction = predictor.predict(AgentSnapshot(stamp=7.0, agents=[]))
    assert prediction.means.shape == (0, 1, 20, 2)
