"""Probability mass of a 2-D Gaussian inside a disc: the numerical kernels of the ``exact`` estimator.

For δ ~ N(μ, Σ) and a disc of radius r centred at q, ``P = Pr(‖δ − q‖ ≤ r)``. Three kernels, each
accurate to ~1e-7 absolute (float64; float32 adds its rounding, ~1e-6):

- :func:`isotropic_mass_series` (Σ = s² I, y = r²/2s² below :data:`SERIES_MAX_Y`): the noncentral χ²
  CDF with 2 dof as a Poisson series, ``P = Σ_n Pois(n; μ) P(n+1, y)`` with μ = ‖μ − q‖²/2s² and
  P(n+1, y) the regularised lower incomplete gamma function. The coefficients P(n+1, y) depend on the
  mode only, so per rollout the series is a polynomial in μ evaluated by Horner's rule (one fused
  multiply-add per term) times e^{−μ}. Truncating after N terms leaves at most P(N+2, y) (the
  coefficients decrease and the Poisson weights sum to one), whatever the distance.
- :func:`isotropic_mass_hermite` (Σ = s² I, small s: y ≥ :data:`SERIES_MAX_Y`): integrate over the
  offset v perpendicular to μ − q with Gauss–Hermite nodes, the chord at v contributing
  Φ((w(v) − d)/s) − Φ((−w(v) − d)/s), w(v) = √(r² − v²). With s ≤ r/5.6 the nodes stay inside the
  disc and 8–12 nodes give < 2e-7.
- :func:`anisotropic_mass` (any Σ): in the eigenbasis of Σ (a rotation, so the disc stays a disc)
  integrate over the minor-axis coordinate u the 1-D Gaussian N(u; m₁, σ₁) times the major-axis
  chord mass Φ((h − m₂)/σ₂) − Φ((−h − m₂)/σ₂), h = √(r² − u²). The window m₁ ± 6σ₁ clipped to
  [−r, r] is mapped to θ with u = r sin θ (which removes the √ singularity at u = ±r) and
  integrated with 24 Gauss–Legendre nodes: max error 1e-7 over σ from 0.03 to 1.2 m and axis
  ratios up to 8.
"""

from __future__ import annotations

import math
from typing import Dict, List, Tuple

import numpy as np
import torch

#: Isotropic modes with y = r²/2s² below this use the Poisson series, the others Gauss–Hermite.
SERIES_MAX_Y = 16.0
#: Truncation error allowed for the Poisson series.
SERIES_TOLERANCE = 1e-7
#: Horner degrees the series is bucketed into (a bucket costs one fused multiply-add per degree).
SERIES_DEGREES = (6, 10, 14, 20, 28, 40)
#: The series argument μ is clamped here so that e^{μ} stays finite in float32 (for y < 16 the mass
#: at μ ≥ 85 is below 1e-12, so clamping does not change the result).
SERIES_MAX_MU = 85.0
#: Gauss–Hermite nodes per y-range: (minimum y, number of nodes).
HERMITE_NODES = ((24.0, 8), (16.0, 12))
#: Window half-width of the anisotropic kernel in minor-axis standard deviations (mass beyond 2e-9).
WINDOW_SIGMAS = 6.0
#: Gauss–Legendre nodes of the anisotropic kernel.
LEGENDRE_NODES = 24

_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def _poisson_upper_tail(n_plus_2: int, y: float) -> float:
    """Pr(Pois(y) ≥ n_plus_2) in float64 (math only, for the degree table)."""
    log_y = math.log(y)
    cdf = 0.0
    for m in range(n_plus_2):
        cdf += math.exp(m * log_y - y - math.lgamma(m + 1))
    return max(0.0, 1.0 - cdf)


def _max_y_for_degree(degree: int, tolerance: float) -> float:
    """Largest y whose series truncated after ``degree`` terms errs below ``tolerance`` (bisection)."""
    lo, hi = 1e-6, 200.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _poisson_upper_tail(degree + 2, mid) < tolerance:
            lo = mid
        else:
            hi = mid
    return lo


#: (degree, largest y it serves) for each Horner bucket.
SERIES_BUCKETS: Tuple[Tuple[int, float], ...] = tuple(
    (n, _max_y_for_degree(n, SERIES_TOLERANCE)) for n in SERIES_DEGREES
)
if SERIES_BUCKETS[-1][1] < SERIES_MAX_Y:
    raise RuntimeError("the largest series degree does not reach SERIES_MAX_Y")


def series_coefficients(y: torch.Tensor, degree: int) -> torch.Tensor:
    """P(n+1, y) = Pr(Pois(y) ≥ n+1) for n = 0..degree: [G] → [degree+1, G, 1] (float64 inside)."""
    y64 = y.to(torch.float64).clamp_min(1e-300)[None, :]
    m = torch.arange(degree + 1, dtype=torch.float64, device=y.device)[:, None]
    pmf = torch.exp(m * torch.log(y64) - y64 - torch.lgamma(m + 1.0))
    return (1.0 - torch.cumsum(pmf, dim=0)).clamp_min(0.0).to(y.dtype)[:, :, None].contiguous()


def isotropic_mass_series(mu: torch.Tensor, coefficients: torch.Tensor) -> torch.Tensor:
    """Disc mass by the Poisson series: ``mu`` [G, K] (= d²/2s²), ``coefficients`` [N+1, G, 1] →
    [G, K] (any shapes for which ``coefficients[n]`` broadcasts against ``mu``).

    P = e^{−μ} Σ_{n≤N} P(n+1, y) μⁿ / n!, evaluated by Horner's rule (in place, one fused
    multiply-add per term).
    """
    degree = coefficients.shape[0] - 1
    mu = mu.clamp_max(SERIES_MAX_MU)
    if degree == 0:
        return torch.exp(-mu).mul_(coefficients[0])
    acc = torch.addcmul(coefficients[degree - 1], coefficients[degree], mu, value=1.0 / degree)
    for n in range(degree - 1, 0, -1):
        torch.addcmul(coefficients[n - 1], acc, mu, value=1.0 / n, out=acc)
    return acc.mul_(torch.exp(mu.neg_()))


_HERMITE_CACHE: Dict[int, Tuple[List[float], List[float]]] = {}


def _half_hermite(nodes: int) -> Tuple[List[float], List[float]]:
    """Non-negative Gauss–Hermite nodes ξ (physicists') and weights for E[f(√2 ξ)], symmetric pairs merged."""
    if nodes not in _HERMITE_CACHE:
        if nodes % 2:
            raise ValueError("use an even number of Hermite nodes")
        xi, w = np.polynomial.hermite.hermgauss(nodes)
        keep = xi > 0
        _HERMITE_CACHE[nodes] = (xi[keep].tolist(), (2.0 * w[keep] / math.sqrt(math.pi)).tolist())
    return _HERMITE_CACHE[nodes]


def isotropic_mass_hermite(distance: torch.Tensor, std: torch.Tensor, radius: torch.Tensor,
                           nodes: int) -> torch.Tensor:
    """Disc mass by Gauss–Hermite over the perpendicular offset: ``distance`` [G, K] = ‖μ − q‖,
    ``std`` [G, 1] = s, ``radius`` [G, 1] → [G, K]. Accurate for s ≤ r / 5.6 (y ≥ 16)."""
    xi, w = _half_hermite(nodes)
    inv = 1.0 / (std * _SQRT2)
    scaled = distance * inv
    total = torch.zeros_like(distance)
    for node, weight in zip(xi, w):
        v = _SQRT2 * node * std
        chord = torch.sqrt((radius * radius - v * v).clamp_min(0.0)) * inv
        total.add_(torch.erf(chord - scaled).add_(torch.erf(chord + scaled)), alpha=0.5 * weight)
    return total


_LEGENDRE_CACHE: Dict[Tuple[int, torch.dtype, str], Tuple[torch.Tensor, torch.Tensor]] = {}


def _legendre(nodes: int, dtype: torch.dtype, device: torch.device) -> Tuple[torch.Tensor, torch.Tensor]:
    key = (nodes, dtype, str(device))
    if key not in _LEGENDRE_CACHE:
        x, w = np.polynomial.legendre.leggauss(nodes)
        _LEGENDRE_CACHE[key] = (torch.as_tensor(x, dtype=dtype, device=device),
                                torch.as_tensor(w, dtype=dtype, device=device))
    return _LEGENDRE_CACHE[key]


def principal_axes(covariances: torch.Tensor, min_std: float) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Minor axis and standard deviations of 2×2 covariances [..., 2, 2].

    Returns ``minor_axis`` [..., 2] (unit vector), ``minor_std`` [...], ``major_std`` [...]; the major
    axis is perpendicular to the minor one. Variances are floored at ``min_std``².
    """
    a, b, c = covariances[..., 0, 0], covariances[..., 0, 1], covariances[..., 1, 1]
    half_trace = 0.5 * (a + c)
    spread = torch.sqrt((0.5 * (a - c)) ** 2 + b * b)
    floor = min_std * min_std
    minor_var = (half_trace - spread).clamp_min(floor)
    major_var = (half_trace + spread).clamp_min(floor)
    angle = 0.5 * torch.atan2(2.0 * b, a - c)  # direction of the major axis
    minor_axis = torch.stack((-torch.sin(angle), torch.cos(angle)), dim=-1)
    return minor_axis, torch.sqrt(minor_var), torch.sqrt(major_var)


def anisotropic_mass(minor_offset: torch.Tensor, major_offset: torch.Tensor, minor_std: torch.Tensor,
                     major_std: torch.Tensor, radius: torch.Tensor,
                     nodes: int = LEGENDRE_NODES) -> torch.Tensor:
    """Disc mass of N(m, diag(σ₁², σ₂²)) in the disc of ``radius`` centred at 0, all tensors [E].

    ``minor_offset`` m₁ and ``major_offset`` m₂ are the mean's coordinates on the minor / major axis
    relative to the disc centre. Works on [E, nodes] temporaries (in place where possible).

    P = Δθ/2 · r / (2 σ₁ √(2π)) · Σ_j w_j e^{−z_j²/2} cos θ_j (erf(c cos θ_j − m₂') + erf(c cos θ_j + m₂'))
    with u_j = r sin θ_j, z_j = (u_j − m₁)/σ₁, c = r/(√2 σ₂), m₂' = m₂/(√2 σ₂).
    """
    x, w = _legendre(nodes, minor_offset.dtype, minor_offset.device)
    half_window = WINDOW_SIGMAS * minor_std
    inv_r = 1.0 / radius
    lo = (minor_offset - half_window).mul_(inv_r).clamp_(-1.0, 1.0)
    hi = (minor_offset + half_window).mul_(inv_r).clamp_(-1.0, 1.0)
    theta_lo = torch.asin_(lo)
    theta_hi = torch.asin_(hi)
    half = (theta_hi - theta_lo).mul_(0.5).clamp_min_(0.0)
    mid = theta_lo.add_(theta_hi).mul_(0.5)
    theta = (half[:, None] * x[None, :]).add_(mid[:, None])  # [E, n]
    cos = torch.cos(theta)
    z = torch.sin_(theta)
    inv1 = 1.0 / minor_std
    z.mul_((radius * inv1)[:, None]).sub_((minor_offset * inv1)[:, None])
    gauss = z.mul_(z).mul_(-0.5).exp_()
    inv2 = 1.0 / (major_std * _SQRT2)
    chord = cos * (radius * inv2)[:, None]
    m2 = (major_offset * inv2)[:, None]
    erf_sum = torch.erf(chord - m2).add_(torch.erf(chord.add_(m2)))
    integral = torch.mv(gauss.mul_(cos).mul_(erf_sum), w)
    return integral.mul_(half * radius * inv1 * (0.5 * _INV_SQRT_2PI))
