# The paper configuration: DRA-MPPI with sigma a constraint at every horizon step and the linear overspeed
# penalty (config/planner.yaml before the risk budget), the weights RESULTS.md's paper
# tables were first produced with (run_experiments --planner-config planner_paper.yaml reproduces that row).
# Validated by dra_mppi_ros.planning.config.PLANNER_SCHEMA; unknown keys are errors.
# Paper values: K=400, T=20, dt=0.2 s, N_mc=20000, sigma=0.05, v_ref=2 m/s, eta in [5, 10].
# The cost weights are this implementation's (the paper gives none): a risk violation (risk_hard per
# step) outweighs any tracking/speed/rotation cost a rollout can collect; risk_soft keeps CP low even
# below sigma; tracking is soft enough to leave the centreline by ~2 m to pass a pedestrian.
planner: dra_mppi          # dra_mppi | vanilla_mppi (the paper's baseline: mean predictions, distance cost)
estimator: null            # one of dra_mppi_ros.risk.METHODS; null: the risk package's DEFAULT_METHOD
plan_estimator: exact      # CP of the applied plan (diagnostics, best-sample fallback); null: same as estimator
device: auto               # auto (cuda when present) | cpu | cuda | cuda:N
dtype: float32
threads: 1                 # torch.set_num_threads at construction (small tensors: 1 is as fast); null: leave it
seed: 0                    # Halton set and Monte Carlo points
num_samples: 400           # K, including the braking sample and the warm start
horizon: 20                # T
dt: 0.2                    # s
n_mc: 20000                # Monte Carlo points per step (monte_carlo estimator)
risk_threshold: 0.05       # sigma
top_samples: 30            # best rollouts returned for visualisation

robot:
  radius: 0.3              # m, added to each pedestrian's radius
  v_min: 0.0               # m/s (no reversing)
  v_max: 2.5               # m/s
  omega_max: 2.0           # rad/s
  a_min: -3.0              # m/s^2, braking
  a_max: 3.0               # m/s^2
  alpha_max: 4.0           # rad/s^2

sampling:
  noise_std: [0.6, 1.0]    # [a m/s^2, alpha rad/s^2]
  knot_every: 2            # spline knot every 2 steps (mppi_torch halton-spline)
  spline_degree: 3
  shift_each_step: true    # seeded Cranley-Patterson shift of the Halton set every step (false: reuse, paper)
  brake_sample: true       # one sample braking to zero velocity (paper)
  warm_start_sample: true  # the shifted previous plan itself, without noise

mppi:
  beta_init: 5.0
  beta_min: 0.001
  beta_max: 100000.0
  eta_min: 5.0             # paper
  eta_max: 10.0            # paper
  beta_decrease: 0.9       # beta *= 0.9 while eta > eta_max
  beta_increase: 1.2       # beta *= 1.2 while eta < eta_min
  beta_updates_per_step: 5 # 1: the paper's single update per iteration
  fallback_to_best: true   # averaged plan over sigma but the best sample is not: apply the best sample

cost:
  v_ref: 2.0               # m/s (paper)
  progress: 4.0            # per metre of progress along the path over the horizon (negative cost)
  lateral: 1.0             # per m^2 of lateral deviation, per step
  speed: 2.0               # per m/s of |v - v_ref|, per step
  overspeed: 10.0          # per m/s above robot.v_max, per step (samples only; 0: hard clamp in the samples)
  overspeed_form: linear   # the original linear penalty (biases the cruise below v_max when v_ref = v_max)
  rotation: 0.5            # per rad/s of |omega|, per step
  risk_soft: 200.0         # omega_soft, times CP, per step
  risk_hard: 1000.0        # omega_hard, per step with CP > sigma
  risk_strict_steps: null  # sigma a constraint over the first N steps only (null: all T, the paper)
  risk_tail_hard: 0.0      # per step with CP > sigma beyond risk_strict_steps
  risk_excess: 0.0         # per unit of CP above sigma in the strict steps (0: the paper)
  risk_discount: 1.0       # soft/tail risk of step t weighted by gamma^(t-1) (1: the paper)
  risk_speed: 0.0          # per (CP x m/s) per strict step: slow where a collision is likely (0: the paper)
  speed_discount: 1.0      # speed term of step t weighted by gamma^(t-1), normalised (1: the paper)
  speed_reference: null    # the speed weight unscaled by v_ref (the paper)
  wall_hard: 1000.0        # per step inside the wall margin
  wall_soft: 500.0         # per metre inside the wall margin, per step
  goal_decel: 1.0          # v_ref capped at sqrt(2 * goal_decel * remaining) near the goal, m/s^2
  collision: 1000.0        # vanilla_mppi: per step overlapping a mean predicted pedestrian
  proximity: 200.0         # vanilla_mppi: per m^2 of (margin - clearance) inside the margin, per step
  proximity_margin: 0.0    # vanilla_mppi: m. 0 = the paper's baseline: it plans around the mean predictions,
                           # cost only where the robot overlaps one. A margin is a hand-tuned risk proxy
                           # (0.5 m: 8/8 successes at 12 pedestrians in a pilot; 0: 6/8).

boundary:                  # static walls (the simulator sets the corridor from the scenario)
  y_min: null
  y_max: null
  segments: []             # [[x0, y0, x1, y1], ...]
  margin: null             # m; null: the robot radius

reference:
  path: []                 # [[x, y], ...]; empty: set at run time (set_reference_path)
  goal: null               # [x, y]; null: the last path point
  goal_tolerance: 0.5      # m of path left

agents:
  max_prediction_age: 1.0  # s; brake when the prediction is older; null: never
  relevance_margin: 3.0    # m beyond the robot's reach (v_max * T * dt) where agents are ignored
  covariance_floor: 1.0e-6 # m^2 added to covariance diagonals
  vanilla_prediction: mean # vanilla_mppi: mean (mixture mean) | modes (every mode with weight > 0)
  covariance_hold_step: null # the planner's risk on the forecast covariances as predicted (the paper)
