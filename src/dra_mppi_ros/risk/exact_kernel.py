"""Compiled (numba) CPU kernel of the ``exact`` estimator: every surviving (rollout, step, mode) entry's
weighted disc mass, accumulated per (step, agent, rollout), in one fused loop (float64 throughout).

Same formulas as the torch kernels of :mod:`.disc_mass` (Poisson series by Horner with the degree of
the pair's bucket, Gauss–Hermite for sharp isotropic modes, the rotated 24-node Gauss–Legendre
integral for anisotropic ones, run vectorised in torch on the entries the kernel lists) and the same
culling bound (:func:`.exact.cull_sigmas`), but no
[pairs, K] temporaries: the rollouts of each step are sorted by x once per call, each (step, mode)
pair visits only the rollouts whose x is within its reach (two binary searches), and an entry is
evaluated only when its distance passes the bound. No allocation inside the loop.

:func:`compile_kernel` returns the jitted function (``cache=True``, like :mod:`.monte_carlo_kernel`)
after a warm-up call on tiny inputs, so that compilation is paid at the estimator's construction.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Tuple

import numba
import numpy as np

#: ``kind`` codes of a pair: 0 .. HERMITE - 1 Poisson series (the degree is in ``degree``),
#: HERMITE Gauss–Hermite (node table row in ``degree``), ANISOTROPIC the Legendre kernel.
SERIES = 0
HERMITE = 1
ANISOTROPIC = 2


def _entries(xs, order, qy, step, mx, my, reach, kind, degree, coef, var, radius, ex, ey, s1, s2, sigmas,
             max_mu, h_node, h_weight, h_count, weight, target, out, a_m1, a_m2, a_pair,
             a_col):  # pragma: no cover - compiled
    """Add every surviving isotropic entry's weighted mass to ``out`` [T N_o, K] and list the surviving
    anisotropic entries (offsets ``a_m1``, ``a_m2`` on the minor / major axis, pair, rollout; their
    Legendre integral runs vectorised in torch, whose erf / exp are SIMD); returns ``(isotropic
    entries, anisotropic entries)``.

    ``xs`` [T, K] rollout x sorted per step, ``order`` [T, K] the rollout of each sorted slot, ``qy``
    [T, K] rollout y (unsorted); per pair g: ``step``, mean ``mx, my``, ``reach`` = r + k σ_major,
    ``kind``, ``degree`` (series degree or Hermite table row), ``coef`` [G, D + 1] series
    coefficients, ``var`` (isotropic variance), ``radius``, minor axis ``ex, ey`` and stds ``s1, s2``
    (anisotropic), ``weight``, ``target`` (row of ``out``).
    """
    count = 0
    count_a = 0
    sqrt2 = math.sqrt(2.0)
    for g in range(step.shape[0]):
        t = step[g]
        big = reach[g]
        big2 = big * big
        cx, cy = mx[g], my[g]
        row = xs[t]
        lo = np.searchsorted(row, cx - big)
        hi = np.searchsorted(row, cx + big)
        r = radius[g]
        w = weight[g]
        tg = target[g]
        kd = kind[g]
        for j in range(lo, hi):
            k = order[t, j]
            ox = row[j] - cx
            oy = qy[t, k] - cy
            if oy * oy >= big2:
                continue
            d2 = ox * ox + oy * oy
            if d2 >= big2:
                continue
            if kd == SERIES:
                mu = d2 * 0.5 / var[g]
                if mu > max_mu:
                    mu = max_mu
                n = degree[g]
                acc = coef[g, n]
                for m in range(n - 1, -1, -1):
                    acc = acc * mu + coef[g, m]
                mass = acc * math.exp(-mu)
            elif kd == HERMITE:
                s = math.sqrt(var[g])
                inv = 1.0 / (s * sqrt2)
                scaled = math.sqrt(d2) * inv
                total = 0.0
                h = degree[g]
                for i in range(h_count[h]):
                    v = sqrt2 * h_node[h, i] * s
                    rest = r * r - v * v
                    chord = math.sqrt(rest if rest > 0.0 else 0.0) * inv
                    total += 0.5 * h_weight[h, i] * (math.erf(chord - scaled) + math.erf(chord + scaled))
                mass = total
            else:
                # Mean relative to the disc on the minor / major axis.
                m1 = -(ox * ex[g] + oy * ey[g])
                m2 = -(oy * ex[g] - ox * ey[g])
                a1, a2 = s1[g], s2[g]
                if abs(m1) >= r + sigmas * a1 or abs(m2) >= r + sigmas * a2:
                    continue
                if d2 > r * r:  # the half-plane bound with the variance along the offset
                    gap = math.sqrt(d2) - r
                    if gap * gap * d2 >= sigmas * sigmas * (m1 * m1 * a1 * a1 + m2 * m2 * a2 * a2):
                        continue
                a_m1[count_a] = m1
                a_m2[count_a] = m2
                a_pair[count_a] = g
                a_col[count_a] = k
                count_a += 1
                continue
            out[tg, k] += w * mass
            count += 1
    return count, count_a


_KERNEL: Optional[Callable[..., Tuple[int, int]]] = None


def _jit(cache: bool) -> Callable[..., Tuple[int, int]]:
    return numba.njit(cache=cache, nogil=True, fastmath=False)(_entries)


def _warm_up(kernel: Callable[..., Tuple[int, int]]) -> None:
    """One call on tiny inputs of the production types, every kind once (compiles, or loads the cache)."""
    xs = np.zeros((1, 1))
    order = np.zeros((1, 1), dtype=np.int64)
    g = 3
    f = np.full(g, 0.1)
    i = np.zeros(g, dtype=np.int64)
    kind = np.array([SERIES, HERMITE, ANISOTROPIC], dtype=np.int64)
    degree = np.array([2, 0, 0], dtype=np.int64)
    nodes = np.zeros((1, 4))
    out = np.zeros((1, 1))
    buf = np.zeros(g)
    kernel(xs, order, xs.copy(), i, f, f.copy(), np.full(g, 2.0), kind, degree, np.full((g, 3), 0.5), f.copy(),
           np.full(g, 0.5), np.ones(g), np.zeros(g), f.copy(), f.copy(), 6.0, 85.0, nodes, nodes.copy(),
           np.array([4], dtype=np.int64), np.ones(g), i.copy(), out, buf, buf.copy(), i.copy(), i.copy())


def compile_kernel() -> Callable[..., Tuple[int, int]]:
    """The jitted kernel, compiled (or loaded from the cache) and warmed up once per process.

    Raises ``ImportError`` / numba errors when numba cannot compile here (the caller falls back to torch)."""
    global _KERNEL
    if _KERNEL is None:
        try:
            kernel = _jit(cache=True)
            _warm_up(kernel)
        except (RuntimeError, OSError):
            kernel = _jit(cache=False)
            _warm_up(kernel)
        _KERNEL = kernel
    return _KERNEL
