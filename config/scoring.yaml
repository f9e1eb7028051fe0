# Offline bag scoring (dra_mppi_ros.evaluation), validated by SCORING_SCHEMA.
# The scenario itself (radii, goal, timeout) comes from each bag's /scenario message.
#
# Generated from dra_mppi_ros.evaluation.config.SCORING_SCHEMA by scripts/write_configs; do not edit it here: edit the
# schema (defaults, docs), then rerun scripts/write_configs (--check names the files that differ).

topics:                                  # Topic names in the bag (the topic contract's defaults; remappable).
  scenario: /scenario                    # std_msgs/String: the run's scenario YAML
  odom: /odom                            # nav_msgs/Odometry: the robot's actual pose (ground truth in simulation)
  ground_truth: /pedestrians/ground_truth  # dra_mppi_ros/AgentArray: the pedestrians' true positions
  predictions: /pedestrians/predictions  # dra_mppi_ros/PredictionArray, per control step
  status: /planner/status                # dra_mppi_ros/PlannerStatus: compute time per step
  tracked: /pedestrians/tracked          # dra_mppi_ros/AgentArray: robot bags' pedestrians (tracker)
  reference_path: /reference_path        # nav_msgs/Path: robot bags' goal (its last point; optional)
  goal: /move_base_simple/goal           # geometry_msgs/PoseStamped: robot bags' goal without a path (optional)
  plan: /planner/plan                    # nav_msgs/Path: the planned trajectory per step (compare_replays: its CP)

# time within this robot-pedestrian centre distance is reported (m), proxemics' personal zone; range >= 0
personal_space: 1.2
cp_method: exact                         # risk estimator of the a-posteriori CP (dra_mppi_ros.risk.METHODS)
# risk level sigma: CP box plots, robot bags' time above it (paper: 0.05); range [0, 1]
cp_threshold: 0.05

robot:                                   # Bags without /scenario (recorded on a robot): score_bags --robot.
  # dra_mppi_ros/AgentArray topic of the pedestrians (e.g. motion capture); empty: topics.tracked
  pedestrians: ''
  # robot radius (m) of bags without /scenario (a /scenario in the bag wins); range >= 0
  robot_radius: 0.3
  pedestrian_radius: 0.3                 # pedestrian radius (m) where the bag has none (radius 0); range >= 0
  goal_tolerance: 0.5                    # the goal is reached within this distance of it (m); range >= 0
  stop_reasons: 3                        # most frequent braking/error reasons reported per bag; range >= 0
