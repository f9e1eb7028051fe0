"""``grid``: the joint CP on a per-step regular grid, bilinearly interpolated at the rollouts.

Per step t a grid of spacing h_t is laid over the sampling rectangle; only the corners of the cells
that hold a rollout are evaluated. At each such node the per-agent disc mass of any Gaussian mixture
(isotropic or not, any number of modes) is computed with the ``exact`` kernels, combined into
1 − Π_o (1 − P^o) on the grid, and every rollout reads the bilinear interpolation of its cell's four
corners.

**Error.** Bilinear interpolation errs by at most h²/8 · max|∇²P|; the joint CP varies on the scale of
the prediction's standard deviation s (|∂²P| ≲ 0.25 / s² across a disc edge), so the error is
≲ 0.03 (h/s)². The spacing follows the sharpest mode at each step, h_t = clamp(``spacing_ratio`` ·
s_min,t, ``min_spacing``, ``max_spacing``); the default ratio 0.25 bounds the error by ~2e-3 and the
measured misclassification of P̂ > σ against ``exact`` (``scripts/risk_accuracy``) stays below 0.2 %.

**Cost.** The number of evaluated nodes per step is at most 4 K and at most the grid's node count;
it is independent of K once the rollouts fill the grid (large K, GPU). With K = 400 fanned out over
metres it is typically *not* cheaper than ``exact`` on a CPU — use it for large K or for a fixed
cost per step.
"""

from __future__ import annotations

from typing import Optional, Union

import torch

from dra_mppi_ros.risk.disc_mass import principal_axes
from dra_mppi_ros.risk.estimator import RiskEstimator
from dra_mppi_ros.risk.exact import ExactEstimator
from dra_mppi_ros.risk.inputs import MIN_STD, MixtureInputs


class GridEstimator(RiskEstimator):
    """Per-step grid + bilinear interpolation (see module docstring)."""

    name = "grid"

    def __init__(self, device: Optional[Union[str, torch.device]] = None,
                 dtype: torch.dtype = torch.float32, spacing_ratio: float = 0.25,
                 min_spacing: float = 0.01, max_spacing: float = 0.25) -> None:
        super().__init__(device, dtype)
        if not (spacing_ratio > 0 and 0 < min_spacing <= max_spacing):
            raise ValueError("need spacing_ratio > 0 and 0 < min_spacing <= max_spacing")
        self.spacing_ratio = float(spacing_ratio)
        self.min_spacing = float(min_spacing)
        self.max_spacing = float(max_spacing)
        self._exact = ExactEstimator(device, dtype)

    def spacing(self, inputs: MixtureInputs) -> torch.Tensor:
        """Grid spacing per step [T] from the sharpest mode at that step."""
        _, minor_std, _ = principal_axes(inputs.covariances, MIN_STD)  # [Q, T]
        return (self.spacing_ratio * minor_std.amin(dim=0)).clamp(self.min_spacing, self.max_spacing)

    def joint_probability(self, inputs: MixtureInputs) -> torch.Tensor:
        q = inputs.positions
        k, steps = inputs.num_rollouts, inputs.horizon
        device = q.device
        h = self.spacing(inputs)  # [T]
        low = q.amin(dim=0)  # [T, 2]
        scaled = (q - low[None]) / h[None, :, None]  # [K, T, 2] in cells
        cell = torch.floor(scaled)
        frac = scaled - cell
        cell = cell.long()
        rows = int(cell[..., 1].max().item()) + 2  # node rows per step (cell + 1)
        corner_offsets = torch.tensor([[0, 0], [1, 0], [0, 1], [1, 1]], device=device)
        corners = cell[:, :, None, :] + corner_offsets  # [K, T, 4, 2]
        step = torch.arange(steps, device=device)[None, :, None]
        span = int((corners[..., 0].max().item() + 1) * rows)
        node_id = step * span + corners[..., 0] * rows + corners[..., 1]  # [K, T, 4]
        unique, inverse = torch.unique(node_id.reshape(-1), return_inverse=True)
        node_step = torch.div(unique, span, rounding_mode="floor")
        counts = torch.bincount(node_step, minlength=steps)
        first = torch.cumsum(counts, 0) - counts
        rank = torch.arange(unique.numel(), device=device) - first[node_step]
        width = int(counts.max().item())
        local = unique - node_step * span
        node_xy = torch.stack((torch.div(local, rows, rounding_mode="floor"), local % rows), dim=-1)
        node_pos = low[node_step] + node_xy.to(q.dtype) * h[node_step, None]  # [U, 2]
        # Nodes laid out [width, T, 2] (padded with each step's first node) for the exact kernels.
        nodes = node_pos[first].unsqueeze(0).repeat(width, 1, 1)
        nodes[rank, node_step] = node_pos
        node_inputs = MixtureInputs(
            positions=nodes, means=inputs.means, covariances=inputs.covariances,
            weights=inputs.weights, agent=inputs.agent, radius=inputs.radius,
            agent_radius=inputs.agent_radius, num_agents=inputs.num_agents, origin=inputs.origin)
        node_joint = self._exact.joint_probability(node_inputs)  # [width, T]
        value = node_joint.t().reshape(-1)[node_step * width + rank]  # [U]
        corner_value = value[inverse].view(k, steps, 4)
        fx, fy = frac[..., 0], frac[..., 1]
        weights = torch.stack(((1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy), dim=-1)
        return (corner_value * weights).sum(-1).clamp_(0.0, 1.0)
