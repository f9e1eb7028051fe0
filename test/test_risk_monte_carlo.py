"""``monte_carlo``: the paper's formula exactly (against a dense brute force), its documented error
against ``exact``, the density-mixing bias, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dra_mppi_ros.risk import make_estimator
from dra_mppi_ros.risk.inputs import prepare_inputs
from dra_mppi_ros.risk.monte_carlo import cpu_kernel
from dra_mppi_ros.risk.scenes import crowd_scene

R = 0.6


def paper_formula(estimator, positions, means, covs, weights, radius):
    """The paper's equations with a dense K × N_mc mask, float64, same unit-square samples."""
    inputs = prepare_inputs(positions, means, covs, weights, radius, torch.device("cpu"), torch.float64)
    q = inputs.positions
    r_max = float(inputs.agent_radius.max())
    low = q.amin(0) - r_max
    size = q.amax(0) + r_max - low
    unit = estimator.unit_points
    out = torch.ones(q.shape[0], q.shape[1], dtype=torch.float64)
    for group_radius in torch.unique(inputs.agent_radius).tolist():
        for t in range(q.shape[1]):
            points = low[t] + unit * size[t]
            survival = torch.ones(points.shape[0], dtype=torch.float64)
            for o in range(inputs.num_agents):
                if float(inputs.agent_radius[o]) != group_radius:
                    continue
                density = torch.zeros(points.shape[0], dtype=torch.float64)
                for i in torch.nonzero(inputs.agent == o).reshape(-1).tolist():
                    d = points - inputs.means[i, t]
                    cov = inputs.covariances[i, t]
                    quad = (d @ torch.linalg.inv(cov) * d).sum(-1)
                    norm = 2 * math.pi * torch.sqrt(torch.linalg.det(cov))
                    density += inputs.weights[i] * torch.exp(-0.5 * quad) / norm
                survival *= 1 - density
            joint = 1 - survival
            mask = (((points[None] - q[:, t, None, :]) ** 2).sum(-1) <= group_radius**2).double()
            n_in = mask.sum(1)
            estimate = math.pi * group_radius**2 * (mask @ joint) / n_in.clamp_min(1)
            out[:, t] *= 1 - torch.where(n_in > 0, estimate, torch.zeros_like(estimate)).clamp(0, 1)
    return (1 - out).clamp(0, 1)


PATHS = ("kernel", "torch") if cpu_kernel() is not None else ("torch",)


def _on_path(estimator, path):
    """Force the estimator onto the compiled kernel or the eager torch path."""
    if path == "torch":
        estimator._kernel = None
    assert (estimator._kernel is not None) == (path == "kernel")
    return estimator


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("bands,cells,dense", [(128, 256, "never"), (7, 3, "never"), (96, 1024, "always"),
                                               (96, 1024, "auto")])
def test_matches_the_dense_paper_formula(bands, cells, dense, path):
    rng = np.random.default_rng(5)
    scene = crowd_scene(rng, agents=5, modes=2, anisotropic=True, rollouts=40, horizon=6)
    radius = np.array([0.6, 0.6, 0.5, 0.6, 0.5])
    est = _on_path(make_estimator("monte_carlo", n_mc=3000, seed=1, bands=bands, cells=cells, dense=dense,
                                  dtype=torch.float64), path)
    got = est(scene.positions, scene.means, scene.covariances, scene.weights, radius)
    expected = paper_formula(est, scene.positions, scene.means, scene.covariances, scene.weights, radius)
    assert expected.max() > 0.1
    assert (got - expected).abs().max() < 1e-9


@pytest.mark.skipif(cpu_kernel() is None, reason="numba kernel not available")
def test_kernel_and_torch_paths_agree_at_production_size():
    """K = 400, T = 20, N_mc = 20000, 12 agents: in float64 the kernel and the torch path agree to
    rounding; the float32 kernel (float64 inside) stays within float32 input rounding of them."""
    rng = np.random.default_rng(11)
    for modes, anisotropic in ((1, False), (4, True)):
        scene = crowd_scene(rng, agents=12, modes=modes, anisotropic=anisotropic, rollouts=400, horizon=20)
        kernel = make_estimator("monte_carlo", dtype=torch.float64)(*scene.arrays)
        eager = _on_path(make_estimator("monte_carlo", dtype=torch.float64), "torch")(*scene.arrays)
        single = make_estimator("monte_carlo")(*scene.arrays)
        assert kernel.max() > 0.5
        assert (kernel - eager).abs().max() < 1e-9
        assert single.dtype == torch.float32
        assert (single.double() - kernel).abs().max() < 1e-4


def test_deterministic_with_a_seed():
    rng = np.random.default_rng(2)
    scene = crowd_scene(rng, agents=12, rollouts=60, horizon=8)
    a = make_estimator("monte_carlo", seed=3)(*scene.arrays)
    b = make_estimator("monte_carlo", seed=3)(*scene.arrays)
    c = make_estimator("monte_carlo", seed=4)(*scene.arrays)
    assert a.max() > 0.05
    assert torch.equal(a, b)
    assert not torch.equal(a, c)
    assert (a - c).abs().mean() < 0.01


def test_agrees_with_exact_within_documented_error():
    """Representative scenes (r = 0.6 m, s from 0.05 to 0.3 m, isotropic and anisotropic): decisions
    P̂ > 0.05 misclassified in < 2 % of the (k, t) pairs and mean absolute error < 0.01."""
    exact = make_estimator("exact")
    mc = make_estimator("monte_carlo")
    rng = np.random.default_rng(7)
    mis, err, n = 0.0, 0.0, 0
    for modes, anisotropic in ((1, False), (4, True)):
        scene = crowd_scene(rng, agents=8, modes=modes, anisotropic=anisotropic, rollouts=200)
        e, m = exact(*scene.arrays), mc(*scene.arrays)
        mis += float(((e > 0.05) != (m > 0.05)).float().sum())
        err += float((e - m).abs().sum())
        n += e.numel()
    assert mis / n < 0.02 and err / n < 0.01, (mis / n, err / n)


def test_single_agent_converges_to_exact_mass():
    # One agent: no density mixing, only MC noise (shrinks with N_mc).
    positions = np.stack([np.linspace(-1.0, 1.0, 21), np.zeros(21)], axis=-1)[:, None, :]
    means = np.zeros((1, 1, 1, 2))
    covs = (0.4**2 * np.eye(2))[None, None, None]
    exact = make_estimator("exact")(positions, means, covs, np.ones((1, 1)), R)
    mc = make_estimator("monte_carlo", n_mc=200_000)(positions, means, covs, np.ones((1, 1)), R)
    assert (mc - exact).abs().max() < 0.01


def test_density_mixing_bias_has_the_documented_sign_and_size():
    """Two broad agents on the same disc: the paper's 1 − Π(1 − p) on densities overestimates the
    joint CP by ≈ P¹P²(1 − 1/(π r²)) for r = 0.6 m (densities nearly uniform over the disc)."""
    positions = np.zeros((1, 1, 2))
    means = np.array([[[[0.3, 0.0]]], [[[-0.3, 0.2]]]])
    covs = np.broadcast_to((1.5**2) * np.eye(2), (2, 1, 1, 2, 2)).copy()
    weights = np.ones((2, 1))
    exact = make_estimator("exact", dtype=torch.float64).agent_probabilities(
        prepare_inputs(positions, means, covs, weights, R, torch.device("cpu"), torch.float64))[0, 0]
    joint = 1 - (1 - exact[0]) * (1 - exact[1])
    mc = make_estimator("monte_carlo", n_mc=400_000, dtype=torch.float64)(positions, means, covs, weights, R)
    bias = float(mc[0, 0] - joint)
    predicted = float(exact[0] * exact[1]) * (1 - 1 / (math.pi * R * R))
    assert predicted > 0
    assert bias == pytest.approx(predicted, rel=0.35)
