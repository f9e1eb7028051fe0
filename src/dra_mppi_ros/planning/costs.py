"""Cost terms of paper eq. (cost), batched over K rollouts of T steps (states ``t = 1 .. T``).

Every function returns a ``[K]`` tensor; inputs are torch tensors on one device. Summed by the planner:
``S_k = C_tracking + C_speed + C_rotation + C_risk (+ C_walls)`` for ``dra_mppi`` and the distance-based
``C_proximity`` in place of ``C_risk`` for ``vanilla_mppi``.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence, Union

import torch

from dra_mppi_ros.planning.reference import ReferencePath


def tracking_cost(
    x: torch.Tensor,
    y: torch.Tensor,
    path: ReferencePath,
    start_s: float,
    progress_weight: float,
    lateral_weight: float,
    segments: Optional[torch.Tensor] = None,
    target_s: Optional[float] = None,
):
    """``C_tracking`` = progress * shortfall + lateral * sum_t d_t^2, and what the speed term needs.

    ``x``, ``y`` [K, T] positions of steps 1..T; ``start_s`` arc length of the current position [m]; arc
    lengths are capped at the goal so that nothing is gained past it; ``d_t`` is the distance to the path.
    The shortfall is ``max(target_s - s_T, 0)`` with ``target_s`` the arc length reached at ``v_ref``
    (capped at the goal): progress is required, but going faster than ``v_ref`` earns nothing, so the speed
    term alone sets the cruise speed. (A plain ``-(s_T - s_0)`` reward, used when ``target_s`` is None,
    is linear in the speeds; MPPI's softmin smooths the ``|v - v_ref|`` kink, and the linear reward then
    shifts the cruise speed above ``v_ref``.)
    Returns ``(cost [K], remaining [K, T], tx, ty)``: the path left to the goal per step [m] and the unit
    path direction at each step's projection (floats or [K, T]).
    """
    s, lateral, tx, ty = path.project_xy(x, y, segments)
    s = torch.clamp(s, max=path.goal_s)
    if target_s is None:
        shortfall = -(s[:, -1] - start_s)
    else:
        shortfall = torch.clamp(min(target_s, path.goal_s) - s[:, -1], min=0.0)
    cost = progress_weight * shortfall + lateral_weight * (lateral * lateral).sum(dim=1)
    return cost, path.goal_s - s, tx, ty


def reference_speed(remaining: torch.Tensor, v_ref: float, goal_decel: float):
    """``v_ref`` capped at ``sqrt(2 goal_decel remaining)`` so that the robot slows down into the goal. [K, T]."""
    if goal_decel <= 0.0:
        return v_ref
    return torch.clamp(torch.sqrt(2.0 * goal_decel * remaining.clamp_min(0.0)), max=v_ref)


def along_path_speed(speed: torch.Tensor, heading: torch.Tensor, tx, ty) -> torch.Tensor:
    """Signed speed along the path ``v cos(psi - path direction)`` [K, T]; tangent ``(tx, ty)`` floats or [K, T]."""
    return speed * (torch.cos(heading) * tx + torch.sin(heading) * ty)


def speed_cost(velocity: torch.Tensor, v_ref, weight: float, discount: float = 1.0) -> torch.Tensor:
    """``C_speed`` = weight * sum_t c_t |v_t - v_ref_t|; ``velocity`` [K, T], ``v_ref`` float or [K, T].

    ``c_t`` = 1 (``discount`` 1: the paper), else ``discount^(t-1)`` normalised so that the ``c_t`` sum to T: the
    term's total weight is unchanged, its weight moves to the first steps (``cost.speed_discount``).

    The planner passes the speed along the path (:func:`along_path_speed`), so that turning round or
    driving across the path does not count as keeping the reference speed.
    """
    error = (velocity - v_ref).abs()
    if discount == 1.0:
        return weight * error.sum(dim=1)
    steps = velocity.shape[1]
    total = sum(discount ** t for t in range(steps))  # on the host: no device sync
    return (weight * steps / total) * (error * discount_profile(discount, velocity)).sum(dim=1)


def speed_scale(weights: Mapping[str, Any]) -> float:
    """The factor on the speed term's weight: ``speed_reference / v_ref`` (1 where ``cost.speed_reference`` is
    null or ``v_ref`` is 0).

    The speed term costs ``|v - v_ref|`` per step, so a robot standing still pays ``v_ref`` per step: at
    v_ref = 1 m/s half what it pays at 2 m/s, while the risk it avoids by waiting costs the same. Stated at a
    reference speed, the weight prices a lost fraction of v_ref alike at any v_ref (the open-space scenarios
    run at 1 m/s; the corridor at 2, where the factor is 1 with the default 2).
    """
    reference, v_ref = weights["speed_reference"], weights["v_ref"]
    if reference is None or v_ref <= 0.0:
        return 1.0
    return float(reference) / float(v_ref)


def discount_profile(gamma: float, like: torch.Tensor) -> torch.Tensor:
    """``gamma^(t-1)`` for the steps t = 1..T of ``like`` [K, T] (its dtype and device): the weight of step t
    in a discounted term (``cost.risk_discount``, ``cost.speed_discount``)."""
    return gamma ** torch.arange(like.shape[1], dtype=like.dtype, device=like.device)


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

    def violation(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Depth [m] by which points ``(x, y)`` [K, T] come closer than ``margin`` to any wall -> [K, T] (>= 0)."""
        depth = torch.zeros_like(x)
        if self.y_min is not None:
            depth = torch.maximum(depth, (self.y_min + self.margin) - y)
        if self.y_max is not None:
            depth = torch.maximum(depth, y - (self.y_max - self.margin))
        if self._start.shape[0]:
            rx = x.unsqueeze(-1) - self._start[:, 0]  # [K, T, W]
            ry = y.unsqueeze(-1) - self._start[:, 1]
            vx, vy = self._vec[:, 0], self._vec[:, 1]
            tau = ((rx * vx + ry * vy) * self._inv_len2).clamp(0.0, 1.0)
            dx, dy = rx - tau * vx, ry - tau * vy
            dist = (dx * dx + dy * dy).amin(dim=-1).sqrt()
            depth = torch.maximum(depth, self.margin - dist)
        return depth.clamp_min(0.0)


def wall_cost(x: torch.Tensor, y: torch.Tensor, walls: Walls, hard_weight: float, soft_weight: float) -> torch.Tensor:
    """``C_walls`` = sum_t (hard * 1[violation > 0] + soft * violation) for points ``(x, y)`` [K, T] -> [K]."""
    if walls.empty:
        return torch.zeros(x.shape[0], dtype=x.dtype, device=x.device)
    depth = walls.violation(x, y)
    return hard_weight * (depth > 0).to(depth.dtype).sum(dim=1) + soft_weight * depth.sum(dim=1)


def clearance_to_agents(x: torch.Tensor, y: torch.Tensor, centres: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
    """Smallest ``|q_t - c_t| - r`` over agents.

    ``x``, ``y`` [K, T] rollout positions, ``centres`` [A, T, 2], ``radii`` [A] -> [K, T] [m].
    """
    dx = x.unsqueeze(-1) - centres[..., 0].t()  # [K, T, A]
    dy = y.unsqueeze(-1) - centres[..., 1].t()
    return ((dx * dx + dy * dy).sqrt() - radii).amin(dim=-1)


def proximity_cost(
    clearance: torch.Tensor, collision_weight: float, proximity_weight: float, margin: float
) -> torch.Tensor:
    """Vanilla MPPI's collision cost: sum_t (collision * 1[clearance < 0] + proximity * (margin - clearance)_+^2)."""
    inside = (clearance < 0).to(clearance.dtype)
    near = (margin - clearance).clamp_min(0.0)
    return collision_weight * inside.sum(dim=1) + proximity_weight * (near * near).sum(dim=1)
