"""SH-MPC: scenario-based nonlinear MPC (after de Groot et al., "Scenario-based motion planning with bounded
probability of collision", IJRR 2023), solved with IPOPT through CasADi.

One :meth:`ShMpcPlanner.plan` per control period:

1. **Scenarios.** ``S`` joint scenarios of every pedestrian's future are drawn from its (mixture) prediction:
   per scenario and agent a mode by its weight, then one standard-normal draw scaled by the mode's Cholesky
   factor at every step (a trajectory scenario).
2. **Linearised collision-free half-spaces around the previous plan.** At each step ``k`` the linearisation
   point is the shifted previous plan's position ``q_k``; a scenario point ``c`` of an agent of collision
   radius ``r`` gives the half-space ``n . p_k >= n . c + r`` with ``n`` the unit vector from ``c`` towards
   ``q_k`` (which excludes the whole disc, whatever ``n``).
3. **Support-scenario removal bounding the probability of violation.** Per step the joint scenarios (all
   agents) are ranked by their clearance to ``q_k``; the ``R`` most constraining are removed, the largest
   ``R`` with ``C(R + d - 1, R) * BinomCDF(R + d - 1; S, sigma) <= beta`` (the sample-and-discard bound of
   Campi & Garatti for a support dimension ``d``): with confidence ``1 - beta`` the plan's probability of
   violating a step's constraints is at most ``sigma`` (``risk_threshold``, the same sigma as DRA-MPPI).
4. **The NLP.** Multiple shooting over T steps of the same second-order unicycle (trapezoid / mid-point
   integration of :mod:`dra_mppi_ros.dynamics`), the same velocity and acceleration bounds as hard bounds;
   the cost: lateral deviation, error of the speed along the path to ``v_ref`` (capped into the goal),
   heading error, yaw rate and accelerations. Per step one slack ``s_k >= 0`` relaxes all collision and
   wall half-spaces with an exact L1 (+ L2) penalty, so an infeasible step is relaxed rather than failed.
   Built once with CasADi (all data are parameters), solved by IPOPT with bounded iterations and wall time,
   warm-started from the shifted previous solution (primal iterate and multipliers, barrier parameter started
   at 1e-4; a cold start after a fallback or reset).
5. **Fallback.** When IPOPT fails (or raises, or returns non-finite values), the robot brakes and the reason
   names the solver status; an iterate stopped by the iteration / time limit is used only when it is feasible
   (``accept_inexact``). Solver status, iterations, slack used and fallback are in the reason and in
   ``diagnostics.extra``; the CP of the applied plan is computed with ``plan_estimator`` as for DRA-MPPI.

Simplified with respect to de Groot et al.: the bound is per step (sigma per step, like DRA-MPPI's
threshold) rather than over the trajectory with a risk allocation; the removal is greedy by clearance to the
previous plan (valid for the sample-and-discard bound, not the paper's optimal removal) and the support is the
a-priori dimension ``d`` instead of the support counted after the solve; of the remaining scenarios each agent
mode contributes only its closest one (at most ``max_constraints`` per step) instead of the polygon of all
non-dominated half-spaces; added by this implementation (not in the paper): a passing side is chosen per
agent from the previous plan, the normals are tilted at least ``side_angle`` away from the path direction
towards it, and an agent still ahead is never to be "passed beyond" at one step while "waited for" at another
(the linearisation alone locks a local solver up in front of a pedestrian on the path, or contradicts itself
when the previous plan runs through one); walls are half-spaces at their closest points (corridor lines and
segments); Python, IPOPT with MUMPS.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from dra_mppi_ros.planning.agents import PlanningAgents
from dra_mppi_ros.planning.baseline import BaselinePlanner, path_frame, project
from dra_mppi_ros.planning.result import STATUS_BRAKING, STATUS_ERROR, STATUS_OK, PlanResult

#: IPOPT return statuses taken as solved.
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: IPOPT return statuses whose iterate is used when it is feasible (``accept_inexact``).
INEXACT = ("Maximum_Iterations_Exceeded", "Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded")

_STEP_PARAMS = 6  # per step: reference point (2), path tangent (2), path heading, v_ref
_SLOT_PARAMS = 3  # per half-space: normal (2), offset


def removable_scenarios(samples: int, epsilon: float, beta: float, support: int) -> Tuple[int, float]:
    """The largest ``R`` with ``C(R + d - 1, R) BinomCDF(R + d - 1; S, eps) <= beta`` and its bound
    (``(0, bound)`` when even ``R = 0`` misses it)."""
    from scipy.special import comb
    from scipy.stats import binom

    best, bound = 0, float(binom.cdf(support - 1, samples, epsilon))
    for removed in range(samples - support + 1):
        value = float(comb(removed + support - 1, removed) * binom.cdf(removed + support - 1, samples, epsilon))
        if value > beta:
            break
        best, bound = removed, value
    return best, bound


class ShMpcPlanner(BaselinePlanner):
    """Scenario-based MPC (see the module docstring); ``planner: sh_mpc``."""

    name = "sh_mpc"

    def __init__(self, config) -> None:
        self._solver = None
        super().__init__(config)
        self._build()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _configure(self, cfg: Dict[str, Any], method: str) -> None:
        sh = cfg["sh_mpc"]
        removed, bound = removable_scenarios(sh["scenarios"], cfg["risk_threshold"], sh["confidence"], sh["support"])
        old = getattr(self, "sh", None)
        self.sh, self.removed, self.removal_bound = sh, removed, bound
        self.num_samples = sh["scenarios"]
        if old is not None and self._solver is not None and _solver_keys(old) != _solver_keys(sh):
            self._build()

    def _build(self) -> None:
        """The NLP with every datum a parameter, and its IPOPT solver (once per configuration)."""
        import casadi as ca

        sh, lim, T, dt = self.sh, self.model.limits, self.horizon, self.dt
        self.num_slots = sh["max_constraints"] + 2 + len(self.wall_segments)
        U = ca.SX.sym("u", 2, T)
        X = ca.SX.sym("x", 5, T)
        S = ca.SX.sym("s", T)
        P = ca.SX.sym("p", 5 + T * (_STEP_PARAMS + _SLOT_PARAMS * self.num_slots))
        x0 = P[0:5]
        cost, dyn, cons = 0, [], []
        prev = x0
        for k in range(T):
            a, alpha = U[0, k], U[1, k]
            v1 = prev[3] + a * dt
            w1 = prev[4] + alpha * dt
            psi1 = prev[2] + 0.5 * (prev[4] + w1) * dt
            mid = 0.5 * (prev[2] + psi1)
            vm = 0.5 * (prev[3] + v1)
            nxt = ca.vertcat(prev[0] + vm * ca.cos(mid) * dt, prev[1] + vm * ca.sin(mid) * dt, psi1, v1, w1)
            xk = X[:, k]
            dyn.append(xk - nxt)
            base = 5 + k * (_STEP_PARAMS + _SLOT_PARAMS * self.num_slots)
            ax, ay, tx, ty, psi_ref, v_ref = (P[base + i] for i in range(_STEP_PARAMS))
            lateral = tx * (xk[1] - ay) - ty * (xk[0] - ax)
            cost += (sh["lateral"] * lateral ** 2 + sh["speed"] * (xk[3] * ca.cos(xk[2] - psi_ref) - v_ref) ** 2
                     + sh["heading"] * (1.0 - ca.cos(xk[2] - psi_ref)) + sh["rotation"] * xk[4] ** 2
                     + sh["acceleration"] * a ** 2 + sh["yaw_acceleration"] * alpha ** 2
                     + sh["slack"] * (S[k] + S[k] ** 2))
            for j in range(self.num_slots):
                q = base + _STEP_PARAMS + _SLOT_PARAMS * j
                cons.append(P[q] * xk[0] + P[q + 1] * xk[1] - P[q + 2] + S[k])
            prev = xk
        z = ca.vertcat(ca.reshape(U, -1, 1), ca.reshape(X, -1, 1), S)
        g = ca.vertcat(*dyn, *cons)
        self._n_dyn, self._n_cons = 5 * T, self.num_slots * T
        opts = {
            "print_time": False, "error_on_fail": False,
            "ipopt": {"print_level": 0, "max_iter": int(sh["max_iter"]), "max_wall_time": float(sh["max_time"]),
                      "tol": float(sh["tolerance"]), "acceptable_tol": 1e-2, "acceptable_iter": 3,
                      "mu_init": 1e-2, "sb": "yes"},
        }
        self._solver = ca.nlpsol("sh_mpc", "ipopt", {"x": z, "p": P, "f": cost, "g": g}, opts)
        # warm start: the shifted primal and multipliers, interior-point barrier started small
        wopts = {"print_time": False, "error_on_fail": False, "ipopt": dict(opts["ipopt"], warm_start_init_point="yes",
                 warm_start_bound_push=1e-6, warm_start_mult_bound_push=1e-6, mu_init=1e-4)}
        self._solver_warm = ca.nlpsol("sh_mpc_warm", "ipopt", {"x": z, "p": P, "f": cost, "g": g}, wopts)
        self._g = ca.Function("g", [z, P], [g])
        inf = np.inf
        lbx_u = np.tile([lim.a_min, -lim.alpha_max], T)
        ubx_u = np.tile([lim.a_max, lim.alpha_max], T)
        lbx_x = np.tile([-inf, -inf, -inf, lim.v_min, -lim.omega_max], T)
        ubx_x = np.tile([inf, inf, inf, lim.v_max, lim.omega_max], T)
        self._lbx = np.concatenate([lbx_u, lbx_x, np.zeros(T)])
        self._ubx = np.concatenate([ubx_u, ubx_x, np.full(T, inf)])
        self._lbg = np.zeros(self._n_dyn + self._n_cons)
        self._ubg = np.concatenate([np.zeros(self._n_dyn), np.full(self._n_cons, inf)])

    def set_boundary(self, y_min=None, y_max=None, segments=(), margin=None) -> None:
        old = len(getattr(self, "wall_segments", ()))
        super().set_boundary(y_min, y_max, segments, margin)
        if self._solver is not None and len(self.wall_segments) != old:
            self._build()  # one half-space slot per wall segment

    def reset(self) -> None:
        super().reset()
        self._warm: Optional[Dict[str, np.ndarray]] = None
        self._rng = np.random.default_rng(self.config["seed"])

    # ------------------------------------------------------------------ the step
    def _step(self, state: np.ndarray, agents: PlanningAgents) -> PlanResult:
        T, lim = self.horizon, self.model.limits
        x0 = state.copy()
        x0[3] = min(max(x0[3], lim.v_min), lim.v_max)
        x0[4] = min(max(x0[4], -lim.omega_max), lim.omega_max)
        guess = self._initial_guess(x0)
        self._robot_xy = state[:2].copy()
        q = guess["X"][:, :2]  # linearisation points [T, 2]
        slots, info = self._half_spaces(q, agents)
        params = np.concatenate([x0, np.concatenate([self._step_params(q), slots.reshape(T, -1)], axis=1).ravel()])
        z0 = np.concatenate([guess["U"].ravel(), guess["X"].ravel(), np.zeros(T)])
        extra: Dict[str, Any] = dict(scenarios=self.sh["scenarios"], removed=self.removed,
                                     removal_bound=self.removal_bound, constraints=info["active"], fallback=False)
        try:
            kwargs = {}
            if guess.get("lam_x") is not None:
                kwargs = {"lam_x0": guess["lam_x"], "lam_g0": guess["lam_g"]}
            solver = self._solver_warm if kwargs else self._solver
            sol = solver(x0=z0, p=params, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=self._ubg, **kwargs)
            stats = solver.stats()
            status, iters = str(stats.get("return_status", "unknown")), int(stats.get("iter_count", -1))
            z = np.asarray(sol["x"], dtype=float).ravel()
            violation = self._violation(z, params)
        except Exception as exc:  # noqa: BLE001 - any solver failure brakes
            return self._fallback(state, agents, extra, "solver raised %s: %s" % (type(exc).__name__, exc), -1)
        extra.update(solver_status=status, iterations=iters, violation=violation)
        if not np.all(np.isfinite(z)):
            return self._fallback(state, agents, extra, "solver returned non-finite values (%s)" % status, iters)
        inexact = status in INEXACT and self.sh["accept_inexact"] and violation <= self.sh["feasibility_tolerance"]
        if status not in SOLVED and not inexact:
            return self._fallback(state, agents, extra, "solver failed (%s after %d iterations)" % (status, iters),
                                  iters)
        U = z[:2 * T].reshape(T, 2)
        X = z[2 * T:7 * T].reshape(T, 5)
        slack = z[7 * T:]
        lx = np.asarray(sol["lam_x"], dtype=float).ravel()
        lg = np.asarray(sol["lam_g"], dtype=float).ravel()
        lam_x = np.concatenate([_shift(lx[:2 * T], T), _shift(lx[2 * T:7 * T], T), _shift(lx[7 * T:], T)])
        lam_g = np.concatenate([_shift(lg[:self._n_dyn], T), _shift(lg[self._n_dyn:], T)])
        self._warm = {"U": U, "X": X, "lam_x": lam_x, "lam_g": lam_g}
        states = self.rollout(state, U)
        slack_max = float(slack.max())
        extra.update(slack=slack_max)
        reason = "ok; ipopt %s in %d iterations" % (status, iters)
        if inexact:
            reason = "ok; ipopt %s in %d iterations: feasible iterate used" % (status, iters)
        if slack_max > self.sh["slack_tolerance"]:
            reason = "constraints relaxed (infeasible): slack %.3f m; ipopt %s in %d iterations" % (
                slack_max, status, iters)
        diag = self.diagnostics(agents, status=STATUS_OK, reason=reason, min_cost=float(sol["f"]),
                                num_samples=self.sh["scenarios"], extra=extra)
        cp = self.set_plan_risk(diag, states, agents)
        command = states[1, 3:5].copy()
        if not np.all(np.isfinite(command)):
            return self._fallback(state, agents, extra, "non-finite plan", iters, STATUS_ERROR)
        return PlanResult(command=command, controls=self._realised(states), states=states,
                          top_states=np.zeros((0, T + 1, 5)), top_costs=np.zeros(0), diagnostics=diag, cp=cp)

    def _realised(self, states: np.ndarray) -> np.ndarray:
        """Accelerations [T, 2] realised between the rolled-out states [T+1, 5]."""
        return np.diff(states[:, 3:5], axis=0) / self.dt

    def _fallback(self, state, agents, extra, why: str, iters: int, status: str = STATUS_BRAKING) -> PlanResult:
        extra.update(fallback=True, iterations=iters)
        extra.setdefault("solver_status", "exception")
        self._warm = None
        return self.braking(state, agents, status, why + ": braking (fallback)",
                            num_samples=self.sh["scenarios"], extra=extra)

    def _violation(self, z: np.ndarray, params: np.ndarray) -> float:
        g = np.asarray(self._g(z, params), dtype=float).ravel()
        dyn = np.abs(g[:self._n_dyn]).max(initial=0.0)
        cons = np.maximum(-g[self._n_dyn:], 0.0).max(initial=0.0)
        lo = np.maximum(self._lbx - z, 0.0).max(initial=0.0)
        hi = np.maximum(z - self._ubx, 0.0).max(initial=0.0)
        return float(max(dyn, cons, lo, hi))

    def _initial_guess(self, x0: np.ndarray) -> Dict[str, np.ndarray]:
        """The shifted previous solution, or (none) a roll-out accelerating towards v_ref along the heading."""
        T = self.horizon
        if self._warm is not None:
            w = self._warm
            U = np.concatenate([w["U"][1:], w["U"][-1:]])
            X = np.concatenate([w["X"][1:], w["X"][-1:]])
            return {"U": U, "X": X, "lam_x": w.get("lam_x"), "lam_g": w.get("lam_g")}
        lim = self.model.limits
        controls = np.zeros((T, 2))
        v = x0[3]
        for k in range(T):
            a = float(np.clip((self.weights["v_ref"] - v) / self.dt, 0.0, lim.a_max))
            controls[k, 0] = a
            v += a * self.dt
        states = self.rollout(x0, controls)
        return {"U": self._realised(states), "X": states[1:]}

    def _step_params(self, q: np.ndarray) -> np.ndarray:
        """Per step [T, 6]: the path point and tangent at the projection of ``q_k``, path heading, v_ref."""
        s, _, _ = project(self.path, q)
        point, tangent = path_frame(self.path, np.minimum(s, self.path.length))
        heading = np.arctan2(tangent[:, 1], tangent[:, 0])
        return np.column_stack([point, tangent, heading, self.reference_speeds(s)])

    def _half_spaces(self, q: np.ndarray, agents: PlanningAgents):
        """Half-space slots [T, slots, 3] (n_x, n_y, b: ``n . p >= b``) around the linearisation points ``q``
        [T, 2]; inactive slots are ``(0, 0, -1)``."""
        T, sh = self.horizon, self.sh
        slots = np.zeros((T, self.num_slots, 3))
        slots[:, :, 2] = -1.0
        active = 0
        n_obs = sh["max_constraints"]
        if agents.num_agents:
            normals, offsets, tight = self._scenario_constraints(q, agents)  # [T, C, 2], [T, C], [T, C]
            order = np.argsort(tight, axis=1)[:, :n_obs]
            rows = np.arange(T)[:, None]
            pick_t = tight[rows, order]
            use = pick_t <= sh["interaction_range"]
            slots[:, :order.shape[1], :2] = np.where(use[..., None], normals[rows, order], 0.0)
            slots[:, :order.shape[1], 2] = np.where(use, offsets[rows, order], -1.0)
            active = int(use.sum())
        # walls: corridor lines and segments, at the closest point to q_k
        m = self.wall_margin
        base = n_obs
        if self.walls.y_min is not None:
            slots[:, base] = (0.0, 1.0, self.walls.y_min + m)
        if self.walls.y_max is not None:
            slots[:, base + 1] = (0.0, -1.0, -(self.walls.y_max - m))
        for i, seg in enumerate(self.wall_segments):
            a, b = seg[:2], seg[2:]
            vec = b - a
            tau = np.clip(((q - a) @ vec) / max(float(vec @ vec), 1e-12), 0.0, 1.0)
            foot = a + tau[:, None] * vec
            d = q - foot
            dist = np.linalg.norm(d, axis=1)
            normal = np.where(dist[:, None] > 1e-6, d / np.maximum(dist, 1e-6)[:, None],
                              np.array([-vec[1], vec[0]]) / max(np.linalg.norm(vec), 1e-12))
            slots[:, base + 2 + i, :2] = normal
            slots[:, base + 2 + i, 2] = (normal * foot).sum(1) + m
        return slots, {"active": active}

    def _scenario_constraints(self, q: np.ndarray, agents: PlanningAgents):
        """One half-space per agent mode and step from its closest scenario left after the removal.
        Returns normals [T, C, 2], offsets [T, C] and tightness [T, C] (``n . q - b``; inf: no scenario left)."""
        T, sh = self.horizon, self.sh
        means = agents.means.numpy()  # [N, M, T, 2]
        covs = agents.covariances.numpy()
        weights = agents.weights.numpy()
        radii = agents.radii.numpy()
        n, m_modes = weights.shape
        S = sh["scenarios"]
        # 1. scenarios: a mode per (scenario, agent), one normal draw per (scenario, agent) for all steps;
        #    arrays are [N, T, 2, S] (scenarios last)
        cum = np.cumsum(weights, axis=1)
        u = self._rng.random((n, S))
        modes = np.minimum((u[:, None, :] > cum[:, :, None]).sum(1), m_modes - 1)  # [N, S]
        z = self._rng.standard_normal((n, 2, S))
        chol = np.linalg.cholesky(covs)  # [N, M, T, 2, 2]
        full = np.matmul(chol.reshape(n, m_modes * T * 2, 2), z).reshape(n, m_modes, T, 2, S)
        full += means[..., None]
        if m_modes == 1:
            points = full[:, 0]
        else:
            onehot = modes[:, None, :] == np.arange(m_modes)[None, :, None]  # [N, M, S]
            points = np.where(onehot[:, :, None, None, :], full, 0.0).sum(1)
        # 2. clearance of every scenario point to q_k; 3. greedy removal of the R most constraining scenarios
        diff = q[None, :, :, None] - points  # [N, T, 2, S]
        clearance = np.sqrt(diff[:, :, 0] ** 2 + diff[:, :, 1] ** 2) - radii[:, None, None]  # [N, T, S]
        keep = np.ones((T, S), dtype=bool)
        if self.removed:
            worst = np.argpartition(clearance.min(axis=0), self.removed - 1, axis=1)[:, :self.removed]  # [T, R]
            keep[np.arange(T)[:, None], worst] = False
        # 4. per agent mode and step the closest kept scenario
        if m_modes == 1:
            cand = np.where(keep[None], clearance, np.inf)[:, None]  # [N, 1, T, S]
        else:
            cand = np.where(keep[None, None] & onehot[:, :, None, :], clearance[:, None], np.inf)  # [N, M, T, S]
        best = np.argmin(cand, axis=-1)  # [N, M, T]
        found = np.isfinite(np.take_along_axis(cand, best[..., None], axis=-1)[..., 0])
        n_idx, t_idx = np.arange(n)[:, None, None], np.arange(T)[None, None, :]
        c = np.stack([points[n_idx, t_idx, 0, best], points[n_idx, t_idx, 1, best]], axis=-1)  # [N, M, T, 2]
        r = radii[:, None, None]
        # side chosen per agent: the previous plan's side of the agent's mean at their closest approach
        s_path, _, tangent = project(self.path, q)
        mean_xy = (weights[:, :, None, None] * means).sum(1)  # [N, T, 2]
        gap = q[None] - mean_xy  # [N, T, 2]
        closest = np.argmin((gap ** 2).sum(-1), axis=1)  # [N]
        tan_c = tangent[closest]  # [N, 2]
        g_c = gap[np.arange(n), closest]
        lateral = tan_c[:, 0] * g_c[:, 1] - tan_c[:, 1] * g_c[:, 0]
        _, agent_lat, _ = project(self.path, mean_xy[np.arange(n), closest])
        side = np.where(np.abs(lateral) > 0.05, np.sign(lateral), np.where(agent_lat > 0.05, -1.0, 1.0))  # [N]
        # normal from the scenario point towards q_k, tilted at least side_angle away from the path direction
        d = q[None, None] - c  # [N, M, T, 2]
        tx, ty = tangent[None, None, :, 0], tangent[None, None, :, 1]
        along = d[..., 0] * tx + d[..., 1] * ty
        across = (tx * d[..., 1] - ty * d[..., 0]) * side[:, None, None]
        phi = np.arctan2(across, -along)
        # a point on the other side than the chosen one maps to the nearer end of [0, pi] (before / beyond)
        phi = np.where(phi < 0.0, np.where(phi > -0.5 * math.pi, 0.0, math.pi), phi)
        lo = math.radians(sh["side_angle"])
        # Consistency over the horizon for an agent still ahead of the robot: at steps where the previous plan is
        # beyond it, "be beyond it" would contradict "be before it" at earlier steps; such steps get "be beside it"
        # (90 deg) when the plan passes it with clearance, else the tilted "be before it" (side_angle).
        rel_now = (self._robot_xy[None, None, None] - c)  # [N, M, T, 2]
        ahead = (rel_now[..., 0] * tx + rel_now[..., 1] * ty) < 0.0
        through = ((np.sqrt((gap ** 2).sum(-1)) - radii[:, None]).min(axis=1) < 0.0)[:, None, None]  # [N, 1, 1]
        beyond_phi = np.where(through, lo, 0.5 * math.pi)
        phi = np.where(ahead, np.where(phi > 0.5 * math.pi, beyond_phi, np.clip(phi, lo, 0.5 * math.pi)),
                       np.clip(phi, lo, math.pi - lo))
        cos_p, sin_p = np.cos(phi), np.sin(phi) * side[:, None, None]
        nx = -cos_p * tx - sin_p * ty  # -cos(phi) * tangent + sin(phi) * side * left normal
        ny = -cos_p * ty + sin_p * tx
        normals = np.stack([nx, ny], axis=-1)  # [N, M, T, 2]
        offsets = (normals * c).sum(-1) + r  # [N, M, T]
        tight = (normals * q[None, None]).sum(-1) - offsets
        tight = np.where(found, tight, np.inf)
        C = n * m_modes
        return (normals.reshape(C, T, 2).transpose(1, 0, 2), offsets.reshape(C, T).T, tight.reshape(C, T).T)


def _shift(values: np.ndarray, steps: int) -> np.ndarray:
    """Per-step blocks of ``values`` moved one step earlier, the last repeated."""
    blocks = values.reshape(steps, -1)
    return np.concatenate([blocks[1:], blocks[-1:]]).ravel()


def _solver_keys(sh: Dict[str, Any]):
    return tuple(sh[k] for k in ("max_constraints", "lateral", "speed", "heading", "rotation", "acceleration",
                                 "yaw_acceleration", "slack", "max_iter", "max_time", "tolerance"))
