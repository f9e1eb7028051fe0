"""MPPI update: importance weights against a numpy reference, temperature adaptation, average, shift."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dra_mppi_ros.planning.mppi import (
    INVALID_COST,
    TemperatureAdapter,
    importance_weights,
    sanitize_costs,
    shift_controls,
    weighted_controls,
)


def test_importance_weights_match_reference():
    costs = np.array([3.0, 1.0, 2.5, 10.0, 1.2])
    w, eta, rho = importance_weights(torch.as_tensor(costs, dtype=torch.float64), 0.7)
    ref = np.exp(-(costs - costs.min()) / 0.7)
    assert rho == pytest.approx(1.0)
    assert eta == pytest.approx(ref.sum())
    np.testing.assert_allclose(w.numpy(), ref / ref.sum())


def test_huge_cost_gaps_do_not_underflow_to_nan():
    costs = torch.tensor([0.0, 1e9, 5e8], dtype=torch.float32)
    w, eta, _ = importance_weights(costs, 1e-3)
    assert torch.isfinite(w).all() and w[0] == pytest.approx(1.0) and eta == pytest.approx(1.0)
    cleaned = sanitize_costs(torch.tensor([float("nan"), float("inf"), 1.0]))
    assert cleaned.tolist() == [INVALID_COST, INVALID_COST, 1.0]


def test_temperature_rules_single_update():
    adapter = TemperatureAdapter(beta=1.0, eta_min=5, eta_max=10, updates_per_step=1)
    adapter.weights(torch.zeros(400))  # eta = 400 > 10
    assert adapter.beta == pytest.approx(0.9)
    adapter = TemperatureAdapter(beta=1.0, eta_min=5, eta_max=10, updates_per_step=1)
    adapter.weights(torch.tensor([0.0, 100.0, 100.0]))  # eta = 1 < 5
    assert adapter.beta == pytest.approx(1.2)
    adapter = TemperatureAdapter(beta=1.0, eta_min=0.5, eta_max=10, updates_per_step=1)
    adapter.weights(torch.tensor([0.0, 0.1, 5.0]))  # in range: unchanged
    assert adapter.beta == 1.0


def test_temperature_brings_eta_into_range():
    costs = torch.as_tensor(np.random.default_rng(0).gamma(2.0, 5.0, size=400), dtype=torch.float32)
    for updates in (1, 5):
        adapter = TemperatureAdapter(beta=50.0, eta_min=5, eta_max=10, updates_per_step=updates)
        for _ in range(60):
            _, eta, _ = adapter.weights(costs)
        _, eta, _ = importance_weights(costs, adapter.beta)
        assert 5.0 * 0.8 <= eta <= 10.0 * 1.25  # within one multiplicative step of the band


def test_temperature_respects_bounds():
    adapter = TemperatureAdapter(beta=1.0, beta_min=0.5, updates_per_step=50)
    adapter.weights(torch.zeros(100))  # all equal: eta = K whatever beta is
    assert adapter.beta == pytest.approx(0.5)


def test_weighted_average_and_shift():
    controls = torch.arange(2 * 3 * 2, dtype=torch.float64).reshape(2, 3, 2)
    u = weighted_controls(torch.tensor([0.25, 0.75], dtype=torch.float64), controls)
    np.testing.assert_allclose(u.numpy(), 0.25 * controls[0].numpy() + 0.75 * controls[1].numpy())
    shifted = shift_controls(u)
    np.testing.assert_allclose(shifted.numpy(), np.concatenate([u.numpy()[1:], u.numpy()[-1:]]))
