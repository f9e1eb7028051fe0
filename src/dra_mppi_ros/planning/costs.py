"""Cost terms of paper eq. (cost), batched over K rollouts of T steps (states ``t = 1 .. T``).

Every function returns a ``[K]`` tensor; inputs are torch tensors on one device. Summed by the planner:
``S_k = C_tracking + C_speed + C_rotation + C_risk (+ C_walls)`` for ``dra_mppi`` and the distance-based
``C_proximity`` in place of ``C_risk`` for ``vanilla_mppi``.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple, Union

import torch

from dra_mppi_ros.planning.reference import ReferencePath


def tracking_cost(
    positions: torch.Tensor,
    path: ReferencePath,
    start_s: float,
    progress_weight: float,
    lateral_weight: float,
    segments: Optional[torch.Tensor] = None,
    target_s: Optional[float] = None,
) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``C_tracking`` = progress * shortfall + lateral * sum_t d_t^2, and the remaining path per step.

    ``positions`` [K, T, 2]; ``start_s`` arc length of the current position [m]; arc lengths are capped at
    the goal so that nothing is gained past it; ``d_t`` is the distance to the path [m].
    The shortfall is ``max(target_s - s_T, 0)`` with ``target_s`` the arc length reached at ``v_ref``
    (capped at the goal): progress is required, but going faster than ``v_ref`` earns nothing, so the speed
    term alone sets the cruise speed. (A plain ``-(s_T - s_0)`` reward, used when ``target_s`` is None,
    is linear in the speeds; MPPI's softmin smooths the ``|v - v_ref|`` kink, and the linear reward then
    shifts the cruise speed above ``v_ref``.)
    Returns ``(cost [K], remaining [K, T], tangent [K, T, 2])``: the path left to the goal per step [m]
    and the unit path direction at each step's projection.
    """
    s, lateral, tangent = path.project(positions, segments)
    s = torch.clamp(s, max=path.goal_s)
    if target_s is None:
        shortfall = -(s[:, -1] - start_s)
    else:
        shortfall = torch.clamp(min(target_s, path.goal_s) - s[:, -1], min=0.0)
    cost = progress_weight * shortfall + lateral_weight * (lateral * lateral).sum(dim=1)
    return cost, path.goal_s - s, tangent


def reference_speed(remaining: torch.Tensor, v_ref: float, goal_decel: float) -> torch.Tensor:
    """``v_ref`` capped at ``sqrt(2 goal_decel remaining)`` so that the robot slows down into the goal. [K, T]."""
    if goal_decel <= 0.0:
        return torch.full_like(remaining, v_ref)
    return torch.clamp(torch.sqrt(2.0 * goal_decel * remaining.clamp_min(0.0)), max=v_ref)


def along_path_speed(speed: torch.Tensor, heading: torch.Tensor, tangent: torch.Tensor) -> torch.Tensor:
    """Signed speed along the path ``v cos(psi - path direction)`` [K, T]: speed, heading [K, T], tangent [K, T, 2]."""
    return speed * (torch.cos(heading) * tangent[..., 0] + torch.sin(heading) * tangent[..., 1])


def speed_cost(velocity: torch.Tensor, v_ref, weight: float) -> torch.Tensor:
    """``C_speed`` = weight * sum_t |v_t - v_ref_t|; ``velocity`` [K, T], ``v_ref`` float or [K, T].

    The planner passes the speed along the path (:func:`along_path_speed`), so that turning round or
    driving across the path does not count as keeping the reference speed.
    """
    return weight * (velocity - v_ref).abs().sum(dim=1)


def rotation_cost(omega: torch.Tensor, weight: float) -> torch.Tensor:
    """``C_rotation`` = weight * sum_t |omega_t|; ``omega`` [K, T]."""
    return weight * omega.abs().sum(dim=1)


def risk_cost(cp: torch.Tensor, threshold: float, soft_weight: float, hard_weight: float) -> torch.Tensor:
    """``C_risk`` = sum_t (omega_soft * P_t + omega_hard * 1[P_t > sigma]); ``cp`` [K, T]."""
    return soft_weight * cp.sum(dim=1) + hard_weight * (cp > threshold).to(cp.dtype).sum(dim=1)


class Walls:
    """Static walls: a corridor ``y_min <= y <= y_max`` and/or segments ``[W, 4]`` (x0, y0, x1, y1).

    ``margin`` [m] is the clearance to keep (typically the robot radius).
    """

    def __init__(
        self,
        y_min: Optional[float] = None,
        y_max: Optional[float] = None,
        segments: Sequence[Sequence[float]] = (),
        margin: float = 0.0,
        device: Union[str, torch.device] = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.y_min = None if y_min is None else float(y_min)
        self.y_max = None if y_max is None else float(y_max)
        self.margin = float(margin)
        seg = torch.as_tensor([list(map(float, s)) for s in segments], dtype=dtype, device=device).reshape(-1, 4)
        self._start = seg[:, :2]
        self._vec = seg[:, 2:] - seg[:, :2]
        self._inv_len2 = 1.0 / (self._vec * self._vec).sum(-1).clamp_min(1e-12)

    @property
    def empty(self) -> bool:
        return self.y_min is None and self.y_max is None and self._start.shape[0] == 0

    def violation(self, positions: torch.Tensor) -> torch.Tensor:
        """Depth [m] by which positions ``[K, T, 2]`` come closer than ``margin`` to any wall -> [K, T] (>= 0)."""
        depth = torch.zeros(positions.shape[:-1], dtype=positions.dtype, device=positions.device)
        y = positions[..., 1]
        if self.y_min is not None:
            depth = torch.maximum(depth, (self.y_min + self.margin) - y)
        if self.y_max is not None:
            depth = torch.maximum(depth, y - (self.y_max - self.margin))
        if self._start.shape[0]:
            rel = positions.unsqueeze(-2) - self._start  # [K, T, W, 2]
            tau = ((rel * self._vec).sum(-1) * self._inv_len2).clamp(0.0, 1.0)
            diff = rel - tau.unsqueeze(-1) * self._vec
            dist = torch.linalg.vector_norm(diff, dim=-1).min(dim=-1).values
            depth = torch.maximum(depth, self.margin - dist)
        return depth.clamp_min(0.0)


def wall_cost(positions: torch.Tensor, walls: Walls, hard_weight: float, soft_weight: float) -> torch.Tensor:
    """``C_walls`` = sum_t (hard * 1[violation > 0] + soft * violation); ``positions`` [K, T, 2] -> [K]."""
    if walls.empty:
        return torch.zeros(positions.shape[0], dtype=positions.dtype, device=positions.device)
    depth = walls.violation(positions)
    return hard_weight * (depth > 0).to(depth.dtype).sum(dim=1) + soft_weight * depth.sum(dim=1)


def clearance_to_agents(positions: torch.Tensor, centres: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
    """Smallest ``|q_t - c_t| - r`` over agents.

    ``positions`` [K, T, 2], ``centres`` [A, T, 2], ``radii`` [A] -> [K, T] [m].
    """
    diff = positions.unsqueeze(2) - centres.transpose(0, 1).unsqueeze(0)  # [K, T, A, 2]
    dist = torch.linalg.vector_norm(diff, dim=-1) - radii
    return dist.min(dim=-1).values


def proximity_cost(
    clearance: torch.Tensor, collision_weight: float, proximity_weight: float, margin: float
) -> torch.Tensor:
    """Vanilla MPPI's collision cost: sum_t (collision * 1[clearance < 0] + proximity * (margin - clearance)_+^2)."""
    inside = (clearance < 0).to(clearance.dtype)
    near = (margin - clearance).clamp_min(0.0)
    return collision_weight * inside.sum(dim=1) + proximity_weight * (near * near).sum(dim=1)
