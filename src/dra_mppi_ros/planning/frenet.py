"""Risk-aware Frenet lattice planner (Werling et al., IJRR 2012; FISS-like refinement after Sun et al., RA-L 2022;
CP risk as in Mustafa et al., RACP, T-IV 2024), ``planner: frenet``.

One :meth:`FrenetPlanner.plan` per control period:

1. **Frenet state.** The robot's state ``[x, y, psi, v, omega]`` projected on the reference path: arc length
   ``s0``, signed lateral offset ``d0`` and, with ``dpsi = psi - path direction``, ``s0' = v cos dpsi``,
   ``d0' = v sin dpsi``, ``s0'' = -v omega sin dpsi``, ``d0'' = v omega cos dpsi`` (no tangential acceleration
   is measured: 0).
2. **Candidates.** For every terminal lateral offset ``d_T`` (``lateral_samples`` in ``[-lateral_range,
   lateral_range]``), terminal speed ``v_T`` (``speed_samples`` in ``[0, v_ref]``) and duration ``T_j``
   (``durations``): a quintic ``d(t)`` from ``(d0, d0', d0'')`` to ``(d_T, 0, 0)`` and a quartic ``s(t)`` from
   ``(s0, s0', s0'')`` to ``(v_T, 0)`` at ``T_j``, held (``d = d_T``, ``s' = v_T``) to the end of the horizon
   (T steps of dt), and converted to Cartesian states along the path. Plus the braking plan of the unicycle.
3. **Limits.** A candidate is dropped when it leaves the unicycle's limits anywhere on the horizon: speed in
   ``[v_min, v_max]`` (no motion backwards along the path), tangential acceleration in ``[a_min, a_max]``,
   yaw rate ``|omega| <= omega_max``, yaw acceleration ``|d omega / dt| <= alpha_max``, curvature
   ``<= curvature_max`` (where moving), and the wall margin.
4. **Cost** = jerk (lateral and longitudinal, integrated) + deviation (``d^2``) + speed (``(s' - v_ref)^2``,
   ``v_ref`` capped into the goal) + the CP risk of each candidate, ``risk_soft * sum_t CP_t + risk_hard *
   #{t: CP_t > sigma}`` (the weights of DRA-MPPI's risk critic, ``cost.risk_soft`` / ``cost.risk_hard``), with
   the joint CP of :mod:`dra_mppi_ros.risk` (``estimator``) against the (mixture) predictions.
5. **Refinement (FISS-like).** ``refine_iterations`` times, the ``refine_top`` cheapest feasible candidates are
   re-sampled at half the previous grid spacing around their ``(d_T, v_T, T_j)`` and evaluated the same way.
6. **Tracking.** The cheapest feasible candidate is the plan; the command is its velocity set-point after one
   step. BRAKING when the braking plan is the cheapest or nothing else is feasible. When no candidate (and not
   the braking plan) keeps CP <= sigma at every step, the plan is the one with the least summed CP instead.

Simplified with respect to the papers: lateral motion is always parameterised in time (Werling's low-speed
mode, ``d(s)``, is replaced by the curvature and yaw-rate checks, which reject sideways motion at low speed);
the reference path is a polyline (its curvature, zero on each segment, is not used in the conversion); FISS's
importance sampling is the simple local re-sampling of step 5; no stopping/velocity-keeping modes of Werling
other than the terminal speeds (0 included).
"""

from __future__ import annotations

import math
from typing import Any, Dict, Tuple

import numpy as np

from dra_mppi_ros.planning.agents import PlanningAgents
from dra_mppi_ros.planning.baseline import BaselinePlanner, path_frame, project
from dra_mppi_ros.planning.result import STATUS_BRAKING, STATUS_OK, PlanResult, braking_result


class FrenetPlanner(BaselinePlanner):
    """Frenet lattice with CP risk (see the module docstring); ``planner: frenet``."""

    name = "frenet"

    def _configure(self, cfg: Dict[str, Any], method: str) -> None:
        from dra_mppi_ros.planning.registry import _estimator

        if getattr(self, "estimator_name", "") != method or getattr(self, "_estimator", None) is None:
            self._estimator = _estimator(method, cfg, self.device, self.dtype)
        self.estimator_name = method
        self.fr = cfg["frenet"]
        self.num_samples = self._grid_size(cfg) + 1

    @staticmethod
    def _grid_size(cfg: Dict[str, Any]) -> int:
        fr = cfg["frenet"]
        refined = fr["refine_iterations"] * fr["refine_top"] * 26
        return fr["lateral_samples"] * fr["speed_samples"] * len(fr["durations"]) + refined

    # ------------------------------------------------------------------ the step
    def _step(self, state: np.ndarray, agents: PlanningAgents) -> PlanResult:
        fr, T, dt = self.fr, self.horizon, self.dt
        frenet0 = self._frenet_state(state)
        v_ref = self.weights["v_ref"]
        lat = np.linspace(-fr["lateral_range"], fr["lateral_range"], fr["lateral_samples"]) \
            if fr["lateral_samples"] > 1 else np.zeros(1)
        speeds = np.linspace(0.0, v_ref, fr["speed_samples"]) if fr["speed_samples"] > 1 else np.full(1, v_ref)
        durations = np.asarray(fr["durations"], dtype=float)
        grid = np.stack(np.meshgrid(lat, speeds, durations, indexing="ij"), -1).reshape(-1, 3)
        steps = np.array([_spacing(lat), _spacing(speeds), _spacing(durations)])
        params, costs, feasible, states, cps, accels = self._evaluate(grid, frenet0, state, agents)
        for _ in range(fr["refine_iterations"]):
            steps = steps / 2.0
            order = np.argsort(np.where(feasible, costs, np.inf))[:fr["refine_top"]]
            order = order[feasible[order]]
            if order.size == 0:
                break
            offsets = np.stack(np.meshgrid(*([np.array([-1.0, 0.0, 1.0])] * 3), indexing="ij"), -1).reshape(-1, 3)
            offsets = offsets[np.any(offsets != 0.0, axis=1)] * steps
            new = (params[order][:, None, :] + offsets[None]).reshape(-1, 3)
            new[:, 0] = np.clip(new[:, 0], -fr["lateral_range"], fr["lateral_range"])
            new[:, 1] = np.clip(new[:, 1], 0.0, self.model.limits.v_max)
            new[:, 2] = np.clip(new[:, 2], dt, None)
            p2, c2, f2, s2, cp2, a2 = self._evaluate(new, frenet0, state, agents)
            params, costs, feasible = np.concatenate([params, p2]), np.concatenate([costs, c2]), np.concatenate([
                feasible, f2])
            states, cps, accels = np.concatenate([states, s2]), np.concatenate([cps, cp2]), np.concatenate([accels, a2])
        # the braking plan, scored like the candidates
        brake = braking_result(self.model, state, T, dt, True, self.diagnostics(agents)).states
        brake_cp = self.collision_probability(brake[None, 1:, :2], agents, self._estimator)[0]
        s_b, d_b, _ = project(self.path, brake[1:, :2])
        brake_cost = self._risk_cost(brake_cp[None])[0] + fr["deviation"] * float((d_b ** 2).sum()) * dt \
            + fr["speed"] * float(((brake[1:, 3] - self.reference_speeds(s_b)) ** 2).sum()) * dt
        n_feasible = int(feasible.sum())
        masked = np.where(feasible, costs, np.inf)
        best = int(np.argmin(masked)) if n_feasible else -1
        use_brake = n_feasible == 0 or brake_cost <= masked[best]
        # No plan keeps CP <= sigma (the braking one neither): the cost's trade-off of speed against steps over
        # sigma no longer means safety, so the plan is the one with the least summed CP (expected colliding steps).
        over = (cps > self.threshold).any(axis=1)
        all_risky = bool(n_feasible) and not bool((feasible & ~over).any()) and bool((brake_cp > self.threshold).any())
        if all_risky:
            risk = np.where(feasible, cps.sum(axis=1), np.inf)
            best = int(np.argmin(risk))
            use_brake = float(brake_cp.sum()) <= risk[best]
        self._accel = 0.0
        if use_brake:
            plan_states, plan_cost = brake, brake_cost
            status = STATUS_BRAKING
            reason = "no feasible candidate: braking" if n_feasible == 0 else "the braking plan has the lowest cost"
            if all_risky:
                reason = "every candidate exceeds the risk threshold: braking minimises the summed CP"
        else:
            plan_states, plan_cost = states[best], float(costs[best])
            self._accel = float(accels[best, 1])
            status, reason = STATUS_OK, "ok; %d of %d lattice candidates feasible" % (n_feasible, len(costs))
            if all_risky:
                reason = "every candidate exceeds the risk threshold: plan minimises the summed CP"
        order = np.argsort(masked)[:min(self.config["top_samples"], n_feasible)]
        diag = self.diagnostics(agents, status=status, reason=reason, min_cost=float(plan_cost),
                                num_samples=int(len(costs) + 1),
                                samples_over_threshold=int((cps > self.threshold).any(axis=1).sum()),
                                extra=dict(candidates=int(len(costs) + 1), feasible=n_feasible,
                                           braking=bool(use_brake),
                                           best=None if use_brake else [float(v) for v in params[best]]))
        cp = self.set_plan_risk(diag, plan_states, agents)
        command = plan_states[1, 3:5].copy()
        controls = np.diff(plan_states[:, 3:5], axis=0) / dt
        return PlanResult(command=command, controls=controls, states=plan_states, top_states=states[order],
                          top_costs=costs[order], diagnostics=diag, cp=cp)

    def reset(self) -> None:
        super().reset()
        self._accel = 0.0

    def _frenet_state(self, state: np.ndarray) -> Tuple[float, float, float, float, float, float]:
        """``(s0, s0', s0'', d0, d0', d0'')`` of the robot ``state`` [5] on the path; the tangential
        acceleration, which the state does not hold, is the previous plan's one step in (0 after a brake)."""
        s, d, tangent = project(self.path, state[None, :2])
        dpsi = state[2] - math.atan2(tangent[0, 1], tangent[0, 0])
        v, w, a = float(state[3]), float(state[4]), self._accel
        c, sn = math.cos(dpsi), math.sin(dpsi)
        return float(s[0]), v * c, a * c - v * w * sn, float(d[0]), v * sn, a * sn + v * w * c

    def _evaluate(self, params: np.ndarray, frenet0, state: np.ndarray, agents: PlanningAgents):
        """Candidates ``params`` [K, 3] = (d_T, v_T, T_j) -> params, cost [K], feasible [K], states [K, T+1, 5],
        CP [K, T], tangential acceleration [K, T+1]."""
        fr, T, dt, lim = self.fr, self.horizon, self.dt, self.model.limits
        s0, sd0, sdd0, d0, dd0, ddd0 = frenet0
        d_T, v_T, T_j = params[:, 0:1], params[:, 1:2], params[:, 2:3]
        t = dt * np.arange(T + 1)[None, :]  # [1, T+1]
        # longitudinal quartic: s'(T_j) = v_T, s''(T_j) = 0
        a3 = (3.0 * (v_T - sd0) - 2.0 * sdd0 * T_j) / (3.0 * T_j ** 2)
        a4 = (-2.0 * (v_T - sd0) + sdd0 * T_j) / (4.0 * T_j ** 3)
        # lateral quintic: d(T_j) = d_T, d'(T_j) = d''(T_j) = 0
        h = d_T - (d0 + dd0 * T_j + 0.5 * ddd0 * T_j ** 2)
        hd = -(dd0 + ddd0 * T_j)
        hdd = -ddd0
        b3 = (10.0 * h - 4.0 * hd * T_j + 0.5 * hdd * T_j ** 2) / T_j ** 3
        b4 = (-15.0 * h + 7.0 * hd * T_j - hdd * T_j ** 2) / T_j ** 4
        b5 = (6.0 * h - 3.0 * hd * T_j + 0.5 * hdd * T_j ** 2) / T_j ** 5
        tc = np.minimum(t, T_j)  # polynomials up to T_j, then held
        rest = t - tc
        s = s0 + sd0 * tc + 0.5 * sdd0 * tc ** 2 + a3 * tc ** 3 + a4 * tc ** 4 + v_T * rest
        sd = np.where(t <= T_j, sd0 + sdd0 * tc + 3 * a3 * tc ** 2 + 4 * a4 * tc ** 3, v_T)
        sdd = np.where(t <= T_j, sdd0 + 6 * a3 * tc + 12 * a4 * tc ** 2, 0.0)
        sddd = np.where(t <= T_j, 6 * a3 + 24 * a4 * tc, 0.0)
        d = d0 + dd0 * tc + 0.5 * ddd0 * tc ** 2 + b3 * tc ** 3 + b4 * tc ** 4 + b5 * tc ** 5
        dd = np.where(t <= T_j, dd0 + ddd0 * tc + 3 * b3 * tc ** 2 + 4 * b4 * tc ** 3 + 5 * b5 * tc ** 4, 0.0)
        ddd = np.where(t <= T_j, ddd0 + 6 * b3 * tc + 12 * b4 * tc ** 2 + 20 * b5 * tc ** 3, 0.0)
        dddd = np.where(t <= T_j, 6 * b3 + 24 * b4 * tc + 60 * b5 * tc ** 2, 0.0)
        # Cartesian states along the path
        point, tangent = path_frame(self.path, s)
        normal = np.stack([-tangent[..., 1], tangent[..., 0]], -1)
        xy = point + d[..., None] * normal
        speed = np.sqrt(sd ** 2 + dd ** 2)
        moving = speed > 0.05
        safe_v2 = np.where(moving, speed ** 2, 1.0)
        heading = np.arctan2(tangent[..., 1], tangent[..., 0]) + np.arctan2(dd, np.maximum(sd, 1e-9))
        heading = np.where(moving, heading, state[2])
        heading[:, 0] = state[2]
        omega = np.where(moving, (sd * ddd - dd * sdd) / safe_v2, 0.0)
        omega[:, 0] = state[4]
        accel = np.where(moving, (sd * sdd + dd * ddd) / np.sqrt(safe_v2), sdd)
        states = np.stack([xy[..., 0], xy[..., 1], heading, speed, omega], -1)  # [K, T+1, 5]
        # limits (a small tolerance for the polynomials' round-off)
        eps = 1e-6
        ok = (speed <= lim.v_max + 1e-3).all(1) & (sd >= -1e-3).all(1) & (speed >= lim.v_min - 1e-3).all(1)
        ok &= ((accel >= lim.a_min - 1e-3) & (accel <= lim.a_max + 1e-3)).all(1)
        ok &= (np.abs(omega) <= lim.omega_max + 1e-3).all(1)
        ok &= (np.abs(np.diff(omega, axis=1)) <= lim.alpha_max * dt * 1.05 + 1e-3).all(1)
        curvature = np.abs(omega) / np.where(moving, speed, 1.0)
        ok &= (np.where(moving, curvature, 0.0) <= fr["curvature_max"] + eps).all(1)
        ok &= ~(np.abs(dd) > 0.05 + 2.0 * np.maximum(sd, 0.0)).any(1)  # no sideways slide at standstill
        if not self.walls.empty:
            import torch

            depth = self.walls.violation(torch.as_tensor(xy[:, 1:, 0]), torch.as_tensor(xy[:, 1:, 1])).numpy()
            ok &= ~(depth > 0.0).any(1)
        # cost: jerk + deviation + speed + risk
        cp = np.zeros((len(params), T))
        if ok.any():
            cp[ok] = self.collision_probability(xy[ok, 1:], agents, self._estimator)
        jerk = fr["jerk_lateral"] * (dddd[:, 1:] ** 2).sum(1) * dt + fr["jerk_longitudinal"] * (sddd[:, 1:] ** 2).sum(
            1) * dt
        v_ref = self.reference_speeds(s[:, 1:])
        cost = jerk + fr["deviation"] * (d[:, 1:] ** 2).sum(1) * dt + fr["speed"] * ((sd[:, 1:] - v_ref) ** 2).sum(
            1) * dt + self._risk_cost(cp)
        return params, cost, ok, states, cp, accel

    def _risk_cost(self, cp: np.ndarray) -> np.ndarray:
        return self.weights["risk_soft"] * cp.sum(1) + self.weights["risk_hard"] * (cp > self.threshold).sum(1)


def _spacing(values: np.ndarray) -> float:
    return float(np.min(np.diff(values))) if len(values) > 1 else 0.5
