"""``exact`` against scipy's noncentral χ², adaptive quadrature and brute-force sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import integrate
from scipy.stats import ncx2, norm

from dra_mppi_ros.risk import joint_collision_probability, make_estimator

R = 0.6


def rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def single_mode(mean, cov, steps: int = 1):
    means = np.broadcast_to(np.asarray(mean, float), (1, 1, steps, 2)).copy()
    covs = np.broadcast_to(np.asarray(cov, float), (1, 1, steps, 2, 2)).copy()
    return means, covs, np.ones((1, 1))


def quad_mass(mean: np.ndarray, cov: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Gaussian mass in the disc by adaptive quadrature over x of the exact y-chord mass."""
    mx, my = mean - centre
    sx, sy, rho = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1]), cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
    cond_sd = sy * math.sqrt(1.0 - rho * rho)

    def integrand(x: float) -> float:
        half = math.sqrt(max(radius * radius - x * x, 0.0))
        cond_mean = my + rho * sy / sx * (x - mx)
        return norm.pdf(x, mx, sx) * (norm.cdf((half - cond_mean) / cond_sd) - norm.cdf((-half - cond_mean) / cond_sd))

    return integrate.quad(integrand, -radius, radius, epsabs=1e-12, epsrel=1e-10, limit=400)[0]


@pytest.mark.parametrize("dtype,tolerance", [(torch.float64, 1e-8), (torch.float32, 2e-6)])
def test_isotropic_matches_noncentral_chi2(dtype, tolerance):
    errors = []
    for s in (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.8, 1.2, 3.0):
        d = np.linspace(0.0, R + 8 * s, 120)
        positions = np.stack([d, np.zeros_like(d)], axis=-1)[:, None, :]
        means, covs, weights = single_mode([0.0, 0.0], s * s * np.eye(2))
        got = joint_collision_probability(positions, means, covs, weights, R, dtype=dtype)
        assert got.dtype == dtype and got.shape == (d.size, 1)
        expected = ncx2.cdf(R * R / (s * s), 2, d * d / (s * s))
        errors.append(np.abs(got.numpy()[:, 0] - expected).max())
    assert max(errors) < tolerance, errors


def test_isotropic_offsets_far_from_origin():
    # Positions and means at 1 km: the estimator re-centres before going to float32.
    s, d = 0.1, np.linspace(0.0, 1.5, 40)
    base = np.array([1000.0, -2000.0])
    positions = (base + np.stack([d, np.zeros_like(d)], axis=-1))[:, None, :]
    means, covs, weights = single_mode(base, s * s * np.eye(2))
    got = joint_collision_probability(positions, means, covs, weights, R).numpy()[:, 0]
    assert np.abs(got - ncx2.cdf(R * R / s**2, 2, d * d / s**2)).max() < 2e-6


def test_anisotropic_matches_quadrature():
    rng = np.random.default_rng(3)
    cases, positions, means, covs = [], [], [], []
    for _ in range(60):
        s1 = math.exp(rng.uniform(math.log(0.03), math.log(1.2)))
        s2 = s1 * math.exp(rng.uniform(0.0, math.log(8.0)))
        rot = rotation(rng.uniform(0, math.pi))
        cov = rot @ np.diag([s1 * s1, s2 * s2]) @ rot.T
        mean = np.array([3.0, -1.0]) + rng.uniform(-1, 1, 2) * (R + 3 * s2)
        cases.append(quad_mass(mean, cov, np.array([3.0, -1.0]), R))
        positions.append([3.0, -1.0])
        means.append(mean)
        covs.append(cov)
    # The cases on the time axis (T = 60) of one rollout and one agent.
    pos = np.array(positions)[None, :, :]
    mixture_means = np.array(means)[None, None]
    mixture_covs = np.array(covs)[None, None]
    got = joint_collision_probability(pos, mixture_means, mixture_covs, np.ones((1, 1)), R,
                                      dtype=torch.float64).numpy()[0]
    assert np.abs(got - np.array(cases)).max() < 1e-6


def sample_mixture(rng, means, covs, weights, n):
    """n samples [n, T, 2] of one agent's mixture (means [M, T, 2], covs [M, T, 2, 2])."""
    mode = rng.choice(len(weights), size=n, p=weights / weights.sum())
    chol = np.linalg.cholesky(covs)  # [M, T, 2, 2]
    z = rng.standard_normal((n, means.shape[1], 2))
    return means[mode] + np.einsum("ntij,ntj->nti", chol[mode], z)


def test_joint_matches_brute_force_sampling():
    """Several agents, isotropic and anisotropic, multi-modal: the probability that any agent is
    within r of the robot, estimated from 200 000 joint samples of the agents."""
    rng = np.random.default_rng(11)
    steps, n_agents, n_modes, n_samples = 3, 3, 3, 200_000
    means = np.zeros((n_agents, n_modes, steps, 2))
    covs = np.zeros((n_agents, n_modes, steps, 2, 2))
    for o in range(n_agents):
        for m in range(n_modes):
            means[o, m] = rng.uniform(-0.8, 0.8, 2) + np.arange(steps)[:, None] * rng.uniform(-0.2, 0.2, 2)
            for t in range(steps):
                s1, s2 = rng.uniform(0.1, 0.4), rng.uniform(0.1, 0.4)
                rot = rotation(rng.uniform(0, math.pi))
                covs[o, m, t] = rot @ np.diag([s1 * s1, s2 * s2]) @ rot.T if o else s1 * s1 * np.eye(2)
    weights = rng.dirichlet(np.ones(n_modes), n_agents)
    positions = rng.uniform(-0.6, 0.6, (4, steps, 2))
    radius = np.array([0.5, 0.6, 0.7])
    samples = [sample_mixture(rng, means[o], covs[o], weights[o], n_samples) for o in range(n_agents)]
    hit_any = np.zeros((positions.shape[0], steps, n_samples), dtype=bool)
    for o in range(n_agents):
        dist = np.linalg.norm(samples[o][None] - positions[:, :, None, :].transpose(0, 2, 1, 3), axis=-1)
        hit_any |= dist.transpose(0, 2, 1) <= radius[o]
    expected = hit_any.mean(-1)
    got = joint_collision_probability(positions, means, covs, weights, radius, dtype=torch.float64).numpy()
    se = np.sqrt(expected * (1 - expected) / n_samples)
    assert np.all(np.abs(got - expected) <= 5 * se + 2e-4), (got, expected)
    assert expected.min() > 0.05  # the scene really tests overlapping discs


def test_zero_weight_modes_are_padding():
    means, covs, _ = single_mode([0.3, 0.1], 0.04 * np.eye(2), steps=2)
    padded_means = np.concatenate([means, np.full_like(means, np.nan)], axis=1)
    padded_covs = np.concatenate([covs, np.full_like(covs, -5.0)], axis=1)
    positions = np.zeros((2, 2, 2))
    plain = joint_collision_probability(positions, means, covs, np.ones((1, 1)), R)
    padded = joint_collision_probability(positions, padded_means, padded_covs, np.array([[1.0, 0.0]]), R)
    assert torch.equal(plain, padded)


def test_joint_of_identical_agents():
    means, covs, _ = single_mode([0.5, 0.0], 0.09 * np.eye(2))
    positions = np.zeros((1, 1, 2))
    single = joint_collision_probability(positions, means, covs, np.ones((1, 1)), R, dtype=torch.float64)
    double = joint_collision_probability(positions, np.concatenate([means, means]), np.concatenate([covs, covs]),
                                         np.ones((2, 1)), R, dtype=torch.float64)
    assert abs(double.item() - (1 - (1 - single.item()) ** 2)) < 1e-12


def test_far_agents_and_sharp_modes():
    # Far agents give exactly zero; a deterministic prediction (zero covariance) is a disc test.
    positions = np.array([[[0.0, 0.0]], [[0.59, 0.0]], [[0.61, 0.0]]])
    means, covs, weights = single_mode([0.0, 0.0], np.zeros((2, 2)))
    sharp = joint_collision_probability(positions, means, covs, weights, R).numpy()[:, 0]
    assert sharp[0] == pytest.approx(1.0, abs=1e-6) and sharp[1] > 0.999 and sharp[2] < 1e-3
    far_means, far_covs, _ = single_mode([50.0, 0.0], 0.25 * np.eye(2))
    far = joint_collision_probability(positions, far_means, far_covs, weights, R)
    assert torch.all(far == 0)


def test_isotropic_and_anisotropic_paths_agree():
    # A covariance an ulp away from isotropic takes the anisotropic kernel: same answer.
    s2 = 0.2**2
    positions = np.stack([np.linspace(0, 1.5, 50), np.zeros(50)], axis=-1)[:, None, :]
    means, iso, weights = single_mode([0.0, 0.0], s2 * np.eye(2))
    _, aniso, _ = single_mode([0.0, 0.0], np.array([[s2 * (1 + 1e-4), 0.0], [0.0, s2]]))
    a = joint_collision_probability(positions, means, iso, weights, R, dtype=torch.float64)
    b = joint_collision_probability(positions, means, aniso, weights, R, dtype=torch.float64)
    assert (a - b).abs().max() < 1e-4


def test_estimator_object_reuse_is_stateless():
    est = make_estimator("exact")
    rng = np.random.default_rng(0)
    means = rng.uniform(-1, 1, (2, 2, 4, 2))
    covs = np.broadcast_to(0.05 * np.eye(2), (2, 2, 4, 2, 2)).copy()
    weights = np.full((2, 2), 0.5)
    positions = rng.uniform(-1, 1, (5, 4, 2))
    first = est(positions, means, covs, weights, R)
    est(positions + 3.0, means, covs, weights, R)
    assert torch.equal(first, est(positions, means, covs, weights, R))


def _disc_mass_mpmath(y: float, mus: np.ndarray) -> np.ndarray:
    """Pr(‖δ − q‖ ≤ r) for δ ~ N(μ, s² I), y = r²/2s², at each μ = ‖μ − q‖²/2s² of ``mus``, to 30 digits
    (mpmath): the Poisson series Σ_n Pois(n; μ) P(n+1, y). (scipy's ncx2.cdf errs by up to ~4e-10 in the tail.)"""
    import mpmath

    with mpmath.workdps(30):
        y_ = mpmath.mpf(y)
        terms = int(y + 12 * math.sqrt(y) + 60)  # beyond, P(n+1, y) < 1e-30
        lower = [mpmath.gammainc(n + 1, 0, y_, regularized=True) for n in range(terms)]
        out = []
        for mu in mus:
            mu_ = mpmath.mpf(float(mu))
            weight, total = mpmath.exp(-mu_), mpmath.mpf(0)
            for n in range(terms):
                total += weight * lower[n]
                weight *= mu_ / (n + 1)
            out.append(float(total))
        return np.array(out)


@pytest.mark.parametrize("y", [0.01, 0.5, 4.0, 15.9, 16.1, 23.9, 24.1, 50.0, 72.0, 99.9, 100.1, 150.0])
def test_compiled_path_matches_the_disc_mass_across_the_series_range(y):
    """The compiled path (float64) serves y = r²/2s² ≤ 100 with the Poisson series truncated at 1e-10 (the torch
    path stops at 16 with a 1e-7 bound) and Gauss–Hermite above; every entry evaluated (no culling), against a
    30-digit reference from the centre to the culling reach (a second, far agent makes N_o = 2)."""
    pytest.importorskip("mpmath")
    from dra_mppi_ros.risk.exact import COMPILED_SERIES_MAX_Y, cull_sigmas

    est = make_estimator("exact", dtype=torch.float64)
    if est._kernel is None:
        pytest.skip("numba is not importable here")
    est.kernel_sigmas = math.inf
    s = R / math.sqrt(2.0 * y)
    d = np.linspace(0.0, R + cull_sigmas(2) * s, 41)
    positions = np.stack([d, np.zeros_like(d)], axis=-1)[:, None, :]
    means = np.zeros((2, 1, 1, 2))
    means[1, 0, 0] = [100.0, 0.0]
    covs = np.broadcast_to(s * s * np.eye(2), (2, 1, 1, 2, 2)).copy()
    got = est(positions, means, covs, np.ones((2, 1)), R).numpy()[:, 0]
    expected = _disc_mass_mpmath(y, d * d / (2 * s * s))
    tolerance = 2e-10 if y <= COMPILED_SERIES_MAX_Y else 2e-7
    assert np.abs(got - expected).max() < tolerance


@pytest.mark.parametrize("sharp", [False, True])
def test_compiled_anisotropic_series_matches_quadrature(sharp):
    """Anisotropic modes on the compiled path: Ruben's series (y₁ = r²/2σ₁² ≤ 100) to 1e-10 of adaptive quadrature
    on random entries (axis ratios 1–10, any angle, offsets across the cull box, no culling); sharper minor axes
    take the adaptive rules of disc_mass (its calibrated 4.5e-8, here 1e-7)."""
    from dra_mppi_ros.risk.exact import COMPILED_SERIES_MAX_Y

    est = make_estimator("exact", dtype=torch.float64)
    if est._kernel is None:
        pytest.skip("numba is not importable here")
    est.kernel_sigmas = math.inf
    rng = np.random.default_rng(41 + sharp)
    worst = 0.0
    for _ in range(24):
        r = rng.uniform(0.45, 0.9)
        y_lo, y_hi = (COMPILED_SERIES_MAX_Y * 1.05, 600.0) if sharp else (0.05, COMPILED_SERIES_MAX_Y * 0.999)
        s1 = r / math.sqrt(2.0 * rng.uniform(y_lo, y_hi))
        s2 = s1 * 10 ** rng.uniform(0.01, 1.0)
        angle = rng.uniform(0, math.pi)
        cov = rotation(angle) @ np.diag([s1**2, s2**2]) @ rotation(angle).T
        offsets = rng.uniform(-1, 1, (5, 2)) * [r + 6.5 * s1, r + 6.5 * s2]
        centres = offsets @ rotation(angle).T  # disc centres relative to the mean, in the world frame
        mean = np.array([0.3, -0.2])
        means, covs, weights = single_mode(mean, cov)
        got = est(mean + centres[:, None, :], means, covs, weights, r).numpy()[:, 0]
        for centre, value in zip(centres, got):
            worst = max(worst, abs(value - quad_mass(mean, cov, mean + centre, r)))
    assert worst < (1e-7 if sharp else 1e-10), worst
