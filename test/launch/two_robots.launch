<?xml version="1.0"?>
<!-- Two full stacks (tracker, predictor, planner) on one master, one per namespace, on a test-owned /clock. -->
<launch>
  <group ns="robot1">
    <include file="$(find dra_mppi_ros)/launch/robot.launch">
      <arg name="use_sim_time" value="true"/>
    </include>
  </group>
  <group ns="robot2">
    <include file="$(find dra_mppi_ros)/launch/robot.launch">
      <arg name="use_sim_time" value="true"/>
    </include>
  </group>
</launch>
