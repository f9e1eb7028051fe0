"""The MPPI core: a dynamics model, a sampler and a list of critics (DRA-MPPI and vanilla MPPI are two lists).

One :meth:`MppiPlanner.plan` per control period (paper Algorithm 1): ``V_k = clip(U_init + E_k)`` for the
Halton-spline noise ``E_k``, plus a braking sample and the warm start ``U_init``; all K rolled out through
the second-order unicycle (the realised accelerations replace ``V_k``); ``S_k`` = the critics' costs summed
(:mod:`.critics`), a rollout "violates" when a safety critic says so (CP > sigma; overlap for vanilla);
importance weights with the online temperature, ``U* = sum_k w_k V_k``, the plan rolled out and evaluated
by the safety critics once more (the risk critic with the plan's estimator); the shifted ``U*`` is the next
warm start; the command is the plan's velocity set-point after one step. Batched over K on one torch
device. Built by :func:`dra_mppi_ros.planning.registry.make_planner`.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import torch

from dra_mppi_ros.dynamics import UnicycleLimits, UnicycleModel
from dra_mppi_ros.planning.agents import PlanningAgents, empty_agents, hold_covariances
from dra_mppi_ros.planning.config import validate_planner_config
from dra_mppi_ros.planning.costs import Walls
from dra_mppi_ros.planning.critics import Critic, CriticContext, score
from dra_mppi_ros.planning.device import resolve_device
from dra_mppi_ros.planning.guard import GuardedPlanner
from dra_mppi_ros.planning.mppi import TemperatureAdapter, sanitize_costs, shift_controls, weighted_controls
from dra_mppi_ros.planning.reaction import ReactionModel
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.planning.result import (
    STATUS_ERROR,
    PlanDiagnostics,
    PlanResult,
    braking_result,
)
from dra_mppi_ros.planning.status import step_status
from dra_mppi_ros.sampling import HaltonSplineNoise
from dra_mppi_ros.types import STATE_OMEGA, STATE_V

#: ``critics(config, device, dtype, previous) -> (critics, estimator name, plan estimator name)``; ``previous``:
#: the critics in use (None at construction), whose estimators may be kept when their method is unchanged.
CriticFactory = Callable[..., Tuple[List[Critic], str, str]]


class MppiPlanner(GuardedPlanner):
    """MPPI over ``critics`` (see the module docstring); ``name`` is the variant's registry name."""

    def __init__(self, config: Mapping[str, Any], name: str, critics: CriticFactory, risk_aware: bool = False) -> None:
        """``risk_aware`` (``registry.risk_aware``): the variant may condition its forecasts on its plan
        (``agents.reaction``) and hold their covariances in its risk (``agents.covariance_hold_step``)."""
        cfg = validate_planner_config(config)
        self.config, self.name = cfg, name
        if cfg["threads"] is not None:
            torch.set_num_threads(cfg["threads"])
        self.device = resolve_device(cfg["device"])
        self.dtype = torch.float32 if cfg["dtype"] == "float32" else torch.float64
        self.horizon, self.dt, self.num_samples = cfg["horizon"], cfg["dt"], cfg["num_samples"]
        robot = dict(cfg["robot"])
        self.robot_radius = robot.pop("radius")
        self.model = UnicycleModel(UnicycleLimits(**robot))
        samp = cfg["sampling"]
        self._use_brake, self._use_warm = samp["brake_sample"], samp["warm_start_sample"]
        self.num_noise_samples = self.num_samples - int(self._use_brake) - int(self._use_warm)
        self.noise = HaltonSplineNoise(self.num_noise_samples, self.horizon, samp["noise_std"],
                                       knot_every=samp["knot_every"], degree=samp["spline_degree"], seed=cfg["seed"],
                                       shift_each_step=samp["shift_each_step"], device=self.device, dtype=self.dtype)
        m = cfg["mppi"]
        self._fallback_to_best = m["fallback_to_best"]
        self.temperature = TemperatureAdapter(
            beta=m["beta_init"], eta_min=m["eta_min"], eta_max=m["eta_max"], decrease=m["beta_decrease"],
            increase=m["beta_increase"], beta_min=m["beta_min"], beta_max=m["beta_max"],
            updates_per_step=m["beta_updates_per_step"])
        self._make_critics = critics
        self._risk_aware = risk_aware
        #: Forecasts conditioned on the nominal plan (``agents.reaction``; None: off, or a variant without it).
        self.reaction: Optional[ReactionModel] = None
        #: The step beyond which the risk holds the forecast covariances (``agents.covariance_hold_step``; None: off).
        self._hold: Optional[int] = None
        self._apply_live(cfg)
        # Samples may exceed v_max (paying ``overspeed``): a hard clamp would make every sample that tries
        # to speed up cheap (its excursion is cut off) and bias the weighted average above v_ref.
        self._sample_speed_limit = None if self.weights["overspeed"] <= 0.0 else float("inf")
        bound = cfg["boundary"]
        self.set_boundary(bound["y_min"], bound["y_max"], bound["segments"], bound["margin"])
        ref = cfg["reference"]
        self.goal_tolerance = ref["goal_tolerance"]
        self.path: Optional[ReferencePath] = None
        if ref["path"]:
            self.set_reference_path(ref["path"], ref["goal"])
        # Reach of the robot within the horizon: agents beyond it plus a margin cannot matter.
        self._reach = max(abs(self.model.limits.v_max), abs(self.model.limits.v_min)) * self.horizon * self.dt
        self._reach += cfg["agents"]["relevance_margin"]
        self._warm = torch.zeros((self.horizon, 2), dtype=self.dtype, device=self.device)
        self.steps = 0
        self._progress: List[Tuple[float, float]] = []  # (now, arc length) of recent steps: stall detection
        self.stalled = False

    # ------------------------------------------------------------------ set-up and live tuning
    def _apply_live(self, cfg: Dict[str, Any]) -> None:
        critics = self._make_critics(cfg, self.device, self.dtype, getattr(self, "critics", None))
        self.critics, self.estimator_name, self.plan_method = critics  # built first: may raise, nothing changed
        self.plan_critics = [c.for_plan() for c in self.critics if c.safety]
        self.config, self.threshold, self.weights = cfg, cfg["risk_threshold"], cfg["cost"]
        reaction = cfg["agents"]["reaction"]
        self.reaction = ReactionModel(reaction, self.dt) if self._risk_aware and reaction["enabled"] else None
        self._hold = cfg["agents"]["covariance_hold_step"] if self._risk_aware else None

    def set_boundary(self, y_min: Optional[float] = None, y_max: Optional[float] = None,
                     segments: Sequence[Sequence[float]] = (), margin: Optional[float] = None) -> None:
        """Static walls: corridor lines ``y_min`` / ``y_max`` and segments ``[x0, y0, x1, y1]``; margin [m]."""
        if y_min is not None and y_max is not None and y_min >= y_max:
            raise ValueError("set_boundary: y_min (%r) must be below y_max (%r)" % (y_min, y_max))
        margin = self.robot_radius if margin is None else margin
        self.walls = Walls(y_min, y_max, segments, margin, self.device, self.dtype)

    def reset(self) -> None:
        """Forget the warm start and the temperature; restart the noise from the seed."""
        self._warm.zero_()
        self.temperature.reset()
        self.noise.reset()
        self.steps = 0
        self._progress, self.stalled = [], False
        for critic in self.critics:
            critic.reset()

    @property
    def warm_start(self) -> np.ndarray:
        """The control sequence [T, 2] the next step starts from (the shifted previous plan)."""
        return self._warm.detach().cpu().numpy().copy()

    # ------------------------------------------------------------------ the step (GuardedPlanner.plan calls)
    def _sample_controls(self, centre: torch.Tensor, brake: Optional[torch.Tensor]) -> torch.Tensor:
        """Sampled control sequences V [K, T, 2]: noise around ``centre`` [T, 2] (the warm start, or the previous
        iteration's average), then ``brake`` [1, T, 2] (None: no braking sample), then ``centre`` itself."""
        parts = [self.model.clamp_controls(centre.unsqueeze(0) + self.noise.sample())]
        if brake is not None:
            parts.append(brake)
        if self._use_warm:
            parts.append(centre.unsqueeze(0))
        return torch.cat(parts, dim=0)

    def _rollout_plan(self, state_t: torch.Tensor, controls: torch.Tensor, ctx: CriticContext):
        """Roll one control sequence [T, 2] out and evaluate the safety critics on it.
        Returns ``(states [T+1, 5], realised controls [T, 2], over: bool, cp [T] numpy or None)``."""
        traj, applied = self.model.rollout_components(state_t, controls.unsqueeze(0), self.dt)
        _, over, cp = score(self.plan_critics, traj, ctx)
        cp_np = None if cp is None else cp[0].detach().cpu().numpy().astype(float)
        return traj.stacked()[0], applied[0], bool(over[0]), cp_np

    def _stall(self, now: float, s: float) -> bool:
        """Whether the robot is stalled (``cost.stall_time``): its arc length ``s`` at ``now`` advanced less than
        ``stall_progress * v_ref * stall_time`` over the last ``stall_time`` seconds (False until it has been
        planning that long, and again after a clock that went back; never with ``risk_strict_steps`` null)."""
        window = self.weights["stall_time"]
        if not window or self.weights["risk_strict_steps"] is None:  # the paper form has no tail to relax
            return False
        if self._progress and now < self._progress[-1][0]:
            self._progress = []
        self._progress.append((float(now), float(s)))
        while len(self._progress) > 1 and self._progress[1][0] <= now - window + 1e-9:
            self._progress.pop(0)
        first_t, first_s = self._progress[0]
        if now - first_t < window - 1e-9:
            return False
        return s - first_s < self.weights["stall_progress"] * self.weights["v_ref"] * window

    def _planned(self, state: np.ndarray, agents: PlanningAgents, start: float) -> PlanResult:
        state_t = torch.as_tensor(state, dtype=self.dtype, device=self.device)
        start_s = self.path.project_point(state[:2])[0]
        self.stalled = self._stall(self.now, start_s)
        if self.reaction is not None:  # the pedestrians' reactions to the plan every sample is drawn around
            nominal, _ = self.model.rollout_components(state_t, self._warm.unsqueeze(0), self.dt)
            plan_xy = nominal.stacked()[0, 1:, :2].detach().cpu().numpy().astype(float)
            agents = self.reaction.condition(agents, state[:2], plan_xy)
        if self._hold is not None:
            agents = hold_covariances(agents, self._hold)
        ctx = CriticContext(self.path, start_s,
                            self.path.segment_window(state[:2], self._reach), self.weights, self.model.limits.v_max,
                            self.walls, agents, self.threshold, self.horizon, self.dt,
                            tail_scale=self.weights["stall_risk_factor"] if self.stalled else 1.0)
        brake = None  # the braking sample depends on the state alone: built once for all iterations
        if self._use_brake:
            brake = torch.as_tensor(self.model.brake_controls(state, self.horizon, self.dt), dtype=self.dtype,
                                    device=self.device).unsqueeze(0)
        average = self._warm
        for _ in range(self.config["mppi"]["iterations"]):  # each iteration samples around the last one's average
            traj, applied = self.model.rollout_components(state_t, self._sample_controls(average, brake), self.dt,
                                                          self._sample_speed_limit)
            costs, over, _ = score(self.critics, traj, ctx)
            costs = sanitize_costs(costs)
            weights, eta, rho = self.temperature.weights(costs)
            average = weighted_controls(weights, applied)
        n_top = min(self.config["top_samples"], costs.shape[0])
        top_costs, top_idx = torch.topk(costs, max(n_top, 1), largest=False)
        best = int(top_idx[0])
        plan_states, plan_controls, plan_over, cp = self._rollout_plan(state_t, average, ctx)
        used_best = False
        if self._fallback_to_best and plan_over and not bool(over[best]):
            # The average of samples passing an agent on either side can run through it (paper, Remark);
            # the lowest-cost sample, which respects the threshold, is the plan instead.
            plan_states, plan_controls, plan_over, cp = self._rollout_plan(state_t, applied[best], ctx)
            used_best = True
        self._warm = shift_controls(plan_controls)
        self.steps += 1
        top_costs, top_idx = top_costs[:n_top], top_idx[:n_top]
        plan_np = plan_states.detach().cpu().numpy().astype(float)
        command = plan_np[1, [STATE_V, STATE_OMEGA]].copy()
        diag = PlanDiagnostics(
            planner=self.name, estimator=self.estimator_name, beta=float(self.temperature.beta), eta=eta,
            min_cost=rho, samples_over_threshold=int(over.sum()), num_samples=int(costs.shape[0]),
            num_agents=agents.num_agents, dropped_agents=agents.dropped, ignored_agents=agents.ignored,
            prediction_age=agents.age)
        if cp is not None:
            diag.cp_first, diag.cp_max = float(cp[0]), float(cp.max())
            diag.steps_over_threshold = int((cp > self.threshold).sum())
        diag.status, diag.reason = step_status(self._use_brake and best == self.num_noise_samples, diag.num_samples,
                                               diag.samples_over_threshold, used_best, plan_over,
                                               diag.steps_over_threshold)
        if self.stalled:
            diag.reason += "; stalled (under %.0f %% of v_ref for %.1f s): risk beyond step %s x %.2f" % (
                100.0 * self.weights["stall_progress"], self.weights["stall_time"],
                self.weights["risk_strict_steps"], self.weights["stall_risk_factor"])
        if not np.all(np.isfinite(command)):
            command = self.brake_command(state)
            diag.status, diag.reason = STATUS_ERROR, "non-finite plan: braking"
            self._warm.zero_()
        diag.compute_time = time.perf_counter() - start
        return PlanResult(command=command, controls=plan_controls.detach().cpu().numpy().astype(float),
                          states=plan_np, top_states=traj.take(top_idx).stacked().detach().cpu().numpy().astype(float),
                          top_costs=top_costs.detach().cpu().numpy().astype(float), diagnostics=diag, cp=cp)

    def _stopped(self, state: np.ndarray, status: str, reason: str, start: float, brake: bool,
                 agents: Optional[PlanningAgents] = None) -> PlanResult:
        """Result that stops the robot: a braking plan; command zero (``brake=False``) or one braking step."""
        self._warm.zero_()
        agents = agents or empty_agents(self.horizon, self.device, self.dtype)
        diag = PlanDiagnostics(planner=self.name, estimator=self.estimator_name, status=status, reason=reason,
                               beta=float(self.temperature.beta), num_agents=0, dropped_agents=agents.dropped,
                               prediction_age=agents.age, compute_time=time.perf_counter() - start)
        return braking_result(self.model, state, self.horizon, self.dt, brake, diag)

