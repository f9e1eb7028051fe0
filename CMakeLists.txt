cmake_minimum_required(VERSION 3.0.2)
project(dra_mppi_ros)

find_package(catkin REQUIRED COMPONENTS dynamic_reconfigure geometry_msgs message_generation std_msgs)

catkin_python_setup()

add_message_files(
  FILES
  Agent.msg
  AgentArray.msg
  PlannerStatus.msg
  Prediction.msg
  PredictionArray.msg
)

generate_messages(DEPENDENCIES geometry_msgs std_msgs)

# Live tuning of the planner (dra_mppi_ros.cfg.PlannerConfig for dynamic_reconfigure's server).
generate_dynamic_reconfigure_options(cfg/Planner.cfg)

catkin_package(CATKIN_DEPENDS dynamic_reconfigure geometry_msgs message_runtime std_msgs)

# Executables: thin wrappers around dra_mppi_ros. catkin writes relay scripts into devel/ and
# install/ whose shebang is the configured PYTHON_EXECUTABLE (the venv with torch).
catkin_install_python(
  PROGRAMS
  scripts/benchmark_perception
  scripts/benchmark_planner
  scripts/benchmark_risk
  scripts/benchmark_simulation
  scripts/benchmark_scoring
  scripts/calibrate_predictor
  scripts/check_setup
  scripts/compare_replays
  scripts/risk_accuracy
  scripts/run_experiments
  scripts/run_paper_experiments
  scripts/demo
  scripts/fuzz_inputs
  scripts/planner_node
  scripts/predictor_node
  scripts/replay
  scripts/score_bags
  scripts/simulator_node
  scripts/sweep
  scripts/tracker_node
  scripts/write_configs
  DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION}
)

install(DIRECTORY config launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
