# Open space, CrowdNav-style circle crossing (Chen et al. 2019): 5 social-force humans start on a circle of
# radius 6 m around the midpoint of the robot's start and goal (each start moved by up to 0.5 m in x and y) and
# walk to the antipode, across the robot's path; an arrival turns round and walks back. No walls; the robot's
# reference is the straight line to a goal 12 m away, at v_ref = v_max = 1 m/s (CrowdNav: v_pref 1 m/s).
name: open_circle_crossing_5
description: "5 humans, circle crossing (radius 6 m), open space, 12 m run at 1 m/s"
seed: 0                       # base seed; run i uses seed + i
timeout: 40.0                 # s (free run ~13 s)
sim_rate: 20.0
control_rate: 5.0
stop_on_collision: false
frame_id: odom
corridor:                     # the arena: only the bounds of the task (no walls)
  x_min: -2.0
  x_max: 14.0
  y_min: -8.0
  y_max: 8.0
  walls: false                # open space: no walls for humans, robot or planner
robot:
  start: [0.0, 0.0, 0.0]      # x, y, yaw
  goal: [12.0, 0.0]           # 12 m away, a straight-line reference
  goal_tolerance: 0.5
  radius: 0.3
  v_ref: 1.0                  # m/s, = the planner's robot.v_max below
pedestrians:
  count: 5
  model: unimodal
  radius: 0.3
  noise_std: 0.3              # w_t ~ N(0, 0.3^2 I) m/s (the paper's noise model)
  noise_step: 0.2
  preferred_speed_mean: 1.0   # m/s (CrowdNav: v_pref 1 m/s)
  preferred_speed_std: 0.1
  preferred_speed_min: 0.8
  preferred_speed_max: 1.2
  spawn:                      # see dra_mppi_ros.simulation.spawn.SPAWN_SCHEMA
    pattern: circle_crossing
    circle_radius: 6.0        # centre: the midpoint of robot.start and robot.goal
    circle_noise: 0.5
    min_separation: 1.0
    robot_clearance: 1.5      # from the robot's start and goal
    respawn: true             # arrivals turn round and cross again: constant density
    goal_margin: 0.3
perception:
  detection_noise_std: 0.05
  labelled: false
  use_tracker: true
  predictor: constant_velocity
  tracker_overrides: {}
  predictor_overrides:        # offline calibration (README, "Offline calibration"; docs/results/sweep.md, round 9):
    calibration:              # the humans turn round at their goals together, which the online window learns too late
      offline: calibration/open_circle_crossing_5.npz   # make calibration: 20 runs, seeds 50000-50019
      offline_weight: 4.0     # windows of weight per step and context beside the online window
simulator: {}
planner_overrides:
  robot:
    v_max: 1.0                # v_ref = v_max: the robot must cruise at v_ref
