"""The topic contract of ../shared/ARCHITECTURE.md: default names, ROS 1 types and nominal rates."""

from __future__ import annotations

from collections import OrderedDict
from typing import NamedTuple, Optional


class TopicSpec(NamedTuple):
    name: str
    msgtype: str  # ROS 1 name, e.g. "nav_msgs/Odometry"
    rate: Optional[float]  # nominal Hz; None for latched / once
    publisher: str


_SPECS = (
    TopicSpec("/odom", "nav_msgs/Odometry", 20.0, "simulator or robot"),
    TopicSpec("/cmd_vel", "geometry_msgs/Twist", 5.0, "planner"),
    TopicSpec("/pedestrians/ground_truth", "dra_mppi_ros/AgentArray", 20.0, "simulator"),
    TopicSpec("/pedestrians/detections", "geometry_msgs/PoseArray", 20.0, "simulator or mocap (unlabelled)"),
    TopicSpec("/pedestrians/tracked", "dra_mppi_ros/AgentArray", 20.0, "tracker"),
    TopicSpec("/pedestrians/predictions", "dra_mppi_ros/PredictionArray", 5.0, "predictor"),
    TopicSpec("/planner/status", "dra_mppi_ros/PlannerStatus", 5.0, "planner"),
    TopicSpec("/planner/plan", "nav_msgs/Path", 5.0, "planner"),
    TopicSpec("/planner/markers", "visualization_msgs/MarkerArray", 5.0, "planner"),
    TopicSpec("/scenario", "std_msgs/String", None, "simulator / runner (latched YAML)"),
)

#: name -> TopicSpec, in the order of the contract table.
TOPICS = OrderedDict((spec.name, spec) for spec in _SPECS)

#: Topics every evaluation bag holds (markers are for rviz and are not recorded).
EVALUATION_TOPICS = (
    "/scenario",
    "/odom",
    "/cmd_vel",
    "/pedestrians/ground_truth",
    "/pedestrians/detections",
    "/pedestrians/tracked",
    "/pedestrians/predictions",
    "/planner/status",
    "/planner/plan",
)


def rosbags_type(msgtype: str) -> str:
    """``pkg/Name`` -> rosbags' ``pkg/msg/Name``."""
    pkg, name = msgtype.split("/")
    return "%s/msg/%s" % (pkg, name)
