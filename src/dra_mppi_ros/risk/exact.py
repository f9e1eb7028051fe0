"""``exact``: the true joint CP under independence, 1 − Π_o (1 − P^o), P^o = Σ_i φ_i Pr(‖δ_i − q‖ ≤ r).

Every (step, mode) pair is classified once per call:

- isotropic (Σ = s² I to 1e-6 relative) → the Poisson series (y = r²/2s² < 16) bucketed by the
  Horner degree its y needs, or Gauss–Hermite for sharper modes (see :mod:`.disc_mass`); both are
  evaluated densely over the K rollouts (no branching, ~10–40 flops per rollout and pair);
- anisotropic → the rotated 1-D Gauss–Legendre kernel, evaluated only for the (rollout, pair)
  combinations whose disc can hold more than ~1e-9 of the mode (|m₁| < r + 6σ₁ and |m₂| < r + 6σ₂ in
  the mode's eigenbasis), in chunks.

Error: < 1e-6 absolute per agent in float32 (~1e-7 in float64), plus the float32 rounding of the
inputs' differences. Cost on one CPU thread, K = 400, T = 20: see ``scripts/benchmark_risk``.
"""

from __future__ import annotations

from typing import Optional, Union

import torch

from dra_mppi_ros.risk import disc_mass
from dra_mppi_ros.risk.estimator import RiskEstimator
from dra_mppi_ros.risk.inputs import MIN_STD, MixtureInputs

#: Relative tolerance under which a covariance counts as isotropic.
ISOTROPY_TOLERANCE = 1e-6
#: A (step, mode) pair is skipped when its mean is farther than r + REACH_SIGMAS σ_major from every
#: rollout of its step (its mass in any disc is then below 1e-10).
REACH_SIGMAS = 7.0


class ExactEstimator(RiskEstimator):
    """Exact joint CP (see module docstring). ``chunk`` bounds the anisotropic kernel's batch."""

    name = "exact"

    def __init__(self, device: Optional[Union[str, torch.device]] = None,
                 dtype: torch.dtype = torch.float32, chunk: int = 2048) -> None:
        super().__init__(device, dtype)
        if chunk < 1:
            raise ValueError("chunk must be positive")
        self.chunk = int(chunk)

    def agent_probabilities(self, inputs: MixtureInputs) -> torch.Tensor:
        """Per-agent collision probability P^o [K, T, N_o]."""
        return self.step_agent_probabilities(inputs).permute(2, 0, 1)

    def step_agent_probabilities(self, inputs: MixtureInputs) -> torch.Tensor:
        """Per-agent collision probability laid out [T, N_o, K] (the kernels' layout)."""
        q, mu, cov = inputs.positions, inputs.means, inputs.covariances
        k, steps, n_q, n_o = inputs.num_rollouts, inputs.horizon, inputs.num_modes, inputs.num_agents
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

        # Pairs that no rollout of their step can reach (the mean farther than r + 7 σ_major from the
        # rollouts' bounding box: mass below 1e-10) are skipped.
        low, high = q.amin(dim=0), q.amax(dim=0)  # [T, 2]
        flat_mean = mean_tq.reshape(-1, 2)
        gap = (torch.maximum(low[step_index] - flat_mean, flat_mean - high[step_index])
               .clamp_min(0.0).pow(2).sum(-1))
        half_trace = 0.5 * trace
        major_var = half_trace + torch.sqrt((0.5 * (a - c)) ** 2 + b * b)
        reach = radius + REACH_SIGMAS * major_var.clamp_min(MIN_STD**2).sqrt()
        near = gap < reach * reach
        iso_idx = torch.nonzero(near & isotropic).reshape(-1)
        if iso_idx.numel():
            step = step_index[iso_idx]
            dx = q_tk[0].index_select(0, step).sub_(flat_mean[iso_idx, 0, None])
            dy = q_tk[1].index_select(0, step).sub_(flat_mean[iso_idx, 1, None])
            d2 = torch.addcmul(dx.mul_(dx), dy, dy)  # [G_iso, K]
            keep = d2.amin(dim=1) < reach[iso_idx] ** 2
            if not bool(keep.all()):
                d2, iso_idx = d2[keep], iso_idx[keep]
            variance = half_trace[iso_idx].clamp_min(MIN_STD**2)
            r_iso = radius[iso_idx]
            y = r_iso * r_iso / (2.0 * variance)
            self._isotropic(result, d2, variance, y, r_iso, weight[iso_idx], target[iso_idx])
        aniso = near & ~isotropic
        if bool(aniso.any()):
            self._anisotropic(result, q_tk, flat_mean, cov_tq, step_index, radius, weight, target, aniso)
        return result.reshape(steps, n_o, k)

    def joint_probability(self, inputs: MixtureInputs) -> torch.Tensor:
        per_agent = self.step_agent_probabilities(inputs).clamp_(0.0, 1.0)
        survival = (1.0 - per_agent).prod(dim=1)  # [T, K]
        return (1.0 - survival).clamp_(0.0, 1.0).t().contiguous()

    @staticmethod
    def _isotropic(result: torch.Tensor, d2: torch.Tensor, variance: torch.Tensor, y: torch.Tensor,
                   radius: torch.Tensor, weight: torch.Tensor, target: torch.Tensor) -> None:
        """Add the isotropic pairs' weighted masses to ``result`` [T * N_o, K]; ``d2`` [G, K] squared
        distances, the other arguments [G] per pair."""
        remaining = torch.ones_like(y, dtype=torch.bool)
        for degree, max_y in disc_mass.SERIES_BUCKETS:
            band = remaining & (y <= min(max_y, disc_mass.SERIES_MAX_Y))
            remaining &= ~band
            idx = torch.nonzero(band).reshape(-1)
            if idx.numel() == 0:
                continue
            coefficients = disc_mass.series_coefficients(y[idx], degree)
            mu = d2.index_select(0, idx).mul_((0.5 / variance[idx])[:, None]).clamp_max_(disc_mass.SERIES_MAX_MU)
            mass = disc_mass.isotropic_mass_series(mu, coefficients)
            result.index_add_(0, target[idx], mass.mul_(weight[idx, None]))
        for min_y, nodes in disc_mass.HERMITE_NODES:
            band = remaining & (y >= min_y)
            remaining &= ~band
            idx = torch.nonzero(band).reshape(-1)
            if idx.numel() == 0:
                continue
            distance = d2.index_select(0, idx).sqrt_()
            mass = disc_mass.isotropic_mass_hermite(distance, variance[idx, None].sqrt(),
                                                    radius[idx, None], nodes)
            result.index_add_(0, target[idx], mass.mul_(weight[idx, None]))
        if bool(remaining.any()):
            raise RuntimeError("isotropic pairs left without a kernel (bucket table inconsistent)")

    def _anisotropic(self, result: torch.Tensor, q_tk: torch.Tensor, means: torch.Tensor,
                     covariances: torch.Tensor, step_index: torch.Tensor, radius: torch.Tensor,
                     weight: torch.Tensor, target: torch.Tensor, selected: torch.Tensor) -> None:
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
        reach1 = (r + disc_mass.WINDOW_SIGMAS * minor_std)[:, None]
        reach2 = (r + disc_mass.WINDOW_SIGMAS * major_std)[:, None]
        near = (m1.abs() < reach1) & (m2.abs() < reach2)
        pairs = torch.nonzero(near)
        flat = result.view(-1)
        for start in range(0, pairs.shape[0], self.chunk):
            rows, cols = pairs[start:start + self.chunk].unbind(1)
            mass = disc_mass.anisotropic_mass(m1[rows, cols], m2[rows, cols], minor_std[rows],
                                              major_std[rows], r[rows])
            group = idx[rows]
            flat.index_add_(0, target[group] * k + cols, mass * weight[group])
