<?xml version="1.0"?>
<!--
  DRA-MPPI on a real robot: tracker + predictor + planner (no simulator).

    roslaunch dra_mppi_ros robot.launch detections:=/mocap/pedestrians labelled:=true cmd_vel:=/jackal/cmd_vel

  Topic names are relative: inside <group ns="robot1"> the whole stack uses /robot1/odom, /robot1/cmd_vel, ...

  In:  odometry (nav_msgs/Odometry) on $(arg odom), pedestrian detections on $(arg detections):
       geometry_msgs/PoseArray (labelled:=false, a people detector) or dra_mppi_ros/AgentArray with ids
       (labelled:=true, motion capture); in any frame tf2 can transform into the planning frame $(arg frame_id).
  Out: the velocity set-point (geometry_msgs/Twist) on $(arg cmd_vel); /planner/status, /planner/plan,
       /planner/markers. The reference path is config reference.path (planner_config) or any nav_msgs/Path
       on $(arg reference_topic).
  Inputs in another frame than $(arg frame_id) are transformed with tf2 at their stamp (or rejected, and the
  planner brakes, when no transform exists). Every node is required (one that dies ends the launch) and
  clears its private parameters first, so parameters left by an earlier launch are never reused.
-->
<launch>
  <arg name="detections" default="pedestrians/detections" doc="topic of the detections (mocap poses)"/>
  <arg name="labelled" default="false" doc="detections are dra_mppi_ros/AgentArray with ids (mocap)"/>
  <arg name="odom" default="odom" doc="robot odometry"/>
  <arg name="cmd_vel" default="cmd_vel" doc="where the velocity set-point goes"/>
  <arg name="reference_topic" default="reference_path" doc="nav_msgs/Path replacing the configured path"/>
  <arg name="frame_id" default="odom" doc="planning frame of odometry, detections and path"/>
  <arg name="planner" default="dra_mppi" doc="a registered planner: dra_mppi | vanilla_mppi | sh_mpc | frenet"/>
  <arg name="predictor" default="constant_velocity" doc="constant_velocity | markov_chain"/>
  <arg name="planner_config" default="$(find dra_mppi_ros)/config/planner.yaml"/>
  <arg name="tracker_config" default="$(find dra_mppi_ros)/config/tracker.yaml"/>
  <arg name="predictor_config" default="$(find dra_mppi_ros)/config/predictor.yaml"/>
  <arg name="use_sim_time" default="false" doc="run on /clock (a simulator or rosbag play --clock)"/>
  <arg name="rviz" default="false"/>
  <arg name="output" default="screen"/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>

  <node pkg="dra_mppi_ros" type="tracker_node" name="tracker" required="true" clear_params="true"
        output="$(arg output)">
    <remap from="pedestrians/detections" to="$(arg detections)"/>
    <param name="config_file" value="$(arg tracker_config)"/>
    <param name="input" value="labelled" if="$(arg labelled)"/>
    <param name="input" value="unlabelled" unless="$(arg labelled)"/>
    <param name="frame_id" value="$(arg frame_id)"/>
  </node>

  <node pkg="dra_mppi_ros" type="predictor_node" name="predictor" required="true" clear_params="true"
        output="$(arg output)">
    <param name="config_file" value="$(arg predictor_config)"/>
    <param name="config/name" value="$(arg predictor)"/>
  </node>

  <node pkg="dra_mppi_ros" type="planner_node" name="planner" required="true" clear_params="true"
        output="$(arg output)">
    <remap from="odom" to="$(arg odom)"/>
    <remap from="cmd_vel" to="$(arg cmd_vel)"/>
    <param name="config_file" value="$(arg planner_config)"/>
    <param name="config/planner" value="$(arg planner)"/>
    <param name="reference_topic" value="$(arg reference_topic)"/>
    <param name="frame_id" value="$(arg frame_id)"/>
  </node>

  <node pkg="rviz" type="rviz" name="rviz" if="$(arg rviz)" args="-d $(find dra_mppi_ros)/rviz/dra_mppi.rviz"/>
</launch>
