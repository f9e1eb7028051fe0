# Open space, CrowdNav-style parallel traffic: 10 social-force humans walk in a 3 m wide, 16 m long band along the
# robot's path, half with the robot and half towards it, re-entering at their end of the band (constant density).
# No walls: the robot may leave the band. Goal 12 m away on a straight-line reference, v_ref = v_max = 1 m/s.
name: open_parallel_traffic_10
description: "10 humans, parallel traffic in a 3 m band, open space, 12 m run at 1 m/s"
seed: 0                       # base seed; run i uses seed + i
timeout: 40.0                 # s (free run ~13 s)
sim_rate: 20.0
control_rate: 5.0
stop_on_collision: false
frame_id: odom
corridor:                     # the traffic band: where humans spawn and re-enter (no walls)
  x_min: -2.0
  x_max: 14.0
  y_min: -1.5
  y_max: 1.5
  walls: false                # open space: no walls for humans, robot or planner
robot:
  start: [0.0, 0.0, 0.0]      # x, y, yaw
  goal: [12.0, 0.0]           # 12 m away, a straight-line reference
  goal_tolerance: 0.5
  radius: 0.3
  v_ref: 1.0                  # m/s, = the planner's robot.v_max below
pedestrians:
  count: 10
  model: unimodal
  radius: 0.3
  noise_std: 0.3              # w_t ~ N(0, 0.3^2 I) m/s (the paper's noise model)
  noise_step: 0.2
  preferred_speed_mean: 1.0   # m/s (CrowdNav: v_pref 1 m/s)
  preferred_speed_std: 0.1
  preferred_speed_min: 0.8
  preferred_speed_max: 1.2
  spawn:                      # see dra_mppi_ros.simulation.spawn.SPAWN_SCHEMA
    pattern: corridor         # lanes along x in the band
    forward_fraction: 0.5     # half walk with the robot, half towards it
    forward_x: [1.5, 14.0]    # walking with the robot: ahead of it
    backward_x: [4.0, 14.0]   # walking towards it: at least 4 m away (closer is a collision at the start)
    wall_clearance: 0.0       # lanes over the whole band
    min_separation: 1.0
    robot_clearance: 2.0
    respawn: true
    goal_margin: 0.5
perception:
  detection_noise_std: 0.05
  labelled: false
  use_tracker: true
  predictor: constant_velocity
  tracker_overrides: {}
  predictor_overrides: {}
simulator: {}
planner_overrides:
  robot:
    v_max: 1.0                # v_ref = v_max: the robot must cruise at v_ref
