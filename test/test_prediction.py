"""Predictors against the paper's pedestrian models simulated independently here."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.prediction import (
    PREDICTOR_SCHEMA,
    PREDICTORS,
    ConstantVelocityPredictor,
    MarkovChainPredictor,
    make_predictor,
    predictor_from_yaml,
    switch_probability_over,
)
from dra_mppi_ros.tracking import MultiTargetTracker
from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T, DT = 20, 0.2
SAMPLES = 20000


def simulate_gaussian(rng, position, velocity, noise_std, count=SAMPLES):
    """Paper: δ_{t+1} = δ_t + (v + w_t) dt, w_t ~ N(0, s² I). Returns [count, T, 2]."""
    noise = rng.normal(0.0, noise_std, (count, T, 2))
    return np.asarray(position) + np.cumsum((np.asarray(velocity) + noise) * DT, axis=1)


def simulate_markov_chain(rng, position, speed, noise_std, q=0.025, x_sign=1.0, y_sign=1.0, count=SAMPLES):
    """Paper: δ_{t+1} = δ_t + (B v + w_t) dt; horizontal B = [1, 0] turns diagonal [1, 1]/√2 with
    probability q at each step and stays diagonal. Returns positions [count, T, 2] and the first
    switch step [count] (T: no switch)."""
    horizontal = np.array([x_sign, 0.0])
    diagonal = np.array([x_sign, y_sign]) / math.sqrt(2.0)
    switched = np.zeros(count, dtype=bool)
    first = np.full(count, T)
    current = np.tile(np.asarray(position, dtype=float), (count, 1))
    out = np.zeros((count, T, 2))
    for t in range(T):
        turning = ~switched & (rng.random(count) < q)
        first[turning] = t
        switched |= turning
        b = np.where(switched[:, None], diagonal, horizontal)
        current = current + (b * speed + rng.normal(0.0, noise_std, (count, 2))) * DT
        out[:, t] = current
    return out, first


def snapshot_of(*agents, stamp=3.0):
    return AgentSnapshot(stamp=stamp, agents=list(agents), frame_id="map")


def mixture_moments(prediction, agent=0):
    """Mean [T, 2] and covariance [T, 2, 2] of one agent's mixture at each step."""
    w = prediction.weights[agent]
    mu = prediction.means[agent]
    mean = np.einsum("m,mti->ti", w, mu)
    centred = mu - mean[None]
    cov = np.einsum("m,mtij->tij", w, prediction.covariances[agent] + centred[..., :, None] * centred[..., None, :])
    return mean, cov


def assert_covariance_close(predicted, samples, rtol=0.10):
    """Every step's empirical covariance [2, 2] of ``samples`` [N, T, 2] within ``rtol`` of ``predicted``
    (relative to the largest eigenvalue, so near-zero off-diagonals are compared on the same scale)."""
    for t in range(samples.shape[1]):
        empirical = np.cov(samples[:, t].T)
        scale = np.linalg.eigvalsh(predicted[t]).max()
        assert np.abs(empirical - predicted[t]).max() <= rtol * scale, (t, empirical, predicted[t])


@pytest.mark.parametrize("noise_std", [0.3, 0.1])
def test_constant_velocity_matches_the_paper_noise_model(noise_std):
    rng = np.random.default_rng(11)
    p, v = np.array([1.0, -2.0]), np.array([1.3, -0.4])
    predictor = make_predictor({"name": "constant_velocity", "noise_std": noise_std, "uncertainty": "paper"})
    prediction = predictor.predict(snapshot_of(AgentState(5, p, v, radius=0.25)))
    assert prediction.means.shape == (1, 1, T, 2) and prediction.covariances.shape == (1, 1, T, 2, 2)
    steps = np.arange(1, T + 1)
    np.testing.assert_allclose(prediction.means[0, 0], p + steps[:, None] * DT * v)
    expected_cov = steps[:, None, None] * DT ** 2 * noise_std ** 2 * np.eye(2)
    np.testing.assert_allclose(prediction.covariances[0, 0], expected_cov)
    np.testing.assert_allclose(prediction.weights, [[1.0]])
    samples = simulate_gaussian(rng, p, v, noise_std)
    np.testing.assert_allclose(samples.mean(axis=0), prediction.means[0, 0], atol=0.01)
    assert_covariance_close(prediction.covariances[0, 0], samples)
    assert prediction.ids.tolist() == [5] and prediction.radii.tolist() == [0.25]
    assert prediction.stamp == 3.0 and prediction.frame_id == "map" and prediction.dt == DT


def test_tracker_covariance_is_added_and_matches_an_uncertain_start():
    rng = np.random.default_rng(5)
    p, v = np.array([0.0, 0.0]), np.array([1.0, 0.5])
    pos_cov = np.array([[0.02, 0.005], [0.005, 0.01]])
    vel_cov = np.array([[0.03, -0.01], [-0.01, 0.02]])
    agent = AgentState(1, p, v, position_covariance=pos_cov, velocity_covariance=vel_cov)
    plain = make_predictor({"noise_std": 0.3, "uncertainty": "paper"}).predict(snapshot_of(agent))
    full = make_predictor({"noise_std": 0.3, "include_tracker_covariance": True,
                           "uncertainty": "paper"}).predict(snapshot_of(agent))
    steps = np.arange(1, T + 1)[:, None, None]
    np.testing.assert_allclose(full.covariances[0, 0] - plain.covariances[0, 0],
                               pos_cov + steps ** 2 * DT ** 2 * vel_cov)
    starts = rng.multivariate_normal(p, pos_cov, SAMPLES)
    velocities = rng.multivariate_normal(v, vel_cov, SAMPLES)
    noise = rng.normal(0.0, 0.3, (SAMPLES, T, 2))
    samples = starts[:, None] + np.cumsum((velocities[:, None] + noise) * DT, axis=1)
    assert_covariance_close(full.covariances[0, 0], samples)


def test_markov_chain_weights_sum_to_one_and_equal_the_chain_probabilities():
    predictor = make_predictor({"name": "markov_chain"})
    assert isinstance(predictor, MarkovChainPredictor) and predictor.num_modes == 4
    q = 0.025
    expected = [(1 - q) ** 0 - (1 - q) ** 5, (1 - q) ** 5 - (1 - q) ** 10, (1 - q) ** 10 - (1 - q) ** 15,
                (1 - q) ** 15]
    np.testing.assert_allclose(predictor.weights, expected)
    np.testing.assert_allclose(predictor.weights, [0.118904, 0.104766, 0.092309, 0.684021], atol=1e-6)
    agents = [AgentState(i, [i, 0.0], [1.0 + 0.1 * i, 0.0]) for i in range(3)]
    prediction = predictor.predict(snapshot_of(*agents))
    np.testing.assert_allclose(prediction.weights.sum(axis=1), 1.0)
    # The chain simulated here: how often the first switch falls in each block of 5 steps.
    rng = np.random.default_rng(2)
    _, first = simulate_markov_chain(rng, [0.0, 0.0], 1.3, 0.3, count=100000)
    frequencies = np.bincount(np.minimum(first // 5, 3), minlength=4) / first.size
    tolerance = 4 * np.sqrt(np.asarray(expected) * (1 - np.asarray(expected)) / first.size)
    assert np.all(np.abs(frequencies - prediction.weights[0]) < tolerance), frequencies


@pytest.mark.parametrize("noise_std", [0.3, 0.1])
@pytest.mark.parametrize("speed", [0.8, 1.3, 1.8])
def test_markov_chain_modes_cover_simulated_multimodal_pedestrians(speed, noise_std):
    rng = np.random.default_rng(int(speed * 10 + noise_std * 100))
    predictor = make_predictor({"name": "markov_chain", "noise_std": noise_std, "uncertainty": "paper"})
    p = np.array([2.0, -1.0])
    prediction = predictor.predict(snapshot_of(AgentState(0, p, [speed, 0.0])))
    samples, _ = simulate_markov_chain(rng, p, speed, noise_std)
    ends = samples[:, -1]
    means, covs = prediction.means[0, :, -1], prediction.covariances[0, :, -1]
    offsets = ends[:, None, :] - means[None]
    mahalanobis2 = np.einsum("nmi,mij,nmj->nm", offsets, np.linalg.inv(covs), offsets)
    covered = np.mean(mahalanobis2.min(axis=1) <= 9.0)
    assert covered >= 0.95, covered
    # The mixture as a whole has the simulated pedestrians' mean and covariance at every step.
    mean, cov = mixture_moments(prediction)
    np.testing.assert_allclose(samples.mean(axis=0), mean, atol=0.025)
    assert_covariance_close(cov, samples)


def test_markov_chain_direction_follows_vx_sign_and_configured_y_sign():
    agent = AgentState(0, [0.0, 0.0], [-1.2, 0.05])
    up = make_predictor({"name": "markov_chain"}).predict(snapshot_of(agent))
    down = make_predictor({"name": "markov_chain", "markov_chain": {"diagonal_y_sign": -1}}).predict(
        snapshot_of(agent)
    )
    speed = np.hypot(-1.2, 0.05)
    # Mode 0 (first switch in steps 0-4) ends left and up / down; the last mode stays nearly horizontal.
    assert up.means[0, 0, -1, 0] < 0 and up.means[0, 0, -1, 1] > 1.0
    assert down.means[0, 0, -1, 1] == pytest.approx(-up.means[0, 0, -1, 1])
    assert up.means[0, -1, -1, 0] < -speed * T * DT * 0.95 and abs(up.means[0, -1, -1, 1]) < 0.2
    # No switch before step 5 in modes 1..3: the first five steps are exactly horizontal at the speed.
    np.testing.assert_allclose(up.means[0, 1:, :5, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(up.means[0, 1:, 4, 0], -speed * 5 * DT)


def test_markov_chain_can_start_in_the_diagonal_state_from_the_heading():
    config = {"name": "markov_chain", "markov_chain": {"infer_state_from_heading": True}}
    diagonal = AgentState(0, [0.0, 0.0], [0.9, -0.9])
    horizontal = AgentState(1, [0.0, 0.0], [1.2, 0.3])  # 14 degrees: still horizontal
    prediction = make_predictor(config).predict(snapshot_of(diagonal, horizontal))
    np.testing.assert_allclose(prediction.weights[0], [1.0, 0.0, 0.0, 0.0])
    steps = np.arange(1, T + 1)[:, None]
    np.testing.assert_allclose(prediction.means[0, 0], steps * DT * np.array([0.9, -0.9]), atol=1e-12)
    np.testing.assert_allclose(prediction.weights[1], make_predictor(config).weights)


def test_markov_chain_edge_cases_stay_finite():
    never = make_predictor({"name": "markov_chain", "markov_chain": {"switch_probability": 0.0}})
    np.testing.assert_allclose(never.weights, [0.0, 0.0, 0.0, 1.0])
    always = make_predictor({"name": "markov_chain", "markov_chain": {"switch_probability": 1.0}})
    np.testing.assert_allclose(always.weights, [1.0, 0.0, 0.0, 0.0])
    short = make_predictor({"name": "markov_chain", "horizon": 7})
    assert short.num_modes == 2
    for predictor in (never, always, short):
        result = predictor.predict(snapshot_of(AgentState(0, [0, 0], [0.0, 0.0]), AgentState(1, [0, 0], [1.0, 0])))
        assert np.all(np.isfinite(result.means)) and np.all(np.isfinite(result.covariances))
        np.testing.assert_allclose(result.means[0], 0.0)  # standing still
        assert np.all(np.linalg.eigvalsh(result.covariances) > 0)
    np.testing.assert_allclose(never.predict(snapshot_of(AgentState(0, [0, 0], [1.0, 0]))).means[0, -1, -1],
                               [T * DT, 0.0])


def test_switch_probability_over_a_simulator_tick_composes_to_the_chain_step():
    tick = switch_probability_over(0.05, 0.025, 0.2)
    assert 1 - (1 - tick) ** 4 == pytest.approx(0.025)


def test_empty_snapshot_and_nonfinite_agents():
    for name in PREDICTORS:
        predictor = make_predictor({"name": name})
        empty = predictor.predict(AgentSnapshot(stamp=1.5))
        assert isinstance(empty, MixturePrediction) and empty.num_agents == 0 and empty.horizon == T
        assert empty.num_modes == predictor.num_modes
        bad = AgentState(1, [np.nan, 0.0], [1.0, 0.0])
        good = AgentState(2, [0.0, 0.0], [1.0, 0.0])
        result = predictor.predict(snapshot_of(bad, good))
        assert result.ids.tolist() == [2] and np.all(np.isfinite(result.means))


def test_registry_and_configuration():
    assert set(PREDICTORS) == {"constant_velocity", "markov_chain"}
    assert isinstance(make_predictor(), ConstantVelocityPredictor)
    assert isinstance(make_predictor({"name": "markov_chain"}), MarkovChainPredictor)
    with pytest.raises(ConfigError, match="name"):
        make_predictor({"name": "social_lstm"})
    with pytest.raises(ConfigError, match="noise_sdt"):
        make_predictor({"noise_sdt": 0.1})
    with pytest.raises(ConfigError, match="markov_chain.switch_interval"):
        make_predictor({"name": "markov_chain", "markov_chain": {"switch_interval": 0}})
    with pytest.raises(ConfigError, match="name"):
        MarkovChainPredictor({"name": "constant_velocity"})
    path = os.path.join(ROOT, "config", "predictor.yaml")  # the schema's rendering (test_config_render)
    predictor = predictor_from_yaml(path)
    assert predictor.config == PREDICTOR_SCHEMA.defaults()
    horizon_10 = make_predictor({"horizon": 10, "dt": 0.1}).predict(snapshot_of(AgentState(0, [0, 0], [1, 0])))
    assert horizon_10.horizon == 10 and horizon_10.dt == 0.1


def test_tracker_output_feeds_the_predictor():
    tracker = MultiTargetTracker()
    rng = np.random.default_rng(0)
    for k in range(21):
        t = k * 0.05
        snapshot = tracker.update_unlabelled(t, np.array([[t, 0.0], [3.0, -t]]) + rng.normal(0, 0.05, (2, 2)))
    for name in PREDICTORS:
        prediction = make_predictor({"name": name, "include_tracker_covariance": True}).predict(snapshot)
        assert prediction.num_agents == 2 and prediction.stamp == pytest.approx(1.0)
        assert np.all(np.linalg.eigvalsh(prediction.covariances) > 0)
        np.testing.assert_allclose(prediction.weights.sum(axis=1), 1.0)
