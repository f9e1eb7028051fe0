"""Halton-spline noise: shape, determinism, per-step variance, smoothness, knots, per-step shifts."""

from __future__ import annotations

import numpy as np
import pytest

from dra_mppi_ros.sampling import HaltonSplineNoise, spline_interpolation_matrix


def test_shape_and_determinism():
    a = HaltonSplineNoise(398, 20, [1.0, 2.0], seed=3).sample().numpy()
    b = HaltonSplineNoise(398, 20, [1.0, 2.0], seed=3).sample().numpy()
    c = HaltonSplineNoise(398, 20, [1.0, 2.0], seed=4).sample().numpy()
    assert a.shape == (398, 20, 2) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.5


def test_zero_mean_and_channel_std_at_every_step():
    noise = HaltonSplineNoise(2000, 20, [1.5, 0.5], seed=0).sample().numpy()
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=0.08)
    np.testing.assert_allclose(noise[..., 0].std(axis=0), 1.5, rtol=0.1)
    np.testing.assert_allclose(noise[..., 1].std(axis=0), 0.5, rtol=0.1)


def test_smoother_than_white_noise():
    noise = HaltonSplineNoise(1000, 20, [1.0, 1.0], seed=0).sample().numpy()
    # White noise of unit variance has E[(e_{t+1} - e_t)^2] = 2.
    assert np.mean(np.diff(noise, axis=1) ** 2) < 1.0


def test_interpolation_passes_through_knots():
    matrix = spline_interpolation_matrix(20, 2, 3)
    assert matrix.shape == (20, 11)
    np.testing.assert_allclose(np.linalg.norm(matrix, axis=1), 1.0)
    for j, t in enumerate(range(0, 20, 2)):
        expected = np.zeros(11)
        expected[j] = 1.0
        np.testing.assert_allclose(matrix[t], expected, atol=1e-12)
    # Few knots: the degree drops instead of failing.
    assert spline_interpolation_matrix(3, 2, 3).shape == (3, 2)


def test_shift_each_step_changes_noise_reproducibly():
    noise = HaltonSplineNoise(100, 20, [1.0, 1.0], seed=1, shift_each_step=True)
    first, second = noise.sample().numpy(), noise.sample().numpy()
    assert np.abs(first - second).max() > 0.5
    noise.reset()
    np.testing.assert_array_equal(noise.sample().numpy(), first)
    fixed = HaltonSplineNoise(100, 20, [1.0, 1.0], seed=1)
    np.testing.assert_array_equal(fixed.sample().numpy(), fixed.sample().numpy())


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        HaltonSplineNoise(0, 20, [1.0, 1.0])
    with pytest.raises(ValueError):
        HaltonSplineNoise(10, 20, [1.0, float("nan")])


def test_fallback_halton_without_scipy_qmc_is_low_discrepancy(monkeypatch):
    from scipy.stats import qmc

    import dra_mppi_ros.sampling.halton_spline as module

    monkeypatch.setattr(module, "qmc", None)
    points = module.scrambled_halton(400, 22, seed=0)
    assert points.shape == (400, 22) and points.min() >= 0.0 and points.max() < 1.0
    np.testing.assert_array_equal(points, module.scrambled_halton(400, 22, seed=0))
    random = np.random.default_rng(0).random((400, 22))
    assert qmc.discrepancy(points) < 0.85 * qmc.discrepancy(random)
    noise = HaltonSplineNoise(400, 20, [1.0, 1.0], seed=0).sample().numpy()
    np.testing.assert_allclose(noise.std(axis=0), 1.0, rtol=0.15)
