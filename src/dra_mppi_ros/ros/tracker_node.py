"""Tracker node: detections -> ``/pedestrians/tracked`` (dra_mppi_ros/AgentArray), one message per input.

Input on ``/pedestrians/detections`` (remap it): ``geometry_msgs/PoseArray`` (``input: unlabelled``,
a people detector: gating + nearest-neighbour association) or ``dra_mppi_ros/AgentArray``
(``input: labelled``, e.g. motion capture: the ids are the labels). With ``use_scenario`` the
simulator's latched ``/scenario`` decides instead: ``perception.labelled`` picks the input kind,
``perception.tracker_overrides`` are merged into the config, and ``perception.use_tracker: false``
relays ``/pedestrians/ground_truth`` unfiltered (as the headless runner does).

Safety: detections stamped more than ``future_tolerance`` (s) ahead of the node's clock are rejected
with a throttled warning (one bad message must not move the tracker's time ahead, or every later
correct detection would look old); detections in another frame than ``frame_id`` are transformed with
tf2 at their stamp, or rejected when no transform exists; when the clock moves backwards every track
is dropped and tracking starts afresh.
"""

from __future__ import annotations

import threading
from typing import Any, Dict, Optional

import rospy
from geometry_msgs.msg import PoseArray
from visualization_msgs.msg import MarkerArray

from dra_mppi_ros.configuration import Field, Schema
from dra_mppi_ros.frames import Pose2D
from dra_mppi_ros.msg import AgentArray
from dra_mppi_ros.ros import conversions, markers
from dra_mppi_ros.ros.guards import FrameResolver
from dra_mppi_ros.ros.params import core_config, node_parameters, run_node, wait_for_scenario
from dra_mppi_ros.task import Scenario, tracker_layer
from dra_mppi_ros.timing import ClockMonitor, StampPolicy
from dra_mppi_ros.tracking import TRACKER_SCHEMA, MultiTargetTracker
from dra_mppi_ros.types import AgentSnapshot

TRACKER_NODE_SCHEMA = Schema(
    {
        "config_file": Field("str", "", "tracker YAML (empty: the package's config/tracker.yaml)"),
        "config": Field("dict", {}, "overrides merged over config_file"),
        "input": Field("str", "unlabelled", "detections type: unlabelled (PoseArray) or labelled (AgentArray)",
                       choices=("unlabelled", "labelled")),
        "use_scenario": Field("bool", False, "take input kind and tracker overrides from the latched /scenario"),
        "scenario_timeout": Field("float", 60.0, "wall seconds to wait for /scenario", minimum=0.0),
        "publish_markers": Field("bool", True, "publish /pedestrians/tracked/markers when someone listens"),
        "frame_id": Field("str", "odom", "tracking frame (detections in other frames are transformed with tf2)"),
        "future_tolerance": Field("float", 0.2, "detections stamped more than this (s) ahead of the clock are "
                                  "rejected", minimum=0.0),
    }
)


class TrackerNode:
    """Runs a :class:`~dra_mppi_ros.tracking.MultiTargetTracker` on every detections message."""

    def __init__(self, params: Dict[str, Any], config: Dict[str, Any], input_kind: str, relay: bool = False,
                 connect: bool = True, frames: Optional[FrameResolver] = None):
        self.params = params
        self.input_kind = "ground_truth" if relay else input_kind
        self.tracker = MultiTargetTracker(config)
        self.frame_id = params["frame_id"]
        self.policy = StampPolicy(1.0, params["future_tolerance"])
        self.clock = ClockMonitor()
        self.lock = threading.Lock()
        self.frames = frames if frames is not None else FrameResolver(self.frame_id, listen=connect)
        if not connect:
            return
        self.pub = rospy.Publisher("pedestrians/tracked", AgentArray, queue_size=10)
        self.marker_pub = rospy.Publisher("pedestrians/tracked/markers", MarkerArray, queue_size=1)
        if relay:
            self.sub = rospy.Subscriber("pedestrians/ground_truth", AgentArray, self._relay, queue_size=10)
        elif input_kind == "labelled":
            self.sub = rospy.Subscriber("pedestrians/detections", AgentArray, self._labelled, queue_size=10)
        else:
            self.sub = rospy.Subscriber("pedestrians/detections", PoseArray, self._unlabelled, queue_size=10)
        rospy.loginfo("%s: tracking %s detections on %s", rospy.get_name(), self.input_kind, self.sub.resolved_name)

    @classmethod
    def from_parameters(cls) -> TrackerNode:
        params = node_parameters(TRACKER_NODE_SCHEMA)
        scenario: Optional[Scenario] = None
        if params["use_scenario"]:
            scenario = wait_for_scenario(params["scenario_timeout"])
        config = core_config(params, lambda data: TRACKER_SCHEMA.validate(data, where="tracker"), "tracker.yaml",
                             tracker_layer(scenario) if scenario is not None else None)
        input_kind = params["input"]
        if scenario is not None:
            input_kind = "labelled" if scenario.perception.labelled else "unlabelled"
        return cls(params, config, input_kind, relay=scenario is not None and not scenario.perception.use_tracker)

    def _publish(self, snapshot: AgentSnapshot) -> None:
        self.pub.publish(conversions.agent_array(snapshot))
        if self.params["publish_markers"] and self.marker_pub.get_num_connections() > 0:
            self.marker_pub.publish(markers.marker_array(markers.agent_markers(snapshot, "tracked")))

    def _admit(self, header: Any, what: str) -> Optional[Pose2D]:
        """The pose of the message's frame in the tracking frame when the message may be used; None (after a
        throttled warning) when it is stamped in the future or its frame cannot be transformed. A backwards
        clock jump resets the tracker first."""
        now = rospy.Time.now().to_sec()
        stamp = conversions.to_seconds(header.stamp)
        if self.clock.jumped(now):
            self.tracker.reset()
            rospy.logwarn("%s: clock jumped back: every track dropped", rospy.get_name())
        reason = self.policy.rejection(stamp, now)
        if reason is None:
            try:
                return self.frames.pose(header.frame_id, stamp)
            except ValueError as exc:
                reason = str(exc)
        rospy.logwarn_throttle(5.0, "%s: %s rejected: %s" % (rospy.get_name(), what, reason))
        return None

    def _unlabelled(self, msg: PoseArray) -> None:
        with self.lock:
            pose = self._admit(msg.header, "detections")
            if pose is None:
                return
            try:
                snapshot = self.tracker.update_unlabelled(
                    conversions.to_seconds(msg.header.stamp), pose.points(conversions.pose_array_to_positions(msg)),
                    frame_id=self.frame_id,
                )
            except ValueError as exc:
                rospy.logwarn_throttle(5.0, "%s: dropped a detections message: %s" % (rospy.get_name(), exc))
                return
        self._publish(snapshot)

    def _labelled(self, msg: AgentArray) -> None:
        with self.lock:
            pose = self._admit(msg.header, "detections")
            if pose is None:
                return
            try:
                ids, positions = conversions.labelled_detections(msg)
                snapshot = self.tracker.update_labelled(
                    conversions.to_seconds(msg.header.stamp), ids, pose.points(positions), frame_id=self.frame_id,
                )
            except ValueError as exc:
                rospy.logwarn_throttle(5.0, "%s: dropped a detections message: %s" % (rospy.get_name(), exc))
                return
        self._publish(snapshot)

    def _relay(self, msg: AgentArray) -> None:
        with self.lock:
            pose = self._admit(msg.header, "ground truth")
            if pose is None:
                return
            try:
                snapshot = pose.snapshot(conversions.agent_array_to_snapshot(msg), self.frame_id)
            except ValueError as exc:
                rospy.logwarn_throttle(5.0, "%s: dropped a ground-truth message: %s" % (rospy.get_name(), exc))
                return
        self._publish(snapshot)



def main() -> int:
    """``rosrun dra_mppi_ros tracker_node``: exit status 0 after a clean shutdown (start-up errors exit non-zero)."""
    run_node("tracker", TrackerNode.from_parameters)
    return 0
