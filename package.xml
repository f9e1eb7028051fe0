<?xml version="1.0"?>
<package format="3">
  <name>dra_mppi_ros</name>
  <version>0.1.0</version>
  <description>
    Dynamic Risk-Aware MPPI (DRA-MPPI): a sampling-based planner that drives a mobile robot
    through a crowd while bounding the joint collision probability with all predicted pedestrians.
    Pure Python (rospy + PyTorch): planner, risk estimators, tracking, prediction, a social-force
    crowd simulator, and an offline bag scorer.
  </description>
  <maintainer email="dra-mppi-ros@example.org">dra_mppi_ros maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>catkin</buildtool_depend>
  <buildtool_depend condition="$ROS_PYTHON_VERSION == 3">python3-setuptools</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>dynamic_reconfigure</depend>
  <depend>geometry_msgs</depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>rviz</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>actionlib</exec_depend>
  <exec_depend>actionlib_msgs</exec_depend>
  <exec_depend>move_base_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-numpy</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-scipy</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-yaml</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-tqdm</exec_depend>
  <exec_depend condition="$ROS_PYTHON_VERSION == 3">python3-matplotlib</exec_depend>
  <!-- torch, filterpy, rosbags and numba come from pip (requirements.txt / requirements-noetic.txt):
       rosdep keys for them are not part of every rosdistro, and an unknown key stops rosdep install. -->

  <test_depend>rostest</test_depend>
  <test_depend condition="$ROS_PYTHON_VERSION == 3">python3-pytest</test_depend>
</package>
