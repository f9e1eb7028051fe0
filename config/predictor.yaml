# Pedestrian predictor (dra_mppi_ros.prediction.make_predictor), validated by PREDICTOR_SCHEMA.
#
# Generated from dra_mppi_ros.prediction.config.PREDICTOR_SCHEMA by scripts/write_configs; do not edit it here: edit the
# schema (defaults, docs), then rerun scripts/write_configs (--check names the files that differ).

name: constant_velocity            # predictor to use; one of: constant_velocity, markov_chain
horizon: 20                        # prediction steps T (paper: 20); range >= 1
dt: 0.2                            # seconds per step (paper: 0.2, the planner's); range >= 1e-06
# std s of the velocity noise w_t (m/s), Sigma_w = s^2 I; step i adds (i+1) dt^2 Sigma_w (paper: 0.3 in simulation, 0.1
# on the real robot); range >= 1e-06
noise_std: 0.3
# paper: Sigma_i = (i+1) dt^2 s^2 I (the paper's model); calibrated: per-step covariances learnt online from the
# predictor's own forecast errors, the paper's model as their prior (calibration section); one of: paper, calibrated
uncertainty: calibrated

# Calibrated uncertainty (uncertainty: calibrated): online per-step residual covariances
# (dra_mppi_ros.prediction.calibration).
calibration:
  window: 300                      # residuals kept per horizon step and context (sliding window); range >= 1
  # pseudo-residuals of the prior (the paper's model with noise_std) in each estimate; range >= 0
  prior_weight: 20.0
  min_samples: 30                  # residuals of a step before its conformal scale is used; range >= 1
  # level whose region the conformal scale matches to the recent residuals; range [0.01, 0.999]
  coverage: 0.95
  # m: a forecast whose agent has another agent this close is calibrated on its own ('close' context); 0: one context;
  # range >= 0
  interaction_distance: 1.5
  max_gap: 0.5                     # s: longest track gap interpolated over to check a forecast; range >= 0
  # m/s: residuals beyond this x elapsed + 0.5 m are tracking errors and dropped; range >= 0
  max_residual_speed: 2.5
  # add the paper's noise model (noise_std) to the calibrated covariances: the white jitter of the motion that the
  # tracked positions, against which residuals are taken, smooth out
  add_noise_model: true
  # m/s: slower agents' residuals are taken in the world frame, not the heading frame; range >= 0
  min_speed: 0.2
  # a residual set from recorded runs of the deployment's crowd (scripts/calibrate_predictor; .npz, a path as given or
  # under config/): its residuals join every estimate beside the online window, so that the region starts calibrated and
  # keeps the rare large errors (pedestrians turning round) the window has not seen yet; null: online only
  offline: null
  # total weight of the offline set per step and context, in windows (1: as much as a full window of online residuals);
  # range >= 0
  offline_weight: 1.0

include_tracker_covariance: false  # add the tracker's uncertainty: position cov + (i+1)^2 dt^2 velocity cov

markov_chain:                      # Markov-chain mixture predictor (paper: Pedestrians with Mixture of Gaussians).
  # probability per step of dt that a horizontally walking pedestrian turns diagonal (paper: 0.025); the diagonal state
  # is absorbing; range [0, 1]
  switch_probability: 0.025
  # steps per mode: mode b holds the first switches in steps [b*k, (b+1)*k), the last mode also 'no switch in the
  # horizon'; T=20, k=5 -> 4 modes (paper); range >= 1
  switch_interval: 5
  # sign of y along the diagonal B = [1/sqrt2, +-1/sqrt2] (x keeps the sign of vx); one of: 1, -1
  diagonal_y_sign: 1
  # a pedestrian heading closer to the diagonal than to the horizontal (> 22.5 deg) is taken to be in the diagonal state
  # already: one diagonal mode with weight 1 along its own y sign. false: every agent starts horizontal (the paper's
  # text); a pedestrian that has turned is then forecast walking straight on (90% SR vs 100% at 8 pedestrians)
  infer_state_from_heading: true
