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
  integrate over one axis' coordinate u the 1-D Gaussian N(u; m_a, σ_a) times the other axis' chord
  mass ½[erf((h − m_b)/√2σ_b) + erf((h + m_b)/√2σ_b)], h = √(r² − u²) — over the minor axis, or over the
  major axis where that is much cheaper (a chord transition that is sharp across one axis is smooth
  across the other). Each entry gets the cheapest rule its table cell allows, from its own parameters
  alone (never from the other entries of the call):

  * skip (mass 0) when the bound B = exp(−max(d₁² + d₂², d_n²)/2) ≥ P is below 1e-9 (d_i: distance beyond
    r in σ_i on each axis, d_n: along the mean's direction; :func:`bound_decade`);
  * full chord, the 1-D mass ½[erf((r − m_a)/√2σ_a) + erf((r + m_a)/√2σ_a)], when the chord mass is 1 to
    1e-12 over the window m_a ± 6σ_a (narrow modes well inside the disc);
  * Gauss–Hermite in u (4, 16 or 32 nodes; no trigonometry, no exp: ~5 ns per node and entry) when the
    window lies inside the disc and the chord argument changes by less than 1 per σ_a;
  * the periodic trapezoidal rule over the whole circle u = r cos y (N = 24, 48 or 64 points, N/2 − 1 of
    them evaluated by symmetry; fixed nodes, so no per-entry trigonometry: ~5.5 ns per node) for modes
    that are wide on the disc's scale, the typical crowd entry, where its node spacing resolves them;
  * Gauss–Legendre in θ, u = r sin θ, over the window m_a ± 6σ_a clipped to [−r, r] (2, 8, 32 or 96
    nodes; ~9.4 ns per node) for the rest: tiny bounds, narrow modes straddling the edge, sharp chord
    transitions. (The kernel before this one used this rule with 24 nodes everywhere; ``nodes=24`` still
    gives it.)

  The node counts are few and coarse because every group of entries sharing a rule costs ~150 µs of
  tensor operations on a CPU. The tables (:data:`HERMITE_TABLE`, :data:`THETA_TABLE`,
  :data:`TRAPEZOID_TABLE`) hold each rule's node count per cell of four features (:func:`plan_cells`):
  the bound decade, the Hermite slope S, the spread σ_a/h_max (the Gaussian's narrowest width in θ) and
  the chord sharpness T across the window. They were calibrated against a reference (composite
  Gauss–Legendre in θ split at the mean and at the chord transitions, 2816 nodes per entry; it agrees with
  ``scipy.integrate.quad`` to 3e-13 and ``dblquad`` to 2e-14) on 1.26 million entries × both orders:
  uniform over the cull box, on the disc's edge u = ±r, on its boundary circle, at the cull boundary, axis
  ratio 10, narrow inside, and entries of crowd scenes (r 0.45–0.9 m, σ₁ 1e-4–1.5 m log-uniform, σ₂/σ₁
  1–10). A cell's count is the largest any of its entries needed for 3e-8 (one step of a fine ladder more
  for Hermite and θ where B ≥ 1e-7), made non-decreasing in the bound and the sharpness, one step more for
  cells with fewer than 300 entries, rounded up to the coarse counts above, and for the trapezoidal rule
  at least the count whose node spacing k (in the cell's narrowest Gaussian widths) keeps the aliasing
  error 2B·exp(−2π²/k²), or B·k/2 where a node may land on an unresolved peak, below 4e-8. Largest error on
  1.26 million fresh entries of those regimes: 4.5e-8 (the 24-node rule: 0.13 for σ ~ 1e-4 m on the edge,
  3e-4 for σ₁ ≥ 0.02 m, 5e-6 on crowd entries). float32 adds its rounding: ≤ 1.3e-6 for σ₁ ≥ 0.02 m; below
  that the float32 rounding of r − u (~1e-7 r) is not small against σ (errors up to ~3e-4, as before).

  Cost on one CPU thread, float32, chunks of 16384 (the compiled path's): ~230–290 ns per entry for crowd
  entries (the 24-node rule: ~380–400 ns, ~700 ns when the allocator page-faults its 1.5 MB temporaries),
  ~350 ns for narrow modes inside the disc, ~530 ns for narrow modes on its boundary (the 24-node rule:
  ~395 ns, with errors up to 0.13). Planning costs a fixed ~0.5 ms per call, so chunks of a few thousand
  entries or fewer (the torch path's default of 2048) are slower than with the 24-node rule.
"""

from __future__ import annotations

import math
import threading
from typing import Dict, List, Optional, Tuple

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
#: Window half-width of the anisotropic kernel in standard deviations of the integration axis (mass beyond 2e-9).
WINDOW_SIGMAS = 6.0
#: Gauss–Legendre nodes of the fixed θ rule (``anisotropic_mass(..., nodes=LEGENDRE_NODES)``, the kernel before the
#: adaptive rules).
LEGENDRE_NODES = 24
#: Rules of the adaptive anisotropic kernel (plan codes decode to (kind, nodes)).
KIND_ZERO, KIND_FULL, KIND_HERMITE, KIND_THETA, KIND_TRAPEZOID = 0, 1, 2, 3, 4
#: Cost of one node evaluation per entry (ns, float32, one CPU thread) by rule: the plan minimises nodes × cost.
COST_HERMITE, COST_THETA, COST_TRAPEZOID = 5.1, 9.4, 5.5
#: Full chord: the chord mass is 1 to 1e-12 over the window when h_min ≥ |m_b| + FULL_MARGIN √2 σ_b.
FULL_MARGIN = 5.0
#: Largest [nodes, entries] temporary of a rule (elements; 256 kB in float32).
ANISOTROPIC_BLOCK = 65536
#: Entries planned at once (the plan's temporaries stay in cache).
PLAN_CHUNK = 16384
#: Node count of the θ rule in cells no rule covers (none of the calibration's cells).
FALLBACK_NODES = 96
#: Table bins (see :func:`plan_cells`): bound decades, Hermite slope half-octaves, spread half-octaves (bin 0:
#: ρ < 2⁻⁵), sharpness octaves.
BOUND_BINS, SLOPE_BINS, SPREAD_BINS, SHARPNESS_BINS = 13, 10, 14, 8
SPREAD_OFFSET = 11
#: Entries whose bound is below 10^(SKIP_BINS − 13) = 1e-9 are skipped (mass 0: the result moves by < 1e-9).
SKIP_BINS = 4
#: Score = cost in 0.1 ns · CODE_SPAN + code (exact in float32 below 2²⁴); cells no rule covers score
#: INVALID_SCORE (+ the fallback's code), and NOT_FULL is above every score.
CODE_SPAN = 1024.0
INVALID_SCORE = 10000.0 * CODE_SPAN
NOT_FULL = 1.2e7
#: The major-axis order is planned for entries whose minor-axis rule costs this much or more (ns).
SWAP_COST = 400.0
#: Up to this many groups are selected one by one; more are grouped by one sort of the entries.
SORT_GROUPS = 3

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



# Node count per cell (0: the rule does not apply), calibrated against the reference (see the module docstring).
# HERMITE_TABLE: rows = slope bins, columns = bound decades; THETA_TABLE / TRAPEZOID_TABLE: rows = spread bin ·
# SHARPNESS_BINS + sharpness bin, columns = bound decades.
HERMITE_TABLE: Tuple[str, ...] = (
    "16 16 16 16  4  4  4  4  4  4  4  4 16",
    "16 16 16 16  4  4  4  4  4  4  4 16 16",
    "16 16 16 16  4  4  4  4  4  4 16 16 16",
    "16 16 16 16  4  4  4  4 16 16 16 16 16",
    "16 16 16 16  4  4  4 16 16 16 16 16 16",
    "16 16 16 16  4  4  4 16 16 16 16 16 16",
    "16 16 16 16  4  4 16 16 16 16 16 16 16",
    "16 16 16 16  4  4 16 16 16 16 16 16 32",
    "16 16 16 16  4  4 16 16 16 32 32 32 32",
    " 0  0  0  0  0  0  0  0  0  0  0  0  0",
)
THETA_TABLE: Tuple[str, ...] = (
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 96 96",
    " 8  8  8  8  2  2 32 32 32 96 96 96 96",
    " 8  8  8  8  8  8 32 96 96  0  0  0  0",
    " 8  8  8  8  8  8 96  0  0  0  0  0  0",
    " 8  8  8  8  8  8 32 96 96 32 32 32 32",
    " 8  8  8  8  8  8 32 96 96 32 32 32 32",
    " 8  8  8  8  8  8  8 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 96 32 32 32 32",
    " 8  8  8  8  8  8 32 96 96 32 32 96 96",
    " 8  8  8  8  8  8 96 96 96  0 96 96 96",
    " 8  8  8  8  8  8 96 96  0  0  0  0  0",
    " 8  8  8  8  8  8 96  0  0  0  0  0  0",
    " 8  8  8  8  8  8 32 96 96 96 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  2 32 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 96 32 32 96 96",
    " 8  8  8  8  8  8 96 96  0  0 96 96 96",
    " 8  8  8  8  8  8 96 96  0  0  0  0  0",
    " 8  8  8  8  8  8 96  0  0  0  0  0  0",
    " 8  8  8  8  8  8 32 96 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 96 32 32 32 96",
    " 8  8  8  8  8  8 32 96 96 96 96 96 96",
    " 8  8  8  8  8  8 32 96  0  0  0  0  0",
    " 8  8  8  8  8  8 32  0  0  0  0  0  0",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  8  8 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 32 32 32 32 96",
    " 8  8  8  8  8  8 96 96  0 96 96 96 96",
    " 8  8  8  8  8  8 96 96 96  0  0  0  0",
    " 8  8  8  8  8  8 96 96  0  0  0  0  0",
    " 8  8  8  8  2  2 32 32 32 32 32 32 96",
    " 8  8  8  8  8  8 32 32 32 32 32 32 96",
    " 8  8  8  8  2  2 32 32 32 32 32 32 96",
    " 8  8  8  8  8  8 32 32 32 32 32 96 96",
    " 8  8  8  8  8  8 96 96 32 32 32 96 96",
    " 8  8  8  8  8  8 96 96 32 96 96 96 96",
    " 8  8  8  8  8  8 32 32 96 96  0  0  0",
    " 8  8  8  8  8  8 96 96  0  0  0  0  0",
    " 8  8  8  8  2  2 32 32 32 32 32 32 96",
    " 8  8  8  8  2  2 32 32 32 32 32 32 96",
    " 8  8  8  8  2  2 32 32 32 32 32 32 96",
    " 8  8  8  8  2  2 32 32 32 32 32 32 96",
    " 8  8  8  8  8  8 32 32 32 32 32 96 96",
    " 8  8  8  8  8  8 96 32 32 96 96 96 96",
    " 8  8  8  8  8  8 96 32 96 96 96  0  0",
    " 8  8  8  8  8  8 96 96  0  0  0  0  0",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2 32 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 32 32 32 32 32 96",
    " 8  8  8  8  8  2 32 32 32 96 96 96 96",
    " 8  8  8  8  8  8 96 96  0  0 96 96  0",
    " 8  8  8  8  8  8 96 96  0  0  0  0  0",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 96",
    " 8  8  8  8  8  2  8 32 32 32 96 96 96",
    " 8  8  8  8  8  8 32 96 96  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  2  2  8  8 32 32 32 32 32",
    " 8  8  8  8  2  2  8  8 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  2  8 32 32 32 32 32 96",
    " 8  8  8  8  8  8 32 96 32 32 96 96 96",
    " 8  8  8  8  8  8 32 96 96  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  2  2  8  8  8 32 32 32 32",
    " 8  8  8  8  2  2  8  8 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  2  8 32 32 32 32 32 96",
    " 8  8  8  8  8  8 32 96 96 96 96 96 96",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  2  2  8  8  8 32 32 32 32",
    " 8  8  8  8  2  2  8  8 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  8  8 32 32 32 32 32 96",
    " 8  8  8  8  8  8 32 96 96 96  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  2  2  8  8  8 32 32 32 32",
    " 8  8  8  8  2  2  8  8 32 32 32 32 32",
    " 8  8  8  8  8  2  8  8 32 32 32 32 32",
    " 8  8  8  8  8  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 32 32 32 32 32",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  2  2  8  8  8 32 32 32 32",
    " 8  8  8  8  2  2  8  8  8 32 32 32 32",
    " 8  8  8  8  2  2  8  8 32 32 32 32 32",
    " 8  8  8  8  2  2  8 32 32 32 32 32 32",
    " 8  8  8  8  8  8 32 96 96 96 96 96 96",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
    " 8  8  8  8  0  0  0  0  0  0  0  0  0",
)
TRAPEZOID_TABLE: Tuple[str, ...] = (
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48  0  0  0  0  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 24  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48  0  0  0  0  0  0  0  0",
    "48 48 48 48 48 64 64  0  0  0  0  0  0",
    "48 48 48 48 24 64 64  0  0  0  0  0  0",
    "48 48 48 48 48 64  0  0  0  0  0  0  0",
    "48 48 48 48 48 64  0  0  0  0  0  0  0",
    "48 48 48 48 48 64  0  0  0  0  0  0  0",
    "48 48 48 48 48 64  0  0  0  0  0  0  0",
    "48 48 48 48 48 64  0  0  0  0  0  0  0",
    "48 48 48 48 48 64  0  0  0  0  0  0  0",
    "48 48 48 48 24 48 48 48 64 64 64 64  0",
    "48 48 48 48 24 48 48 64 64 64 64 64  0",
    "48 48 48 48 48 48 64 64  0  0  0  0  0",
    "48 48 48 48 48 48  0  0  0  0  0  0  0",
    "48 48 48 48 48 48  0  0  0  0  0  0  0",
    "48 48 48 48 48 48  0  0  0  0  0  0  0",
    "48 48 48 48 48 48  0  0  0  0  0  0  0",
    "48 48 48 48 48 48  0  0  0  0  0  0  0",
    "48 48 48 48 24 48 48 48 48 48 48 48 64",
    "48 48 48 48 48 48 48 48 48 48 48 48 64",
    "48 48 48 48 24 48 48 64 64 64 64 64 64",
    "48 48 48 48 48 48 48  0  0  0  0  0  0",
    "48 48 48 48 48 48 64  0  0  0  0  0  0",
    "48 48 48 48 48 48 64  0  0  0  0  0  0",
    "48 48 48 48 48 48 48  0  0  0  0  0  0",
    "48 48 48 48 48 48 64  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 48 48 48 48 48 48",
    "48 48 48 48 24 24 24 48 48 48 48 48 48",
    "48 48 48 48 24 24 48 48 48 48 48 48 48",
    "48 48 48 48 24 24 48 48 64 64 64 64 64",
    "48 48 48 48 48 48 48 64  0  0  0  0  0",
    "48 48 48 48 48 48 64  0  0  0  0  0  0",
    "48 48 48 48 48 48 64  0  0  0  0  0  0",
    "48 48 48 48 48 48 64  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 24 24 24 24 48 48",
    "48 48 48 48 24 24 24 24 24 24 24 48 48",
    "48 48 48 48 24 24 24 24 48 48 48 48 48",
    "48 48 48 48 24 24 24 48 48 48 48 48 48",
    "48 48 48 48 48 48 24 64  0  0  0  0  0",
    "48 48 48 48 48 24 48  0  0  0  0  0  0",
    "48 48 48 48 48 48 64  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 48 48 48 48 48 48",
    "48 48 48 48 24 24 24 48 64 64 64 64 64",
    "48 48 48 48 48 24 24 64  0  0  0  0  0",
    "48 48 48 48 48 48 48  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 48 48 48 48",
    "48 48 48 48 48 24 24 48 48 48 64 64 64",
    "48 48 48 48 48 48 48 64 48 64  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 48 48 48",
    "48 48 48 48 48 24 24 24 48 48 48 64 64",
    "48 48 48 48 48 48 48 48 64 64 64 64  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 48 48 48",
    "48 48 48 48 48 48 24 24 48 48 48 48 64",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 48 24 24 24 24 24 24 24 24",
    "48 48 48 48 48 24 24 24 24 24 48 48 48",
    "48 48 48 48 48 48 48 48 24 48 48 48 48",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 24 24",
    "48 48 48 48 24 24 24 24 24 24 24 48 48",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
    "48 48 48 48  0  0  0  0  0  0  0  0  0",
)


# --- anisotropic kernel ---------------------------------------------------------------------------------------------

_NODE_CACHE: Dict[Tuple[str, int, torch.dtype, str], Tuple[torch.Tensor, ...]] = {}


def _legendre(nodes: int, dtype: torch.dtype, device: torch.device) -> Tuple[torch.Tensor, ...]:
    """Gauss–Legendre abscissae [n, 1] and weights [n] on [−1, 1]."""
    key = ("legendre", nodes, dtype, str(device))
    if key not in _NODE_CACHE:
        x, w = np.polynomial.legendre.leggauss(nodes)
        _NODE_CACHE[key] = (torch.as_tensor(x[:, None], dtype=dtype, device=device),
                            torch.as_tensor(w, dtype=dtype, device=device))
    return _NODE_CACHE[key]


def _hermite(nodes: int, dtype: torch.dtype, device: torch.device) -> Tuple[torch.Tensor, ...]:
    """Gauss–Hermite nodes t [n, 1] and weights [n] for ½ E[f(Z)], Z ~ N(0, 1)."""
    key = ("hermite", nodes, dtype, str(device))
    if key not in _NODE_CACHE:
        xi, w = np.polynomial.hermite.hermgauss(nodes)
        _NODE_CACHE[key] = (torch.as_tensor(_SQRT2 * xi[:, None], dtype=dtype, device=device),
                            torch.as_tensor(0.5 * w / math.sqrt(math.pi), dtype=dtype, device=device))
    return _NODE_CACHE[key]


def _trapezoid(nodes: int, dtype: torch.dtype, device: torch.device) -> Tuple[torch.Tensor, ...]:
    """cos y_j, sin y_j and the log of the weights (2π/N) sin y_j, [m, 1] each, of the N-point periodic rule,
    y_j = 2πj/N for j = 1 .. N/2 − 1 (the even integrand vanishes at y = 0 and π; the other half mirrors these)."""
    key = ("trapezoid", nodes, dtype, str(device))
    if key not in _NODE_CACHE:
        y = 2.0 * math.pi * np.arange(1, nodes // 2) / nodes
        _NODE_CACHE[key] = tuple(torch.as_tensor(v[:, None], dtype=dtype, device=device)
                                 for v in (np.cos(y), np.sin(y), np.log(np.sin(y) * 2.0 * math.pi / nodes)))
    return _NODE_CACHE[key]


_SCRATCH = threading.local()


def _scratch(name: str, numel: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """A reusable flat buffer of at least ``numel`` elements (per thread): fresh temporaries of a few hundred kB
    cost page faults on every call with the default CPU allocator, which made the kernel several times slower."""
    cache = getattr(_SCRATCH, "buffers", None)
    if cache is None:
        cache = _SCRATCH.buffers = {}
    key = (name, dtype, str(device))
    buf = cache.get(key)
    if buf is None or buf.numel() < numel:
        buf = cache[key] = torch.empty(max(numel, 1), dtype=dtype, device=device)
    return buf[:numel]


def _blocks(count: int, rows: int) -> List[slice]:
    """Entry slices such that a [rows, entries] temporary holds at most ANISOTROPIC_BLOCK elements."""
    step = max(1, ANISOTROPIC_BLOCK // max(rows, 1))
    return [slice(s, min(s + step, count)) for s in range(0, count, step)]


def _buffers(rows: int, count: int, like: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    flat = _scratch("nodes", 3 * rows * count, like.dtype, like.device)
    return tuple(flat[k * rows * count:(k + 1) * rows * count].view(rows, count) for k in range(3))  # type: ignore


#: Rows of the parameter matrix of the rules ([4, entries]): amp = r/(√2σ_a), nshift = −a/(√2σ_a), c = r/(√2σ_b),
#: bb = b/(√2σ_b) for a = |m_a|, b = |m_b| (a on the integration axis, b on the chord axis).
_AMP, _NSHIFT, _C, _BB = range(4)


def _params(a: torch.Tensor, b: torch.Tensor, sa: torch.Tensor, sb: torch.Tensor, r: torch.Tensor,
            out: Optional[torch.Tensor] = None) -> torch.Tensor:
    """The parameter matrix [4, E] of entries a = |m_a|, b = |m_b| ([E] each)."""
    p = torch.empty((4,) + tuple(a.shape), dtype=a.dtype, device=a.device) if out is None else out
    ninv = torch.mul(sa, -_SQRT2, out=p[_AMP]).reciprocal_()
    torch.mul(a, ninv, out=p[_NSHIFT])
    ninv.mul_(r).neg_()
    kb = torch.mul(sb, _SQRT2, out=p[_C]).reciprocal_()
    torch.mul(b, kb, out=p[_BB])
    kb.mul_(r)
    return p


def _theta_rule(p: torch.Tensor, nodes: int) -> torch.Tensor:
    """Gauss–Legendre in θ (u = r sin θ) over the window a ± 6σ_a clipped to [−r, r]."""
    x, w = _legendre(nodes, p.dtype, p.device)
    amp, nshift, c, bb = p.unbind(0)
    inv = amp.reciprocal()
    centre = nshift * inv  # −a/r
    hi = torch.sub(centre, inv, alpha=WINDOW_SIGMAS / _SQRT2).neg_().clamp_(-1.0, 1.0).asin_()  # (a + 6σ_a)/r
    lo = torch.add(centre, inv, alpha=WINDOW_SIGMAS / _SQRT2).neg_().clamp_(-1.0, 1.0).asin_()  # (a − 6σ_a)/r
    half = (hi - lo).mul_(0.5)
    mid = lo.add_(hi).mul_(0.5)
    out = torch.empty_like(amp)
    for s in _blocks(amp.shape[0], nodes):
        th, cs, tmp = _buffers(nodes, s.stop - s.start, amp)
        torch.addcmul(mid[s], half[s], x, out=th)
        torch.cos(th, out=cs)
        g = th.sin_().mul_(amp[s]).add_(nshift[s])  # (u − a)/(√2σ_a)
        g.mul_(g).neg_().exp_().mul_(cs)
        ac = cs.mul_(c[s])
        torch.sub(ac, bb[s], out=tmp).erf_()
        tmp.add_(ac.add_(bb[s]).erf_())
        torch.mv(g.mul_(tmp).t(), w, out=out[s])
    return out.mul_(half).mul_(amp).mul_(_SQRT2 * 0.5 * _INV_SQRT_2PI)


def _trapezoid_rule(p: torch.Tensor, nodes: int) -> torch.Tensor:
    """The periodic trapezoidal rule over the whole circle u = r cos y (fixed nodes: no per-entry trigonometry)."""
    cos_y, sin_y, log_w = _trapezoid(nodes, p.dtype, p.device)
    rows = cos_y.shape[0]
    amp, nshift, c, bb = p.unbind(0)
    nbb = bb.neg()
    out = torch.empty_like(amp)
    for s in _blocks(amp.shape[0], rows):
        g, lo, hi = _buffers(rows, s.stop - s.start, amp)
        torch.addcmul(nshift[s], amp[s], cos_y, out=g)  # (u − a)/(√2σ_a)
        torch.addcmul(log_w, g, g, value=-1.0, out=g).clamp_min_(-80.0).exp_()  # weight · Gaussian; the clamp keeps
        torch.addcmul(nbb[s], sin_y, c[s], out=lo).erf_()                     # float32 exp off its slow path
        lo.add_(torch.addcmul(bb[s], sin_y, c[s], out=hi).erf_())
        torch.sum(g.mul_(lo), dim=0, out=out[s])
    return out.mul_(amp).mul_(_SQRT2 * 0.5 * _INV_SQRT_2PI)


def _hermite_rule(p: torch.Tensor, nodes: int) -> torch.Tensor:
    """Gauss–Hermite over u = a + σ_a t (the window inside the disc, the chord mass smooth over it)."""
    t, w = _hermite(nodes, p.dtype, p.device)
    amp, nshift, c, bb = p.unbind(0)
    step = torch.div(c, amp).mul_(1.0 / _SQRT2)  # k_b σ_a
    ka = torch.mul(step, nshift).mul_(-_SQRT2)  # k_b a
    outer = c + ka  # k_b (r + u) = outer + step t, k_b (r − u) = inner − step t
    inner = ka.neg_().add_(c)
    out = torch.empty_like(amp)
    for s in _blocks(amp.shape[0], nodes):
        h, lo, tmp = _buffers(nodes, s.stop - s.start, amp)
        torch.addcmul(outer[s], step[s], t, out=h)
        h.mul_(torch.addcmul(inner[s], step[s], t, value=-1.0, out=tmp)).clamp_min_(1e-30).sqrt_()  # k_b h(u)
        torch.sub(h, bb[s], out=lo).erf_()
        lo.add_(h.add_(bb[s]).erf_())
        torch.mv(lo.t(), w, out=out[s])
    return out


def _full_rule(p: torch.Tensor, nodes: int) -> torch.Tensor:
    """Chord mass 1 over the window: the 1-D mass of N(a, σ_a²) in [−r, r],
    ½[erf((r − a)/√2σ_a) + erf((r + a)/√2σ_a)]."""
    amp, nshift = p[_AMP], p[_NSHIFT]
    return torch.erf(amp + nshift).add_(torch.erf(amp - nshift)).mul_(0.5)


_RULES = {KIND_FULL: _full_rule, KIND_HERMITE: _hermite_rule, KIND_THETA: _theta_rule,
          KIND_TRAPEZOID: _trapezoid_rule}

_CONSTANTS: Dict[Tuple[str, str], torch.Tensor] = {}


def _int_constant(value: int, device: torch.device) -> torch.Tensor:
    """A cached 0-dim int32 tensor (ops with a Python int convert it to a tensor on every call)."""
    key = (str(value), str(device))
    if key not in _CONSTANTS:
        _CONSTANTS[key] = torch.tensor(value, dtype=torch.int32, device=device)
    return _CONSTANTS[key]


#: Biased float32 exponents (⌊log2 x⌋ + 127) of the lowest bin of the slope², spread² and sharpness features.
_SLOPE_E0, _SPREAD_E0, _SHARP_E0 = 127 - (SLOPE_BINS - 1), 127 - SPREAD_OFFSET, 126
_CELL_OFFSET = BOUND_BINS * (_SHARP_E0 + SHARPNESS_BINS * (_SPREAD_E0 + SPREAD_BINS * _SLOPE_E0))


def bound_decade(a1: torch.Tensor, a2: torch.Tensor, s1: torch.Tensor, s2: torch.Tensor,
                 r: torch.Tensor) -> torch.Tensor:
    """Bound bin [E] (int32): ⌊log10 B⌋ + 13 clamped to [0, 12], B = exp(−max(d₁² + d₂², d_n²)/2) ≥ the mass,
    with d_i = (|m_i| − r)⁺/σ_i on each axis and d_n = (‖m‖ − r)⁺/σ_n along the mean's direction, σ_n² =
    (m₁²σ₁² + m₂²σ₂²)/‖m‖² (the disc lies in a half-plane that far from the mean). Bins below
    :data:`SKIP_BINS` (B < 1e-9) are skipped."""
    t = _scratch("bound", 4 * a1.shape[0], a1.dtype, a1.device).view(4, -1)
    axes = torch.sub(a1, r, out=t[0]).clamp_min_(0.0).div_(s1)
    axes.mul_(axes)
    d2 = torch.sub(a2, r, out=t[1]).clamp_min_(0.0).div_(s2)
    axes.addcmul_(d2, d2)
    prod = torch.mul(a1, s1, out=t[1])
    prod.mul_(prod).addcmul_(torch.mul(a2, s2, out=t[2]), t[2])
    prod.clamp_min_(1e-300 if a1.dtype == torch.float64 else 1e-38)
    msq = torch.mul(a1, a1, out=t[2]).addcmul_(a2, a2)
    radial = torch.sqrt(msq, out=t[3]).sub_(r).clamp_min_(0.0)
    radial.mul_(radial).mul_(msq).div_(prod)
    decade = torch.maximum(axes, radial, out=axes).mul_(-0.5 / math.log(10.0)).floor_().add_(BOUND_BINS)
    return decade.clamp_(0.0, BOUND_BINS - 1).to(torch.int32)


def plan_cells(a: torch.Tensor, b: torch.Tensor, sa: torch.Tensor, sb: torch.Tensor, r: torch.Tensor,
               i_b: torch.Tensor, name: str = "plan") -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Table cell (int64 [E]) of entries integrated over the axis of a = |m_a|, σ_a (chord axis: b = |m_b|, σ_b),
    the full-chord gap ([E], > 0: the chord mass is 1 to 1e-12 over the whole window) and the parameter matrix
    [4, E]; ``i_b`` from :func:`bound_decade`. The cell is ((slope bin · SPREAD_BINS + spread bin) · SHARPNESS_BINS
    + sharpness bin) · BOUND_BINS + bound bin. E ≤ :data:`PLAN_CHUNK` keeps the temporaries in cache.

    Features (window u ∈ [a − 6σ_a, a + 6σ_a] ∩ [−r, r], h_min = √(r² − u_max²), h_max = √(r² − u_min²) with
    u_min = max(a − 6σ_a, 0), k_b = 1/(√2 σ_b)): the Hermite slope S = σ_a u_max k_b / h_min (largest change of
    the chord argument per σ_a; huge when the window reaches the edge) in half-octaves (bin 9: S ≥ 1, no Hermite
    rule); the spread ρ = σ_a / h_max (the Gaussian's narrowest width in θ over the window) in half-octaves; the
    sharpness T = u_max k_b Δθ (chord transition widths across the window in θ, with Δθ ≈ D / √max(h_min², D r/2)
    for the window length D in u: D/h inside the disc, √(2D/r) at its edge) in octaves.
    """
    e = a.shape[0]
    work = _scratch(name, 12 * e, a.dtype, a.device).view(12, e)
    p = _params(a, b, sa, sb, r, out=work[:4])
    umax, up, h2, gap, r2, slope, spread, sharp = work[4:].unbind(0)
    features = work[9:]  # slope², spread², sharpness
    kb = torch.mul(sb, _SQRT2, out=gap).reciprocal_()
    torch.mul(r, r, out=r2)
    torch.add(a, sa, alpha=WINDOW_SIGMAS, out=umax)
    torch.minimum(umax, r, out=umax)
    torch.add(umax, r, out=up)
    torch.sub(r, umax, out=h2).mul_(up).clamp_min_(1e-30)  # h_min²
    torch.mul(sa, umax, out=slope).mul_(kb)
    slope.mul_(slope).div_(h2)  # S²
    span = torch.sub(umax, a, out=sharp).add_(sa, alpha=WINDOW_SIGMAS)
    torch.minimum(span, up, out=span)  # D = u_max − max(a − 6σ_a, −r)
    width = torch.mul(span, r, out=up).mul_(0.5)
    torch.maximum(width, h2, out=width).rsqrt_().mul_(umax).mul_(kb)
    torch.mul(width, span, out=sharp)  # T = u_max k_b D / √max(h_min², D r/2)
    # spread: σ_a / h_max, the Gaussian's narrowest width in θ over the window (h_max at u_min = max(a − 6σ_a, 0))
    low = torch.sub(a, sa, alpha=WINDOW_SIGMAS, out=umax).clamp_min_(0.0)
    hmax2 = torch.addcmul(r2, low, low, value=-1.0, out=r2).clamp_min_(1e-30)
    torch.mul(sa, sa, out=spread).div_(hmax2)  # ρ²
    torch.add(b, sb, alpha=_SQRT2 * FULL_MARGIN, out=gap)  # kb is no longer needed
    torch.sub(h2, gap.mul_(gap), out=gap)  # h_min² − (b + 5√2 σ_b)²
    if features.dtype != torch.float32:
        features = features.clamp_(max=1e30).to(torch.float32)
    ex = torch.bitwise_right_shift(features.view(torch.int32), _int_constant(23, a.device))  # biased exponents
    i_s, i_r, i_t = ex.unbind(0)
    i_s.clamp_(_SLOPE_E0, _SLOPE_E0 + SLOPE_BINS - 1)
    i_r.clamp_(_SPREAD_E0, _SPREAD_E0 + SPREAD_BINS - 1)
    i_t.clamp_(_SHARP_E0, _SHARP_E0 + SHARPNESS_BINS - 1)
    cell = torch.add(i_b, i_t, alpha=BOUND_BINS)
    cell.add_(i_r, alpha=BOUND_BINS * SHARPNESS_BINS).add_(i_s, alpha=BOUND_BINS * SHARPNESS_BINS * SPREAD_BINS)
    return cell.sub_(_int_constant(_CELL_OFFSET, a.device)).long(), gap, p


_SCORE_CACHE: Dict[Tuple[torch.dtype, str], torch.Tensor] = {}
_DECODE: List[Tuple[int, int]] = []


def _rows(table: Tuple[str, ...]) -> List[List[int]]:
    return [[int(v) for v in row.split()] for row in table]


def anisotropic_rules() -> List[Tuple[int, int]]:
    """(kind, nodes) of each plan code (see :func:`anisotropic_plan`): 0 skip, 1 full chord, then each rule's
    node counts."""
    if not _DECODE:
        codes = [(KIND_ZERO, 0), (KIND_FULL, 0)]
        for kind, table in ((KIND_HERMITE, HERMITE_TABLE), (KIND_THETA, THETA_TABLE),
                            (KIND_TRAPEZOID, TRAPEZOID_TABLE)):
            codes.extend((kind, n) for n in sorted({n for row in _rows(table) for n in row} - {0}))
        codes.append((KIND_THETA, FALLBACK_NODES))
        _DECODE.extend(dict.fromkeys(codes))
        if len(_DECODE) > int(CODE_SPAN):
            raise RuntimeError("too many anisotropic rules for the plan's code field")
    return _DECODE


def _score_table(dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Flat score table over the cells of :func:`plan_cells`: cost (0.1 ns) · CODE_SPAN + code of the cheapest
    rule (Hermite, θ or trapezoid); 0 (the skip code) in the bound bins below :data:`SKIP_BINS`."""
    key = (dtype, str(device))
    if key not in _SCORE_CACHE:
        index = {kn: i for i, kn in enumerate(anisotropic_rules())}
        fallback = INVALID_SCORE + index[(KIND_THETA, FALLBACK_NODES)]
        scores = []
        for kind, table, cost in ((KIND_HERMITE, HERMITE_TABLE, COST_HERMITE), (KIND_THETA, THETA_TABLE, COST_THETA),
                                  (KIND_TRAPEZOID, TRAPEZOID_TABLE, COST_TRAPEZOID)):
            rows = np.array(_rows(table), dtype=np.int64)
            evals = rows // 2 - 1 if kind == KIND_TRAPEZOID else rows
            code = np.vectorize(lambda n, k=kind: index.get((k, int(n)), 0))(rows)
            scores.append(np.where(rows > 0, np.round(evals * cost * 10.0) * CODE_SPAN + code, fallback))
        hermite = scores[0].reshape(SLOPE_BINS, 1, 1, BOUND_BINS)
        others = np.minimum(scores[1], scores[2]).reshape(1, SPREAD_BINS, SHARPNESS_BINS, BOUND_BINS)
        score = np.minimum(hermite, others)
        score[..., :SKIP_BINS] = 0.0  # mass below 1e-9: skipped
        _SCORE_CACHE[key] = torch.as_tensor(score.reshape(-1), dtype=dtype, device=device)
    return _SCORE_CACHE[key]


def _scores(cell: torch.Tensor, gap: torch.Tensor) -> torch.Tensor:
    """Score of the cheapest rule per entry (float [E]); score 1 (the full-chord code) where ``gap`` > 0."""
    best = _score_table(gap.dtype, gap.device).index_select(0, cell)
    full = gap.mul_(1e30).clamp_(0.0, 1.0)
    return torch.minimum(best, full.mul_(1.0 - NOT_FULL).add_(NOT_FULL), out=best)


def anisotropic_plan(a1: torch.Tensor, a2: torch.Tensor, s1: torch.Tensor, s2: torch.Tensor,
                     r: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Rule code of every entry (int64 [E], indexing :func:`anisotropic_rules`), the parameter matrix [4, E] and the
    table cell [E] of the chosen integration order. The minor-axis order is planned for all entries, the major-axis
    order for those whose minor-axis rule costs :data:`SWAP_COST` or more; an entry takes the cheaper. ``a1``,
    ``a2`` = |m₁|, |m₂|."""
    i_b = bound_decade(a1, a2, s1, s2, r)
    cell, gap, p = plan_cells(a1, a2, s1, s2, r, i_b)
    score = _scores(cell, gap)
    limit = SWAP_COST * 10.0 * CODE_SPAN
    if float(score.max()) >= limit:
        hard = torch.nonzero(score >= limit).view(-1)
        g = lambda x: x.index_select(0, hard)  # noqa: E731
        cell_v, gap, q = plan_cells(g(a2), g(a1), g(s2), g(s1), g(r), g(i_b), name="swapped")
        swapped = _scores(cell_v, gap)
        better = torch.nonzero(swapped < score.index_select(0, hard)).view(-1)
        if better.numel():
            columns = hard.index_select(0, better)
            score.index_copy_(0, columns, swapped.index_select(0, better))
            p.index_copy_(1, columns, q.index_select(1, better))
            cell.index_copy_(0, columns, cell_v.index_select(0, better))
    return score.to(torch.int64).bitwise_and_(int(CODE_SPAN) - 1), p, cell


def anisotropic_mass(minor_offset: torch.Tensor, major_offset: torch.Tensor, minor_std: torch.Tensor,
                     major_std: torch.Tensor, radius: torch.Tensor, nodes: Optional[int] = None) -> torch.Tensor:
    """Disc mass of N(m, diag(σ₁², σ₂²)) in the disc of ``radius`` centred at 0, all tensors [E].

    ``minor_offset`` m₁ and ``major_offset`` m₂ are the mean's coordinates on the minor / major axis relative to
    the disc centre: P = ∫ N(u; m₁, σ₁) · ½[erf((h(u) − m₂)/√2σ₂) + erf((h(u) + m₂)/√2σ₂)] du, h = √(r² − u²)
    (or with the axes swapped). By default each entry gets the rule and node count of its table cell (see the
    module docstring), grouped by rule. ``nodes`` = n instead evaluates every entry with the fixed n-node
    Gauss–Legendre rule in θ over the window m₁ ± 6σ₁ (the kernel before the adaptive rules had n = 24; a large
    n serves as a reference away from sharp chord transitions).
    """
    a1, a2 = minor_offset.abs(), major_offset.abs()
    if nodes is not None:
        return _theta_rule(_params(a1, a2, minor_std, major_std, radius), int(nodes))
    if a1.shape[0] <= PLAN_CHUNK:
        return _adaptive(a1, a2, minor_std, major_std, radius)
    out = torch.empty_like(minor_offset)
    for start in range(0, a1.shape[0], PLAN_CHUNK):
        part = slice(start, min(start + PLAN_CHUNK, a1.shape[0]))
        out[part] = _adaptive(a1[part], a2[part], minor_std[part], major_std[part], radius[part])
    return out


def _adaptive(a1: torch.Tensor, a2: torch.Tensor, s1: torch.Tensor, s2: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    if a1.shape[0] == 0:
        return torch.zeros_like(a1)
    codes, p, _ = anisotropic_plan(a1, a2, s1, s2, r)
    rules = anisotropic_rules()
    counts = {k: c for k, c in enumerate(torch.bincount(codes, minlength=len(rules)).tolist()) if c}
    order = sorted(counts)
    if len(order) == 1:  # one rule for every entry: no gathering
        kind, nodes = rules[order[0]]
        return torch.zeros_like(a1) if kind == KIND_ZERO else _RULES[kind](p, nodes)
    active = [code for code in order if rules[code][0] != KIND_ZERO]
    if len(active) <= SORT_GROUPS:  # a few groups: select each (cheaper than sorting all entries)
        out = torch.zeros_like(a1)
        for code in active:
            idx = torch.nonzero(codes == code).view(-1)
            kind, nodes = rules[code]
            out.index_copy_(0, idx, _RULES[kind](p.index_select(1, idx), nodes))
        return out
    # many groups: one sort, then each rule evaluates a contiguous slice
    codes, perm = torch.sort(codes)
    p = p.index_select(1, perm)
    result = torch.zeros_like(a1)
    start = 0
    for code in order:
        stop = start + counts[code]
        kind, nodes = rules[code]
        if kind != KIND_ZERO:
            result[start:stop] = _RULES[kind](p[:, start:stop], nodes)
        start = stop
    return torch.empty_like(a1).index_copy_(0, perm, result)
