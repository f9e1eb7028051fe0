"""``exact``: the true joint CP under independence, 1 − Π_o (1 − P^o), P^o = Σ_i φ_i Pr(‖δ_i − q‖ ≤ r).

Culling first (:func:`cull_sigmas` proves the bound): a (step, mode) pair whose mean is r + k σ_major or
more from the bounding box of its step's rollouts is dropped whole, and of the rest only the (rollout,
step, mode) entries that can hold more than Φ̄(k) of the mode are evaluated (k ≈ 6–6.8, chosen so that
the joint CP of every (rollout, step) changes by at most :data:`CULL_TOLERANCE` = 1e-9). In a crowd
most entries are farther apart than that and contribute nothing; ``stats`` counts what survives. The
surviving entries of every (step, mode) pair are classified once per call:

- isotropic (Σ = s² I to 1e-6 relative) → the Poisson series (y = r²/2s² < 16) bucketed by the
  Horner degree its y needs, or Gauss–Hermite for sharper modes (see :mod:`.disc_mass`), evaluated on
  the flat list of entries with d < r + k s (one batched kernel per bucket);
- anisotropic → the rotated 1-D Gauss–Legendre kernel, evaluated only for the entries with
  |m₁| < r + kσ₁ and |m₂| < r + kσ₂ in the mode's eigenbasis, in chunks.

``cull=False`` evaluates every entry (the reference of the culling tests; in float32 far entries then
carry the kernels' rounding noise, ~1e-8, which culling removes).

Error: < 1e-6 absolute per agent in float32 (~1e-7 in float64), plus the float32 rounding of the
inputs' differences. Cost on one CPU thread, K = 400, T = 20: see ``scripts/benchmark_risk``.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable, Dict, Optional, Tuple, Union

import numpy as np
import torch

from dra_mppi_ros.risk import disc_mass
from dra_mppi_ros.risk.estimator import RiskEstimator
from dra_mppi_ros.risk.inputs import MIN_STD, MixtureInputs

#: Relative tolerance under which a covariance counts as isotropic.
ISOTROPY_TOLERANCE = 1e-6
#: Largest change of the joint CP of any (rollout, step) that culling may cause (see :func:`cull_sigmas`).
CULL_TOLERANCE = 1e-9

_LOG = logging.getLogger(__name__)

_CULL_SIGMAS: Dict[int, float] = {}


def normal_tail(x: float) -> float:
    """Φ̄(x) = Pr(Z ≥ x) for a standard normal Z (float64)."""
    return 0.5 * math.erfc(x / math.sqrt(2.0))


def cull_sigmas(num_agents: int, tolerance: float = CULL_TOLERANCE) -> float:
    """The k of the culling test: the smallest k (to 1e-6) with ``num_agents`` · Φ̄(k) ≤ ``tolerance``.

    The bound. For a mode N(μ, Σ) and the disc of radius r centred at q with d = ‖q − μ‖ > r, every
    point z of the disc has u·(z − μ) ≥ d − r for the unit vector u = (q − μ)/d, so the disc lies in a
    half-plane and its mass is at most Pr(uᵀ(δ − μ) ≥ d − r) = Φ̄((d − r)/σ_u), σ_u² = uᵀΣu ≤ λ_max(Σ).
    Likewise, if the disc lies beyond r + k σ_i from μ along a principal axis i (|m_i| ≥ r + k σ_i), its
    mass is at most Φ̄(k). So a (rollout, step, mode) entry is skipped only when d ≥ r + k σ_major
    (isotropic modes, and whole (step, mode) pairs against the rollouts' bounding box, whose distance
    bounds every rollout's from below) or |m_i| ≥ r + k σ_i on a principal axis (anisotropic modes):
    its mass is ≤ Φ̄(k), its weighted contribution to its agent's P^o ≤ φ_i Φ̄(k) with Σ_i φ_i = 1, so
    each P^o drops by at most Φ̄(k), and the joint CP 1 − Π_o (1 − P^o), 1-Lipschitz in each P^o,
    by at most N_o Φ̄(k) ≤ ``tolerance``. E.g. k = 6.0 for one agent, 6.65 for 48, 6.76 for 96.
    """
    n = max(int(num_agents), 1)
    if n not in _CULL_SIGMAS:
        lo, hi = 0.0, 40.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if n * normal_tail(mid) <= tolerance:
                hi = mid
            else:
                lo = mid
        _CULL_SIGMAS[n] = hi
    return _CULL_SIGMAS[n]


_KERNEL_STATE: Dict[str, Any] = {}
_KERNEL_SERIES, _KERNEL_HERMITE, _KERNEL_ANISOTROPIC = 0, 1, 2
#: (degree, largest y) of each series bucket, capped at SERIES_MAX_Y.
_BUCKET_LIMITS = tuple((degree, min(max_y, disc_mass.SERIES_MAX_Y)) for degree, max_y in disc_mass.SERIES_BUCKETS)


def cpu_kernel() -> Optional[Callable[..., Tuple[int, int]]]:
    """The compiled CPU kernel of :mod:`.exact_kernel` (compiled once per process, at the first estimator's
    construction), or None when numba is not importable or cannot compile here (then the torch path runs)."""
    if "kernel" not in _KERNEL_STATE:
        try:
            from dra_mppi_ros.risk.exact_kernel import compile_kernel

            _KERNEL_STATE["kernel"] = compile_kernel()
        except Exception as error:  # ImportError, or any numba compilation failure
            _LOG.debug("exact: numba kernel unavailable (%s: %s); using the torch path", type(error).__name__, error)
            _KERNEL_STATE["kernel"] = None
    return _KERNEL_STATE["kernel"]


def _tables() -> Tuple[np.ndarray, ...]:
    """Gauss–Hermite tables of the kernel: nodes and weights [rows, n] and the node count of each row."""
    if "tables" not in _KERNEL_STATE:
        rows = [disc_mass._half_hermite(nodes) for _, nodes in disc_mass.HERMITE_NODES]
        width = max(len(x) for x, _ in rows)
        h_node = np.zeros((len(rows), width))
        h_weight = np.zeros((len(rows), width))
        for i, (x, w) in enumerate(rows):
            h_node[i, :len(x)], h_weight[i, :len(w)] = x, w
        counts = np.array([len(x) for x, _ in rows], dtype=np.int64)
        _KERNEL_STATE["tables"] = (h_node, h_weight, counts)
    return _KERNEL_STATE["tables"]


class ExactEstimator(RiskEstimator):
    """Exact joint CP (see module docstring). ``chunk`` bounds the anisotropic kernel's batch; ``cull=False``
    evaluates every (rollout, step, mode) entry (the reference culling is tested against).

    After each call ``stats`` holds ``candidates`` (K · T · Q entries), ``pairs_near`` ((step, mode)
    pairs within reach of the rollouts' bounding box) and ``evaluated`` (entries the kernels ran on).
    """

    name = "exact"

    def __init__(self, device: Optional[Union[str, torch.device]] = None,
                 dtype: torch.dtype = torch.float32, chunk: int = 2048, cull: bool = True) -> None:
        super().__init__(device, dtype)
        if chunk < 1:
            raise ValueError("chunk must be positive")
        self.chunk = int(chunk)
        self.cull = bool(cull)
        self.stats: Dict[str, int] = {"candidates": 0, "pairs_near": 0, "evaluated": 0}
        on_cpu = self.device is None or self.device.type == "cpu"
        self._kernel = cpu_kernel() if on_cpu and self.cull else None

    def agent_probabilities(self, inputs: MixtureInputs) -> torch.Tensor:
        """Per-agent collision probability P^o [K, T, N_o]."""
        return self.step_agent_probabilities(inputs).permute(2, 0, 1)

    def step_agent_probabilities(self, inputs: MixtureInputs) -> torch.Tensor:
        """Per-agent collision probability laid out [T, N_o, K] (the kernels' layout)."""
        q, mu, cov = inputs.positions, inputs.means, inputs.covariances
        k, steps, n_q, n_o = inputs.num_rollouts, inputs.horizon, inputs.num_modes, inputs.num_agents
        sigmas = cull_sigmas(n_o) if self.cull else math.inf
        # Pairs g = t * Q + i (step t, active mode i); every kernel works on [pairs, K].
        mean_tq = mu.transpose(0, 1)  # [T, Q, 2]
        cov_tq = cov.transpose(0, 1).reshape(steps * n_q, 2, 2)
        a, b, c = cov_tq[:, 0, 0], cov_tq[:, 0, 1], cov_tq[:, 1, 1]
        trace = a + c
        isotropic = ((a - c).abs() <= ISOTROPY_TOLERANCE * trace) & (b.abs() <= ISOTROPY_TOLERANCE * trace)
        radius = inputs.radius.repeat(steps)
        weight = inputs.weights.repeat(steps)
        step_index = torch.arange(steps, device=q.device).repeat_interleave(n_q)
        target = step_index * n_o + inputs.agent.repeat(steps)
        result = torch.zeros(steps * n_o, k, dtype=q.dtype, device=q.device)
        q_tk = q.permute(2, 1, 0)  # [2, T, K]
        flat_mean = mean_tq.reshape(-1, 2)
        stats = {"candidates": k * steps * n_q, "pairs_near": steps * n_q, "evaluated": 0}

        if self.cull:
            # (step, mode) pairs that no rollout of their step can reach: the mean is r + k σ_major or more
            # from the rollouts' bounding box, hence from every disc (see cull_sigmas).
            low, high = q.amin(dim=0), q.amax(dim=0)  # [T, 2]
            gap = (torch.maximum(low[step_index] - flat_mean, flat_mean - high[step_index])
                   .clamp_min(0.0).pow(2).sum(-1))
            major_var = 0.5 * trace + torch.sqrt((0.5 * (a - c)) ** 2 + b * b)
            reach = radius + sigmas * major_var.clamp_min(MIN_STD**2).sqrt()
            near = gap < reach * reach
            stats["pairs_near"] = int(near.sum())
        else:
            near = torch.ones_like(isotropic)
        if self._kernel is not None and q.device.type == "cpu":
            stats["evaluated"] = self._kernel_entries(result, q, flat_mean, cov_tq, isotropic, step_index, radius,
                                                      weight, target, near, sigmas)
            self.stats = stats
            return result.reshape(steps, n_o, k)
        iso_idx = torch.nonzero(near & isotropic).reshape(-1)
        if iso_idx.numel():
            stats["evaluated"] += self._isotropic(result, q_tk, flat_mean, 0.5 * trace, step_index, radius, weight,
                                                  target, iso_idx, sigmas)
        aniso = near & ~isotropic
        if bool(aniso.any()):
            stats["evaluated"] += self._anisotropic(result, q_tk, flat_mean, cov_tq, step_index, radius, weight,
                                                    target, aniso, sigmas)
        self.stats = stats
        return result.reshape(steps, n_o, k)

    def joint_probability(self, inputs: MixtureInputs) -> torch.Tensor:
        per_agent = self.step_agent_probabilities(inputs).clamp_(0.0, 1.0)
        survival = (1.0 - per_agent).prod(dim=1)  # [T, K]
        return (1.0 - survival).clamp_(0.0, 1.0).t().contiguous()

    def _kernel_entries(self, result: torch.Tensor, q: torch.Tensor, means: torch.Tensor, cov: torch.Tensor,
                        isotropic: torch.Tensor, step_index: torch.Tensor, radius: torch.Tensor, weight: torch.Tensor,
                        target: torch.Tensor, near: torch.Tensor, sigmas: float) -> int:
        """The compiled path (:mod:`.exact_kernel`, float64): fills ``result`` [T N_o, K], returns the
        number of entries evaluated."""
        idx = torch.nonzero(near).reshape(-1)
        if idx.numel() == 0:
            return 0
        q64 = q.detach().to(torch.float64).numpy()
        qx = np.ascontiguousarray(q64[:, :, 0].T)  # [T, K]
        qy = np.ascontiguousarray(q64[:, :, 1].T)
        order = np.argsort(qx, axis=1, kind="stable")
        xs = np.ascontiguousarray(np.take_along_axis(qx, order, axis=1))
        sel = idx.numpy()
        mu = means.detach().to(torch.float64).numpy()[sel]
        cv = cov.detach().to(torch.float64).numpy()[sel]
        a, b, c = cv[:, 0, 0], cv[:, 0, 1], cv[:, 1, 1]
        iso = isotropic.numpy()[sel]
        r = radius.detach().to(torch.float64).numpy()[sel]
        floor = MIN_STD**2
        half_trace = 0.5 * (a + c)
        spread = np.sqrt((0.5 * (a - c)) ** 2 + b * b)
        var = np.maximum(half_trace, floor)
        minor_std = np.sqrt(np.maximum(half_trace - spread, floor))
        major_std = np.sqrt(np.maximum(half_trace + spread, floor))
        angle = 0.5 * np.arctan2(2.0 * b, a - c)
        ex, ey = -np.sin(angle), np.cos(angle)
        y = r * r / (2.0 * var)
        kind = np.full(sel.size, _KERNEL_ANISOTROPIC, dtype=np.int64)
        degree = np.zeros(sel.size, dtype=np.int64)
        series = iso & (y <= disc_mass.SERIES_MAX_Y)
        remaining = series.copy()
        for bucket_degree, max_y in _BUCKET_LIMITS:
            band = remaining & (y <= max_y)
            degree[band] = bucket_degree
            remaining &= ~band
        kind[series] = _KERNEL_SERIES
        left = iso & ~series
        for row, (min_y, _) in enumerate(disc_mass.HERMITE_NODES):
            band = left & (y >= min_y)
            degree[band] = row
            kind[band] = _KERNEL_HERMITE
            left &= ~band
        if bool(left.any()):
            raise RuntimeError("isotropic pairs left without a kernel (bucket table inconsistent)")
        max_degree = disc_mass.SERIES_DEGREES[-1]
        coef = np.zeros((sel.size, max_degree + 1))
        if bool(series.any()):
            coef[series] = disc_mass.series_coefficients(torch.from_numpy(y[series]), max_degree)[:, :, 0].numpy().T
        if bool(series.any()):
            # P(n+1, y) / n!: the kernel's Horner chain then needs no division.
            coef[series] *= np.exp(-np.cumsum(np.log(np.maximum(np.arange(max_degree + 1), 1.0))))[None, :]
        reach = r + sigmas * np.where(iso, np.sqrt(var), major_std)
        out = np.zeros(result.shape)
        aniso = kind == _KERNEL_ANISOTROPIC
        capacity = int(aniso.sum()) * int(q.shape[0])
        a_m1, a_m2 = np.empty(capacity), np.empty(capacity)
        a_pair, a_col = np.empty(capacity, dtype=np.int64), np.empty(capacity, dtype=np.int64)
        w64 = weight.detach().to(torch.float64).numpy()[sel]
        h_node, h_weight, h_count = _tables()
        count, count_a = self._kernel(xs, order, qy, step_index.numpy()[sel], np.ascontiguousarray(mu[:, 0]),
                                      np.ascontiguousarray(mu[:, 1]), reach, kind, degree, coef, var, r, ex, ey,
                                      minor_std, major_std, float(sigmas), disc_mass.SERIES_MAX_MU, h_node, h_weight,
                                      h_count, w64, target.numpy()[sel], out, a_m1, a_m2, a_pair, a_col)
        total = torch.from_numpy(out)
        if count_a:
            pair = torch.from_numpy(a_pair[:count_a])
            dtype = result.dtype
            mass = disc_mass.anisotropic_mass(torch.from_numpy(a_m1[:count_a]).to(dtype),
                                              torch.from_numpy(a_m2[:count_a]).to(dtype),
                                              torch.from_numpy(minor_std).to(dtype)[pair],
                                              torch.from_numpy(major_std).to(dtype)[pair],
                                              torch.from_numpy(r).to(dtype)[pair])
            cols = torch.from_numpy(a_col[:count_a])
            flat_target = torch.from_numpy(target.numpy()[sel])[pair] * total.shape[1] + cols
            total.view(-1).index_add_(0, flat_target, mass.to(torch.float64).mul_(torch.from_numpy(w64)[pair]))
        result.copy_(total)
        return int(count) + int(count_a)

    @staticmethod
    def _isotropic(result: torch.Tensor, q_tk: torch.Tensor, means: torch.Tensor, half_trace: torch.Tensor,
                   step_index: torch.Tensor, radius: torch.Tensor, weight: torch.Tensor, target: torch.Tensor,
                   idx: torch.Tensor, sigmas: float) -> int:
        """Add the isotropic pairs ``idx``' weighted masses to ``result`` [T * N_o, K], evaluated only at the
        (pair, rollout) entries closer than r + ``sigmas`` s (all of them when ``sigmas`` is inf); returns
        the number of entries evaluated. The other arguments are [G] per pair (``q_tk`` [2, T, K])."""
        k = q_tk.shape[2]
        variance = half_trace[idx].clamp_min(MIN_STD**2)
        r_all = radius[idx]
        y_all = r_all * r_all / (2.0 * variance)
        # Kernel of each pair: series buckets by degree, then Hermite node counts; pairs ordered by kernel so
        # that each kernel's entries are one contiguous run.
        kernel = torch.full_like(idx, -1)
        bounds = []
        for number, (_, max_y) in enumerate(disc_mass.SERIES_BUCKETS):
            bounds.append(("series", number))
            kernel[(kernel < 0) & (y_all <= min(max_y, disc_mass.SERIES_MAX_Y))] = len(bounds) - 1
        for number, (min_y, _) in enumerate(disc_mass.HERMITE_NODES):
            bounds.append(("hermite", number))
            kernel[(kernel < 0) & (y_all >= min_y)] = len(bounds) - 1
        if bool((kernel < 0).any()):
            raise RuntimeError("isotropic pairs left without a kernel (bucket table inconsistent)")
        kernel, order = torch.sort(kernel, stable=True)
        idx, variance, r_all, y_all = idx[order], variance[order], r_all[order], y_all[order]
        step = step_index[idx]
        dx = q_tk[0].index_select(0, step).sub_(means[idx, 0, None])
        dy = q_tk[1].index_select(0, step).sub_(means[idx, 1, None])
        d2 = torch.addcmul(dx.mul_(dx), dy, dy)  # [G_iso, K]
        if math.isinf(sigmas):
            entries = torch.arange(d2.numel(), device=d2.device)
        else:
            reach = r_all + sigmas * variance.sqrt()
            entries = torch.nonzero((d2 < (reach * reach)[:, None]).view(-1)).reshape(-1)
        if entries.numel() == 0:
            return 0
        rows = torch.div(entries, k, rounding_mode="floor")
        cols = entries - rows * k
        d2e = d2.view(-1)[entries]
        runs = torch.searchsorted(kernel, torch.arange(len(bounds) + 1, device=kernel.device))
        pair_runs = runs.tolist()
        entry_runs = torch.searchsorted(rows, runs).tolist()
        flat = result.view(-1)
        for number, (kind, which) in enumerate(bounds):
            e0, e1 = entry_runs[number], entry_runs[number + 1]
            if e1 <= e0:
                continue
            p0 = pair_runs[number]
            local = rows[e0:e1]
            if kind == "series":
                degree = disc_mass.SERIES_BUCKETS[which][0]
                coefficients = disc_mass.series_coefficients(y_all[p0:pair_runs[number + 1]], degree)[:, :, 0]
                coefficients = coefficients[:, local - p0]  # [N + 1, E]
                mu = d2e[e0:e1].mul_(0.5 / variance[local]).clamp_max_(disc_mass.SERIES_MAX_MU)
                mass = disc_mass.isotropic_mass_series(mu, coefficients)
            else:
                mass = disc_mass.isotropic_mass_hermite(d2e[e0:e1].sqrt_(), variance[local].sqrt(), r_all[local],
                                                        disc_mass.HERMITE_NODES[which][1])
            flat.index_add_(0, target[idx[local]] * k + cols[e0:e1], mass.mul_(weight[idx[local]]))
        return int(entries.numel())

    def _anisotropic(self, result: torch.Tensor, q_tk: torch.Tensor, means: torch.Tensor,
                     covariances: torch.Tensor, step_index: torch.Tensor, radius: torch.Tensor,
                     weight: torch.Tensor, target: torch.Tensor, selected: torch.Tensor, sigmas: float) -> int:
        k = q_tk.shape[2]
        idx = torch.nonzero(selected).reshape(-1)
        minor_axis, minor_std, major_std = disc_mass.principal_axes(covariances[idx], MIN_STD)
        step = step_index[idx]
        # Mean relative to each rollout's disc, on the minor / major axis: [G_a, K].
        ox = means[idx, 0, None] - q_tk[0, step]
        oy = means[idx, 1, None] - q_tk[1, step]
        ex, ey = minor_axis[:, 0, None], minor_axis[:, 1, None]
        m1 = ox * ex + oy * ey
        m2 = oy * ex - ox * ey
        r = radius[idx]
        if math.isinf(sigmas):
            pairs = torch.nonzero(torch.ones_like(m1, dtype=torch.bool))
        else:
            # The disc lies beyond r + k σ on one principal axis: mass <= Φ̄(k) (see cull_sigmas).
            reach1 = (r + sigmas * minor_std)[:, None]
            reach2 = (r + sigmas * major_std)[:, None]
            pairs = torch.nonzero((m1.abs() < reach1) & (m2.abs() < reach2))
        flat = result.view(-1)
        for start in range(0, pairs.shape[0], self.chunk):
            rows, cols = pairs[start:start + self.chunk].unbind(1)
            mass = disc_mass.anisotropic_mass(m1[rows, cols], m2[rows, cols], minor_std[rows],
                                              major_std[rows], r[rows])
            group = idx[rows]
            flat.index_add_(0, target[group] * k + cols, mass * weight[group])
        return int(pairs.shape[0])
