# Offline bag scoring (dra_mppi_ros.evaluation), validated by SCORING_SCHEMA.
# The scenario itself (radii, goal, timeout) comes from each bag's /scenario message.
topics:                              # names in the bag (the topic contract's defaults; remappable)
  scenario: /scenario                # std_msgs/String, the run's scenario YAML
  odom: /odom                        # nav_msgs/Odometry, the robot's actual pose (ground truth in simulation)
  ground_truth: /pedestrians/ground_truth  # dra_mppi_ros/AgentArray, the pedestrians' true positions
  predictions: /pedestrians/predictions    # dra_mppi_ros/PredictionArray, one per control step
  status: /planner/status            # dra_mppi_ros/PlannerStatus, compute time per planner step
personal_space: 1.2                  # "time within" this robot-pedestrian centre distance (m), proxemics' personal zone
cp_method: exact                     # risk estimator for the a-posteriori CP (dra_mppi_ros.risk.METHODS)
cp_threshold: 0.05                   # risk level sigma drawn on the CP box plots (paper: 0.05)
