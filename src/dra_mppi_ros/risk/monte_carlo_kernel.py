"""Compiled (numba) CPU kernel of the ``monte_carlo`` estimator: P_joint at the MC points and the
disc averages, for every step of one radius group, in one call (float64 throughout).

Same formulas and the same band/cell structure as the torch path of :mod:`.monte_carlo`:

- **Densities.** Per step and agent, the box that bounds every mode's ellipse
  ``log_norm − ½ dᵀ Σ⁻¹ d ≥ min_exponent`` is mapped to bands and x-cells (one cell of margin);
  only the sorted points there are visited, each mode's exponent is evaluated directly from the
  offset to its mean, and ``exp`` is taken only where the exponent is ≥ ``min_exponent`` (the torch
  path adds e^{min_exponent} ≈ 2e-35 there instead). Then S(x) = Π_o (1 − p_o(x)) and
  P_joint = 1 − S, prefix-summed in the sorted order.
- **Disc sums.** Per rollout and band the inner chord gives a run of cells wholly inside the disc,
  summed from the prefix sums; the points between the inner and the outer chord are tested one by
  one. Steps flagged ``dense`` test every point against every disc instead.

:func:`compile_kernel` returns the jitted function (``cache=True``: the machine code is stored next
to this module, or under ``NUMBA_CACHE_DIR`` / the user cache when that is not writable, and loaded
by later processes; without any writable cache it compiles in memory) after a warm-up call on tiny
inputs, so that the compilation is paid at the estimator's construction.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numba
import numpy as np

from dra_mppi_ros.jit import compile_cached


def _disc_estimates(ux, uy, cell_start, bands, cells, qx, qy, size, modes, agent_start, radius,
                    dense, min_exponent, out):  # pragma: no cover - compiled
    """Fill ``out`` [K, T] with π r² / N_in Σ P_joint 1[in disc] (0 where N_in = 0).

    ``ux``, ``uy`` [N] unit-square points sorted by (band, x); ``cell_start`` [B (C + 1)] the index of
    the first point of each (band, x-cell); ``qx``, ``qy`` [K, T] rollout positions relative to each
    step's rectangle centre; ``size`` [T, 2] rectangle sizes; ``modes`` [T, Q, 6] per step and mode
    (mean x, mean y relative to the centre, precision a00, a01, a11, log(weight / (2π |Σ|^½))),
    modes grouped by agent with agent a's modes at ``agent_start[a] : agent_start[a + 1]``;
    ``dense`` [T] bool.
    """
    n = ux.shape[0]
    rollouts, steps = qx.shape[0], qx.shape[1]
    n_agents = agent_start.shape[0] - 1
    row = cells + 1
    r2 = radius * radius
    area = math.pi * r2
    px = np.empty(n)
    py = np.empty(n)
    joint = np.empty(n)
    prefix = np.empty(n + 1)
    for t in range(steps):
        sx = size[t, 0]
        sy = size[t, 1]
        for j in range(n):
            px[j] = (ux[j] - 0.5) * sx
            py[j] = (uy[j] - 0.5) * sy
            joint[j] = 1.0
        # Survival Π_o (1 − p_o) over each agent's box.
        for a in range(n_agents):
            m0 = agent_start[a]
            m1 = agent_start[a + 1]
            x_lo = math.inf
            x_hi = -math.inf
            y_lo = math.inf
            y_hi = -math.inf
            for m in range(m0, m1):
                limit = 2.0 * (modes[t, m, 5] - min_exponent)
                if limit <= 0.0:
                    continue
                a00 = modes[t, m, 2]
                a01 = modes[t, m, 3]
                a11 = modes[t, m, 4]
                det = a00 * a11 - a01 * a01
                hx = math.sqrt(limit * a11 / det)
                hy = math.sqrt(limit * a00 / det)
                x_lo = min(x_lo, modes[t, m, 0] - hx)
                x_hi = max(x_hi, modes[t, m, 0] + hx)
                y_lo = min(y_lo, modes[t, m, 1] - hy)
                y_hi = max(y_hi, modes[t, m, 1] + hy)
            if x_lo > x_hi:
                continue
            b_lo = int(math.floor(min(max((y_lo / sy + 0.5) * bands, -2.0), bands + 2.0))) - 1
            b_hi = int(math.floor(min(max((y_hi / sy + 0.5) * bands, -2.0), bands + 2.0))) + 1
            c_lo = int(math.floor(min(max((x_lo / sx + 0.5) * cells, -2.0), cells + 2.0))) - 1
            c_hi = int(math.floor(min(max((x_hi / sx + 0.5) * cells, -2.0), cells + 2.0))) + 1
            b_lo = max(b_lo, 0)
            b_hi = min(b_hi, bands - 1)
            c_lo = max(c_lo, 0)
            c_hi = min(c_hi, cells - 1)
            if b_lo > b_hi or c_lo > c_hi:
                continue
            for b in range(b_lo, b_hi + 1):
                j0 = cell_start[b * row + c_lo]
                j1 = cell_start[b * row + c_hi + 1]
                for j in range(j0, j1):
                    density = 0.0
                    for m in range(m0, m1):
                        dx = px[j] - modes[t, m, 0]
                        dy = py[j] - modes[t, m, 1]
                        exponent = modes[t, m, 5] - 0.5 * (modes[t, m, 2] * dx * dx
                                                           + 2.0 * modes[t, m, 3] * dx * dy
                                                           + modes[t, m, 4] * dy * dy)
                        if exponent >= min_exponent:
                            density += math.exp(exponent)
                    joint[j] *= 1.0 - density
        prefix[0] = 0.0
        for j in range(n):
            joint[j] = 1.0 - joint[j]
            prefix[j + 1] = prefix[j] + joint[j]
        if dense[t]:
            for k in range(rollouts):
                x0 = qx[k, t]
                y0 = qy[k, t]
                total = 0.0
                count = 0
                for j in range(n):
                    dx = px[j] - x0
                    dy = py[j] - y0
                    if dx * dx + dy * dy <= r2:
                        total += joint[j]
                        count += 1
                out[k, t] = area * total / count if count > 0 else 0.0
            continue
        half_x = radius / sx * cells
        half_y = radius / sy * bands
        inv_half_y = 1.0 / half_y
        for k in range(rollouts):
            x0 = qx[k, t]
            y0 = qy[k, t]
            cx = (x0 / sx + 0.5) * cells
            cy = (y0 / sy + 0.5) * bands
            first = int(min(max(math.floor(cy - half_y), 0.0), bands - 1.0))
            last = int(min(max(math.floor(cy + half_y), 0.0), bands - 1.0))
            total = 0.0
            count = 0.0
            for b in range(first, last + 1):
                lo = b - cy
                near = max(max(lo, -1.0 - lo), 0.0) * inv_half_y
                far = max(abs(lo), abs(lo + 1.0)) * inv_half_y
                outer = math.sqrt(max(1.0 - near * near, 0.0)) * half_x
                inner = math.sqrt(max(1.0 - far * far, 0.0)) * half_x
                c_a = min(max(math.floor(cx - outer), 0.0), float(cells))
                c_d = min(max(math.ceil(cx + outer), 0.0), float(cells))
                c_b = min(max(math.ceil(cx - inner), c_a), c_d)
                c_c = min(max(math.floor(cx + inner), c_b), c_d)
                base = b * row
                i_a = cell_start[base + int(c_a)]
                i_b = cell_start[base + int(c_b)]
                i_c = cell_start[base + int(c_c)]
                i_d = cell_start[base + int(c_d)]
                total += prefix[i_c] - prefix[i_b]
                count += i_c - i_b
                for j in range(i_a, i_b):  # branch-free: inside/outside is a coin flip here
                    dx = px[j] - x0
                    dy = py[j] - y0
                    inside = 1.0 if dx * dx + dy * dy <= r2 else 0.0
                    total += inside * joint[j]
                    count += inside
                for j in range(i_c, i_d):  # branch-free: inside/outside is a coin flip here
                    dx = px[j] - x0
                    dy = py[j] - y0
                    inside = 1.0 if dx * dx + dy * dy <= r2 else 0.0
                    total += inside * joint[j]
                    count += inside
            out[k, t] = area * total / count if count > 0.0 else 0.0


_KERNEL: Optional[Callable[..., None]] = None


def _jit(cache: bool) -> Callable[..., None]:
    return numba.njit(cache=cache, nogil=True, fastmath=False)(_disc_estimates)


def _warm_up(kernel: Callable[..., None]) -> None:
    """One call on tiny inputs of the production types (compiles, or loads the cache)."""
    unit = np.array([[0.25, 0.25], [0.75, 0.75]])
    cell_start = np.array([0, 1, 1, 2, 2], dtype=np.int64)  # 2 bands × (1 + 1) cell edges
    q = np.zeros((1, 1))
    modes = np.array([[[0.0, 0.0, 1.0, 0.0, 1.0, -1.0]]])
    out = np.empty((1, 1))
    for dense in (False, True):
        kernel(unit[:, 0].copy(), unit[:, 1].copy(), cell_start, 2, 1, q, q.copy(), np.ones((1, 2)), modes,
               np.array([0, 1], dtype=np.int64), 0.5, np.array([dense]), -80.0, out)


def compile_kernel() -> Callable[..., None]:
    """The jitted kernel, compiled (or loaded from the cache) and warmed up once per process.

    Raises ``ImportError`` / numba errors when numba cannot compile here (the caller falls back to
    torch)."""
    global _KERNEL
    if _KERNEL is None:
        _KERNEL = compile_cached(lambda cache: _jit(cache=cache), _warm_up)
    return _KERNEL
