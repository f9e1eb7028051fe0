"""Planner configuration: :data:`PLANNER_SCHEMA` (``config/planner.yaml``: its rendering, scripts/write_configs).

Values from the paper: K = 400 samples, T = 20 steps of dt = 0.2 s, N_mc = 20000, sigma = 0.05,
v_ref = 2 m/s, eta in [5, 10]. The cost weights are this implementation's (the paper gives none);
they are chosen so that a risk violation (``risk_hard`` per step) outweighs any tracking, speed or
rotation cost a rollout can accumulate, the linear risk term (``risk_soft``) keeps the CP low even
below the threshold, and tracking is soft enough to let the robot leave the centreline by a couple
of metres to pass a pedestrian.
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional

from dra_mppi_ros.configuration import ConfigError, Field, Schema, deep_merge
from dra_mppi_ros.dynamics import UNICYCLE_SCHEMA

ROBOT_SCHEMA = Schema(
    dict(
        {"radius": Field("float", 0.3, "robot collision radius [m] (added to each agent's radius)", minimum=0.0)},
        **UNICYCLE_SCHEMA.fields,
    ),
    doc="Robot footprint and second-order unicycle bounds.",
)

SAMPLING_SCHEMA = Schema(
    {
        "noise_std": Field(
            "list", [0.6, 1.0], "std of the control noise [a m/s^2, alpha rad/s^2]", item="float", length=2, minimum=0.0
        ),
        "knot_every": Field("int", 2, "one spline knot every this many steps (paper/mppi_torch: 2)", minimum=1),
        "spline_degree": Field("int", 3, "degree of the interpolating spline through the knots", minimum=1, maximum=5),
        "shift_each_step": Field(
            "bool", True, "re-randomise the Halton set each step by a seeded Cranley-Patterson shift (false: reuse, "
            "as the paper)"
        ),
        "brake_sample": Field("bool", True, "include the sample that brakes to zero velocity (paper: yes)"),
        "warm_start_sample": Field("bool", True, "include the shifted previous plan itself, without noise"),
    },
    doc="Halton-spline control noise.",
)

MPPI_SCHEMA = Schema(
    {
        "beta_init": Field("float", 5.0, "initial temperature beta [cost units]", minimum=1e-9),
        "beta_min": Field("float", 1e-3, "lower bound of beta", minimum=1e-12),
        "beta_max": Field("float", 1e5, "upper bound of beta", minimum=1e-9),
        "eta_min": Field("float", 5.0, "beta grows (x beta_increase) while eta < eta_min (paper: 5)", minimum=1.0),
        "eta_max": Field("float", 10.0, "beta shrinks (x beta_decrease) while eta > eta_max (paper: 10)", minimum=1.0),
        "beta_decrease": Field("float", 0.9, "factor applied to beta when eta > eta_max", minimum=0.01, maximum=1.0),
        "beta_increase": Field("float", 1.2, "factor applied to beta when eta < eta_min", minimum=1.0),
        "beta_updates_per_step": Field(
            "int", 5, "beta updates per control step on the current costs (1: once per step, as the paper)", minimum=1
        ),
        "iterations": Field(
            "int", 1, "MPPI iterations per control step, each sampling num_samples rollouts around the previous "
            "iteration's weighted average (the first: around the warm start), the temperature adapted at each; the "
            "last one's average is the plan (1: the paper; compute grows with it)", minimum=1
        ),
        "fallback_to_best": Field(
            "bool", True, "when the averaged plan violates the safety criterion (CP > sigma; vanilla: overlap) and "
            "the lowest-cost sample does not, apply that sample instead (false: always the average, as the paper)"
        ),
    },
    doc="Importance weights and the online temperature update.",
)

COST_SCHEMA = Schema(
    {
        "v_ref": Field("float", 2.0, "reference speed [m/s] (paper: 2)", minimum=0.0),
        "progress": Field("float", 4.0, "weight of the negative progress along the path at the last step [1/m]",
                          minimum=0.0),
        "lateral": Field("float", 0.3, "weight of the squared lateral deviation from the path, per step [1/m^2] "
                         "(0.3: room to pass round a crowd; 1.0 before; tuning seeds 30000-30039, "
                         "docs/results/sweep.md)", minimum=0.0),
        "speed": Field("float", 2.0, "weight of |v - v_ref| per step [s/m]", minimum=0.0),
        "speed_reference": Field(
            "float", 2.0, "the speed [m/s] at which the speed weight is stated: DRA-MPPI scales the speed term by "
            "speed_reference / v_ref, so that standing still costs the same fraction of the reference speed at any "
            "v_ref (a robot at v_ref 1 m/s would otherwise pay half as much for waiting, against the same risk). "
            "The default 2 = the corridor's v_ref, where the factor is 1 (null: unscaled, the paper; vanilla MPPI: "
            "always unscaled). Open space, tuning seeds 30720-30919: 591/600 against 558/600, 0 timeouts against 26; "
            "held-out campaign: circle crossing 15 95 of 100 against 91, 2 timeouts against 7 (docs/results/sweep.md, "
            "round 17)", nullable=True, minimum=0.001),
        "speed_discount": Field(
            "float", 1.0, "the speed term of step t weighted by speed_discount^(t-1), normalised to the same total "
            "weight (1: every step alike, the paper; DRA-MPPI only: vanilla MPPI has no discounted risk). With the "
            "risk discounted (risk_discount) and the speed not, waiting now and hurrying later is cheap, and the "
            "robot plans the same wait again at every step. Measured, off: 0.85 with risk_speed 400 over a whole "
            "campaign, 0.2-1.2 s faster but 23 collisions against 15 in 1400 runs (docs/results/sweep.md, round 13)",
            minimum=0.0, maximum=1.0),
        "overspeed": Field("float", 1.0, "weight of the excess above robot.v_max per step (see overspeed_form); > 0 "
                           "makes v_max soft in the samples "
                           "(the plan itself is always clamped), 0 clamps the samples", minimum=0.0),
        "overspeed_form": Field("str", "quadratic", "overspeed penalty of the excess e = (v - v_max)_+: quadratic "
                                "(overspeed * e^2: no slope at v_max, so v_ref = v_max cruises at v_ref) or linear "
                                "(overspeed * e: the paper configuration's; pulls the cruise below v_max)",
                                choices=("linear", "quadratic")),
        "rotation": Field("float", 0.5, "weight of |omega| per step [s/rad]", minimum=0.0),
        "risk_soft": Field("float", 200.0, "weight of the collision probability per step (omega_soft)", minimum=0.0),
        "risk_hard": Field("float", 1000.0, "cost per step with CP above the threshold (omega_hard)", minimum=0.0),
        "risk_strict_steps": Field("int", 5, "the CP threshold is a constraint (risk_hard, violation flag) over the "
                                   "first this many steps only (5: 1 s); later steps pay risk_tail_hard (null: every "
                                   "step, the paper). A risk budget over the horizon: circle crossing 15, seeds "
                                   "1000-1019: 20/20 vs 15/20 (docs/results/sweep.md)", nullable=True, minimum=0),
        "risk_excess": Field("float", 20000.0, "weight of sum_t (CP_t - sigma)_+ over the strict steps: the "
                             "constraint's violation by its size, so that a robot boxed in (every sample over sigma) "
                             "takes the least likely collision, not the fewest violating steps (0: the paper; 20000 = "
                             "risk_hard / sigma: CP 0.1 over sigma costs a violating step)", minimum=0.0),
        "risk_tail_hard": Field("float", 0.0, "cost per step with CP above the threshold beyond risk_strict_steps",
                                minimum=0.0),
        "risk_discount": Field("float", 0.85, "soft and tail risk of step t weighted by risk_discount^(t-1) (1: the "
                               "paper)", minimum=0.0, maximum=1.0),
        "risk_speed": Field("float", 200.0, "weight of sum_t CP_t |v_t| over the strict steps [s/m]: slow where a "
                            "collision is likely (0: the paper); head-on 12, seeds 1000-1019: 20/20 vs 19/20 "
                            "(docs/results/sweep.md)", minimum=0.0),
        "stall_time": Field("float", None, "s: the robot is stalled when its progress along the path over the last "
                            "stall_time seconds is below stall_progress x v_ref x stall_time; while stalled the soft "
                            "and tail risk beyond risk_strict_steps is scaled by stall_risk_factor (the strict steps "
                            "keep their constraint): a freezing robot waits for gaps a horizon of seconds does not "
                            "see (null: off). Measured, off: 3 s on circle crossing 15, seeds 30320-30399, "
                            "timeouts 10 -> 1 and collisions 0 -> 3 of 80 (docs/results/sweep.md, round 10)",
                            nullable=True, minimum=0.0),
        "stall_progress": Field("float", 0.25, "fraction of v_ref x stall_time below which the robot is stalled",
                                minimum=0.0, maximum=1.0),
        "stall_risk_factor": Field("float", 0.25, "factor on the risk beyond the strict steps while stalled",
                                   minimum=0.0, maximum=1.0),
        "wall_hard": Field("float", 1000.0, "cost per step closer to a wall than the margin", minimum=0.0),
        "wall_soft": Field("float", 500.0, "cost per metre of wall-margin violation per step", minimum=0.0),
        "goal_decel": Field("float", 1.0, "v_ref is capped at sqrt(2 * goal_decel * remaining path) [m/s^2]",
                            minimum=0.0),
        "collision": Field("float", 1000.0, "vanilla_mppi: cost per step overlapping a mean predicted agent",
                           minimum=0.0),
        "proximity": Field("float", 200.0, "vanilla_mppi: weight of (margin - clearance)^2 inside the margin [1/m^2]",
                           minimum=0.0),
        "proximity_margin": Field("float", 0.0, "vanilla_mppi: clearance below which proximity is penalised [m]; "
                                  "0: the paper's baseline (it plans around the mean predictions, collision cost "
                                  "only where the robot overlaps one). A margin is a hand-tuned risk proxy (0.5 m: "
                                  "8/8 successes at 12 pedestrians in a pilot; 0: 6/8)", minimum=0.0),
    },
    doc="Cost weights (paper eq. cost): tracking, speed, rotation, risk, walls; vanilla collision terms.",
)

BOUNDARY_SCHEMA = Schema(
    {
        "y_min": Field("float", None, "lower corridor wall [m] (null: none)", nullable=True),
        "y_max": Field("float", None, "upper corridor wall [m] (null: none)", nullable=True),
        "segments": Field("list", [], "extra wall segments, each [x0, y0, x1, y1] [m]", item="any"),
        "margin": Field("float", None, "clearance kept from walls [m] (null: the robot radius)", nullable=True,
                        minimum=0.0),
    },
    doc="Static walls (the simulator sets the corridor from the scenario).",
)

REFERENCE_SCHEMA = Schema(
    {
        "path": Field("list", [], "reference polyline [[x, y], ...] [m] (empty: set at run time, "
                      "set_reference_path)", item="any"),
        "goal": Field("list", None, "goal [x, y] [m] (null: the path's last point)", item="float", length=2,
                      nullable=True),
        "goal_tolerance": Field("float", 0.5, "goal reached within this remaining path length [m]", minimum=0.0),
    },
    doc="Reference path and goal.",
)

REACTION_SCHEMA = Schema(
    {
        "enabled": Field("bool", False, "dra_mppi: shift the forecast means beyond from_step by the pedestrians' "
                         "expected reaction to the robot's nominal plan (dra_mppi_ros.planning.reaction); false: the "
                         "forecasts as predicted (the paper). Measured, off: circle crossing 15, 160 runs, timeouts "
                         "15 -> 7 and collisions 5 -> 8 (docs/results/sweep.md, round 11)"),
        "gain": Field("float", 1.0, "g: the strength of every pedestrian's reaction (0: none)", minimum=0.0),
        "strength": Field("float", 2.0, "A [m/s^2]: the repulsion at contact, gain 1", minimum=0.0),
        "range": Field("float", 2.0, "B [m]: the repulsion's decay length", minimum=1e-3),
        "anisotropy": Field("float", 0.35, "lambda: weight of a robot behind the pedestrian (1: isotropic)",
                            minimum=0.0, maximum=1.0),
        "relaxation_time": Field("float", 0.5, "tau [s]: the deviation's relaxation back to the forecast velocity",
                                 minimum=1e-3),
        "from_step": Field("int", 5, "steps 1..from_step keep the plain forecast (the near-term risk does not count "
                           "on pedestrians stepping aside; 5 = cost.risk_strict_steps); later steps are shifted",
                           minimum=0),
        "max_offset": Field("float", 1.5, "m: the largest shift of a forecast mean", minimum=0.0),
    },
    doc="Forecasts conditioned on the robot's plan (agents.reaction, DRA-MPPI only).",
)

AGENTS_SCHEMA = Schema(
    {
        "max_prediction_age": Field(
            "float", 1.0, "brake when the prediction is older than this [s] (null: never)", nullable=True, minimum=0.0
        ),
        "relevance_margin": Field(
            "float", 3.0, "ignore agents farther than the robot's reach (v_max * T * dt) plus this (+4 std) over the "
            "horizon [m]",
            minimum=0.0,
        ),
        "covariance_floor": Field("float", 1e-6, "added to covariance diagonals for conditioning [m^2]", minimum=0.0),
        "vanilla_prediction": Field(
            "str", "mean", "vanilla_mppi: agent positions used (mean: mixture mean; modes: every mode with weight > 0)",
            choices=("mean", "modes"),
        ),
        "covariance_hold_step": Field(
            "int", None, "dra_mppi: the forecast covariances of the steps beyond this one held at this step's in the "
            "planner's risk, and so in its plan's reported CP (the means still move; the forecasts, the recorded "
            "predictions and the scorer's CP are unchanged): a plan is re-planned every step, so the spread of the "
            "far steps, which covers every path (the freezing robot problem), need not block it now (null: the "
            "forecasts as predicted, the paper). "
            "Measured, off: 5 with cost.risk_soft 400 over a whole campaign, 0.1-1.0 s faster in 11 of 14 scenarios "
            "and 5 timeouts against 7, the same 1379 successes in 1400 runs, 16 collisions against 15, 48 targets "
            "against 50 (docs/results/sweep.md, rounds 15-16)",
            nullable=True, minimum=1),
        "reaction": REACTION_SCHEMA,
    },
    doc="How predictions enter the planner.",
)

SH_MPC_SCHEMA = Schema(
    {
        "scenarios": Field("int", 500, "joint scenarios S sampled per step from the mixtures (all agents at once)",
                           minimum=10),
        "confidence": Field("float", 1e-3, "beta: the bound P[violation probability > sigma] <= beta fixes how many "
                            "support scenarios may be removed (sample-and-discard)", minimum=1e-12, maximum=0.5),
        "support": Field("int", 2, "support dimension of one step's scenario program (2: a position)", minimum=1),
        "max_constraints": Field("int", 8, "half-spaces per step (closest agent modes; the rest are dropped; IPOPT "
                                 "time grows with them)",
                                 minimum=1),
        "interaction_range": Field("float", 4.0, "agent modes farther than this from the previous plan [m] give no "
                                   "constraint", minimum=0.0),
        "side_angle": Field("float", 45.0, "half-space normals are kept at least this far [deg] from the path "
                            "direction, towards the side chosen for passing each agent", minimum=0.0, maximum=89.0),
        "lateral": Field("float", 1.0, "weight of the squared lateral deviation per step [1/m^2]", minimum=0.0),
        "speed": Field("float", 2.0, "weight of (v cos(psi - path direction) - v_ref)^2 per step [s^2/m^2]",
                       minimum=0.0),
        "heading": Field("float", 1.0, "weight of 1 - cos(psi - path direction) per step", minimum=0.0),
        "rotation": Field("float", 0.1, "weight of omega^2 per step [s^2/rad^2]", minimum=0.0),
        "acceleration": Field("float", 0.05, "weight of a^2 per step", minimum=0.0),
        "yaw_acceleration": Field("float", 0.02, "weight of alpha^2 per step", minimum=0.0),
        "slack": Field("float", 1e3, "weight of the slack (L1 and L2) relaxing infeasible constraints [1/m]",
                       minimum=0.0),
        "slack_tolerance": Field("float", 1e-3, "slack above this [m] is reported as a relaxed plan", minimum=0.0),
        "max_iter": Field("int", 40, "IPOPT iterations per step", minimum=0),
        "max_time": Field("float", 0.15, "IPOPT wall-clock limit per step [s]", minimum=1e-3),
        "tolerance": Field("float", 1e-4, "IPOPT tol", minimum=1e-12),
        "accept_inexact": Field("bool", True, "use an iterate stopped by max_iter / max_time when it is feasible "
                                "(false: brake, as on any failure)"),
        "feasibility_tolerance": Field("float", 1e-3, "largest constraint violation of an accepted inexact iterate",
                                       minimum=0.0),
    },
    doc="planner: sh_mpc (scenario-based MPC, CasADi + IPOPT; planning/sh_mpc.py).",
)

FRENET_SCHEMA = Schema(
    {
        "lateral_range": Field("float", 2.4, "terminal lateral offsets d_T span [-range, range] [m]", minimum=0.0),
        "lateral_samples": Field("int", 9, "terminal lateral offsets sampled", minimum=1),
        "speed_samples": Field("int", 5, "terminal speeds sampled in [0, v_ref]", minimum=1),
        "durations": Field("list", [1.5, 2.5, 4.0], "manoeuvre durations T_j [s]", item="float", minimum=0.05),
        "jerk_lateral": Field("float", 0.05, "weight of the integrated squared lateral jerk", minimum=0.0),
        "jerk_longitudinal": Field("float", 0.05, "weight of the integrated squared longitudinal jerk",
                                   minimum=0.0),
        "deviation": Field("float", 0.5, "weight of the integrated squared lateral offset [1/(m^2 s)]", minimum=0.0),
        "speed": Field("float", 2.0, "weight of the integrated (s' - v_ref)^2 [s/m^2]", minimum=0.0),
        "curvature_max": Field("float", 4.0, "largest path curvature of a candidate where moving [1/m]",
                               minimum=0.0),
        "refine_iterations": Field("int", 2, "FISS-like refinements: re-sample around the best candidates",
                                   minimum=0),
        "refine_top": Field("int", 4, "candidates re-sampled around per refinement", minimum=1),
    },
    doc="planner: frenet (risk-aware Frenet lattice; planning/frenet.py); risk weights: cost.risk_soft / risk_hard.",
)

PLANNER_SCHEMA = Schema(
    {
        "planner": Field("str", "dra_mppi", "planner (a name of dra_mppi_ros.planning.registry.PLANNERS): dra_mppi, "
                         "vanilla_mppi (the paper's baseline: mean predictions, distance cost), sh_mpc, frenet"),
        "estimator": Field("str", None, "risk estimator (one of dra_mppi_ros.risk.METHODS; null: the risk package's "
                           "DEFAULT_METHOD)",
                           nullable=True),
        "plan_estimator": Field("str", "exact", "risk estimator for the applied plan's CP (diagnostics, fallback); "
                                "null: the same as estimator", nullable=True),
        "device": Field("str", "auto", "torch device: auto (cuda when present), cpu, cuda, cuda:N"),
        "dtype": Field("str", "float32", "torch dtype", choices=("float32", "float64")),
        "threads": Field("int", 1, "torch.set_num_threads at construction (null: leave as is); the step's "
                         "tensors are small, so 1 is as fast and avoids oversubscription", nullable=True, minimum=1),
        "seed": Field("int", 0, "seed of the Halton set and of the Monte Carlo estimator", minimum=0),
        "num_samples": Field("int", 1000, "K rollouts per step, brake and warm-start samples included (paper: "
                             "400; 1000: 295 / 300 against 290 / 300 successes on fresh seeds 40000-40099, "
                             "docs/results/sweep.md, ~10 ms a step on one CPU thread); 2000: faster in every "
                             "scenario of a held-out campaign (0.06-0.66 s) but 19 collisions against 16 in 1400 runs "
                             "and 49 of 57 targets against 50, so not shipped (sweep.md, round 19)", minimum=3),
        "horizon": Field("int", 20, "T steps (paper: 20)", minimum=2),
        "dt": Field("float", 0.2, "step length [s] (paper: 0.2)", minimum=1e-3),
        "n_mc": Field("int", 20000, "Monte Carlo points per step for monte_carlo (paper: 20000)", minimum=1),
        "risk_threshold": Field("float", 0.05, "CP threshold sigma (paper: 0.05)", minimum=0.0, maximum=1.0),
        "top_samples": Field("int", 30, "best rollouts returned for visualisation (paper: 30)", minimum=0),
        "robot": ROBOT_SCHEMA,
        "sampling": SAMPLING_SCHEMA,
        "mppi": MPPI_SCHEMA,
        "cost": COST_SCHEMA,
        "boundary": BOUNDARY_SCHEMA,
        "reference": REFERENCE_SCHEMA,
        "agents": AGENTS_SCHEMA,
        "sh_mpc": SH_MPC_SCHEMA,
        "frenet": FRENET_SCHEMA,
    },
    doc="DRA-MPPI / vanilla MPPI planner.",
)


#: Deep merge of planner config layers (the one merge of :mod:`dra_mppi_ros.configuration`).
merge_config = deep_merge


def validate_planner_config(config: Optional[Mapping[str, Any]], source: str = "") -> Dict[str, Any]:
    """Validate against :data:`PLANNER_SCHEMA`, then the cross-field rules; defaults filled in."""
    values = PLANNER_SCHEMA.validate(config or {}, source=source)
    prefix = (source + ": ") if source else ""
    from dra_mppi_ros.planning.registry import PLANNERS  # the registry imports this module

    if values["planner"] not in PLANNERS:
        raise ConfigError("%splanner: %r is not one of %s" % (prefix, values["planner"],
                                                              ", ".join(repr(name) for name in PLANNERS)))
    mppi = values["mppi"]
    if mppi["eta_min"] > mppi["eta_max"]:
        raise ConfigError("%smppi.eta_min (%r) exceeds mppi.eta_max (%r)" % (prefix, mppi["eta_min"], mppi["eta_max"]))
    if mppi["beta_min"] > mppi["beta_max"]:
        raise ConfigError("%smppi.beta_min exceeds mppi.beta_max" % prefix)
    if mppi["eta_max"] > values["num_samples"]:
        raise ConfigError("%smppi.eta_max (%r) exceeds num_samples" % (prefix, mppi["eta_max"]))
    if values["top_samples"] > values["num_samples"]:
        raise ConfigError("%stop_samples exceeds num_samples" % prefix)
    bound = values["boundary"]
    if bound["y_min"] is not None and bound["y_max"] is not None and bound["y_min"] >= bound["y_max"]:
        raise ConfigError("%sboundary.y_min must be below boundary.y_max" % prefix)
    for i, seg in enumerate(bound["segments"]):
        if not isinstance(seg, (list, tuple)) or len(seg) != 4 or not all(_is_number(v) for v in seg):
            raise ConfigError("%sboundary.segments[%d]: expected [x0, y0, x1, y1], got %r" % (prefix, i, seg))
    for i, point in enumerate(values["reference"]["path"]):
        if not isinstance(point, (list, tuple)) or len(point) != 2 or not all(_is_number(v) for v in point):
            raise ConfigError("%sreference.path[%d]: expected [x, y], got %r" % (prefix, i, point))
    device = values["device"]
    if device not in ("auto", "cpu", "cuda") and not device.startswith("cuda:"):
        raise ConfigError("%sdevice: expected auto, cpu, cuda or cuda:N, got %r" % (prefix, device))
    return values


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
