"""Predictions as the planner uses them: sanitised, aligned to the planning steps, on the torch device.

A :class:`~dra_mppi_ros.types.MixturePrediction` made at ``stamp`` gives step ``i`` at
``stamp + (i + 1) * prediction.dt``; the planner needs positions at ``now + t * dt`` for
``t = 1 .. T``. Means are interpolated linearly in time (extrapolated linearly beyond either end:
constant velocity), covariances interpolated and held at the ends. The prediction must already have
passed :func:`dra_mppi_ros.validity.check_prediction` (the planner does that first: dropped agents
removed, repairs applied, unsafe predictions never reach here); agents that cannot come near any
rollout within the horizon are ignored (counted).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np
import torch

from dra_mppi_ros.types import MixturePrediction


@dataclass
class PlanningAgents:
    """Agents aligned to the planner's steps.

    - ``means`` [N, M, T, 2], ``covariances`` [N, M, T, 2, 2], ``weights`` [N, M] (rows sum to 1) torch
    - ``radii`` [N] torch: robot radius + agent radius (the collision distance) [m]
    - ``ids`` [N] numpy; ``dropped``: agents removed for invalid values; ``ignored``: agents out of reach
    - ``age``: ``now - prediction.stamp`` [s], negative when there was no prediction
    """

    means: torch.Tensor
    covariances: torch.Tensor
    weights: torch.Tensor
    radii: torch.Tensor
    ids: np.ndarray
    dropped: int = 0
    ignored: int = 0
    age: float = -1.0

    @property
    def num_agents(self) -> int:
        return int(self.means.shape[0])


def hold_covariances(agents: PlanningAgents, step: int) -> PlanningAgents:
    """``agents`` with the covariances of the steps beyond ``step`` (1-based) set to step ``step``'s
    (``agents.covariance_hold_step``); the means, weights and radii are kept. ``agents`` itself when no step lies
    beyond ``step`` or there are no agents."""
    if step >= agents.covariances.shape[2] or not agents.num_agents:
        return agents
    cov = agents.covariances.clone()
    cov[:, :, step:] = cov[:, :, step - 1:step]
    return replace(agents, covariances=cov)


def empty_agents(horizon: int, device: torch.device, dtype: torch.dtype, dropped: int = 0, ignored: int = 0,
                 age: float = -1.0) -> PlanningAgents:
    """No agents (N = 0, M = 1)."""
    return PlanningAgents(
        means=torch.zeros((0, 1, horizon, 2), dtype=dtype, device=device),
        covariances=torch.zeros((0, 1, horizon, 2, 2), dtype=dtype, device=device),
        weights=torch.zeros((0, 1), dtype=dtype, device=device),
        radii=torch.zeros(0, dtype=dtype, device=device),
        ids=np.zeros(0, dtype=np.int64),
        dropped=dropped,
        ignored=ignored,
        age=age,
    )


def _time_indices(now: float, stamp: float, pred_dt: float, dt: float, horizon: int):
    """Fractional prediction index of each planning step t = 1..T: f = (now + t dt - stamp) / pred_dt - 1."""
    times = now + dt * np.arange(1, horizon + 1, dtype=float)
    return (times - stamp) / pred_dt - 1.0


def align_prediction(prediction: MixturePrediction, now: float, dt: float, horizon: int):
    """Means [N, M, T, 2] and covariances [N, M, T, 2, 2] (numpy) at ``now + t * dt``, t = 1..T."""
    steps = prediction.horizon
    frac = _time_indices(now, prediction.stamp, prediction.dt, dt, horizon)
    exact = np.allclose(frac, np.round(frac), atol=1e-6) and frac[0] > -1e-6 and frac[-1] < steps - 1 + 1e-6
    if exact:
        idx = np.round(frac).astype(int)
        return prediction.means[:, :, idx], prediction.covariances[:, :, idx]
    if steps == 1:
        return (
            np.repeat(prediction.means, horizon, axis=2),
            np.repeat(prediction.covariances, horizon, axis=2),
        )
    lower = np.clip(np.floor(frac).astype(int), 0, steps - 2)
    alpha = frac - lower  # may leave [0, 1]: linear extrapolation of the means
    m0, m1 = prediction.means[:, :, lower], prediction.means[:, :, lower + 1]
    means = m0 + (m1 - m0) * alpha[None, None, :, None]
    alpha_c = np.clip(alpha, 0.0, 1.0)[None, None, :, None, None]
    c0, c1 = prediction.covariances[:, :, lower], prediction.covariances[:, :, lower + 1]
    return means, c0 + (c1 - c0) * alpha_c


def prepare_agents(
    prediction: Optional[MixturePrediction],
    now: float,
    dt: float,
    horizon: int,
    robot_xy: Sequence[float],
    robot_radius: float,
    reach: float,
    covariance_floor: float,
    device: torch.device,
    dtype: torch.dtype,
    dropped: int = 0,
) -> PlanningAgents:
    """Align a checked prediction to the planning steps and move it to ``device``.

    ``dropped``: agents the validity check removed (reported in the result).

    ``reach`` [m]: how far the robot can get within the horizon plus a margin; agents whose every mode
    stays farther than ``reach + radius + 4 std`` from ``robot_xy`` are ignored.
    """
    if prediction is None:
        return empty_agents(horizon, device, dtype, dropped=dropped)
    age = float(now - prediction.stamp)
    if prediction.num_agents == 0:
        return empty_agents(horizon, device, dtype, dropped=dropped, age=age)
    pred = prediction
    means, covs = align_prediction(pred, now, dt, horizon)
    weights = np.where(pred.weights > 0, pred.weights, 0.0)
    weights = weights / weights.sum(axis=1, keepdims=True)
    covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    covs = covs + covariance_floor * np.eye(2)
    radii = pred.radii + robot_radius
    # Reachability: closest approach of any weighted mode to the robot's current position.
    dist = np.linalg.norm(means - np.asarray(robot_xy, dtype=float).reshape(2), axis=-1)  # [N, M, T]
    spread = 4.0 * np.sqrt(np.maximum(covs[..., 0, 0], covs[..., 1, 1]) + np.abs(covs[..., 0, 1]))
    clearance = np.where(weights[:, :, None] > 0, dist - spread, np.inf).min(axis=(1, 2))
    near = clearance <= reach + radii
    ignored = int((~near).sum())
    if not near.any():
        return empty_agents(horizon, device, dtype, dropped=dropped, ignored=ignored, age=age)
    if ignored:
        means, covs, weights, radii = means[near], covs[near], weights[near], radii[near]
    return PlanningAgents(
        means=torch.as_tensor(means, dtype=dtype, device=device),
        covariances=torch.as_tensor(covs, dtype=dtype, device=device),
        weights=torch.as_tensor(weights, dtype=dtype, device=device),
        radii=torch.as_tensor(radii, dtype=dtype, device=device),
        ids=pred.ids[near],
        dropped=dropped,
        ignored=ignored,
        age=age,
    )
