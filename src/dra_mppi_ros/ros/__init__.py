"""The ROS 1 layer: rospy nodes over the core, and msg <-> core conversions.

The only part of the package that imports rospy or generated message classes:

- :mod:`.conversions`: genpy messages <-> core types (messages built by the one codec,
  :class:`dra_mppi_ros.codec.MessageCodec`, as the headless recorder's, so ``rosbag record`` bags and headless
  bags agree);
- :mod:`.markers`: rviz MarkerArrays (plan, samples, predictions, reference path, walls, agents);
- :mod:`.params`: node parameters from rosparam, validated against the core schemas;
- :mod:`.simulator_node`, :mod:`.tracker_node`, :mod:`.predictor_node`, :mod:`.planner_node`: the nodes;
- :mod:`.demo`: ``make demo`` (roscore + ``roslaunch sim.launch`` + recorded bag + scoring).
"""

from __future__ import annotations
