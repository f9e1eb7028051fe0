# DRA-MPPI planner (validated by dra_mppi_ros.planning.config.PLANNER_SCHEMA; unknown keys are errors).
# Paper values: K=400, T=20, dt=0.2 s, N_mc=20000, sigma=0.05, v_ref=2 m/s, eta in [5, 10].
# The cost weights are this implementation's (the paper gives none): a risk violation (risk_hard per
# step) outweighs any tracking/speed/rotation cost a rollout can collect; risk_soft keeps CP low even
# below sigma; tracking is soft enough to leave the centreline by ~2 m to pass a pedestrian.
#
# Generated from dra_mppi_ros.planning.config.PLANNER_SCHEMA by scripts/write_configs; do not edit it here: edit the
# schema (defaults, docs), then rerun scripts/write_configs (--check names the files that differ).

# planner (a name of dra_mppi_ros.planning.registry.PLANNERS): dra_mppi, vanilla_mppi (the paper's baseline: mean
# predictions, distance cost), sh_mpc, frenet
planner: dra_mppi
# risk estimator (one of dra_mppi_ros.risk.METHODS; null: the risk package's DEFAULT_METHOD)
estimator: null
# risk estimator for the applied plan's CP (diagnostics, fallback); null: the same as estimator
plan_estimator: exact
device: auto                    # torch device: auto (cuda when present), cpu, cuda, cuda:N
dtype: float32                  # torch dtype; one of: float32, float64
# torch.set_num_threads at construction (null: leave as is); the step's tensors are small, so 1 is as fast and avoids
# oversubscription; range >= 1
threads: 1
seed: 0                         # seed of the Halton set and of the Monte Carlo estimator; range >= 0
# K rollouts per step, brake and warm-start samples included (paper: 400; 1000: 295 / 300 against 290 / 300 successes on
# fresh seeds 40000-40099, docs/results/sweep.md, ~10 ms a step on one CPU thread); 2000: faster in every scenario of a
# held-out campaign (0.06-0.66 s) but 19 collisions against 16 in 1400 runs and 49 of 57 targets against 50, so not
# shipped (sweep.md, round 19); range >= 3
num_samples: 1000
horizon: 20                     # T steps (paper: 20); range >= 2
dt: 0.2                         # step length [s] (paper: 0.2); range >= 0.001
n_mc: 20000                     # Monte Carlo points per step for monte_carlo (paper: 20000); range >= 1
risk_threshold: 0.05            # CP threshold sigma (paper: 0.05); range [0, 1]
top_samples: 30                 # best rollouts returned for visualisation (paper: 30); range >= 0

robot:                          # Robot footprint and second-order unicycle bounds.
  radius: 0.3                   # robot collision radius [m] (added to each agent's radius); range >= 0
  v_min: 0.0                    # lowest forward speed [m/s] (negative allows reversing); range <= 0
  v_max: 2.5                    # highest forward speed [m/s]; range >= 0
  omega_max: 2.0                # highest yaw rate magnitude [rad/s]; range >= 0
  a_min: -3.0                   # strongest braking acceleration [m/s^2] (negative); range <= 0
  a_max: 3.0                    # strongest forward acceleration [m/s^2]; range >= 0
  alpha_max: 4.0                # highest yaw acceleration magnitude [rad/s^2]; range >= 0

sampling:                       # Halton-spline control noise.
  noise_std: [0.6, 1.0]         # std of the control noise [a m/s^2, alpha rad/s^2]; each item >= 0
  knot_every: 2                 # one spline knot every this many steps (paper/mppi_torch: 2); range >= 1
  spline_degree: 3              # degree of the interpolating spline through the knots; range [1, 5]
  # re-randomise the Halton set each step by a seeded Cranley-Patterson shift (false: reuse, as the paper)
  shift_each_step: true
  brake_sample: true            # include the sample that brakes to zero velocity (paper: yes)
  warm_start_sample: true       # include the shifted previous plan itself, without noise

mppi:                           # Importance weights and the online temperature update.
  beta_init: 5.0                # initial temperature beta [cost units]; range >= 1e-09
  beta_min: 0.001               # lower bound of beta; range >= 1e-12
  beta_max: 100000.0            # upper bound of beta; range >= 1e-09
  eta_min: 5.0                  # beta grows (x beta_increase) while eta < eta_min (paper: 5); range >= 1
  eta_max: 10.0                 # beta shrinks (x beta_decrease) while eta > eta_max (paper: 10); range >= 1
  beta_decrease: 0.9            # factor applied to beta when eta > eta_max; range [0.01, 1]
  beta_increase: 1.2            # factor applied to beta when eta < eta_min; range >= 1
  # beta updates per control step on the current costs (1: once per step, as the paper); range >= 1
  beta_updates_per_step: 5
  # MPPI iterations per control step, each sampling num_samples rollouts around the previous iteration's weighted
  # average (the first: around the warm start), the temperature adapted at each; the last one's average is the plan (1:
  # the paper; compute grows with it); range >= 1
  iterations: 1
  # when the averaged plan violates the safety criterion (CP > sigma; vanilla: overlap) and the lowest-cost sample does
  # not, apply that sample instead (false: always the average, as the paper)
  fallback_to_best: true

# Cost weights (paper eq. cost): tracking, speed, rotation, risk, walls; vanilla collision terms.
cost:
  v_ref: 2.0                    # reference speed [m/s] (paper: 2); range >= 0
  progress: 4.0                 # weight of the negative progress along the path at the last step [1/m]; range >= 0
  # weight of the squared lateral deviation from the path, per step [1/m^2] (0.3: room to pass round a crowd; 1.0
  # before; tuning seeds 30000-30039, docs/results/sweep.md); range >= 0
  lateral: 0.3
  speed: 2.0                    # weight of |v - v_ref| per step [s/m]; range >= 0
  # the speed [m/s] at which the speed weight is stated: DRA-MPPI scales the speed term by speed_reference / v_ref, so
  # that standing still costs the same fraction of the reference speed at any v_ref (a robot at v_ref 1 m/s would
  # otherwise pay half as much for waiting, against the same risk). The default 2 = the corridor's v_ref, where the
  # factor is 1 (null: unscaled, the paper; vanilla MPPI: always unscaled). Open space, tuning seeds 30720-30919:
  # 591/600 against 558/600, 0 timeouts against 26; held-out campaign: circle crossing 15 95 of 100 against 91, 2
  # timeouts against 7 (docs/results/sweep.md, round 17); range >= 0.001
  speed_reference: 2.0
  # the speed term of step t weighted by speed_discount^(t-1), normalised to the same total weight (1: every step alike,
  # the paper; DRA-MPPI only: vanilla MPPI has no discounted risk). With the risk discounted (risk_discount) and the
  # speed not, waiting now and hurrying later is cheap, and the robot plans the same wait again at every step. Measured,
  # off: 0.85 with risk_speed 400 over a whole campaign, 0.2-1.2 s faster but 23 collisions against 15 in 1400 runs
  # (docs/results/sweep.md, round 13); range [0, 1]
  speed_discount: 1.0
  # weight of the excess above robot.v_max per step (see overspeed_form); > 0 makes v_max soft in the samples (the plan
  # itself is always clamped), 0 clamps the samples; range >= 0
  overspeed: 1.0
  # overspeed penalty of the excess e = (v - v_max)_+: quadratic (overspeed * e^2: no slope at v_max, so v_ref = v_max
  # cruises at v_ref) or linear (overspeed * e: the paper configuration's; pulls the cruise below v_max);
  # one of: linear, quadratic
  overspeed_form: quadratic
  rotation: 0.5                 # weight of |omega| per step [s/rad]; range >= 0
  risk_soft: 200.0              # weight of the collision probability per step (omega_soft); range >= 0
  risk_hard: 1000.0             # cost per step with CP above the threshold (omega_hard); range >= 0
  # the CP threshold is a constraint (risk_hard, violation flag) over the first this many steps only (5: 1 s); later
  # steps pay risk_tail_hard (null: every step, the paper). A risk budget over the horizon: circle crossing 15, seeds
  # 1000-1019: 20/20 vs 15/20 (docs/results/sweep.md); range >= 0
  risk_strict_steps: 5
  # weight of sum_t (CP_t - sigma)_+ over the strict steps: the constraint's violation by its size, so that a robot
  # boxed in (every sample over sigma) takes the least likely collision, not the fewest violating steps (0: the paper;
  # 20000 = risk_hard / sigma: CP 0.1 over sigma costs a violating step); range >= 0
  risk_excess: 20000.0
  risk_tail_hard: 0.0           # cost per step with CP above the threshold beyond risk_strict_steps; range >= 0
  # soft and tail risk of step t weighted by risk_discount^(t-1) (1: the paper); range [0, 1]
  risk_discount: 0.85
  # weight of sum_t CP_t |v_t| over the strict steps [s/m]: slow where a collision is likely (0: the paper); head-on 12,
  # seeds 1000-1019: 20/20 vs 19/20 (docs/results/sweep.md); range >= 0
  risk_speed: 200.0
  # s: the robot is stalled when its progress along the path over the last stall_time seconds is below stall_progress x
  # v_ref x stall_time; while stalled the soft and tail risk beyond risk_strict_steps is scaled by stall_risk_factor
  # (the strict steps keep their constraint): a freezing robot waits for gaps a horizon of seconds does not see (null:
  # off). Measured, off: 3 s on circle crossing 15, seeds 30320-30399, timeouts 10 -> 1 and collisions 0 -> 3 of 80
  # (docs/results/sweep.md, round 10); range >= 0
  stall_time: null
  stall_progress: 0.25          # fraction of v_ref x stall_time below which the robot is stalled; range [0, 1]
  stall_risk_factor: 0.25       # factor on the risk beyond the strict steps while stalled; range [0, 1]
  wall_hard: 1000.0             # cost per step closer to a wall than the margin; range >= 0
  wall_soft: 500.0              # cost per metre of wall-margin violation per step; range >= 0
  goal_decel: 1.0               # v_ref is capped at sqrt(2 * goal_decel * remaining path) [m/s^2]; range >= 0
  collision: 1000.0             # vanilla_mppi: cost per step overlapping a mean predicted agent; range >= 0
  proximity: 200.0              # vanilla_mppi: weight of (margin - clearance)^2 inside the margin [1/m^2]; range >= 0
  # vanilla_mppi: clearance below which proximity is penalised [m]; 0: the paper's baseline (it plans around the mean
  # predictions, collision cost only where the robot overlaps one). A margin is a hand-tuned risk proxy (0.5 m: 8/8
  # successes at 12 pedestrians in a pilot; 0: 6/8); range >= 0
  proximity_margin: 0.0

boundary:                       # Static walls (the simulator sets the corridor from the scenario).
  y_min: null                   # lower corridor wall [m] (null: none)
  y_max: null                   # upper corridor wall [m] (null: none)
  segments: []                  # extra wall segments, each [x0, y0, x1, y1] [m]
  margin: null                  # clearance kept from walls [m] (null: the robot radius); range >= 0

reference:                      # Reference path and goal.
  path: []                      # reference polyline [[x, y], ...] [m] (empty: set at run time, set_reference_path)
  goal: null                    # goal [x, y] [m] (null: the path's last point)
  goal_tolerance: 0.5           # goal reached within this remaining path length [m]; range >= 0

agents:                         # How predictions enter the planner.
  max_prediction_age: 1.0       # brake when the prediction is older than this [s] (null: never); range >= 0
  # ignore agents farther than the robot's reach (v_max * T * dt) plus this (+4 std) over the horizon [m]; range >= 0
  relevance_margin: 3.0
  covariance_floor: 1.0e-06     # added to covariance diagonals for conditioning [m^2]; range >= 0
  # vanilla_mppi: agent positions used (mean: mixture mean; modes: every mode with weight > 0); one of: mean, modes
  vanilla_prediction: mean
  # dra_mppi: the forecast covariances of the steps beyond this one held at this step's in the planner's risk, and so in
  # its plan's reported CP (the means still move; the forecasts, the recorded predictions and the scorer's CP are
  # unchanged): a plan is re-planned every step, so the spread of the far steps, which covers every path (the freezing
  # robot problem), need not block it now (null: the forecasts as predicted, the paper). Measured, off: 5 with
  # cost.risk_soft 400 over a whole campaign, 0.1-1.0 s faster in 11 of 14 scenarios and 5 timeouts against 7, the same
  # 1379 successes in 1400 runs, 16 collisions against 15, 48 targets against 50 (docs/results/sweep.md, rounds 15-16);
  # range >= 1
  covariance_hold_step: null

  reaction:                     # Forecasts conditioned on the robot's plan (agents.reaction, DRA-MPPI only).
    # dra_mppi: shift the forecast means beyond from_step by the pedestrians' expected reaction to the robot's nominal
    # plan (dra_mppi_ros.planning.reaction); false: the forecasts as predicted (the paper). Measured, off: circle
    # crossing 15, 160 runs, timeouts 15 -> 7 and collisions 5 -> 8 (docs/results/sweep.md, round 11)
    enabled: false
    gain: 1.0                   # g: the strength of every pedestrian's reaction (0: none); range >= 0
    strength: 2.0               # A [m/s^2]: the repulsion at contact, gain 1; range >= 0
    range: 2.0                  # B [m]: the repulsion's decay length; range >= 0.001
    anisotropy: 0.35            # lambda: weight of a robot behind the pedestrian (1: isotropic); range [0, 1]
    relaxation_time: 0.5        # tau [s]: the deviation's relaxation back to the forecast velocity; range >= 0.001
    # steps 1..from_step keep the plain forecast (the near-term risk does not count on pedestrians stepping aside; 5 =
    # cost.risk_strict_steps); later steps are shifted; range >= 0
    from_step: 5
    max_offset: 1.5             # m: the largest shift of a forecast mean; range >= 0

sh_mpc:                         # planner: sh_mpc (scenario-based MPC, CasADi + IPOPT; planning/sh_mpc.py).
  scenarios: 500                # joint scenarios S sampled per step from the mixtures (all agents at once); range >= 10
  # beta: the bound P[violation probability > sigma] <= beta fixes how many support scenarios may be removed
  # (sample-and-discard); range [1e-12, 0.5]
  confidence: 0.001
  support: 2                    # support dimension of one step's scenario program (2: a position); range >= 1
  # half-spaces per step (closest agent modes; the rest are dropped; IPOPT time grows with them); range >= 1
  max_constraints: 8
  # agent modes farther than this from the previous plan [m] give no constraint; range >= 0
  interaction_range: 4.0
  # half-space normals are kept at least this far [deg] from the path direction, towards the side chosen for passing
  # each agent; range [0, 89]
  side_angle: 45.0
  lateral: 1.0                  # weight of the squared lateral deviation per step [1/m^2]; range >= 0
  speed: 2.0                    # weight of (v cos(psi - path direction) - v_ref)^2 per step [s^2/m^2]; range >= 0
  heading: 1.0                  # weight of 1 - cos(psi - path direction) per step; range >= 0
  rotation: 0.1                 # weight of omega^2 per step [s^2/rad^2]; range >= 0
  acceleration: 0.05            # weight of a^2 per step; range >= 0
  yaw_acceleration: 0.02        # weight of alpha^2 per step; range >= 0
  slack: 1000.0                 # weight of the slack (L1 and L2) relaxing infeasible constraints [1/m]; range >= 0
  slack_tolerance: 0.001        # slack above this [m] is reported as a relaxed plan; range >= 0
  max_iter: 40                  # IPOPT iterations per step; range >= 0
  max_time: 0.15                # IPOPT wall-clock limit per step [s]; range >= 0.001
  tolerance: 0.0001             # IPOPT tol; range >= 1e-12
  # use an iterate stopped by max_iter / max_time when it is feasible (false: brake, as on any failure)
  accept_inexact: true
  feasibility_tolerance: 0.001  # largest constraint violation of an accepted inexact iterate; range >= 0

# planner: frenet (risk-aware Frenet lattice; planning/frenet.py); risk weights: cost.risk_soft / risk_hard.
frenet:
  lateral_range: 2.4            # terminal lateral offsets d_T span [-range, range] [m]; range >= 0
  lateral_samples: 9            # terminal lateral offsets sampled; range >= 1
  speed_samples: 5              # terminal speeds sampled in [0, v_ref]; range >= 1
  durations: [1.5, 2.5, 4.0]    # manoeuvre durations T_j [s]; each item >= 0.05
  jerk_lateral: 0.05            # weight of the integrated squared lateral jerk; range >= 0
  jerk_longitudinal: 0.05       # weight of the integrated squared longitudinal jerk; range >= 0
  deviation: 0.5                # weight of the integrated squared lateral offset [1/(m^2 s)]; range >= 0
  speed: 2.0                    # weight of the integrated (s' - v_ref)^2 [s/m^2]; range >= 0
  curvature_max: 4.0            # largest path curvature of a candidate where moving [1/m]; range >= 0
  refine_iterations: 2          # FISS-like refinements: re-sample around the best candidates; range >= 0
  refine_top: 4                 # candidates re-sampled around per refinement; range >= 1
