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
from dra_mppi_ros.risk.inputs import MIN_STD, MixtureInputs, combine_agents

#: Relative tolerance under which a covariance counts as isotropic.
ISOTROPY_TOLERANCE = 1e-6


class ExactEstimator(RiskEstimator):
    """Exact joint CP (see module docstring). ``chunk`` bounds the anisotropic kernel's batch."""

    name = "exact"

    def __init__(self, device: Optional[Union[str, torch.device]] = None,
                 dtype: torch.dtype = torch.float32, chunk: int = 16384) -> None:
        super().__init__(device, dtype)
        if chunk < 1:
            raise ValueError("chunk must be positive")
        self.chunk = int(chunk)

    def agent_probabilities(self, inputs: MixtureInputs) -> torch.Tensor:
        """Per-agent collision probability P^o [K, T, N_o]."""
        q, mu, cov = inputs.positions, inputs.means, inputs.covariances
        k, steps, n_q, n_o = inputs.num_rollouts, inputs.horizon, inputs.num_modes, inputs.num_agents
        # Pairs g = t * Q + i (step t, active mode i), laid out like d2 [K, T, Q].
        mean_tq = mu.transpose(0, 1)  # [T, Q, 2]
        cov_tq = cov.transpose(0, 1)  # [T, Q, 2, 2]
        a, b, c = cov_tq[..., 0, 0], cov_tq[..., 0, 1], cov_tq[..., 1, 1]
        trace = a + c
        isotropic = ((a - c).abs() <= ISOTROPY_TOLERANCE * trace) & (b.abs() <= ISOTROPY_TOLERANCE * trace)
        isotropic = isotropic.reshape(-1)
        radius = inputs.radius[None, :].expand(steps, n_q).reshape(-1)
        weight = inputs.weights[None, :].expand(steps, n_q).reshape(-1)
        step_index = torch.arange(steps, device=q.device)[:, None].expand(steps, n_q).reshape(-1)
        target = step_index * n_o + inputs.agent[None, :].expand(steps, n_q).reshape(-1)
        result = torch.zeros(k, steps * n_o, dtype=q.dtype, device=q.device)

        if bool(isotropic.any()):
            diff = q[:, :, None, :] - mean_tq[None]
            d2 = (diff * diff).sum(-1).reshape(k, steps * n_q)
            variance = (0.5 * trace).reshape(-1).clamp_min(MIN_STD**2)
            y = radius * radius / (2.0 * variance)
            self._isotropic(result, d2, variance, y, radius, weight, target, isotropic)
        if not bool(isotropic.all()):
            self._anisotropic(result, inputs, mean_tq.reshape(-1, 2), cov_tq.reshape(-1, 2, 2),
                              radius, weight, target, ~isotropic)
        return result.reshape(k, steps, n_o)

    def joint_probability(self, inputs: MixtureInputs) -> torch.Tensor:
        return combine_agents(self.agent_probabilities(inputs))

    @staticmethod
    def _isotropic(result: torch.Tensor, d2: torch.Tensor, variance: torch.Tensor, y: torch.Tensor,
                   radius: torch.Tensor, weight: torch.Tensor, target: torch.Tensor,
                   isotropic: torch.Tensor) -> None:
        remaining = isotropic.clone()
        for degree, max_y in disc_mass.SERIES_BUCKETS:
            band = remaining & (y <= min(max_y, disc_mass.SERIES_MAX_Y))
            remaining &= ~band
            idx = torch.nonzero(band).reshape(-1)
            if idx.numel() == 0:
                continue
            coefficients = disc_mass.series_coefficients(y[idx], degree)
            mu = d2.index_select(1, idx) * (0.5 / variance[idx])
            mass = disc_mass.isotropic_mass_series(mu, coefficients)
            result.index_add_(1, target[idx], mass * weight[idx])
        for min_y, nodes in disc_mass.HERMITE_NODES:
            band = remaining & (y >= min_y)
            remaining &= ~band
            idx = torch.nonzero(band).reshape(-1)
            if idx.numel() == 0:
                continue
            distance = d2.index_select(1, idx).sqrt()
            mass = disc_mass.isotropic_mass_hermite(distance, variance[idx].sqrt(), radius[idx], nodes)
            result.index_add_(1, target[idx], mass * weight[idx])
        if bool(remaining.any()):
            raise RuntimeError("isotropic pairs left without a kernel (bucket table inconsistent)")

    def _anisotropic(self, result: torch.Tensor, inputs: MixtureInputs, means: torch.Tensor,
                     covariances: torch.Tensor, radius: torch.Tensor, weight: torch.Tensor,
                     target: torch.Tensor, selected: torch.Tensor) -> None:
        q = inputs.positions
        steps, n_q, n_o = inputs.horizon, inputs.num_modes, inputs.num_agents
        idx = torch.nonzero(selected).reshape(-1)
        minor_axis, minor_std, major_std = disc_mass.principal_axes(covariances[idx], MIN_STD)
        step = idx // n_q
        offset = means[idx][None, :, :] - q[:, step, :]  # [K, G_a, 2] mean relative to the disc
        m1 = (offset * minor_axis[None]).sum(-1)
        m2 = offset[..., 1] * minor_axis[None, :, 0] - offset[..., 0] * minor_axis[None, :, 1]
        r = radius[idx]
        near = (m1.abs() < r + disc_mass.WINDOW_SIGMAS * minor_std) & (
            m2.abs() < r + disc_mass.WINDOW_SIGMAS * major_std)
        pairs = torch.nonzero(near)
        flat = result.view(-1)
        for start in range(0, pairs.shape[0], self.chunk):
            rows, cols = pairs[start:start + self.chunk].unbind(1)
            mass = disc_mass.anisotropic_mass(m1[rows, cols], m2[rows, cols], minor_std[cols],
                                              major_std[cols], r[cols])
            group = idx[cols]
            flat.index_add_(0, rows * (steps * n_o) + target[group], mass * weight[group])
