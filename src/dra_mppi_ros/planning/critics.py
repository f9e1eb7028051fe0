"""Critics: the cost terms of an MPPI planner as small objects scoring one batch of rollouts.

A critic is called as ``critic(rollouts, context) -> CriticResult``: ``cost`` [K], and optionally
``violates`` [K] bool (rollouts that break the critic's safety criterion: CP > sigma at some step,
overlap with a mean predicted agent) and ``cp`` [K, T] (joint collision probability per step). The
planner sums the costs in list order and ORs the violations; which critics a planner uses is data
(:data:`dra_mppi_ros.planning.registry.MPPI_VARIANTS`), as in nav2's MPPI controller.

:class:`CriticContext` holds what the critics of one step share: the reference path and its projection
of the rollouts (computed once, used by tracking and speed), the cost weights, the robot's limits, the
walls, the agents, the risk threshold.

The terms (paper eq. (cost); weights in ``config/planner.yaml`` ``cost``):

- ``tracking``: progress shortfall against the arc length reached at ``v_ref`` + lateral deviation^2;
- ``speed``: |speed along the path - v_ref| (v_ref capped near the goal); in the risk-aware variants its weight
  is stated at the speed ``cost.speed_reference`` (scaled by it / v_ref) and may move to the first steps
  (``cost.speed_discount``);
- ``rotation``: |omega|;
- ``overspeed``: speed above ``robot.v_max`` (samples may exceed it; quadratic by default, linear as the
  paper configuration; weight 0: no term);
- ``walls``: inside the wall margin (hard per step + soft per metre);
- ``risk``: ``omega_soft * P_t + omega_hard * 1[P_t > sigma]`` with ``P`` from a risk estimator (DRA-MPPI);
  optionally a risk budget over the horizon (:func:`risk_profile_cost`: sigma strict for the first steps) and
  ``risk_speed * sum_t P_t |v_t|`` (:func:`risk_speed_cost`: slow where a collision is likely);
- ``proximity``: vanilla MPPI's distance cost around the mean predicted positions.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Mapping, NamedTuple, Optional, Sequence, Tuple

import torch

from dra_mppi_ros.dynamics import Trajectories
from dra_mppi_ros.planning.agents import PlanningAgents
from dra_mppi_ros.planning.costs import (
    Walls,
    along_path_speed,
    clearance_to_agents,
    discount_profile,
    proximity_cost,
    reference_speed,
    risk_cost,
    rotation_cost,
    speed_cost,
    speed_scale,
    wall_cost,
)
from dra_mppi_ros.planning.reference import ReferencePath


class CriticResult(NamedTuple):
    """``cost`` [K]; ``violates`` [K] bool or None (no safety criterion); ``cp`` [K, T] or None."""

    cost: torch.Tensor
    violates: Optional[torch.Tensor] = None
    cp: Optional[torch.Tensor] = None


@dataclass
class CriticContext:
    """What the critics of one planning step share (see the module docstring)."""

    path: ReferencePath
    start_s: float
    segments: Optional[torch.Tensor]
    weights: Mapping[str, Any]
    v_max: float
    walls: Walls
    agents: PlanningAgents
    threshold: float
    horizon: int
    dt: float
    tail_scale: float = 1.0  # on the risk beyond the strict steps (< 1 while MppiPlanner is stalled: stall_time)
    _projection: Dict[int, Tuple[Any, ...]] = field(default_factory=dict, repr=False)

    def projection(self, traj: Trajectories):
        """``(s, lateral, tx, ty)`` of steps 1..T of ``traj`` on the path, ``s`` capped at the goal (cached)."""
        key = id(traj)
        if key not in self._projection:
            s, lateral, tx, ty = self.path.project_xy(traj.x[:, 1:], traj.y[:, 1:], self.segments)
            self._projection[key] = (torch.clamp(s, max=self.path.goal_s), lateral, tx, ty)
        return self._projection[key]


class Critic(abc.ABC):
    """One cost term; ``name`` is its key in the variant tables; ``safety``: it reports ``violates`` (and is
    evaluated on the applied plan too)."""

    name = "critic"
    safety = False

    @abc.abstractmethod
    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        """Score the K rollouts of ``traj`` (states [K, T+1] per component)."""

    def for_plan(self) -> Critic:
        """The critic that evaluates the applied plan (the risk critic: with the plan's estimator)."""
        return self

    def reset(self) -> None:  # noqa: B027 - most critics keep no state: doing nothing is the right default
        """Forget per-run state (estimator buffers)."""


class TrackingCritic(Critic):
    name = "tracking"

    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        w = ctx.weights
        s, lateral, _, _ = ctx.projection(traj)
        target = ctx.start_s + w["v_ref"] * ctx.horizon * ctx.dt
        shortfall = torch.clamp(min(target, ctx.path.goal_s) - s[:, -1], min=0.0)
        return CriticResult(w["progress"] * shortfall + w["lateral"] * (lateral * lateral).sum(dim=1))


class SpeedCritic(Critic):
    """``speed * scale * sum_t c_t |v_t - v_ref_t|`` (:func:`speed_cost`). ``risk_aware`` (the variants with the
    risk critic, whose risk is discounted and does not depend on v_ref): ``c_t`` follows ``cost.speed_discount``
    and ``scale`` is :func:`speed_scale` (``cost.speed_reference / v_ref``); else ``c_t`` = 1 and ``scale`` = 1."""

    name = "speed"

    def __init__(self, risk_aware: bool = False) -> None:
        self.risk_aware = risk_aware

    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        w = ctx.weights
        s, _, tx, ty = ctx.projection(traj)
        v_ref = reference_speed(ctx.path.goal_s - s, w["v_ref"], w["goal_decel"])
        if self.risk_aware:
            weight, discount = w["speed"] * speed_scale(w), w["speed_discount"]
        else:
            weight, discount = w["speed"], 1.0
        return CriticResult(speed_cost(along_path_speed(traj.v[:, 1:], traj.psi[:, 1:], tx, ty), v_ref, weight,
                                       discount))


class RotationCritic(Critic):
    name = "rotation"

    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        return CriticResult(rotation_cost(traj.omega[:, 1:], ctx.weights["rotation"]))


class OverspeedCritic(Critic):
    """Speed above ``robot.v_max`` in the samples (soft limit; the applied plan is always clamped).

    ``overspeed_form: quadratic`` (default): ``overspeed * sum_t (v_t - v_max)_+^2``; ``linear`` (the paper
    configuration's): ``overspeed * sum_t (v_t - v_max)_+``. The linear form puts a kink of slope
    ``overspeed`` at ``v_max``: with ``v_ref = v_max`` the nominal plan sits on it, samples above pay
    ``speed + overspeed`` per m/s and samples below only ``speed``, so MPPI's weighted average of symmetric
    noise is pulled below ``v_max`` (measured on the empty corridor with v_max = v_ref = 2 m/s: 20.5 s
    instead of 18.6 s, ~1.7 m/s). The quadratic penalty has no slope at ``v_max``, so the average is unbiased
    to first order while large excursions are still penalised (18.75 s; at v_max = v_ref = 1 m/s 35.9 s for
    a 35.7 s ideal)."""

    name = "overspeed"

    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        weight = ctx.weights["overspeed"]
        if weight <= 0.0:
            return CriticResult(None)
        excess = (traj.v[:, 1:] - ctx.v_max).clamp_min(0.0)
        if ctx.weights.get("overspeed_form", "linear") == "quadratic":
            excess = excess * excess
        return CriticResult(weight * excess.sum(dim=1))


class WallsCritic(Critic):
    name = "walls"

    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        if ctx.walls.empty:
            return CriticResult(None)
        w = ctx.weights
        return CriticResult(wall_cost(traj.x[:, 1:], traj.y[:, 1:], ctx.walls, w["wall_hard"], w["wall_soft"]))


#: ``estimator(positions [K, T, 2], means, covariances, weights, radii) -> cp [K, T]`` (see dra_mppi_ros.risk).
Estimator = Callable[..., torch.Tensor]


class RiskCritic(Critic):
    """The joint collision probability of every rollout step from ``estimator``; ``plan_estimator``
    evaluates the applied plan (diagnostics and the best-sample fallback)."""

    name = "risk"
    safety = True

    def __init__(self, estimator: Estimator, plan_estimator: Optional[Estimator] = None, method: str = "",
                 plan_method: str = ""):
        self.estimator, self.method = estimator, method
        self.plan_estimator = plan_estimator if plan_estimator is not None else estimator
        self.plan_method = plan_method or method

    def for_plan(self) -> Critic:
        if self.plan_estimator is self.estimator:
            return self
        return RiskCritic(self.plan_estimator, method=self.plan_method)

    def reset(self) -> None:
        for est in (self.estimator, self.plan_estimator):
            if hasattr(est, "reset"):
                est.reset()

    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        agents = ctx.agents
        k = traj.x.shape[0]
        if agents.num_agents == 0:
            return CriticResult(torch.zeros(k, dtype=traj.x.dtype, device=traj.x.device),
                                torch.zeros(k, dtype=torch.bool, device=traj.x.device), torch.zeros_like(traj.x[:, 1:]))
        positions = traj.positions()
        cp = self.estimator(positions, agents.means, agents.covariances, agents.weights, agents.radii)
        cp = torch.as_tensor(cp, dtype=positions.dtype, device=positions.device)
        cp = torch.nan_to_num(cp, nan=1.0, posinf=1.0, neginf=0.0).clamp(0.0, 1.0)
        w = ctx.weights
        cost, violates = risk_profile_cost(cp, ctx.threshold, w, ctx.tail_scale)
        speed_weight = w.get("risk_speed", 0.0)
        if speed_weight > 0.0:
            cost = cost + speed_weight * risk_speed_cost(cp, traj.v[:, 1:], w)
        return CriticResult(cost, violates, cp)


def risk_profile_cost(cp: torch.Tensor, threshold: float, w: Mapping[str, Any],
                      tail_scale: float = 1.0) -> Tuple[torch.Tensor, torch.Tensor]:
    """``(cost [K], violates [K])`` of the CP ``cp`` [K, T] under the risk's time profile (``cost`` weights ``w``).

    Paper form (``risk_strict_steps`` null, ``risk_discount`` 1): ``sum_t omega_soft P_t + omega_hard 1[P_t >
    sigma]``, a rollout violating when any step's CP exceeds sigma. A risk budget over the horizon: only the first
    ``risk_strict_steps`` steps are a constraint (``omega_hard`` per step over sigma, the violation flag that the
    best-sample fallback and the status use: where the forecast is informative and the paper reports its CP); later
    steps pay ``risk_tail_hard`` per step over sigma and the soft term only. ``risk_discount`` gamma weighs step t
    (t = 1..T) by gamma^(t-1) in the soft and tail terms (the forecast's information decays with t).

    ``risk_excess`` adds ``risk_excess * sum_t (P_t - sigma)_+`` over the strict steps: the constraint's violation
    by its size (an exact L1 penalty), not only by the count of violating steps. When every sample exceeds sigma
    (boxed in), the count alone prefers two steps at CP 0.9 to three at 0.06; with the excess term the robot
    takes the rollout that is least likely to collide. Rollouts under sigma pay nothing for it.

    ``tail_scale`` multiplies the soft and tail terms of the steps beyond the strict ones (MppiPlanner's stall
    relief, ``cost.stall_time``; 1: none).
    """
    steps = cp.shape[1]
    strict = w.get("risk_strict_steps")
    strict = steps if strict is None else max(0, min(int(strict), steps))
    gamma = float(w.get("risk_discount", 1.0))
    excess = float(w.get("risk_excess", 0.0))
    over = cp > threshold
    if strict == steps and gamma == 1.0:
        cost = risk_cost(cp, threshold, w["risk_soft"], w["risk_hard"])
    else:
        profile = discount_profile(gamma, cp)
        if tail_scale != 1.0 and strict < steps:
            profile = torch.cat([profile[:strict], profile[strict:] * tail_scale])
        over_f = over.to(cp.dtype)
        cost = w["risk_soft"] * (cp * profile).sum(dim=1) + w["risk_hard"] * over_f[:, :strict].sum(dim=1)
        if strict < steps:
            cost = cost + w.get("risk_tail_hard", 0.0) * (over_f[:, strict:] * profile[strict:]).sum(dim=1)
    if excess > 0.0 and strict:
        cost = cost + excess * torch.clamp(cp[:, :strict] - threshold, min=0.0).sum(dim=1)
    violates = over[:, :strict].any(dim=1) if strict else torch.zeros_like(over[:, 0])
    return cost, violates


def risk_speed_cost(cp: torch.Tensor, speed: torch.Tensor, w: Mapping[str, Any]) -> torch.Tensor:
    """``sum_t P_t |v_t|`` [K] over the strict steps (all T when ``risk_strict_steps`` is null): speed where a
    collision is likely costs, so that a robot boxed in (every sample over sigma) slows down instead of swerving
    at full speed, and passes oncoming pedestrians slower (``cost.risk_speed`` times this; 0: the paper)."""
    steps = cp.shape[1]
    strict = w.get("risk_strict_steps")
    strict = steps if strict is None else max(0, min(int(strict), steps))
    return (cp[:, :strict] * speed[:, :strict].abs()).sum(dim=1)


class ProximityCritic(Critic):
    """Vanilla MPPI: the agents are their mean predicted positions (``mode="mean"``) or every mode with
    positive weight (``"modes"``), avoided by distance only: ``collision`` per step overlapping one plus
    ``proximity * (margin - clearance)^2`` within the margin. No collision probability."""

    name = "proximity"
    safety = True

    def __init__(self, mode: str = "mean"):
        self.mode = mode

    def _centres(self, agents: PlanningAgents, horizon: int) -> Tuple[torch.Tensor, torch.Tensor]:
        if self.mode == "mean":
            return torch.einsum("nm,nmtd->ntd", agents.weights, agents.means), agents.radii
        n, m = agents.weights.shape
        keep = (agents.weights > 0).reshape(-1)
        centres = agents.means.reshape(n * m, horizon, 2)[keep]
        radii = agents.radii.unsqueeze(1).expand(n, m).reshape(-1)[keep]
        return centres, radii

    def __call__(self, traj: Trajectories, ctx: CriticContext) -> CriticResult:
        k = traj.x.shape[0]
        if ctx.agents.num_agents == 0:
            return CriticResult(torch.zeros(k, dtype=traj.x.dtype, device=traj.x.device),
                                torch.zeros(k, dtype=torch.bool, device=traj.x.device))
        centres, radii = self._centres(ctx.agents, ctx.horizon)
        clearance = clearance_to_agents(traj.x[:, 1:], traj.y[:, 1:], centres, radii)
        w = ctx.weights
        return CriticResult(proximity_cost(clearance, w["collision"], w["proximity"], w["proximity_margin"]),
                            clearance.amin(dim=1) < 0)


def score(critics: Sequence[Critic], traj: Trajectories, ctx: CriticContext):
    """``(cost [K] or None, violates [K] bool, cp [K, T] or None)``: the critics' costs summed in list order,
    their violations OR-ed, the first CP reported."""
    cost = over = cp = None
    for critic in critics:
        out = critic(traj, ctx)
        if out.cost is not None:
            cost = out.cost if cost is None else cost + out.cost
        if out.violates is not None:
            over = out.violates if over is None else over | out.violates
        cp = out.cp if cp is None else cp
    if over is None:
        over = torch.zeros(traj.x.shape[0], dtype=torch.bool, device=traj.x.device)
    return cost, over, cp
