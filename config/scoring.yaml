# Offline bag scoring (dra_mppi_ros.evaluation), validated by SCORING_SCHEMA.
# The scenario itself (radii, goal, timeout) comes from each bag's /scenario message.
topics:                              # names in the bag (the topic contract's defaults; remappable)
  scenario: /scenario                # std_msgs/String, the run's scenario YAML
  odom: /odom                        # nav_msgs/Odometry, the robot's actual pose (ground truth in simulation)
  ground_truth: /pedestrians/ground_truth  # dra_mppi_ros/AgentArray, the pedestrians' true positions
  predictions: /pedestrians/predictions    # dra_mppi_ros/PredictionArray, one per control step
  status: /planner/status            # dra_mppi_ros/PlannerStatus, compute time per planner step
  tracked: /pedestrians/tracked      # dra_mppi_ros/AgentArray, robot bags: the pedestrians (tracker output)
  reference_path: /reference_path    # nav_msgs/Path, robot bags: the goal is its last point (optional)
  goal: /move_base_simple/goal       # geometry_msgs/PoseStamped, robot bags: the goal without a path (optional)
  plan: /planner/plan                # nav_msgs/Path, the plan of each step (compare_replays: its CP)
personal_space: 1.2                  # "time within" this robot-pedestrian centre distance (m), proxemics' personal zone
cp_method: exact                     # risk estimator for the a-posteriori CP (dra_mppi_ros.risk.METHODS)
cp_threshold: 0.05                   # risk level sigma: CP box plots, robot bags' time above it (paper: 0.05)
robot:                               # bags without /scenario (recorded on a robot): score_bags --robot
  pedestrians: ""                    # AgentArray topic of the pedestrians, e.g. motion capture; "": topics.tracked
  robot_radius: 0.3                  # m (a /scenario in the bag wins)
  pedestrian_radius: 0.3             # m, where a message gives radius 0
  goal_tolerance: 0.5                # m: the goal is reached this close to it
  stop_reasons: 3                    # most frequent BRAKING/ERROR reasons listed per bag
