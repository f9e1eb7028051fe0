# Pedestrian predictor (dra_mppi_ros.prediction.make_predictor), validated by PREDICTOR_SCHEMA.
name: constant_velocity            # constant_velocity | markov_chain
horizon: 20                        # prediction steps T (paper: 20)
dt: 0.2                            # seconds per step (paper: 0.2)
noise_std: 0.3                     # velocity noise std s (m/s), Sigma_w = s^2 I (paper: 0.3 sim, 0.1 real robot)
uncertainty: calibrated            # calibrated: learnt online from the forecast errors | paper: Sigma_i = (i+1) dt^2 s^2 I
calibration:                       # uncertainty: calibrated (dra_mppi_ros.prediction.calibration)
  window: 300                      # residuals kept per horizon step and context (sliding window)
  prior_weight: 20.0               # pseudo-residuals of the prior (the paper's model with noise_std)
  min_samples: 30                  # residuals of a step before its conformal scale is used
  coverage: 0.95                   # level whose region the conformal scale matches to the recent residuals
  interaction_distance: 1.5        # m: agents with a neighbour this close are calibrated apart; 0: one context
  max_gap: 0.5                     # s: longest track gap interpolated over to check a forecast
  max_residual_speed: 2.5          # m/s: residuals beyond this x elapsed + 0.5 m are tracking errors (dropped)
  add_noise_model: true            # add the paper's Sigma_i: the jitter the tracked positions (residuals' reference) smooth out
  min_speed: 0.2                   # m/s: slower agents' residuals in the world frame, not the heading frame
include_tracker_covariance: false  # add position cov + (i+1)^2 dt^2 velocity cov from the tracker
markov_chain:
  switch_probability: 0.025        # per step: horizontal -> diagonal (absorbing), paper: 0.025
  switch_interval: 5               # steps per mode: T=20 -> 4 modes (paper)
  diagonal_y_sign: 1               # diagonal B = [1/sqrt2, +-1/sqrt2]; x keeps the sign of vx
  infer_state_from_heading: true   # heading > 22.5 deg: already diagonal (absorbing), one mode of weight 1.
                                   # false: every agent starts horizontal (the paper's text); a pedestrian that
                                   # has turned is then forecast walking straight on (90% SR vs 100% at 8 ped.)
