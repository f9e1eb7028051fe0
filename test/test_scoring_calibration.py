"""Forecast calibration in the scorer: HDR coverage tests (Gaussian exact, mixtures by Monte Carlo), matching
forecast agents to ground truth, per-run coverage and expected collisions from a recorded bag."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from dra_mppi_ros.evaluation import calibration
from dra_mppi_ros.evaluation.calibration import associate, coverage_counts, hdr_levels, interpolate_crowd
from dra_mppi_ros.evaluation.predictions import step_from_checked
from dra_mppi_ros.types import MixturePrediction
from dra_mppi_ros.validity import check_prediction


def test_gaussian_hdr_covers_its_level():
    rng = np.random.default_rng(1)
    q = 4000
    chol = np.array([[0.3, 0.0], [0.2, 0.1]])
    cov = chol @ chol.T
    x = rng.standard_normal((q, 2)) @ chol.T + 1.0
    u = hdr_levels(x, np.ones((q, 1, 2)), np.broadcast_to(cov, (q, 1, 2, 2)), np.ones((q, 1)))
    for level in (0.5, 0.9, 0.95):
        assert np.mean(u <= level) == pytest.approx(level, abs=0.02)
    # a forecast half as wide (std) is overconfident: its 95 % region holds only 1 - exp(-chi2_95 / 8) ~ 53 %
    narrow = hdr_levels(x, np.ones((q, 1, 2)), np.broadcast_to(cov / 4, (q, 1, 2, 2)), np.ones((q, 1)))
    assert np.mean(narrow <= 0.95) == pytest.approx(1 - math.exp(-(-2 * math.log(0.05)) / 8), abs=0.03)


def test_mixture_hdr_by_monte_carlo():
    rng = np.random.default_rng(2)
    q = 3000
    means = np.array([[0.0, 0.0], [2.0, 0.5]])
    stds = np.array([0.2, 0.4])
    weights = np.array([0.3, 0.7])
    mode = rng.random(q) < weights[1]
    x = means[mode.astype(int)] + rng.standard_normal((q, 2)) * stds[mode.astype(int)][:, None]
    covs = np.stack([np.eye(2) * s ** 2 for s in stds])
    u = hdr_levels(x, np.broadcast_to(means, (q, 2, 2)), np.broadcast_to(covs, (q, 2, 2, 2)),
                   np.broadcast_to(weights, (q, 2)))
    for level in (0.5, 0.9, 0.95):
        assert np.mean(u <= level) == pytest.approx(level, abs=0.025)
    # a mixture of two identical modes is the Gaussian: the Monte Carlo u agrees with the exact one
    same = hdr_levels(x[:200], np.zeros((200, 2, 2)), np.broadcast_to(np.eye(2) * 0.09, (200, 2, 2, 2)),
                      np.full((200, 2), 0.5))
    exact = hdr_levels(x[:200], np.zeros((200, 1, 2)), np.broadcast_to(np.eye(2) * 0.09, (200, 1, 2, 2)),
                       np.ones((200, 1)))
    assert np.max(np.abs(same - exact)) < 0.05


def _random_mixtures(seed, q, modes):
    """Q random forecasts of ``modes`` modes: anisotropic covariances (a few near-singular), ~30 % of the modes of
    zero weight (a row keeps at least one), so that some rows are single-mode; the truth near, on and far from
    the modes."""
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(q, modes, 2)) * 1.5
    factor = rng.normal(size=(q, modes, 2, 2)) * rng.uniform(0.05, 0.8, size=(q, modes, 1, 1))
    covariances = factor @ np.swapaxes(factor, -1, -2) + 1e-4 * np.eye(2)
    covariances[::17] = np.outer([1.0, 2.0], [1.0, 2.0]) * 0.01  # singular: the floor keeps it usable
    weights = rng.random((q, modes))
    weights[rng.random((q, modes)) < 0.3] = 0.0
    weights[np.sum(weights, axis=1) == 0, rng.integers(modes)] = 0.4
    x = means[np.arange(q), rng.integers(modes, size=q)] + rng.normal(size=(q, 2)) * rng.choice([0.1, 1.0, 5.0], (q, 1))
    x[::23] = means[::23, 0]  # on a mode's mean
    return x, means, covariances, weights


@pytest.mark.parametrize("modes", [1, 2, 3, 4])
def test_hdr_levels_fast_paths_match_the_reference(modes):
    """:func:`hdr_levels` (the compiled kernel where numba is) makes the numpy fallback's draws: the same u, up to
    a draw flipping at a density tie (the rounding of exp). The fallback itself is checked against known regions
    above (test_gaussian_hdr_covers_its_level, test_mixture_hdr_by_monte_carlo)."""
    x, means, covariances, weights = _random_mixtures(modes, 300, modes)
    reference = calibration._hdr_levels_numpy(x, means, covariances, weights)
    if modes > 1:
        single = np.count_nonzero(weights > 0, axis=1) == 1
        assert 0 < np.count_nonzero(single) < x.shape[0]  # both kinds of rows are exercised
    fast = hdr_levels(x, means, covariances, weights)
    assert np.max(np.abs(fast - reference)) <= 1.0 / calibration.HDR_SAMPLES
    assert np.count_nonzero(fast != reference) <= 1
    # fewer draws, another seed, and one row alone: the same
    few = hdr_levels(x[:40], means[:40], covariances[:40], weights[:40], samples=37, seed=5)
    slow = calibration._hdr_levels_numpy(x[:40], means[:40], covariances[:40], weights[:40], samples=37, seed=5)
    np.testing.assert_allclose(few, slow, rtol=0, atol=1.0 / 37)
    one = hdr_levels(x[1:2], means[1:2], covariances[1:2], weights[1:2])
    assert one[0] == pytest.approx(reference[1], abs=1.0 / calibration.HDR_SAMPLES)


def test_hdr_kernel_matches_the_reference_and_propagates_nan():
    """The compiled kernel itself (skipped without numba): its u equals the reference's on random mixtures of
    1-4 modes with zero-weight modes, and a zero-weight mode whose mean is NaN poisons the density as in numpy
    (every comparison false: u = 0) rather than being skipped."""
    pytest.importorskip("numba")
    kernel = calibration._compiled_kernel()
    assert kernel is not None
    for modes in (2, 3, 4):
        x, means, covariances, weights = _random_mixtures(10 + modes, 200, modes)
        reference = calibration._hdr_levels_numpy(x, means, covariances, weights)
        fast = calibration._hdr_levels(x, means, covariances, weights, calibration.HDR_SAMPLES, calibration._SEED,
                                       kernel)
        assert np.count_nonzero(fast != reference) <= 1
        assert np.max(np.abs(fast - reference)) <= 1.0 / calibration.HDR_SAMPLES
    means = np.array([[[0.0, 0.0], [1.0, 0.0], [np.nan, np.nan]]])
    covariances = np.broadcast_to(np.eye(2) * 0.25, (1, 3, 2, 2))
    weights = np.array([[0.5, 0.5, 0.0]])
    x = np.array([[3.0, 0.0]])
    reference = calibration._hdr_levels_numpy(x, means, covariances, weights)
    assert reference[0] == 0.0
    assert hdr_levels(x, means, covariances, weights)[0] == 0.0
    finite = means.copy()
    finite[0, 2] = 50.0
    assert hdr_levels(x, finite, covariances, weights)[0] == calibration._hdr_levels_numpy(
        x, finite, covariances, weights)[0]
    assert hdr_levels(x, finite, covariances, weights)[0] > 0.9


def test_coverage_counts_without_numba_match(monkeypatch):
    """The per-run fields of a mixture forecast are the same when numba cannot be imported (the numpy fallback)."""
    stamps, positions = _crowd(0.0)
    n = 3
    k = np.arange(1, 21, dtype=float)
    base = positions[0][:, None, None, :] + (k * 0.2)[None, None, :, None] * np.array([1.0, 0.0])
    means = np.concatenate([base, base + np.array([0.0, 0.4]), base - np.array([0.3, 0.0])], axis=1)
    covs = np.broadcast_to(np.diag([0.04, 0.09]), (n, 3, 20, 2, 2)).copy()
    weights = np.array([[0.5, 0.3, 0.2], [0.6, 0.4, 0.0], [1.0, 0.0, 0.0]])
    prediction = MixturePrediction(np.arange(n), np.full(n, 0.3), means, covs, weights, 0.2, 0.0)
    steps = [step_from_checked(check_prediction(prediction), True)]
    _, off = _crowd(0.1)
    fast = coverage_counts(steps, stamps, off, reference_noise_std=0.3)
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba raises ImportError
    monkeypatch.delitem(sys.modules, "dra_mppi_ros.evaluation.hdr_kernel", raising=False)
    monkeypatch.setattr(calibration, "_KERNEL_STATE", {})
    assert calibration._compiled_kernel() is None
    assert coverage_counts(steps, stamps, off, reference_noise_std=0.3) == fast


def test_association_is_greedy_one_to_one_and_gated():
    origins = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0]])
    truth = np.array([[0.12, 0.0], [np.nan, np.nan], [-0.3, 0.0]])
    assert associate(origins, truth).tolist() == [2, 0, -1]


def test_interpolation_of_the_crowd():
    stamps = np.array([0.0, 1.0, 2.0])
    positions = np.array([[[0.0, 0.0], [1.0, 1.0]], [[1.0, 0.0], [np.nan, np.nan]], [[2.0, 0.0], [3.0, 3.0]]])
    out = interpolate_crowd(stamps, positions, np.array([0.5, 1.0, 1.5, 2.5]))
    assert out[0, 0].tolist() == [0.5, 0.0] and out[1, 0].tolist() == [1.0, 0.0]
    assert np.isnan(out[0, 1]).all() and np.isnan(out[2, 1]).all() and np.isnan(out[3]).all()


def _crowd(offset: float):
    """Three pedestrians walking along +x at 1 m/s sampled at 20 Hz; true positions shifted by ``offset`` in y
    from t = 0.1 s on (so forecasts made at t = 0 from the unshifted state miss them by ``offset``)."""
    stamps = np.arange(0, 101) * 0.05
    starts = np.array([[0.0, 0.0], [0.0, 2.0], [3.0, -2.0]])
    positions = starts[None] + stamps[:, None, None] * np.array([1.0, 0.0])
    positions[stamps > 0.05, :, 1] += offset
    return stamps, positions


def _steps(positions_now: np.ndarray, stamp: float, std: float, ids=(101, 102, 103)):
    n = positions_now.shape[0]
    k = np.arange(1, 21, dtype=float)
    means = positions_now[:, None, None, :] + (k * 0.2)[None, None, :, None] * np.array([1.0, 0.0])
    covs = np.broadcast_to(np.eye(2) * std ** 2, (n, 1, 20, 2, 2)).copy()
    prediction = MixturePrediction(np.array(ids), np.full(n, 0.3), means, covs, np.ones((n, 1)), 0.2, stamp)
    return step_from_checked(check_prediction(prediction), True)


def test_coverage_counts_match_tracks_to_pedestrians():
    stamps, positions = _crowd(0.0)
    order = [2, 0, 1]  # tracker order and ids differ from the simulator's
    steps = [_steps(positions[0][order], 0.0, 0.05, ids=(7, 8, 9))]
    exact = coverage_counts(steps, stamps, positions)
    assert exact["coverage_n_s1"] == 3 and exact["coverage_n_s20"] == 3  # 4.0 s < the recorded 5 s
    assert exact["coverage_95_s1"] == 1.0 and exact["coverage_50_s20"] == 1.0
    stamps, shifted = _crowd(0.3)  # 6 std off: outside every region
    missed = coverage_counts(steps, stamps, shifted)
    assert missed["coverage_95_s1"] == 0.0 and missed["coverage_95_s20"] == 0.0
    late = [_steps(positions[60][order], 3.0, 0.05)]  # step 20 at 7 s: beyond the recording, not tested
    counted = coverage_counts(late, stamps, positions)
    assert counted["coverage_n_s10"] == 3 and counted["coverage_n_s20"] == 0 and math.isnan(counted["coverage_95_s20"])


def test_paper_model_coverage_beside_the_recorded_one():
    """The same pairs against the paper's Sigma_w model (k dt^2 s^2 I at step k, on the recorded means): a wide
    recorded forecast covers a 0.3 m miss at every step; the paper's model (s = 0.3 m/s, dt = 0.2 s: 0.06 m at
    step 1, 0.27 m at step 20) misses it at step 1 (5 std) and covers it at step 20 (1.1 std)."""
    stamps, shifted = _crowd(0.3)
    steps = [_steps(_crowd(0.0)[1][0], 0.0, 1.0)]  # forecasts from the unshifted state, recorded std 1 m
    plain = coverage_counts(steps, stamps, shifted)
    assert "coverage_paper_95_s1" not in plain  # no noise_std recorded: no paper-model column
    both = coverage_counts(steps, stamps, shifted, reference_noise_std=0.3)
    assert both["coverage_95_s1"] == 1.0 and both["coverage_95_s20"] == 1.0
    assert both["coverage_paper_95_s1"] == 0.0  # 5 std: outside the 2.45-std ellipse
    assert both["coverage_paper_95_s5"] == 1.0 and both["coverage_paper_95_s20"] == 1.0  # 2.2 and 1.1 std
    wider = coverage_counts(steps, stamps, shifted, reference_noise_std=3.0)  # 0.6 m at step 1: covered
    assert wider["coverage_paper_95_s1"] == 1.0


def test_paper_model_coverage_of_a_mixture():
    """Two equal modes 1 m apart (the Monte Carlo HDR test) with the paper's covariances: the truth on one mode
    is inside, 0.3 m off both is outside at step 1."""
    stamps, positions = _crowd(0.0)
    n = 3
    k = np.arange(1, 21, dtype=float)
    base = positions[0][:, None, None, :] + (k * 0.2)[None, None, :, None] * np.array([1.0, 0.0])
    means = np.concatenate([base, base + np.array([0.0, 1.0])], axis=1)  # [N, 2, T, 2]
    covs = np.broadcast_to(np.eye(2) * 4.0, (n, 2, 20, 2, 2)).copy()
    prediction = MixturePrediction(np.arange(n), np.full(n, 0.3), means, covs, np.full((n, 2), 0.5), 0.2, 0.0)
    steps = [step_from_checked(check_prediction(prediction), True)]
    on_mode = coverage_counts(steps, stamps, positions, reference_noise_std=0.3)
    assert on_mode["coverage_paper_95_s1"] == 1.0 and on_mode["coverage_95_s1"] == 1.0
    _, off = _crowd(0.3)
    assert coverage_counts(steps, stamps, off, reference_noise_std=0.3)["coverage_paper_95_s1"] == 0.0


def test_run_metrics_from_a_bag(tmp_path):
    from dra_mppi_ros.evaluation import score_bag
    from dra_mppi_ros.evaluation.config import SCORING_SCHEMA
    from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
    from dra_mppi_ros.task import Scenario

    scenario = Scenario.from_dict({
        "name": "unit_corridor", "timeout": 30.0,
        "robot": {"start": [0.0, 0.0, 0.0], "goal": [20.05, 0.0], "goal_tolerance": 0.5, "radius": 0.3},
        "pedestrians": {"count": 2, "radius": 0.3, "model": "unimodal"},
    }).with_run(planner="dra_mppi", seed=3, index=0, predictor_config={"uncertainty": "calibrated", "noise_std": 0.3})
    t = 100.0 + np.arange(241) / 20.0
    # pedestrian 42 walks head-on at 1 m/s: centre distance 20 - 3 t is below 0.6 m for t in (6.47, 6.87) s
    positions, velocities = linear_pedestrians(t, [7, 42], [[10.0, 2.5], [20.0, 0.0]], [[0.0, 0.0], [-1.0, 0.0]])
    path = write_run_bag(str(tmp_path / "run.bag"), scenario,
                         SyntheticRun(t, straight_robot(t, 2.0), np.array([7, 42]), positions, velocities),
                         compute_times=[0.01 + 0.001 * (j % 7) for j in range(61)])
    score = score_bag(path, SCORING_SCHEMA.defaults())
    assert not score.failed, score.error
    assert score.coverage_n_s1 > 50 and score.coverage_95_s1 == 1.0  # forecasts from the true state: exact means
    assert score.coverage_paper_95_s1 == 1.0  # the paper's model on the same exact means (noise_std recorded)
    assert score.uncertainty == "calibrated"
    assert score.coverage_n_s20 < score.coverage_n_s1  # the last 4 s of forecasts reach past the recording
    assert score.colliding_steps == 2 and score.collision  # control steps at 6.6 and 6.8 s (forecast times)
    assert score.expected_collisions >= score.max_cp > 0.5
    assert score.compute_time_max_ms == pytest.approx(16.0) and score.compute_time_p50_ms == pytest.approx(13.0)
