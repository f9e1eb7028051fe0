"""Compiled (numba) CPU kernel of the ``exact`` estimator: every surviving (rollout, step, mode) entry's
weighted disc mass, accumulated per (step, agent, rollout), in one fused loop (float64 throughout).

Same culling bound as the torch path (:func:`.exact.cull_sigmas`); the kernels are series that float64 makes
cheap and exact, in P(k+1, y) = Pr(Pois(y) ≥ k+1) with y = r²/2σ_min² ≤ :data:`.exact.COMPILED_SERIES_MAX_Y`
(100), each pair with its own degree N for a truncation bound P(N+2, y) < :data:`.exact.COMPILED_SERIES_TOLERANCE`
(1e-10) whatever the offset:

- isotropic modes: the noncentral χ² CDF, Σ_k Pois(k; μ) P(k+1, y), by Horner in ν = d²/r² with coefficients
  scaled so that no factorial underflows, times e^{−μ} (:func:`_exp_neg`, plain arithmetic that vectorises;
  the torch path stops the series at y = 16 and uses Gauss–Hermite, whose erf calls cost ~20× a term);
- anisotropic modes: Ruben's series (Ann. Math. Stat. 33, 1962; Kotz, Johnson & Boyd 1967) for the quadratic
  form σ₁²(Z₁+δ₁)² + σ₂²(Z₂+δ₂)² ≤ r² with β = σ₁² (the minor variance): P = Σ_k c_k P(k+1, r²/2σ₁²), the
  mixture weights c_k ≥ 0 (Σ c_k = 1) from c₀ = (σ₁/σ₂) e^{−(δ₁²+δ₂²)/2} and a recursion that is O(1) per term
  in two dimensions, evaluated for a pair's entries in lockstep (it vectorises); no quadrature, no erf.

Sharper modes (y > 100) use Gauss–Hermite (isotropic) or the adaptive rules of
:func:`.disc_mass.anisotropic_mass`, run vectorised in torch on the entries :func:`_list_anisotropic` lists.

No [pairs, K] temporaries: the rollouts of each step are binned by x once per call (:func:`_bin_rows`, a
counting sort), each (step, mode) pair within reach of the step's bounding box (:func:`_near_pairs`) visits
only the bins its reach overlaps (:func:`_window`), and an entry is evaluated only when its distance passes
the bound; the per-agent sums and the survival
product touch only the rollouts an agent reached, so the cost follows the surviving entries, not
T · N_o · K. No allocation inside the loop.

:func:`compile_kernel` returns the jitted functions (``cache=True``, like :mod:`.monte_carlo_kernel`)
after a warm-up call on tiny inputs, so that compilation is paid at the estimator's construction.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Optional

import numba
import numpy as np

from dra_mppi_ros.jit import compile_cached

#: ``kind`` codes of a pair: 0 .. HERMITE - 1 Poisson series (the degree is in ``degree``),
#: HERMITE Gauss–Hermite (node table row in ``degree``), ANISOTROPIC the vectorised anisotropic kernel.
SERIES = 0
HERMITE = 1
ANISOTROPIC = 2
#: Anisotropic modes whose minor axis is not sharp (y₁ = r²/2σ₁² ≤ the series limit): Ruben's series, in the loop.
ANISOTROPIC_SERIES = 3


def _window(starts, low, scale, x0, x1):  # pragma: no cover - compiled (inlined)
    """Slots [j0, j1) of one step's binned rollouts (:func:`_bin_rows`) that hold every rollout with x0 ≤ x ≤ x1
    (whole bins: a superset, the distance test follows). The bin of x is ⌊(x − low) · scale⌋, monotone in x in
    floating point too, so no rollout in range is missed."""
    nb = starts.shape[0] - 1
    if scale == 0.0:  # every rollout of the step has x = low
        if x0 <= low <= x1:
            return starts[0], starts[nb]
        return 0, 0
    f0 = (x0 - low) * scale
    f1 = (x1 - low) * scale
    if f1 < 0.0 or f0 > nb:
        return 0, 0
    b0 = int(f0) if f0 > 0.0 else 0
    b1 = int(f1) if f1 < nb else nb - 1
    if b0 > nb - 1:
        b0 = nb - 1
    return starts[b0], starts[b1 + 1]


_WINDOW = numba.njit(inline="always", cache=True)(_window)


def _bin_rows(q, order, xs, ys, starts, low, scale, box):  # pragma: no cover - compiled
    """Per step t of the rollouts ``q`` [K, T, 2]: the bounding box ``box[t]`` = (x_min, x_max, y_min, y_max), and
    the rollouts in ``B`` = ``starts.shape[1] − 1`` bins of x over [x_min, x_max] by a counting sort (stable in
    the rollout index, O(K + B)): ``order[t]`` the rollout of each slot, ``xs[t]`` / ``ys[t]`` its x / y,
    ``starts[t, b]`` the first slot of bin b (``starts[t, B]`` = K), bin = ⌊(x − ``low[t]``) · ``scale[t]``⌋."""
    k_total, n_steps = q.shape[0], q.shape[1]
    nb = starts.shape[1] - 1
    counts = np.empty(nb, dtype=np.int64)
    bins = np.empty(k_total, dtype=np.int64)
    for t in range(n_steps):
        x_min = x_max = q[0, t, 0]
        y_min = y_max = q[0, t, 1]
        for k in range(1, k_total):
            x, y = q[k, t, 0], q[k, t, 1]
            x_min = x if x < x_min else x_min
            x_max = x if x > x_max else x_max
            y_min = y if y < y_min else y_min
            y_max = y if y > y_max else y_max
        box[t, 0], box[t, 1], box[t, 2], box[t, 3] = x_min, x_max, y_min, y_max
        width = x_max - x_min
        sc = nb / width if width > 0.0 else 0.0
        low[t], scale[t] = x_min, sc
        for b in range(nb):
            counts[b] = 0
        for k in range(k_total):
            b = int((q[k, t, 0] - x_min) * sc)
            b = b if b < nb else nb - 1
            bins[k] = b
            counts[b] += 1
        total = 0
        for b in range(nb):
            starts[t, b] = total
            total += counts[b]
            counts[b] = starts[t, b]
        starts[t, nb] = total
        for k in range(k_total):
            j = counts[bins[k]]
            counts[bins[k]] += 1
            order[t, j] = k
            xs[t, j] = q[k, t, 0]
            ys[t, j] = q[k, t, 1]


def _near_pairs(box, means, reach, near):  # pragma: no cover - compiled
    """The (step, mode) pairs g = t · Q + i whose mean ``means[i, t]`` ([Q, T, 2]) is within ``reach[g]`` of step t's
    bounding box ``box[t]`` (the others reach no rollout: see :func:`.exact.cull_sigmas`), in g order, into
    ``near``; returns their number."""
    n_q, n_steps = means.shape[0], means.shape[1]
    count = 0
    for t in range(n_steps):
        for i in range(n_q):
            g = t * n_q + i
            mx, my = means[i, t, 0], means[i, t, 1]
            gx = box[t, 0] - mx
            gx = mx - box[t, 1] if mx - box[t, 1] > gx else gx
            gx = gx if gx > 0.0 else 0.0
            gy = box[t, 2] - my
            gy = my - box[t, 3] if my - box[t, 3] > gy else gy
            gy = gy if gy > 0.0 else 0.0
            if gx * gx + gy * gy < reach[g] * reach[g]:
                near[count] = g
                count += 1
    return count


def _anisotropic_entry(ox, oy, ux, uy, r, a1, a2, sigmas, big2):  # pragma: no cover - compiled (inlined)
    """The culling test of one anisotropic entry (see :func:`.exact.cull_sigmas`), branch-free so that a loop over
    rollouts vectorises: the mean's offsets ``(m1, m2)`` from the disc on the minor / major axis (``(ux, uy)`` the
    minor axis, ``(ox, oy)`` the disc centre relative to the mean, stds ``a1 ≤ a2``), and whether the entry is
    kept: within the reach (d² < ``big2``), inside r + kσᵢ on both axes, and not beyond the half-plane bound with
    the variance along the offset."""
    d2 = ox * ox + oy * oy
    m1 = -(ox * ux + oy * uy)
    m2 = -(oy * ux - ox * uy)
    rr = r * r
    gap = math.sqrt(d2 if d2 > rr else rr) - r
    inside = (d2 < big2) & (abs(m1) < r + sigmas * a1) & (abs(m2) < r + sigmas * a2)
    plane = (d2 > rr) & (gap * gap * d2 >= sigmas * sigmas * (m1 * m1 * a1 * a1 + m2 * m2 * a2 * a2))
    return m1, m2, inside and not plane


_ANISOTROPIC_ENTRY = numba.njit(inline="always", cache=True)(_anisotropic_entry)


def _list_anisotropic(xs, order, ys, starts, low, scale, near, n_near, means, reach, kind, radius, ex, ey, s1, s2,
                      sigmas, a_m1, a_m2, a_pair, a_col):  # pragma: no cover - compiled
    """List the surviving entries of the anisotropic pairs among ``near[:n_near]``: offsets ``a_m1``, ``a_m2`` of
    the mean from the disc on the minor / major axis, pair, rollout (in pair order); returns their number.

    Rollouts binned per step as :func:`_bin_rows` leaves them; per pair g = t · Q + i: mean ``means[i, t]``,
    ``reach`` = r + k σ_major, ``kind``, ``radius``, minor axis ``ex, ey`` and stds ``s1, s2``.
    """
    n_q = means.shape[0]
    count = 0
    for p in range(n_near):
        g = near[p]
        if kind[g] != ANISOTROPIC:
            continue
        t, i = g // n_q, g % n_q
        big = reach[g]
        big2 = big * big
        cx, cy = means[i, t, 0], means[i, t, 1]
        r = radius[g]
        a1, a2 = s1[g], s2[g]
        ux, uy = ex[g], ey[g]
        j0, j1 = _WINDOW(starts[t], low[t], scale[t], cx - big, cx + big)
        for j in range(j0, j1):
            m1, m2, keep = _ANISOTROPIC_ENTRY(xs[t, j] - cx, ys[t, j] - cy, ux, uy, r, a1, a2, sigmas, big2)
            if not keep:
                continue
            a_m1[count] = m1
            a_m2[count] = m2
            a_pair[count] = g
            a_col[count] = order[t, j]
            count += 1
    return count


def _exp_neg(x):  # pragma: no cover - compiled (inlined)
    """e^{−x} for 0 ≤ x ≤ 500 (:data:`.exact.COMPILED_MAX_MU`), as plain arithmetic that vectorises (libm's exp
    does not, and cost a fifth of the loop): the Taylor polynomial of degree 12 at u = x / 2048 ≤ 0.25, squared
    11 times. Relative error below 3e-13 on [0, 500] (truncation u¹³/13! · 2048, rounding ~2048 ulp)."""
    u = -x * (1.0 / 2048.0)
    p = 1.0 / 479001600.0
    p = p * u + 1.0 / 39916800.0
    p = p * u + 1.0 / 3628800.0
    p = p * u + 1.0 / 362880.0
    p = p * u + 1.0 / 40320.0
    p = p * u + 1.0 / 5040.0
    p = p * u + 1.0 / 720.0
    p = p * u + 1.0 / 120.0
    p = p * u + 1.0 / 24.0
    p = p * u + 1.0 / 6.0
    p = p * u + 0.5
    p = p * u + 1.0
    p = p * u + 1.0
    for _ in range(11):
        p = p * p
    return p


#: The jitted, inlined :func:`_exp_neg` that :func:`_accumulate` calls.
_EXP_NEG = numba.njit(inline="always", cache=True)(_exp_neg)


def _scatter(values, columns, count, row, mark, stamp, cols, n_cols):  # pragma: no cover - compiled (inlined)
    """Add ``values[:count]`` to the current agent's ``row`` at ``columns``, listing each rollout the agent touches
    for the first time (``mark`` ≠ ``stamp``) in ``cols``; returns the new length of ``cols``."""
    for e in range(count):
        c = columns[e]
        if mark[c] != stamp:
            mark[c] = stamp
            cols[n_cols] = c
            n_cols += 1
        row[c] += values[e]
    return n_cols


_SCATTER = numba.njit(inline="always", cache=True)(_scatter)


def _accumulate(xs, order, ys, starts, low, scale, near, n_near, means, reach, kind, degree, offset, coef, filled,
                y, var, inv_y, radius, ex, ey, s1, s2, sigmas, max_mu, h_node, h_weight, h_count, weight, agent, a_mass,
                a_pair, a_col, n_a, joint, per_agent):  # pragma: no cover - compiled
    """Per step, over the pairs ``near[:n_near]`` (g = t · Q + i, in g order, mean ``means[i, t]``; rollouts binned
    as :func:`_bin_rows` leaves them): every pair's surviving entries (isotropic: the series or Hermite,
    evaluated here; anisotropic: the listed masses ``a_mass`` [n_a]) summed per rollout into the agent's P^o, and
    each agent folded into the survival Π_o (1 − clamp(P^o)) of the rollouts it touched once its last pair is done
    (the pairs of one agent are contiguous within a step); then ``joint`` [T, K] = 1 − survival. ``per_agent``
    [T, N_o, K] (zeros) receives P^o when it has T rows. Returns the isotropic entries evaluated.

    Work is proportional to the surviving entries, not to T · N_o · K: the touched rollouts of the current
    agent are listed (``cols``, stamped in ``mark``) and only they are folded and reset. The candidate
    list is branch-free (every rollout in the x window is written, the count advances when within reach).

    Series pairs: ``coef[offset[g] + n]`` = P(n+1, y) yⁿ / n!, a polynomial in ν = μ / y = d² / r² (no
    factorial underflows at high degree), times e^{−μ}, μ = d² / 2 s² clamped at ``max_mu``; filled the first
    time a rollout comes within reach (``filled[g]``), so that pairs no rollout reaches cost nothing.
    """
    count = 0
    sqrt2 = math.sqrt(2.0)
    n_steps, k_total = joint.shape
    keep_agents = per_agent.shape[0] == n_steps
    buf_mu = np.empty(k_total)
    buf_nu = np.empty(k_total)
    buf_acc = np.empty(k_total)
    buf_prev = np.empty(k_total)
    win_a = np.empty(k_total)
    win_b = np.empty(k_total)
    win_k = np.empty(k_total, dtype=np.int64)
    buf_s = np.empty(k_total)
    buf_t = np.empty(k_total)
    buf_col = np.empty(k_total, dtype=np.int64)
    row = np.zeros(k_total)
    mark = np.full(k_total, -1, dtype=np.int64)
    cols = np.empty(k_total, dtype=np.int64)
    survival = np.empty(k_total)
    stamp = 0
    n_cols = 0
    n_q = means.shape[0]
    p = 0
    a = 0
    for t in range(n_steps):
        for k in range(k_total):
            survival[k] = 1.0
        xrow = xs[t]
        yrow = ys[t]
        orow = order[t]
        current = -1
        while True:
            last = p >= n_near or near[p] // n_q != t
            g = -1 if last else near[p]
            if last or agent[g] != current:
                for e in range(n_cols):  # fold the finished agent into the survival of its rollouts
                    c = cols[e]
                    v = row[c]
                    if keep_agents:
                        per_agent[t, current, c] = v
                    v = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
                    survival[c] *= 1.0 - v
                    row[c] = 0.0
                n_cols = 0
                stamp += 1
                if last:
                    break
                current = agent[g]
            kd = kind[g]
            w = weight[g]
            if kd == ANISOTROPIC:
                while a < n_a and a_pair[a] == g:
                    c = a_col[a]
                    if mark[c] != stamp:
                        mark[c] = stamp
                        cols[n_cols] = c
                        n_cols += 1
                    row[c] += w * a_mass[a]
                    a += 1
                p += 1
                continue
            big = reach[g]
            big2 = big * big
            i = g % n_q
            cx, cy = means[i, t, 0], means[i, t, 1]
            n_buf = 0
            j0, j1 = _WINDOW(starts[t], low[t], scale[t], cx - big, cx + big)
            if kd == ANISOTROPIC_SERIES:
                r = radius[g]
                a1, a2 = s1[g], s2[g]
                ux, uy = ex[g], ey[g]
                inv1, inv2 = 1.0 / (a1 * a1), 1.0 / (a2 * a2)
                for j in range(j0, j1):  # the culling test over the window (vectorises), then compressed
                    q = j - j0
                    m1, m2, keep = _ANISOTROPIC_ENTRY(xrow[j] - cx, yrow[j] - cy, ux, uy, r, a1, a2, sigmas, big2)
                    win_a[q] = m1 * m1 * inv1
                    win_b[q] = m2 * m2 * inv2
                    win_k[q] = 1 if keep else 0
                for q in range(j1 - j0):
                    buf_mu[n_buf] = win_a[q]  # δ₁²
                    buf_nu[n_buf] = win_b[q]  # δ₂²
                    buf_col[n_buf] = orow[j0 + q]
                    n_buf += win_k[q]
                count += n_buf
                if n_buf == 0:
                    p += 1
                    continue
                base = offset[g]
                n = degree[g]
                if not filled[g]:
                    _FILL_SERIES(y[g], n, coef, base, False)
                    filled[g] = True
                # Ruben's series: P = Σ_k c_k P(k+1, y₁) with 2k c_k = S_k + δ₂²(1−ρ) T_k + δ₁² c_{k−1},
                # S_k = Σ_{j<k} ρ^{k−j} c_j, T_k = Σ_{j<k} (k−j) ρ^{k−j−1} c_j (O(1) per term), ρ = 1 − σ₁²/σ₂².
                rho = 1.0 - a1 * a1 * inv2
                rest = 1.0 - rho
                ratio = a1 / a2
                tail0 = coef[base]
                for e in range(n_buf):
                    # δ₁² + δ₂² ≥ 2 max_mu puts the disc ≥ 22σᵢ away on an axis (σ₁ ≥ r/14 here): mass < 1e-16.
                    half = 0.5 * (buf_mu[e] + buf_nu[e])
                    c0 = ratio * _EXP_NEG(half) if half < max_mu else 0.0
                    buf_prev[e] = c0
                    buf_acc[e] = c0 * tail0
                    buf_s[e] = 0.0
                    buf_t[e] = 0.0
                    buf_nu[e] *= rest
                for m in range(1, n + 1):
                    tail = coef[base + m]
                    inv2m = 0.5 / m
                    for e in range(n_buf):
                        prev = buf_prev[e]
                        s_old = buf_s[e]
                        t_new = rho * buf_t[e] + s_old + prev
                        s_new = rho * (s_old + prev)
                        c = (s_new + buf_nu[e] * t_new + buf_mu[e] * prev) * inv2m
                        buf_t[e] = t_new
                        buf_s[e] = s_new
                        buf_prev[e] = c
                        buf_acc[e] += c * tail
                for e in range(n_buf):
                    buf_acc[e] *= w
                n_cols = _SCATTER(buf_acc, buf_col, n_buf, row, mark, stamp, cols, n_cols)
                p += 1
                continue
            for j in range(j0, j1):
                ox = xrow[j] - cx
                oy = yrow[j] - cy
                d2 = ox * ox + oy * oy
                buf_mu[n_buf] = d2
                buf_col[n_buf] = orow[j]
                n_buf += 1 if d2 < big2 else 0
            count += n_buf
            if n_buf == 0:
                p += 1
                continue
            if kd == SERIES:
                to_mu = 0.5 / var[g]
                to_nu = inv_y[g]
                base = offset[g]
                n = degree[g]
                if not filled[g]:  # first rollout within reach of this pair (the table is kept per prediction)
                    _FILL_SERIES(y[g], n, coef, base, True)
                    filled[g] = True
                top = coef[base + n]
                for e in range(n_buf):
                    mu = buf_mu[e] * to_mu
                    mu = mu if mu < max_mu else max_mu
                    buf_mu[e] = mu
                    buf_nu[e] = mu * to_nu
                    buf_acc[e] = top
                for m in range(n - 1, -1, -1):
                    cf = coef[base + m]
                    for e in range(n_buf):
                        buf_acc[e] = buf_acc[e] * buf_nu[e] + cf
                for e in range(n_buf):
                    buf_acc[e] *= w * _EXP_NEG(buf_mu[e])
            else:
                r = radius[g]
                s = math.sqrt(var[g])
                inv = 1.0 / (s * sqrt2)
                h = degree[g]
                for e in range(n_buf):
                    scaled = math.sqrt(buf_mu[e]) * inv
                    total = 0.0
                    for node in range(h_count[h]):
                        v = sqrt2 * h_node[h, node] * s
                        rest = r * r - v * v
                        chord = math.sqrt(rest if rest > 0.0 else 0.0) * inv
                        total += 0.5 * h_weight[h, node] * (math.erf(chord - scaled) + math.erf(chord + scaled))
                    buf_acc[e] = w * total
            n_cols = _SCATTER(buf_acc, buf_col, n_buf, row, mark, stamp, cols, n_cols)
            p += 1
        for k in range(k_total):
            v = 1.0 - survival[k]
            joint[t, k] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
    return count


def _poisson_tail(n_plus_2, value):  # pragma: no cover - compiled
    """Pr(Pois(value) ≥ n_plus_2) as 1 − Σ_{m < n_plus_2} pmf(m) (the pmf by its recursion)."""
    pmf = math.exp(-value)
    cdf = pmf
    for m in range(1, n_plus_2):
        pmf *= value / m
        cdf += pmf
    return 1.0 - cdf


def _series_limits(tolerance, max_degree):  # pragma: no cover - compiled
    """``limits[n]``: a y (by bisection, from below) up to which the series truncated after n terms errs below
    ``tolerance`` (Pr(Pois(y) ≥ n + 2) < tolerance), n = 0 .. ``max_degree``; non-decreasing in n. A pair's degree
    is the first n with limits[n] ≥ y (never too few terms)."""
    limits = np.empty(max_degree + 1)
    for n in range(max_degree + 1):
        lo, hi = 0.0, 1000.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if _POISSON_TAIL(n + 2, mid) < tolerance:
                lo = mid
            else:
                hi = mid
        limits[n] = lo if n == 0 or lo > limits[n - 1] else limits[n - 1]
    return limits


def _fill_series(value, n, coef, base, scaled):  # pragma: no cover - compiled (inlined)
    """``coef[base + m]`` for m = 0 .. n, y = ``value``: P(m+1, y) = Pr(Pois(y) ≥ m+1), times yᵐ / m! when
    ``scaled`` (the isotropic series' Horner coefficients; Ruben's series uses the plain tails). The Poisson pmf
    by its recursion p_m = p_{m−1} y / m; yᵐ / m! likewise."""
    pmf = math.exp(-value)
    cdf = pmf
    power = 1.0
    tail = 1.0 - cdf
    coef[base] = tail if tail > 0.0 else 0.0
    for m in range(1, n + 1):
        pmf *= value / m
        cdf += pmf
        if scaled:
            power *= value / m
        tail = 1.0 - cdf
        coef[base + m] = (tail if tail > 0.0 else 0.0) * power


_POISSON_TAIL = numba.njit(cache=True)(_poisson_tail)
_FILL_SERIES = numba.njit(inline="always", cache=True)(_fill_series)


def _pair_table(cov, radius, weight, agent, sigmas, iso_tolerance, floor, max_y, limits, max_degree,
                hermite_min_y):  # pragma: no cover - compiled
    """What the kernels need of every (step, mode) pair g = t · Q + i, from the modes' covariances ``cov``
    [Q, T, 2, 2], combined ``radius``, ``weight`` and ``agent`` [Q] (float64 inside): the kernel kind (isotropic to
    ``iso_tolerance`` relative → SERIES for y = r²/2s² ≤ ``max_y`` else HERMITE, with the first row of
    ``hermite_min_y`` it reaches in ``degree``; anisotropic → ANISOTROPIC_SERIES for y₁ = r²/2σ₁² ≤ ``max_y`` else
    ANISOTROPIC), the series degree (the first n with ``limits[n]`` ≥ y, at most ``max_degree``) and the start of
    its coefficients in one flat array (``offset``; ``total`` of them), the isotropic variance (floored), the
    principal stds (floored), the minor axis, the culling reach r + k σ (σ_major when anisotropic).
    Returns ``(r, var, y, inv_y, reach, minor, major, ex, ey, kind, degree, offset, w, agent, total, n_listed)``,
    ``n_listed`` the ANISOTROPIC pairs (their entries are listed for the torch rules)."""
    n_q, n_steps = cov.shape[0], cov.shape[1]
    n_pairs = n_q * n_steps
    r_out, var_out, y_out, inv_y = np.empty(n_pairs), np.empty(n_pairs), np.empty(n_pairs), np.empty(n_pairs)
    reach, minor_out, major_out = np.empty(n_pairs), np.empty(n_pairs), np.empty(n_pairs)
    ex, ey, w_out = np.empty(n_pairs), np.empty(n_pairs), np.empty(n_pairs)
    kind = np.empty(n_pairs, dtype=np.int64)
    degree = np.zeros(n_pairs, dtype=np.int64)
    offset = np.zeros(n_pairs, dtype=np.int64)
    agent_out = np.empty(n_pairs, dtype=np.int64)
    total = 0
    n_listed = 0
    for t in range(n_steps):
        for i in range(n_q):
            g = t * n_q + i
            a = float(cov[i, t, 0, 0])
            b = float(cov[i, t, 0, 1])
            c = float(cov[i, t, 1, 1])
            r = float(radius[i])
            trace = a + c
            iso = abs(a - c) <= iso_tolerance * trace and abs(b) <= iso_tolerance * trace
            half = 0.5 * trace
            spread = math.sqrt((0.5 * (a - c)) ** 2 + b * b)
            var = half if half > floor else floor
            up, down = half + spread, half - spread
            major = math.sqrt(up if up > floor else floor)
            minor = math.sqrt(down if down > floor else floor)
            angle = 0.5 * math.atan2(2.0 * b, a - c)
            r_out[g], var_out[g], minor_out[g], major_out[g] = r, var, minor, major
            ex[g], ey[g] = -math.sin(angle), math.cos(angle)
            w_out[g], agent_out[g] = float(weight[i]), agent[i]
            if iso:
                reach[g] = r + sigmas * math.sqrt(var)
                y = r * r / (2.0 * var)
                kd = SERIES if y <= max_y else HERMITE
            else:
                reach[g] = r + sigmas * major
                y = r * r / (2.0 * minor * minor)
                kd = ANISOTROPIC_SERIES if y <= max_y else ANISOTROPIC
            y_out[g], inv_y[g] = y, 1.0 / y
            kind[g] = kd
            offset[g] = total
            if kd == SERIES or kd == ANISOTROPIC_SERIES:
                n = np.searchsorted(limits, y)
                n = n if n < max_degree else max_degree
                degree[g] = n
                total += n + 1
            elif kd == HERMITE:
                row = -1
                for h in range(hermite_min_y.shape[0]):
                    if y >= hermite_min_y[h]:
                        row = h
                        break
                degree[g] = row  # -1: no row reaches (the caller raises)
            else:
                n_listed += 1
    return (r_out, var_out, y_out, inv_y, reach, minor_out, major_out, ex, ey, kind, degree, offset, w_out,
            agent_out, total, n_listed)


class Kernels(NamedTuple):
    """The jitted functions of this module, by name."""

    bin_rows: Callable[..., None]
    near_pairs: Callable[..., int]
    list_anisotropic: Callable[..., int]
    accumulate: Callable[..., int]
    series_limits: Callable[..., np.ndarray]
    pair_table: Callable[..., tuple]


_KERNELS: Optional[Kernels] = None


def _jit(cache: bool) -> Kernels:
    jit = numba.njit(cache=cache, nogil=True, fastmath=False)
    return Kernels(jit(_bin_rows), jit(_near_pairs), jit(_list_anisotropic), jit(_accumulate), jit(_series_limits),
                   jit(_pair_table))


def _warm_up(kernels: Kernels) -> None:
    """One call of each on tiny inputs of the production types, every kind once (compiles, or loads the cache)."""
    k_total, n_steps, n_q, bins = 3, 1, 3, 4
    q = np.array([[[0.3, 0.1]], [[0.1, 0.3]], [[0.2, 0.2]]])
    order = np.zeros((n_steps, k_total), dtype=np.int64)
    xs, ys = np.zeros((n_steps, k_total)), np.zeros((n_steps, k_total))
    starts = np.zeros((n_steps, bins + 1), dtype=np.int64)
    low, scale, box = np.zeros(n_steps), np.zeros(n_steps), np.zeros((n_steps, 4))
    kernels.bin_rows(q, order, xs, ys, starts, low, scale, box)
    means = np.full((n_q, n_steps, 2), 0.2)
    reach = np.full(n_q, 2.0)
    near = np.zeros(n_q, dtype=np.int64)
    n_near = kernels.near_pairs(box, means, reach, near)
    kind = np.array([SERIES, HERMITE, ANISOTROPIC], dtype=np.int64)
    kinds = (kind, np.array([ANISOTROPIC_SERIES, HERMITE, ANISOTROPIC], dtype=np.int64))
    limits = kernels.series_limits(1e-10, 8)
    for dtype in (np.float32, np.float64):
        kernels.pair_table(np.tile(np.eye(2, dtype=dtype), (2, 1, 1, 1)), np.full(2, 0.5, dtype=dtype),
                           np.full(2, 0.5, dtype=dtype), np.zeros(2, dtype=np.int64), 6.0, 1e-6, 1e-8, 100.0, limits,
                           8, np.array([24.0, 16.0]))
    degree = np.array([int(np.searchsorted(limits, 0.5)), 0, 0], dtype=np.int64)
    offset = np.zeros(n_q, dtype=np.int64)
    coef = np.empty(int(degree[0]) + 1)
    f = np.full(n_q, 0.1)
    idx = np.zeros(n_q, dtype=np.int64)
    capacity = n_q * k_total
    a_m1, a_m2 = np.zeros(capacity), np.zeros(capacity)
    a_pair, a_col = np.zeros(capacity, dtype=np.int64), np.zeros(capacity, dtype=np.int64)
    n_a = kernels.list_anisotropic(xs, order, ys, starts, low, scale, near, n_near, means, reach, kind,
                                   np.full(n_q, 0.5), np.ones(n_q), np.zeros(n_q), f, f.copy(), 6.0, a_m1, a_m2,
                                   a_pair, a_col)
    nodes = np.zeros((1, 4))
    for per_agent, kind in zip((np.zeros((n_steps, 1, k_total)), np.zeros((0, 0, 0))), kinds):
        kernels.accumulate(xs, order, ys, starts, low, scale, near, n_near, means, reach, kind, degree, offset,
                           coef, np.zeros(n_q, dtype=np.bool_), np.full(n_q, 0.5), f.copy(), np.full(n_q, 2.0),
                           np.full(n_q, 0.5), np.ones(n_q), np.zeros(n_q), f.copy(), f.copy(), 6.0, 500.0, nodes,
                           nodes.copy(),
                           np.array([4], dtype=np.int64), np.ones(n_q), idx, np.zeros(n_a), a_pair, a_col, n_a,
                           np.zeros((n_steps, k_total)), per_agent)


def compile_kernel() -> Kernels:
    """The :class:`Kernels` jitted, compiled (or loaded from the cache)
    and warmed up once per process. Raises ``ImportError`` / numba errors when numba cannot compile here (the
    caller falls back to torch)."""
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = compile_cached(lambda cache: _jit(cache=cache), _warm_up)
    return _KERNELS
