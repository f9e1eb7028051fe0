# Stress suite: a denser paper corridor, 16 social-force pedestrians (paper's densest: 12).
name: stress_dense_16
description: "16 pedestrians, unimodal model, 6 m corridor, 35 m run at 2 m/s"
seed: 0                       # base seed; run i uses seed + i
timeout: 60.0                 # s; a run that has not reached the goal by then ends unsuccessfully
sim_rate: 20.0                # Hz (paper: simulator at 20 Hz)
control_rate: 5.0             # Hz (paper: controllers at 5 Hz)
stop_on_collision: false      # a collision is recorded; the run goes on to the goal or the timeout
frame_id: odom
corridor:                     # 6 m wide (paper); pedestrians enter and leave at the open ends x_min / x_max
  x_min: -5.0
  x_max: 40.0
  y_min: -3.0
  y_max: 3.0
robot:                        # Jackal-like; drives the centreline at v_ref to the far end (free run ~18 s)
  start: [0.0, 0.0, 0.0]      # x, y, yaw
  goal: [35.0, 0.0]
  goal_tolerance: 0.5         # m of path left
  radius: 0.3
  v_ref: 2.0                  # m/s (paper)
pedestrians:
  count: 16
  model: unimodal
  radius: 0.3                 # m (paper)
  noise_std: 0.3              # w_t ~ N(0, 0.3^2 I) m/s (paper)
  noise_step: 0.2             # s, dt of the paper's noise model (the planner's step)
  preferred_speed_mean: 1.3   # m/s, drawn per pedestrian (pedsim: N(1.34, 0.26^2))
  preferred_speed_std: 0.2
  preferred_speed_min: 0.8
  preferred_speed_max: 1.8
  switch_probability: 0.025   # multimodal: horizontal -> diagonal per chain step (paper)
  chain_step: 0.2             # s, Markov-chain step (the planner's dt)
  diagonal_y_sign: 1          # multimodal: diagonal B = [+-1, 1] / sqrt(2) (predictor markov_chain.diagonal_y_sign)
  spawn:                      # see dra_mppi_ros.simulation.spawn.SPAWN_SCHEMA
    forward_fraction: 0.5     # half walk with the robot (+x) and are overtaken, half come towards it
    forward_x: [3.0, 15.0]
    backward_x: [10.0, 40.0]
    wall_clearance: 0.6
    min_separation: 1.0
    robot_clearance: 2.0
    respawn: true             # arrivals re-enter at their end as new pedestrians: constant density
    goal_margin: 0.5
perception:
  detection_noise_std: 0.05   # m, position noise of the simulated detector (unlabelled PoseArray)
  labelled: false
  use_tracker: true           # Kalman tracker (config/tracker.yaml) on the detections
  predictor: constant_velocity
  tracker_overrides: {}       # overrides of config/tracker.yaml
  predictor_overrides: {}     # overrides of config/predictor.yaml
simulator: {}                 # overrides of config/simulator.yaml
planner_overrides: {}         # overrides of the planner config
