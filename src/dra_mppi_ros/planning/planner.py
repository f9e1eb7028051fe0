"""MPPI planners: DRA-MPPI (risk-aware, paper Algorithm 1) and the vanilla MPPI baseline.

One :meth:`MppiPlanner.plan` call per control period:

1. ``V_k = clip(U_init + E_k)`` for the ``K - 2`` Halton-spline noise sequences ``E_k``, plus the sample
   that brakes to zero velocity and the warm start ``U_init`` itself (no noise);
2. roll all K out through the second-order unicycle (the realised accelerations replace ``V_k``, so the
   average below only mixes feasible sequences);
3. ``S_k`` = tracking + speed + rotation + walls + the agent term: ``risk`` for DRA-MPPI (the joint
   collision probability of every rollout step from :mod:`dra_mppi_ros.risk`), a distance penalty
   around the mean predicted positions for vanilla MPPI;
4. importance weights with the online temperature, ``U* = sum_k w_k V_k``, the plan rolled out and, for
   DRA-MPPI, its CP evaluated once more; the shifted ``U*`` is the next warm start;
5. the command is the velocity set-point ``(v, omega)`` of the plan after one step.

Everything is batched over K on one torch device; only the rollout loops over T.
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from dra_mppi_ros.configuration import ConfigError, load_yaml
from dra_mppi_ros.dynamics import Trajectories, UnicycleLimits, UnicycleModel
from dra_mppi_ros.planning.agents import PlanningAgents, empty_agents, prepare_agents
from dra_mppi_ros.planning.config import merge_config, validate_planner_config
from dra_mppi_ros.planning.costs import (
    Walls,
    along_path_speed,
    clearance_to_agents,
    proximity_cost,
    reference_speed,
    risk_cost,
    rotation_cost,
    speed_cost,
    tracking_cost,
    wall_cost,
)
from dra_mppi_ros.planning.mppi import TemperatureAdapter, sanitize_costs, shift_controls, weighted_controls
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.planning.result import (
    STATUS_BRAKING,
    STATUS_ERROR,
    STATUS_GOAL_REACHED,
    STATUS_OK,
    PlanDiagnostics,
    PlanResult,
)
from dra_mppi_ros.sampling import HaltonSplineNoise
from dra_mppi_ros.types import STATE_OMEGA, STATE_V, MixturePrediction
from dra_mppi_ros.validity import DROPPED, UNSAFE, check_prediction, report_repairs

#: ``estimator_factory(method, device=, dtype=, n_mc=, seed=)`` -> callable
#: ``(positions [K, T, 2], means, covariances, weights, radius) -> cp [K, T]`` (see dra_mppi_ros.risk).
EstimatorFactory = Callable[..., Callable[..., torch.Tensor]]


def resolve_device(name: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; otherwise ``torch.device(name)`` (must be available)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device: %r requested but CUDA is not available" % name)
    return device


class MppiPlanner:
    """Shared MPPI machinery; subclasses add the agent cost term. Build one with :func:`make_planner`.

    ``config``: a mapping validated against :data:`~dra_mppi_ros.planning.config.PLANNER_SCHEMA`
    (unknown keys raise :class:`ConfigError`; missing keys take defaults).
    """

    name = "mppi"

    def __init__(self, config: Optional[Mapping[str, Any]] = None) -> None:
        cfg = validate_planner_config(config)
        self.config = cfg
        if cfg["threads"] is not None:
            torch.set_num_threads(cfg["threads"])
        self.device = resolve_device(cfg["device"])
        self.dtype = torch.float32 if cfg["dtype"] == "float32" else torch.float64
        self.horizon = cfg["horizon"]
        self.dt = cfg["dt"]
        self.num_samples = cfg["num_samples"]
        self.threshold = cfg["risk_threshold"]
        robot = dict(cfg["robot"])
        self.robot_radius = robot.pop("radius")
        self.model = UnicycleModel(UnicycleLimits(**robot))
        samp = cfg["sampling"]
        self._use_brake = samp["brake_sample"]
        self._use_warm = samp["warm_start_sample"]
        self.num_noise_samples = self.num_samples - int(self._use_brake) - int(self._use_warm)
        self.noise = HaltonSplineNoise(
            self.num_noise_samples,
            self.horizon,
            samp["noise_std"],
            knot_every=samp["knot_every"],
            degree=samp["spline_degree"],
            seed=cfg["seed"],
            shift_each_step=samp["shift_each_step"],
            device=self.device,
            dtype=self.dtype,
        )
        m = cfg["mppi"]
        self._fallback_to_best = m["fallback_to_best"]
        self.temperature = TemperatureAdapter(
            beta=m["beta_init"], eta_min=m["eta_min"], eta_max=m["eta_max"], decrease=m["beta_decrease"],
            increase=m["beta_increase"], beta_min=m["beta_min"], beta_max=m["beta_max"],
            updates_per_step=m["beta_updates_per_step"],
        )
        self.weights = cfg["cost"]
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

    # ------------------------------------------------------------------ live tuning
    #: What a running planner can change between steps (:meth:`retune`): name -> key path in the config.
    LIVE_KEYS = {
        "risk_threshold": ("risk_threshold",),
        "risk_soft": ("cost", "risk_soft"),
        "risk_hard": ("cost", "risk_hard"),
        "v_ref": ("cost", "v_ref"),
        "estimator": ("estimator",),
    }

    def live_values(self) -> Dict[str, Any]:
        """The current values of :attr:`LIVE_KEYS` (``estimator``: the one running, "" for vanilla MPPI)."""
        out = {}
        for name, path in self.LIVE_KEYS.items():
            value: Any = self.config
            for key in path:
                value = value[key]
            out[name] = value
        if self.estimator_name:
            out["estimator"] = self.estimator_name
        elif out["estimator"] is None:  # vanilla MPPI runs none: report what dra_mppi would run
            from dra_mppi_ros import risk

            out["estimator"] = risk.DEFAULT_METHOD
        return out

    def retune(self, changes: Mapping[str, Any]) -> Dict[str, Any]:
        """Apply ``changes`` (names of :attr:`LIVE_KEYS` -> values) between two steps, validated by the planner
        schema exactly like the YAML. A rejected value raises :class:`ConfigError` naming the key and changes
        nothing. Returns :meth:`live_values` after the change."""
        unknown = sorted(set(changes) - set(self.LIVE_KEYS))
        if unknown:
            raise ConfigError("live tuning: unknown key(s) %s (tunable: %s)" % (
                ", ".join(repr(k) for k in unknown), ", ".join(self.LIVE_KEYS)))
        overrides: Dict[str, Any] = {}
        for name, value in changes.items():
            path = self.LIVE_KEYS[name]
            node = overrides
            for key in path[:-1]:
                node = node.setdefault(key, {})
            node[path[-1]] = value
        cfg = validate_planner_config(merge_config(self.config, overrides), source="live tuning")
        self._apply_live(cfg)
        return self.live_values()

    def _apply_live(self, cfg: Dict[str, Any]) -> None:
        self.config = cfg
        self.threshold = cfg["risk_threshold"]
        self.weights = cfg["cost"]

    # ------------------------------------------------------------------ set-up
    @classmethod
    def from_yaml(cls, path: Union[str, os.PathLike], overrides: Optional[Mapping[str, Any]] = None, **kwargs):
        """Build from a YAML file (plus ``overrides`` merged in); errors name the file."""
        data = merge_config(load_yaml(path), overrides)
        try:
            validate_planner_config(data)
        except ConfigError as exc:
            raise ConfigError("%s: %s" % (os.fspath(path), exc)) from None
        if cls is MppiPlanner:
            return make_planner(data, **kwargs)
        planner = cls(data, **kwargs)
        warm_up(planner)
        return planner

    @property
    def estimator_name(self) -> str:
        return ""

    def set_reference_path(self, points: Sequence[Sequence[float]], goal: Optional[Sequence[float]] = None) -> None:
        """Reference polyline ``[P, 2]`` (P >= 2) and the goal ``[2]`` on it (default: its last point)."""
        self.path = ReferencePath(points, goal, device=self.device, dtype=self.dtype)

    def set_boundary(
        self,
        y_min: Optional[float] = None,
        y_max: Optional[float] = None,
        segments: Sequence[Sequence[float]] = (),
        margin: Optional[float] = None,
    ) -> None:
        """Static walls: corridor lines ``y_min`` / ``y_max`` and segments ``[x0, y0, x1, y1]``; margin [m]."""
        if y_min is not None and y_max is not None and y_min >= y_max:
            raise ValueError("set_boundary: y_min (%r) must be below y_max (%r)" % (y_min, y_max))
        self.walls = Walls(
            y_min, y_max, segments, self.robot_radius if margin is None else margin, self.device, self.dtype
        )

    def reset(self) -> None:
        """Forget the warm start and the temperature; restart the noise from the seed."""
        self._warm.zero_()
        self.temperature.reset()
        self.noise.reset()
        self.steps = 0

    @property
    def warm_start(self) -> np.ndarray:
        """The control sequence [T, 2] the next step starts from (the shifted previous plan)."""
        return self._warm.detach().cpu().numpy().copy()

    def brake_command(self, state: Sequence[float]) -> np.ndarray:
        """Velocity set-point [2] after one step of braking towards zero at the largest deceleration."""
        state = _check_state(state)
        control = self.model.brake_controls(state, 1, self.dt)[0]
        return self.model.step(state, control, self.dt)[[STATE_V, STATE_OMEGA]]

    # ------------------------------------------------------------------ agent term (per variant)
    def _agent_terms(self, traj: Trajectories, agents: PlanningAgents, for_plan: bool):
        """The agent cost term for K rollouts.

        Returns ``(cost [K], over [K] bool, cp [K, T] or None)``: ``over`` marks rollouts that violate the
        variant's safety criterion (CP > sigma at some step; overlap with a mean agent for vanilla MPPI);
        ``for_plan`` selects the estimator kept for the applied plan.
        """
        k = traj.x.shape[0]
        zeros = torch.zeros(k, dtype=traj.x.dtype, device=traj.x.device)
        return zeros, torch.zeros(k, dtype=torch.bool, device=traj.x.device), None

    # ------------------------------------------------------------------ the step
    def plan(
        self, state: Sequence[float], prediction: Optional[MixturePrediction] = None, now: float = 0.0
    ) -> PlanResult:
        """Plan from ``state`` [5] = [x, y, psi, v, omega] given the agents' ``prediction`` at time ``now`` [s]."""
        start = time.perf_counter()
        state = _check_state(state)
        now = float(now)
        if not np.isfinite(now):
            raise ValueError("plan: now must be a finite time [s], got %r" % (now,))
        if prediction is not None and not isinstance(prediction, MixturePrediction):
            raise TypeError("plan: prediction must be a MixturePrediction or None, got %s" % type(prediction).__name__)
        result = self._plan(state, prediction, now, start)
        result.diagnostics.stamp = now
        return result

    def _plan(self, state: np.ndarray, prediction: Optional[MixturePrediction], now: float, start: float):
        if self.path is None:
            return self._stopped(state, STATUS_BRAKING, "no reference path", start, brake=True)
        remaining = self.path.remaining(state[:2])
        if remaining <= self.goal_tolerance:
            return self._stopped(state, STATUS_GOAL_REACHED, "goal reached (%.2f m left)" % remaining, start,
                                 brake=False)
        max_age = self.config["agents"]["max_prediction_age"]
        if prediction is not None and max_age is not None and now - float(prediction.stamp) > max_age:
            agents = empty_agents(self.horizon, self.device, self.dtype, age=now - float(prediction.stamp))
            return self._stopped(state, STATUS_BRAKING, "predictions stale (%.2f s old)" % agents.age, start,
                                 brake=True, agents=agents)
        checked = None
        if prediction is not None:
            checked = check_prediction(prediction)
            if not checked.safe:
                agents = empty_agents(self.horizon, self.device, self.dtype, dropped=checked.num_dropped,
                                      age=now - float(prediction.stamp))
                return self._stopped(state, STATUS_BRAKING, "prediction invalid: " + checked.summary(UNSAFE),
                                     start, brake=True, agents=agents)
            report_repairs(checked)
            prediction = checked.prediction
        agents = prepare_agents(
            prediction, now, self.dt, self.horizon, state[:2], self.robot_radius, self._reach,
            self.config["agents"]["covariance_floor"], self.device, self.dtype,
            dropped=checked.num_dropped if checked is not None else 0,
        )
        result = self._mppi_step(state, agents, start)
        if checked is not None and checked.dropped and result.diagnostics.status == STATUS_OK:
            result.diagnostics.reason = "ok; dropped %d invalid agent(s): %s" % (
                checked.num_dropped, checked.summary(DROPPED))
        return result

    def _sample_controls(self, state: np.ndarray) -> torch.Tensor:
        """Sampled control sequences V [K, T, 2]: noise around the warm start, then brake, then warm start."""
        parts = [self.model.clamp_controls(self._warm.unsqueeze(0) + self.noise.sample())]
        if self._use_brake:
            brake = self.model.brake_controls(state, self.horizon, self.dt)
            parts.append(torch.as_tensor(brake, dtype=self.dtype, device=self.device).unsqueeze(0))
        if self._use_warm:
            parts.append(self._warm.unsqueeze(0))
        return torch.cat(parts, dim=0)

    def _costs(self, traj: Trajectories, start_s: float, segments: torch.Tensor) -> torch.Tensor:
        """Every cost term except the agents': tracking, speed, overspeed, rotation, walls -> [K]."""
        w = self.weights
        x, y, v = traj.x[:, 1:], traj.y[:, 1:], traj.v[:, 1:]
        target = start_s + w["v_ref"] * self.horizon * self.dt
        cost, remaining, tx, ty = tracking_cost(x, y, self.path, start_s, w["progress"], w["lateral"], segments, target)
        v_ref = reference_speed(remaining, w["v_ref"], w["goal_decel"])
        cost = cost + speed_cost(along_path_speed(v, traj.psi[:, 1:], tx, ty), v_ref, w["speed"])
        cost = cost + rotation_cost(traj.omega[:, 1:], w["rotation"])
        if w["overspeed"] > 0.0:
            cost = cost + w["overspeed"] * (v - self.model.limits.v_max).clamp_min(0.0).sum(dim=1)
        if not self.walls.empty:
            cost = cost + wall_cost(x, y, self.walls, w["wall_hard"], w["wall_soft"])
        return cost

    def _rollout_plan(self, state_t: torch.Tensor, controls: torch.Tensor, agents: PlanningAgents):
        """Roll one control sequence [T, 2] out within the hard bounds and evaluate its agent term.

        Returns ``(states [T+1, 5], realised controls [T, 2], over: bool, cp [T] numpy or None)``.
        """
        traj, applied = self.model.rollout_components(state_t, controls.unsqueeze(0), self.dt)
        _, over, cp = self._agent_terms(traj, agents, for_plan=True)
        cp_np = None if cp is None else cp[0].detach().cpu().numpy().astype(float)
        return traj.stacked()[0], applied[0], bool(over[0]), cp_np

    def _mppi_step(self, state: np.ndarray, agents: PlanningAgents, start: float) -> PlanResult:
        state_t = torch.as_tensor(state, dtype=self.dtype, device=self.device)
        controls = self._sample_controls(state)
        traj, applied = self.model.rollout_components(state_t, controls, self.dt, self._sample_speed_limit)
        start_s, _ = self.path.project_point(state[:2])
        segments = self.path.segment_window(state[:2], self._reach)
        costs = self._costs(traj, start_s, segments)
        agent_cost, over, _ = self._agent_terms(traj, agents, for_plan=False)
        costs = sanitize_costs(costs + agent_cost)
        weights, eta, rho = self.temperature.weights(costs)
        n_top = min(self.config["top_samples"], costs.shape[0])
        top_costs, top_idx = torch.topk(costs, max(n_top, 1), largest=False)
        best = int(top_idx[0])
        plan_states, plan_controls, plan_over, cp = self._rollout_plan(
            state_t, weighted_controls(weights, applied), agents
        )
        used_best = False
        if self._fallback_to_best and plan_over and not bool(over[best]):
            # The average of samples passing an agent on either side can run through it (paper, Remark);
            # the lowest-cost sample, which respects the threshold, is the plan instead.
            plan_states, plan_controls, plan_over, cp = self._rollout_plan(state_t, applied[best], agents)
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
            prediction_age=agents.age,
        )
        if cp is not None:
            diag.cp_first = float(cp[0])
            diag.cp_max = float(cp.max())
            diag.steps_over_threshold = int((cp > self.threshold).sum())
        status, reason = STATUS_OK, "ok"
        if self._use_brake and best == self.num_noise_samples:
            status, reason = STATUS_BRAKING, "the braking sample has the lowest cost"
        if diag.num_samples and diag.samples_over_threshold == diag.num_samples:
            reason = "every sample exceeds the risk threshold: plan minimises it"
        elif used_best:
            reason = "averaged plan crossed the threshold: lowest-cost sample used"
        elif plan_over:
            reason = "plan exceeds the risk threshold at %d steps" % diag.steps_over_threshold
        if not np.all(np.isfinite(command)):
            command = self.brake_command(state)
            status, reason = STATUS_ERROR, "non-finite plan: braking"
            self._warm.zero_()
        diag.status, diag.reason = status, reason
        diag.compute_time = time.perf_counter() - start
        return PlanResult(
            command=command,
            controls=plan_controls.detach().cpu().numpy().astype(float),
            states=plan_np,
            top_states=traj.take(top_idx).stacked().detach().cpu().numpy().astype(float),
            top_costs=top_costs.detach().cpu().numpy().astype(float),
            diagnostics=diag,
            cp=cp,
        )

    def _stopped(self, state: np.ndarray, status: str, reason: str, start: float, brake: bool,
                 agents: Optional[PlanningAgents] = None) -> PlanResult:
        """Result that stops the robot: a braking plan; command zero (``brake=False``) or one braking step."""
        self._warm.zero_()
        controls = self.model.brake_controls(state, self.horizon, self.dt)
        states = [state]
        for control in controls:
            states.append(self.model.step(states[-1], control, self.dt))
        states_np = np.stack(states)
        command = states_np[1, [STATE_V, STATE_OMEGA]].copy() if brake else np.zeros(2)
        agents = agents or empty_agents(self.horizon, self.device, self.dtype)
        diag = PlanDiagnostics(
            planner=self.name, estimator=self.estimator_name, status=status, reason=reason,
            beta=float(self.temperature.beta), num_agents=0, dropped_agents=agents.dropped,
            prediction_age=agents.age, compute_time=time.perf_counter() - start,
        )
        return PlanResult(
            command=command, controls=controls, states=states_np, top_states=np.zeros((0, self.horizon + 1, 5)),
            top_costs=np.zeros(0), diagnostics=diag, cp=None,
        )


def warm_up(planner: MppiPlanner) -> None:
    """One planning step on a synthetic scene (isotropic, anisotropic and multi-modal agents) so that lazy
    allocations and first-call costs are paid now; then the planner is reset (state as constructed)."""
    path = planner.path
    steps = planner.horizon
    t = planner.dt * np.arange(1, steps + 1)
    means = np.zeros((2, 2, steps, 2))
    means[:, :, :, 0] = np.array([3.0, 4.0])[:, None, None] - 0.5 * t
    means[1, 1, :, 1] = 0.3 * t
    covs = np.broadcast_to(np.diag([0.04, 0.04]), (2, 2, steps, 2, 2)).copy()
    covs[1] = np.array([[0.09, 0.02], [0.02, 0.04]])
    prediction = MixturePrediction([0, 1], [0.3, 0.3], means, covs, [[1.0, 0.0], [0.7, 0.3]], planner.dt)
    try:
        planner.set_reference_path([[0.0, 0.0], [10.0, 0.0], [20.0, 1.0]])
        planner.plan([0.0, 0.0, 0.0, 1.0, 0.0], prediction, 0.0)
    finally:
        planner.path = path
        planner.reset()


class DraMppiPlanner(MppiPlanner):
    """DRA-MPPI: ``C_risk = sum_t omega_soft P_t + omega_hard 1[P_t > sigma]`` with P from a risk estimator.

    ``estimator_factory`` defaults to :func:`dra_mppi_ros.risk.make_estimator`; two estimators are built at
    construction, ``estimator`` for the K rollouts and ``plan_estimator`` (default ``exact``) for the
    applied plan's CP (diagnostics and the best-sample fallback), so that each keeps its buffers. An
    injected factory builds both with the ``estimator`` name.
    """

    name = "dra_mppi"

    def __init__(self, config: Optional[Mapping[str, Any]] = None,
                 estimator_factory: Optional[EstimatorFactory] = None) -> None:
        super().__init__(config)
        self._custom_factory = estimator_factory is not None
        if estimator_factory is None:
            from dra_mppi_ros import risk

            estimator_factory = risk.make_estimator
        self._factory = estimator_factory
        self.method, self.plan_method, self.estimator, self.plan_estimator = self._estimators(self.config)

    def _estimators(self, cfg: Mapping[str, Any]):
        """``(method, plan_method, estimator, plan_estimator)`` for ``cfg``; an unknown name raises ConfigError."""
        method, plan_method = cfg["estimator"], cfg["plan_estimator"]
        if not self._custom_factory:
            from dra_mppi_ros import risk

            method = risk.DEFAULT_METHOD if method is None else method
            plan_method = method if plan_method is None else plan_method
            for key, name in (("estimator", method), ("plan_estimator", plan_method)):
                if name not in risk.METHODS:
                    raise ConfigError(
                        "%s: %r is not one of %s" % (key, name, ", ".join(repr(m) for m in risk.METHODS))
                    )
        else:
            method = "custom" if method is None else method
            plan_method = method
        options = dict(n_mc=cfg["n_mc"], seed=cfg["seed"])
        reuse = getattr(self, "method", None), getattr(self, "plan_method", None)
        estimator = self.estimator if reuse[0] == method else _build_estimator(
            self._factory, method, self.device, self.dtype, options)
        plan_estimator = self.plan_estimator if reuse[1] == plan_method else _build_estimator(
            self._factory, plan_method, self.device, self.dtype, options)
        return method, plan_method, estimator, plan_estimator

    def _apply_live(self, cfg: Mapping[str, Any]) -> None:
        estimators = self._estimators(cfg)  # may raise: nothing has changed yet
        super()._apply_live(cfg)
        self.method, self.plan_method, self.estimator, self.plan_estimator = estimators

    @property
    def estimator_name(self) -> str:
        return self.method

    def reset(self) -> None:
        super().reset()
        for est in (self.estimator, self.plan_estimator):
            if hasattr(est, "reset"):
                est.reset()

    def _cp(self, estimator, positions: torch.Tensor, agents: PlanningAgents) -> torch.Tensor:
        cp = estimator(positions, agents.means, agents.covariances, agents.weights, agents.radii)
        cp = torch.as_tensor(cp, dtype=positions.dtype, device=positions.device)
        return torch.nan_to_num(cp, nan=1.0, posinf=1.0, neginf=0.0).clamp(0.0, 1.0)

    def _agent_terms(self, traj: Trajectories, agents: PlanningAgents, for_plan: bool):
        if agents.num_agents == 0:
            cost, over, _ = super()._agent_terms(traj, agents, for_plan)
            return cost, over, torch.zeros_like(traj.x[:, 1:])
        cp = self._cp(self.plan_estimator if for_plan else self.estimator, traj.positions(), agents)
        w = self.weights
        cost = risk_cost(cp, self.threshold, w["risk_soft"], w["risk_hard"])
        return cost, cp.amax(dim=1) > self.threshold, cp


class VanillaMppiPlanner(MppiPlanner):
    """Vanilla MPPI baseline: the agents are their mean predicted positions, avoided by distance only.

    ``agents.vanilla_prediction``: ``mean`` (each agent's mixture mean) or ``modes`` (every mode with
    positive weight as its own obstacle). Cost per step: ``collision`` when a rollout overlaps an agent
    (clearance < 0, clearance = distance - robot radius - agent radius) plus
    ``proximity * (proximity_margin - clearance)^2`` within the margin. No collision probability.
    """

    name = "vanilla_mppi"

    def __init__(self, config: Optional[Mapping[str, Any]] = None, estimator_factory: Any = None) -> None:
        super().__init__(config)

    def _centres(self, agents: PlanningAgents) -> Tuple[torch.Tensor, torch.Tensor]:
        """Obstacle centres [A, T, 2] and collision radii [A]."""
        if self.config["agents"]["vanilla_prediction"] == "mean":
            return torch.einsum("nm,nmtd->ntd", agents.weights, agents.means), agents.radii
        n, m = agents.weights.shape
        keep = (agents.weights > 0).reshape(-1)
        centres = agents.means.reshape(n * m, self.horizon, 2)[keep]
        radii = agents.radii.unsqueeze(1).expand(n, m).reshape(-1)[keep]
        return centres, radii

    def _agent_terms(self, traj: Trajectories, agents: PlanningAgents, for_plan: bool):
        if agents.num_agents == 0:
            return super()._agent_terms(traj, agents, for_plan)
        centres, radii = self._centres(agents)
        clearance = clearance_to_agents(traj.x[:, 1:], traj.y[:, 1:], centres, radii)
        w = self.weights
        cost = proximity_cost(clearance, w["collision"], w["proximity"], w["proximity_margin"])
        return cost, clearance.amin(dim=1) < 0, None


PLANNERS = {"dra_mppi": DraMppiPlanner, "vanilla_mppi": VanillaMppiPlanner}


def estimator_name_for(config: Mapping[str, Any]) -> str:
    """The risk estimator a planner built from the validated ``config`` runs ("" for vanilla MPPI)."""
    if config["planner"] != DraMppiPlanner.name:
        return ""
    from dra_mppi_ros import risk

    return risk.DEFAULT_METHOD if config["estimator"] is None else config["estimator"]


def make_planner(config: Optional[Mapping[str, Any]] = None, estimator_factory: Optional[EstimatorFactory] = None,
                 ) -> MppiPlanner:
    """The planner variant named by ``config['planner']`` (``dra_mppi`` or ``vanilla_mppi``), warmed up
    (:func:`warm_up`: first-call costs are paid here, not in the first control period)."""
    cfg = validate_planner_config(config)
    planner = PLANNERS[cfg["planner"]](cfg, estimator_factory=estimator_factory)
    warm_up(planner)
    return planner


def _build_estimator(factory: EstimatorFactory, method: str, device: torch.device, dtype: torch.dtype,
                     options: Mapping[str, Any]):
    """``factory(method, device=, dtype=, **options)``, leaving out the options the method does not take
    (``n_mc`` and ``seed`` only matter to sampling estimators)."""
    options = dict(options)
    while True:
        try:
            return factory(method, device=device, dtype=dtype, **options)
        except TypeError as exc:
            unknown = [name for name in options if "'%s'" % name in str(exc)]
            if not unknown:
                raise
            for name in unknown:
                options.pop(name)


def _check_state(state: Sequence[float]) -> np.ndarray:
    try:
        arr = np.asarray(state, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError("robot state must be 5 numbers [x, y, psi, v, omega], got %r" % (state,)) from None
    if arr.shape != (5,):
        raise ValueError("robot state must be [x, y, psi, v, omega] (5 values), got %d values" % arr.size)
    if not np.all(np.isfinite(arr)):
        raise ValueError("robot state must be finite, got %s" % (arr.tolist(),))
    return arr
