"""Predictions as the planner uses them: time alignment, sanitising, relevance filtering."""

from __future__ import annotations

import numpy as np
import torch

from dra_mppi_ros.planning.agents import align_prediction, prepare_agents
from dra_mppi_ros.types import MixturePrediction
from dra_mppi_ros.validity import check_prediction

T, DT = 20, 0.2


def constant_velocity(stamp, position, velocity, steps=T, dt=DT, n=1):
    t = dt * np.arange(1, steps + 1)
    means = np.asarray(position, float)[None, None, None, :] + np.asarray(velocity, float) * t[None, None, :, None]
    means = np.repeat(means, n, axis=0)
    var = 0.01 * np.arange(1, steps + 1)
    cov = np.broadcast_to(var[None, None, :, None, None] * np.eye(2), (n, 1, steps, 2, 2)).copy()
    return MixturePrediction(np.arange(n), np.full(n, 0.3), means, cov, np.ones((n, 1)), dt, stamp=stamp)


def test_alignment_is_identity_when_stamps_match():
    pred = constant_velocity(1.0, [2.0, 1.0], [1.0, -0.5])
    means, covs = align_prediction(pred, 1.0, DT, T)
    np.testing.assert_array_equal(means, pred.means)
    np.testing.assert_array_equal(covs, pred.covariances)


def test_alignment_interpolates_and_extrapolates_in_time():
    pred = constant_velocity(0.0, [2.0, 1.0], [1.0, -0.5], steps=10, dt=0.4)
    now = 0.13  # 0.13 s after the prediction, other step length, beyond its 4 s horizon at the end
    means, covs = align_prediction(pred, now, DT, T)
    times = now + DT * np.arange(1, T + 1)
    expected = np.array([2.0, 1.0]) + np.array([1.0, -0.5]) * times[:, None]
    np.testing.assert_allclose(means[0, 0], expected, atol=1e-12)
    var = covs[0, 0, :, 0, 0]
    assert np.all(np.diff(var) >= 0) and var[-1] == 0.01 * 10  # held at the last step
    assert var[0] == 0.01  # before the prediction's first step: held, not shrunk
    np.testing.assert_allclose(var[1], 0.01 * ((now + 2 * DT) / 0.4), atol=1e-12)  # interpolated


def test_invalid_agents_are_dropped_unsafe_ones_flagged_and_far_agents_ignored():
    pred = constant_velocity(0.0, [3.0, 0.0], [0.0, 0.0], n=4)
    pred.means[1, 0, 3, 1] = np.inf
    pred.means[3] += np.array([80.0, 0.0])  # far away
    checked = check_prediction(pred)
    assert checked.safe and checked.num_dropped == 1 and checked.prediction.ids.tolist() == [0, 2, 3]
    agents = prepare_agents(checked.prediction, 0.0, DT, T, [0.0, 0.0], 0.3, 13.0, 1e-6, torch.device("cpu"),
                            torch.float32, dropped=checked.num_dropped)
    assert agents.num_agents == 2 and agents.dropped == 1 and agents.ignored == 1
    assert agents.ids.tolist() == [0, 2]
    assert torch.allclose(agents.radii, torch.tensor([0.6, 0.6]))
    assert agents.means.shape == (2, 1, T, 2) and agents.covariances.shape == (2, 1, T, 2, 2)
    pred.covariances[2, 0, 5] = np.array([[1.0, 2.0], [2.0, 1.0]])  # clearly not positive semi-definite
    checked = check_prediction(pred)
    assert not checked.safe and "agent 2 covariance not positive semi-definite (mode 0, step 5" in checked.summary(
        "unsafe")


def test_weights_are_normalised_and_padding_modes_ignored():
    pred = constant_velocity(0.0, [3.0, 0.0], [0.0, 0.0])
    means = np.concatenate([pred.means, np.full_like(pred.means, 1e3)], axis=1)
    covs = np.concatenate([pred.covariances, np.zeros_like(pred.covariances)], axis=1)  # padding: zero cov
    padded = MixturePrediction([0], [0.3], means, covs, [[2.0, 0.0]], DT)
    agents = prepare_agents(padded, 0.0, DT, T, [0.0, 0.0], 0.3, 13.0, 1e-6, torch.device("cpu"), torch.float64)
    assert agents.num_agents == 1 and agents.dropped == 0
    np.testing.assert_allclose(agents.weights.numpy(), [[1.0, 0.0]])
