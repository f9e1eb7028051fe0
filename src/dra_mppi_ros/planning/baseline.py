"""What the non-MPPI planners (:mod:`.sh_mpc`, :mod:`.frenet`) share: the :class:`~.protocol.Planner` surface.

The same inputs and checks as :class:`~dra_mppi_ros.planning.planner.MppiPlanner` (state and ``now`` checked,
no path -> brake, goal reached -> stop, stale or unsafe prediction -> brake with the reason, the one validity
rule of :func:`dra_mppi_ros.validity.check_prediction`, agents aligned to the plan's steps by
:func:`~.agents.prepare_agents`), the same robot model and limits, the same diagnostics: the CP of the
applied plan (first step, max over the horizon, steps over sigma) computed with ``plan_estimator``.
Subclasses implement :meth:`BaselinePlanner._step`. Numpy float64 on the CPU.
"""

from __future__ import annotations

import abc
import math
import time
from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np
import torch

from dra_mppi_ros.dynamics import UnicycleLimits, UnicycleModel
from dra_mppi_ros.planning.agents import PlanningAgents, empty_agents
from dra_mppi_ros.planning.config import validate_planner_config
from dra_mppi_ros.planning.costs import Walls
from dra_mppi_ros.planning.guard import GuardedPlanner
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.planning.result import (
    PlanDiagnostics,
    PlanResult,
    braking_result,
)


class BaselinePlanner(GuardedPlanner):
    """Common part of the SH-MPC and Frenet planners (see the module docstring)."""

    #: registry name, set by the subclass
    name = ""

    def __init__(self, config: Mapping[str, Any]) -> None:
        cfg = validate_planner_config(config)
        self.config = cfg
        self.device = torch.device("cpu")
        self.dtype = torch.float64
        self.horizon, self.dt = cfg["horizon"], cfg["dt"]
        self.num_samples = 0
        robot = dict(cfg["robot"])
        self.robot_radius = robot.pop("radius")
        self.model = UnicycleModel(UnicycleLimits(**robot))
        self.estimator_name = ""
        self._apply_live(cfg)
        bound = cfg["boundary"]
        self.set_boundary(bound["y_min"], bound["y_max"], bound["segments"], bound["margin"])
        ref = cfg["reference"]
        self.goal_tolerance = ref["goal_tolerance"]
        self.path: Optional[ReferencePath] = None
        if ref["path"]:
            self.set_reference_path(ref["path"], ref["goal"])
        lim = self.model.limits
        self._reach = max(abs(lim.v_max), abs(lim.v_min)) * self.horizon * self.dt + cfg["agents"]["relevance_margin"]
        self.reset()

    # ------------------------------------------------------------------ set-up and live tuning
    def _apply_live(self, cfg: Dict[str, Any]) -> None:
        from dra_mppi_ros.planning.registry import _estimator, estimator_names

        method, plan_method = estimator_names(cfg)
        old = getattr(self, "plan_method", None)
        plan_estimator = self._plan_estimator if old == plan_method else _estimator(plan_method, cfg, self.device,
                                                                                   self.dtype)
        self._configure(cfg, method)  # subclass part first: may raise, nothing changed
        self._plan_estimator, self.plan_method = plan_estimator, plan_method
        self.config, self.threshold, self.weights = cfg, cfg["risk_threshold"], cfg["cost"]

    def _configure(self, cfg: Dict[str, Any], method: str) -> None:
        """Subclass hook of :meth:`_apply_live` (``method``: the configured risk estimator)."""

    def set_boundary(self, y_min: Optional[float] = None, y_max: Optional[float] = None,
                     segments: Sequence[Sequence[float]] = (), margin: Optional[float] = None) -> None:
        """Static walls: corridor lines ``y_min`` / ``y_max`` and segments ``[x0, y0, x1, y1]``; margin [m]."""
        if y_min is not None and y_max is not None and y_min >= y_max:
            raise ValueError("set_boundary: y_min (%r) must be below y_max (%r)" % (y_min, y_max))
        margin = self.robot_radius if margin is None else margin
        self.walls = Walls(y_min, y_max, segments, margin, self.device, self.dtype)
        self.wall_segments = np.asarray([list(map(float, s)) for s in segments], dtype=float).reshape(-1, 4)
        self.wall_margin = float(margin)

    def reset(self) -> None:
        """Forget the warm start and per-run state."""
        self.steps = 0

    # ------------------------------------------------------------------ the step (GuardedPlanner.plan calls)
    def _planned(self, state: np.ndarray, agents: PlanningAgents, start: float) -> PlanResult:
        result = self._step(state, agents)
        self.steps += 1
        result.diagnostics.compute_time = time.perf_counter() - start
        return result

    @abc.abstractmethod
    def _step(self, state: np.ndarray, agents: PlanningAgents) -> PlanResult:
        """The planner's own step from a checked state [5] and the prepared agents (each subclass: sh_mpc, frenet)."""

    # ------------------------------------------------------------------ helpers for subclasses
    def diagnostics(self, agents: PlanningAgents, **fields: Any) -> PlanDiagnostics:
        return PlanDiagnostics(planner=self.name, estimator=self.estimator_name, num_agents=agents.num_agents,
                               dropped_agents=agents.dropped, ignored_agents=agents.ignored,
                               prediction_age=agents.age, **fields)

    def collision_probability(self, positions: np.ndarray, agents: PlanningAgents, estimator=None) -> np.ndarray:
        """Joint CP [K, T] of ``positions`` [K, T, 2] (``estimator``: default the plan estimator)."""
        positions = np.asarray(positions, dtype=float)
        if agents.num_agents == 0:
            return np.zeros(positions.shape[:2])
        est = self._plan_estimator if estimator is None else estimator
        cp = est(torch.as_tensor(positions, dtype=self.dtype), agents.means, agents.covariances, agents.weights,
                 agents.radii)
        return cp.detach().cpu().numpy().astype(float)

    def set_plan_risk(self, diag: PlanDiagnostics, states: np.ndarray, agents: PlanningAgents) -> np.ndarray:
        """CP [T] of the plan ``states`` [T+1, 5] into ``diag`` (cp_first, cp_max, steps_over_threshold)."""
        cp = self.collision_probability(states[None, 1:, :2], agents)[0]
        diag.cp_first, diag.cp_max = float(cp[0]), float(cp.max())
        diag.steps_over_threshold = int((cp > self.threshold).sum())
        return cp

    def rollout(self, state: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """States [T+1, 5] of ``controls`` [T, 2] from ``state`` through the unicycle (bounds applied): the
        step of :class:`~dra_mppi_ros.dynamics.UnicycleModel` in scalar arithmetic (one state is too small
        for numpy's per-call overhead)."""
        lim, dt = self.model.limits, self.dt
        x, y, psi, v, w = (float(value) for value in state)
        out = np.empty((len(controls) + 1, 5))
        out[0] = x, y, psi, v, w
        for k, (a, alpha) in enumerate(np.asarray(controls, dtype=float).tolist()):
            v_lo, v_hi = v + lim.a_min * dt, v + lim.a_max * dt
            w_lo, w_hi = w - lim.alpha_max * dt, w + lim.alpha_max * dt
            v1 = min(max(v + a * dt, v_lo), v_hi)
            w1 = min(max(w + alpha * dt, w_lo), w_hi)
            v1 = min(max(v1, min(max(v_lo, lim.v_min), v_hi)), max(min(v_hi, lim.v_max), v_lo))
            w1 = min(max(w1, min(max(w_lo, -lim.omega_max), w_hi)), max(min(w_hi, lim.omega_max), w_lo))
            psi1 = psi + 0.5 * (w + w1) * dt
            mid, vm = 0.5 * (psi + psi1), 0.5 * (v + v1)
            x, y = x + vm * math.cos(mid) * dt, y + vm * math.sin(mid) * dt
            psi, v, w = psi1, v1, w1
            out[k + 1] = x, y, psi, v, w
        return out

    def reference_speeds(self, s: np.ndarray) -> np.ndarray:
        """``v_ref`` capped at ``sqrt(2 goal_decel remaining)`` at arc lengths ``s`` [...]."""
        v_ref, decel = self.weights["v_ref"], self.weights["goal_decel"]
        if decel <= 0.0:
            return np.full(np.shape(s), v_ref)
        remaining = np.maximum(self.path.goal_s - np.asarray(s, dtype=float), 0.0)
        return np.minimum(np.sqrt(2.0 * decel * remaining), v_ref)

    def braking(self, state: np.ndarray, agents: PlanningAgents, status: str, reason: str,
                **fields: Any) -> PlanResult:
        """The braking plan (one braking step commanded) with its CP, ``status`` and ``reason``."""
        diag = self.diagnostics(agents, status=status, reason=reason, **fields)
        result = braking_result(self.model, state, self.horizon, self.dt, True, diag)
        result.cp = self.set_plan_risk(diag, result.states, agents)
        return result

    def _stopped(self, state: np.ndarray, status: str, reason: str, start: float, brake: bool,
                 agents: Optional[PlanningAgents] = None) -> PlanResult:
        """Result that stops the robot: a braking plan; command zero (``brake=False``) or one braking step."""
        self.reset()
        agents = agents or empty_agents(self.horizon, self.device, self.dtype)
        diag = PlanDiagnostics(planner=self.name, estimator=self.estimator_name, status=status, reason=reason,
                               num_agents=0, dropped_agents=agents.dropped, prediction_age=agents.age,
                               compute_time=time.perf_counter() - start)
        return braking_result(self.model, state, self.horizon, self.dt, brake, diag)


def path_frame(path: ReferencePath, s: np.ndarray):
    """Point [..., 2] and unit tangent [..., 2] of the polyline ``path`` at arc lengths ``s`` [...]
    (extended straight beyond either end)."""
    s = np.asarray(s, dtype=float)
    i = np.clip(np.searchsorted(path.seg_s0, s, side="right") - 1, 0, path.num_segments - 1)
    tangent = path.seg_vec[i] / path.seg_len[i][..., None]
    point = path.seg_start[i] + (s - path.seg_s0[i])[..., None] * tangent
    return point, tangent


def project(path: ReferencePath, xy: np.ndarray):
    """Arc length [N], signed lateral offset [N] (left of the path positive) and unit tangent [N, 2] of ``xy``
    [N, 2] on ``path`` (closest segment)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    rel = xy[:, None, :] - path.seg_start[None]  # [N, S, 2]
    tau = np.clip((rel * path.seg_vec[None]).sum(-1) / path.seg_len[None] ** 2, 0.0, 1.0)
    # beyond the ends: straight extension of the first / last segment
    raw = (rel * path.seg_vec[None]).sum(-1) / path.seg_len[None] ** 2
    tau[:, 0] = np.minimum(raw[:, 0], tau[:, 0]) if path.num_segments > 1 else raw[:, 0]
    tau[:, -1] = np.maximum(raw[:, -1], tau[:, -1]) if path.num_segments > 1 else raw[:, -1]
    foot = path.seg_start[None] + tau[..., None] * path.seg_vec[None]
    dist2 = ((xy[:, None, :] - foot) ** 2).sum(-1)
    best = np.argmin(dist2, axis=1)
    rows = np.arange(len(xy))
    tangent = path.seg_vec[best] / path.seg_len[best][:, None]
    s = path.seg_s0[best] + tau[rows, best] * path.seg_len[best]
    d = xy - foot[rows, best]
    lateral = tangent[:, 0] * d[:, 1] - tangent[:, 1] * d[:, 0]
    return s, lateral, tangent
