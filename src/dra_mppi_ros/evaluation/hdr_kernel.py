"""Compiled (numba) kernel of :func:`.calibration.hdr_levels`' Monte Carlo test of a mixture: for each forecast,
the stratified draws, the mixture density at every draw and at the truth, and ``u`` = the fraction of draws
denser than the truth, in one loop over forecasts (float64, no [Q, L, M, 2] temporaries: per forecast the
draws' positions, exponents and running densities in [L] buffers allocated once per call; mode by mode, the
exponents of all draws in a branch-free loop that vectorises, then their ``exp`` in a loop that pipelines).

The arithmetic follows the numpy path (:func:`.calibration._hdr_levels_numpy`) operation by operation, in the
same order: the mode of draw ``l`` is the number of cumulative weights below its stratum (at most M - 1), the
draw ``(m_x + l11 z_0, (m_y + l21 z_0) + l22 z_1)``, the squared Mahalanobis distance
``d0 i00 d0 + d0 i01 d1 + d1 i10 d0 + d1 i11 d1`` (einsum's order), the mode's log-density
``(-0.5 d^2 - 0.5 logdet) - ln 2 pi``, the density ``sum_m exp(.) w_m`` in mode order. A mode of zero weight
adds ``exp(.) * 0``, which is 0 unless the exponent is NaN or overflows; the kernel skips its ``exp`` when the
exponent is at most 709 (finite) and adds the product otherwise, so NaN / inf propagate as in numpy. ``u`` is
the numpy path's up to the rounding of ``exp`` (libm's here, numpy's SIMD one there; ``test_scoring_calibration``).

:func:`compile_kernel` returns the jitted function (``cache=True``, like :mod:`dra_mppi_ros.risk.exact_kernel`)
after a warm-up call on tiny inputs; it raises when numba is missing or cannot compile (the caller then runs
the numpy path).
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numba
import numpy as np

from dra_mppi_ros.jit import compile_cached

_LOG_2PI = math.log(2.0 * math.pi)
#: Largest exponent whose ``exp`` is certainly finite (``exp`` overflows above ~709.78).
_FINITE_EXPONENT = 709.0


def _density(px, py, q, means, inverse, logdet, weights):  # pragma: no cover - compiled (inlined)
    """Mixture density of forecast ``q`` at (px, py), in :func:`.calibration._mixture_density`'s order."""
    total = 0.0
    for m in range(weights.shape[1]):
        d0 = px - means[q, m, 0]
        d1 = py - means[q, m, 1]
        d2 = d0 * inverse[q, m, 0, 0] * d0
        d2 = d2 + d0 * inverse[q, m, 0, 1] * d1
        d2 = d2 + d1 * inverse[q, m, 1, 0] * d0
        d2 = d2 + d1 * inverse[q, m, 1, 1] * d1
        exponent = -0.5 * d2 - 0.5 * logdet[q, m] - _LOG_2PI
        w = weights[q, m]
        if w == 0.0 and exponent <= _FINITE_EXPONENT:
            continue  # exp(exponent) * 0 == 0: adds nothing
        total = total + math.exp(exponent) * w
    return total


_DENSITY = numba.njit(inline="always", cache=True)(_density)


def _hdr_rows(rows, x, means, inverse, logdet, weights, l11, l21, l22, z, strata, u):  # pragma: no cover
    """``u[r]`` for each forecast ``r`` of ``rows`` (compiled): the fraction of its ``L = z.shape[0]`` draws whose
    mixture density exceeds the density at ``x[r]``. ``l11`` / ``l21`` / ``l22`` [Q, M] are the modes' Cholesky
    factors, ``z`` [L, 2] the standard normals, ``strata`` [L] the stratified mode choice in (0, 1).

    Per forecast: the draws' positions into ``px`` / ``py`` [L], then mode by mode (outer) the term of every draw
    (inner, independent iterations that pipeline) added to its running density ``total`` [L]: each draw's sum is
    still taken in mode order, as in numpy."""
    n_modes = weights.shape[1]
    n_draws = z.shape[0]
    cumulative = np.empty(n_modes)
    px = np.empty(n_draws)
    py = np.empty(n_draws)
    total = np.empty(n_draws)
    exponent = np.empty(n_draws)
    for i in range(rows.shape[0]):
        q = rows[i]
        running = 0.0
        for m in range(n_modes):
            running = weights[q, m] if m == 0 else running + weights[q, m]
            cumulative[m] = running
        density_x = _DENSITY(x[q, 0], x[q, 1], q, means, inverse, logdet, weights)
        for draw in range(n_draws):
            s = strata[draw]
            mode = 0
            for m in range(n_modes):
                if s > cumulative[m]:
                    mode += 1
            if mode > n_modes - 1:
                mode = n_modes - 1
            z0 = z[draw, 0]
            z1 = z[draw, 1]
            px[draw] = means[q, mode, 0] + l11[q, mode] * z0
            py[draw] = means[q, mode, 1] + l21[q, mode] * z0 + l22[q, mode] * z1
            total[draw] = 0.0
        for m in range(n_modes):
            mx, my = means[q, m, 0], means[q, m, 1]
            i00, i01, i10, i11 = inverse[q, m, 0, 0], inverse[q, m, 0, 1], inverse[q, m, 1, 0], inverse[q, m, 1, 1]
            half_logdet = 0.5 * logdet[q, m]
            w = weights[q, m]
            for draw in range(n_draws):  # no branch, no call: vectorises
                d0 = px[draw] - mx
                d1 = py[draw] - my
                d2 = d0 * i00 * d0
                d2 = d2 + d0 * i01 * d1
                d2 = d2 + d1 * i10 * d0
                d2 = d2 + d1 * i11 * d1
                exponent[draw] = -0.5 * d2 - half_logdet - _LOG_2PI
            if w == 0.0:
                for draw in range(n_draws):
                    if not exponent[draw] <= _FINITE_EXPONENT:  # exp(.) * 0 is 0 unless NaN or overflowing
                        total[draw] = total[draw] + math.exp(exponent[draw]) * w
            else:
                for draw in range(n_draws):
                    total[draw] = total[draw] + math.exp(exponent[draw]) * w
        above = 0
        for draw in range(n_draws):
            if total[draw] > density_x:
                above += 1
        u[q] = above / n_draws


_KERNEL: Optional[Callable[..., None]] = None


def _warm_up(kernel: Callable[..., None]) -> None:
    """Compile for the scorer's dtypes on a two-forecast, two-mode input."""
    q, m, n = 2, 2, 4
    means = np.zeros((q, m, 2))
    inverse = np.broadcast_to(np.eye(2), (q, m, 2, 2)).copy()
    ones = np.ones((q, m))
    kernel(np.arange(q, dtype=np.int64), np.zeros((q, 2)), means, inverse, np.zeros((q, m)), 0.5 * ones, ones,
           np.zeros((q, m)), ones.copy(), np.zeros((n, 2)), (np.arange(n) + 0.5) / n, np.zeros(q))


def compile_kernel() -> Callable[..., None]:
    """The jitted :func:`_hdr_rows`, compiled (or loaded from numba's cache) and warmed up once per process.

    Raises ``ImportError`` / numba errors when numba cannot compile here (the caller runs the numpy path)."""
    global _KERNEL
    if _KERNEL is None:
        _KERNEL = compile_cached(lambda cache: numba.njit(cache=cache, nogil=True)(_hdr_rows), _warm_up)
    return _KERNEL
