"""Compiled (numba) CPU kernel of the ``exact`` estimator: every surviving (rollout, step, mode) entry's
weighted disc mass, accumulated per (step, agent, rollout), in one fused loop (float64 throughout).

Same formulas as the torch kernels of :mod:`.disc_mass` (Poisson series by Horner with the degree of
the pair's bucket, Gauss–Hermite for sharp isotropic modes; for anisotropic ones the rules of
:func:`.disc_mass.anisotropic_mass`, run vectorised in torch on the entries the kernel lists) and the same
culling bound (:func:`.exact.cull_sigmas`), but no
[pairs, K] temporaries: the rollouts of each step are sorted by x once per call (:func:`_sort_rows`), each (step, mode)
pair visits only the rollouts whose x is within its reach (two binary searches), and an entry is
evaluated only when its distance passes the bound. No allocation inside the loop.

:func:`compile_kernel` returns the jitted function (``cache=True``, like :mod:`.monte_carlo_kernel`)
after a warm-up call on tiny inputs, so that compilation is paid at the estimator's construction.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Optional

import numba
import numpy as np

#: ``kind`` codes of a pair: 0 .. HERMITE - 1 Poisson series (the degree is in ``degree``),
#: HERMITE Gauss–Hermite (node table row in ``degree``), ANISOTROPIC the vectorised anisotropic kernel.
SERIES = 0
HERMITE = 1
ANISOTROPIC = 2


def _list_anisotropic(xs, order, ys, step, mx, my, reach, kind, radius, ex, ey, s1, s2, sigmas, a_m1, a_m2,
                      a_pair, a_col):  # pragma: no cover - compiled
    """List the surviving entries of the anisotropic pairs: offsets ``a_m1``, ``a_m2`` of the mean from the
    disc on the minor / major axis, pair, rollout (in pair order); returns their number.

    ``xs`` [T, K] rollout x sorted per step, ``order`` [T, K] the rollout of each sorted slot, ``ys``
    [T, K] rollout y in the same (sorted) order; per pair g (sorted by step): ``step``, mean ``mx, my``, ``reach`` =
    r + k σ_major, ``kind``, ``radius``, minor axis ``ex, ey`` and stds ``s1, s2``.
    """
    count = 0
    for g in range(step.shape[0]):
        if kind[g] != ANISOTROPIC:
            continue
        t = step[g]
        big = reach[g]
        big2 = big * big
        cx, cy = mx[g], my[g]
        row = xs[t]
        r = radius[g]
        a1, a2 = s1[g], s2[g]
        lim1, lim2 = r + sigmas * a1, r + sigmas * a2
        for j in range(np.searchsorted(row, cx - big), np.searchsorted(row, cx + big)):
            ox = row[j] - cx
            oy = ys[t, j] - cy
            d2 = ox * ox + oy * oy
            if d2 >= big2:
                continue
            k = order[t, j]
            m1 = -(ox * ex[g] + oy * ey[g])
            m2 = -(oy * ex[g] - ox * ey[g])
            if abs(m1) >= lim1 or abs(m2) >= lim2:
                continue
            if d2 > r * r:  # the half-plane bound with the variance along the offset
                gap = math.sqrt(d2) - r
                if gap * gap * d2 >= sigmas * sigmas * (m1 * m1 * a1 * a1 + m2 * m2 * a2 * a2):
                    continue
            a_m1[count] = m1
            a_m2[count] = m2
            a_pair[count] = g
            a_col[count] = k
            count += 1
    return count


def _accumulate(xs, order, ys, step, mx, my, reach, kind, degree, coef, var, radius, max_mu, h_node, h_weight,
                h_count, weight, agent, a_mass, a_pair, a_col, n_a, acc, joint,
                per_agent):  # pragma: no cover - compiled
    """Per step: the isotropic pairs' surviving entries (series or Hermite) and the listed anisotropic
    masses ``a_mass`` [n_a] added per (agent, rollout) into ``acc`` [N_o, K], then the joint CP
    ``joint`` [T, K] = 1 − Π_o (1 − clamp(P^o)); ``per_agent`` [T, N_o, K] receives P^o when it has
    T rows. Returns the isotropic entries evaluated.

    ``coef`` [G, D + 1] holds P(n+1, y) / n! (plain Horner in μ: no division in the chain); ``degree``
    the series degree or the Hermite table row; ``var`` the isotropic variance.
    """
    count = 0
    sqrt2 = math.sqrt(2.0)
    n_steps, k_total = joint.shape
    n_agents = acc.shape[0]
    buf_mu = np.empty(k_total)
    buf_acc = np.empty(k_total)
    buf_col = np.empty(k_total, dtype=np.int64)
    g = 0
    a = 0
    n_pairs = step.shape[0]
    for t in range(n_steps):
        acc[:, :] = 0.0
        while g < n_pairs and step[g] == t:
            kd = kind[g]
            if kd == ANISOTROPIC:
                g += 1
                continue
            big = reach[g]
            big2 = big * big
            cx, cy = mx[g], my[g]
            row = xs[t]
            n_buf = 0
            for j in range(np.searchsorted(row, cx - big), np.searchsorted(row, cx + big)):
                ox = row[j] - cx
                oy = ys[t, j] - cy
                d2 = ox * ox + oy * oy
                if d2 < big2:
                    buf_mu[n_buf] = d2
                    buf_col[n_buf] = order[t, j]
                    n_buf += 1
            count += n_buf
            w = weight[g]
            o = agent[g]
            if kd == SERIES:
                # Horner over the buffer term by term: independent chains (vectorised, no latency chain).
                scale = 0.5 / var[g]
                n = degree[g]
                top = coef[g, n]
                for e in range(n_buf):
                    mu = buf_mu[e] * scale
                    buf_mu[e] = mu if mu < max_mu else max_mu
                    buf_acc[e] = top
                for m in range(n - 1, -1, -1):
                    c = coef[g, m]
                    for e in range(n_buf):
                        buf_acc[e] = buf_acc[e] * buf_mu[e] + c
                for e in range(n_buf):
                    acc[o, buf_col[e]] += w * buf_acc[e] * math.exp(-buf_mu[e])
            else:
                r = radius[g]
                s = math.sqrt(var[g])
                inv = 1.0 / (s * sqrt2)
                h = degree[g]
                for e in range(n_buf):
                    scaled = math.sqrt(buf_mu[e]) * inv
                    total = 0.0
                    for i in range(h_count[h]):
                        v = sqrt2 * h_node[h, i] * s
                        rest = r * r - v * v
                        chord = math.sqrt(rest if rest > 0.0 else 0.0) * inv
                        total += 0.5 * h_weight[h, i] * (math.erf(chord - scaled) + math.erf(chord + scaled))
                    acc[o, buf_col[e]] += w * total
            g += 1
        while a < n_a and step[a_pair[a]] == t:
            p = a_pair[a]
            acc[agent[p], a_col[a]] += weight[p] * a_mass[a]
            a += 1
        for k in range(k_total):
            survival = 1.0
            for o in range(n_agents):
                v = acc[o, k]
                v = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
                survival *= 1.0 - v
            v = 1.0 - survival
            joint[t, k] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
        if per_agent.shape[0] == n_steps:
            per_agent[t] = acc
    return count


def _series_table(y, degree, kind, inv_factorials, coef):  # pragma: no cover - compiled
    """``coef[g, n]`` = P(n+1, y_g) / n! = Pr(Pois(y_g) ≥ n+1) / n! for n = 0 .. ``degree[g]`` of every series
    pair g (the coefficients of :func:`_accumulate`'s Horner chain; the Poisson pmf by its recursion
    p_m = p_{m−1} y / m, the same values as :func:`.disc_mass.series_coefficients` to ~1e-15)."""
    for g in range(y.shape[0]):
        if kind[g] != SERIES:
            continue
        value = y[g]
        pmf = math.exp(-value)
        cdf = pmf
        tail = 1.0 - cdf
        coef[g, 0] = (tail if tail > 0.0 else 0.0) * inv_factorials[0]
        for m in range(1, degree[g] + 1):
            pmf *= value / m
            cdf += pmf
            tail = 1.0 - cdf
            coef[g, m] = (tail if tail > 0.0 else 0.0) * inv_factorials[m]


def _sort_rows(qx, qy, order, xs, ys):  # pragma: no cover - compiled
    """Each step's rollouts sorted by x: ``order`` [T, K] the rollout of each sorted slot, ``xs`` / ``ys`` [T, K]
    their x / y in that order. Step 0 by a full argsort, each later step by insertion sort from the previous
    step's order (rollouts move little per step, so that is nearly linear in K)."""
    n_steps, k_total = qx.shape
    if n_steps == 0:
        return
    first = np.argsort(qx[0])
    for j in range(k_total):
        order[0, j] = first[j]
    for t in range(1, n_steps):
        for j in range(k_total):
            order[t, j] = order[t - 1, j]
        row = qx[t]
        for j in range(1, k_total):
            k = order[t, j]
            x = row[k]
            i = j - 1
            while i >= 0 and row[order[t, i]] > x:
                order[t, i + 1] = order[t, i]
                i -= 1
            order[t, i + 1] = k
    for t in range(n_steps):
        for j in range(k_total):
            k = order[t, j]
            xs[t, j] = qx[t, k]
            ys[t, j] = qy[t, k]


class Kernels(NamedTuple):
    """The jitted functions of this module, by name."""

    list_anisotropic: Callable[..., int]
    accumulate: Callable[..., int]
    series_table: Callable[..., None]
    sort_rows: Callable[..., None]


_KERNELS: Optional[Kernels] = None


def _jit(cache: bool) -> Kernels:
    jit = numba.njit(cache=cache, nogil=True, fastmath=False)
    return Kernels(jit(_list_anisotropic), jit(_accumulate), jit(_series_table), jit(_sort_rows))


def _warm_up(kernels: Kernels) -> None:
    """One call of each on tiny inputs of the production types, every kind once (compiles, or loads the cache)."""
    listing, accumulate, series, sort_rows = kernels
    grid = np.array([[0.3, 0.1, 0.2], [0.1, 0.3, 0.2]])
    sort_rows(grid, grid.copy(), np.zeros((2, 3), dtype=np.int64), np.zeros((2, 3)), np.zeros((2, 3)))
    series(np.full(3, 0.5), np.array([2, 0, 0], dtype=np.int64), np.array([SERIES, HERMITE, ANISOTROPIC],
                                                                           dtype=np.int64),
           np.ones(3), np.zeros((3, 3)))
    xs = np.zeros((1, 1))
    order = np.zeros((1, 1), dtype=np.int64)
    g = 3
    f = np.full(g, 0.1)
    i = np.zeros(g, dtype=np.int64)
    kind = np.array([SERIES, HERMITE, ANISOTROPIC], dtype=np.int64)
    buf = np.zeros(g)
    n_a = listing(xs, order, xs.copy(), i, f, f.copy(), np.full(g, 2.0), kind, np.full(g, 0.5), np.ones(g),
                  np.zeros(g), f.copy(), f.copy(), 6.0, buf, buf.copy(), i.copy(), i.copy())
    nodes = np.zeros((1, 4))
    accumulate(xs, order, xs.copy(), i, f, f.copy(), np.full(g, 2.0), kind, np.array([2, 0, 0], dtype=np.int64),
               np.full((g, 3), 0.5), f.copy(), np.full(g, 0.5), 85.0, nodes, nodes.copy(),
               np.array([4], dtype=np.int64), np.ones(g), i.copy(), buf.copy(), i.copy(), i.copy(), n_a,
               np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1, 1)))
    accumulate(xs, order, xs.copy(), i, f, f.copy(), np.full(g, 2.0), kind, np.array([2, 0, 0], dtype=np.int64),
               np.full((g, 3), 0.5), f.copy(), np.full(g, 0.5), 85.0, nodes, nodes.copy(),
               np.array([4], dtype=np.int64), np.ones(g), i.copy(), buf.copy(), i.copy(), i.copy(), n_a,
               np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((0, 0, 0)))


def compile_kernel() -> Kernels:
    """``(list_anisotropic, accumulate, series_table, sort_rows)`` jitted, compiled (or loaded from the cache)
    and warmed up once per process. Raises ``ImportError`` / numba errors when numba cannot compile here (the
    caller falls back to torch)."""
    global _KERNELS
    if _KERNELS is None:
        try:
            kernels = _jit(cache=True)
            _warm_up(kernels)
        except (RuntimeError, OSError):
            kernels = _jit(cache=False)
            _warm_up(kernels)
        _KERNELS = kernels
    return _KERNELS
