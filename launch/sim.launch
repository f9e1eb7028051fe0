<?xml version="1.0"?>
<!--
  One simulated crowd run through ROS: simulator + tracker + predictor + planner (+ rviz, + rosbag record).

    roslaunch dra_mppi_ros sim.launch scenario:=corridor_8_unimodal planner:=dra_mppi seed:=3 rviz:=true
    roslaunch dra_mppi_ros sim.launch record:=true bag:=/tmp/run.bag      # bag of the evaluation topics

  Time: with use_sim_time (default) the simulator publishes /clock and paces it at real_time_factor x
  real time; every node runs on that clock (the planner's 5 Hz is 5 Hz of simulated time, so
  real_time_factor < 1 gives a slow computer the same control rate). The run ends at the goal or the
  scenario's timeout; with shutdown_on_finish the simulator then exits and, being required, ends the launch.

  Failures end the launch as a whole: every node is required (a node that exits on a configuration error,
  or a recorder that cannot write its bag, stops the run instead of leaving a silent, unrecorded or
  half-working one; scripts/demo reports such a death with a non-zero exit status), and every node clears
  its private parameters first (clear_params), so nothing an earlier launch or rosrun left on the master
  is reused.
-->
<launch>
  <arg name="scenario" default="corridor_4_unimodal" doc="name of config/scenarios/NAME.yaml"/>
  <arg name="scenario_file" default="$(find dra_mppi_ros)/config/scenarios/$(arg scenario).yaml"
       doc="scenario YAML (overrides scenario)"/>
  <arg name="planner" default="dra_mppi" doc="a registered planner: dra_mppi | vanilla_mppi | sh_mpc | frenet"/>
  <arg name="estimator" default="" doc="risk estimator (empty: config/planner.yaml's)"/>
  <arg name="predictor" default="" doc="constant_velocity | markov_chain (empty: the scenario's)"/>
  <arg name="seed" default="-1" doc="simulation seed (-1: the scenario's)"/>
  <arg name="rviz" default="false" doc="start rviz with rviz/dra_mppi.rviz"/>
  <arg name="record" default="false" doc="rosbag record the evaluation topics to bag"/>
  <arg name="bag" default="dra_mppi_run.bag" doc="bag path (relative: to ROS_HOME, ~/.ros)"/>
  <arg name="use_sim_time" default="true" doc="simulated clock on /clock (false: wall clock)"/>
  <arg name="real_time_factor" default="1.0" doc="simulated seconds per wall second (use_sim_time only)"/>
  <arg name="shutdown_on_finish" default="true" doc="end the launch when the run ends"/>
  <arg name="planner_config" default="$(find dra_mppi_ros)/config/planner.yaml"/>
  <arg name="tracker_config" default="$(find dra_mppi_ros)/config/tracker.yaml"/>
  <arg name="predictor_config" default="$(find dra_mppi_ros)/config/predictor.yaml"/>
  <arg name="simulator_config" default="$(find dra_mppi_ros)/config/simulator.yaml"/>
  <arg name="output" default="log" doc="node output: log | screen"/>
  <arg name="required" default="true"
       doc="a tracker, predictor, planner or recorder that exits ends the launch (false: it can be restarted by hand)"/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>

  <node pkg="dra_mppi_ros" type="simulator_node" name="simulator" required="true" clear_params="true"
        output="$(arg output)">
    <param name="scenario_file" value="$(arg scenario_file)"/>
    <param name="config_file" value="$(arg simulator_config)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="planner" value="$(arg planner)"/>
    <param name="estimator" value="$(arg estimator)"/>
    <param name="planner_config" value="$(arg planner_config)"/>
    <param name="tracker_config" value="$(arg tracker_config)"/>
    <param name="predictor_config" value="$(arg predictor_config)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="shutdown_on_finish" value="$(arg shutdown_on_finish)"/>
    <!-- start stepping once the tracker and the planner are connected (and the recorder, when recording) -->
    <rosparam param="wait_for" if="$(arg record)">["/cmd_vel", "/pedestrians/detections", "/pedestrians/ground_truth"]</rosparam>
    <rosparam param="wait_for" unless="$(arg record)">["/cmd_vel", "/pedestrians/detections"]</rosparam>
  </node>

  <node pkg="dra_mppi_ros" type="tracker_node" name="tracker" required="$(arg required)" clear_params="true"
        output="$(arg output)">
    <param name="config_file" value="$(arg tracker_config)"/>
    <param name="use_scenario" value="true"/>
  </node>

  <node pkg="dra_mppi_ros" type="predictor_node" name="predictor" required="$(arg required)" clear_params="true"
        output="$(arg output)">
    <param name="config_file" value="$(arg predictor_config)"/>
    <param name="use_scenario" value="true"/>
    <param name="config/name" value="$(arg predictor)" if="$(eval predictor != '')"/>
  </node>

  <node pkg="dra_mppi_ros" type="planner_node" name="planner" required="$(arg required)" clear_params="true"
        output="$(arg output)">
    <param name="config_file" value="$(arg planner_config)"/>
    <param name="use_scenario" value="true"/>
    <param name="config/planner" value="$(arg planner)"/>
    <param name="config/estimator" value="$(arg estimator)" if="$(eval estimator != '')"/>
  </node>

  <node pkg="rosbag" type="record" name="recorder" if="$(arg record)" required="$(arg required)" output="$(arg output)"
        args="-O $(arg bag) /scenario /odom /cmd_vel /pedestrians/ground_truth /pedestrians/detections /pedestrians/tracked /pedestrians/predictions /planner/status /planner/plan"/>

  <node pkg="rviz" type="rviz" name="rviz" if="$(arg rviz)" args="-d $(find dra_mppi_ros)/rviz/dra_mppi.rviz"/>
</launch>
