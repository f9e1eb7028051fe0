"""Tracker and predictor nodes without a master: rospy's publishers, subscribers and timers are faked."""

from __future__ import annotations

import numpy as np
import pytest

from dra_mppi_ros.types import AgentSnapshot, AgentState


class Sink:
    def __init__(self, *args, **kwargs):
        self.messages = []

    def publish(self, message):
        self.messages.append(message)

    def get_num_connections(self):
        return 1


class FakeSubscriber:
    def __init__(self, name, msg_class, callback, **kwargs):
        self.resolved_name, self.msg_class, self.callback = name, msg_class, callback


@pytest.fixture
def fake_ros(ros_env, monkeypatch):
    import rospy

    monkeypatch.setattr(rospy, "Publisher", Sink)
    monkeypatch.setattr(rospy, "Subscriber", FakeSubscriber)
    monkeypatch.setattr(rospy, "Timer", lambda *args, **kwargs: None)
    clock = [3.0]
    monkeypatch.setattr(rospy.Time, "now", staticmethod(lambda: rospy.Time.from_sec(clock[0])))
    from dra_mppi_ros.ros import conversions

    conversions.clock = clock  # the tests set ROS time through it
    yield conversions
    del conversions.clock


def _tracker(params, config, kind, **kwargs):
    from dra_mppi_ros.ros.guards import FrameResolver
    from dra_mppi_ros.ros.tracker_node import TRACKER_NODE_SCHEMA, TrackerNode

    params = TRACKER_NODE_SCHEMA.validate(params)  # a tf buffer without a listener (no master)
    return TrackerNode(params, config, kind, frames=FrameResolver(params["frame_id"], listen=False), **kwargs)


def _predictor(params, config):
    from dra_mppi_ros.ros.predictor_node import PREDICTOR_NODE_SCHEMA, PredictorNode

    return PredictorNode(PREDICTOR_NODE_SCHEMA.validate(params), config)


def _snapshot(t, ids, positions):
    return AgentSnapshot(t, [AgentState(i, p, [0.0, 0.0], 0.3) for i, p in zip(ids, positions)])


def test_tracker_node_tracks_unlabelled_and_labelled_detections(fake_ros):
    from dra_mppi_ros.tracking import TRACKER_SCHEMA

    config = TRACKER_SCHEMA.validate({"confirmation_hits": 2})
    fake_ros.clock[0] = 0.2
    unlabelled = _tracker({"publish_markers": True}, config, "unlabelled")
    assert unlabelled.sub.msg_class.__name__ == "PoseArray"
    for k in range(4):
        unlabelled.sub.callback(fake_ros.pose_array(0.05 * (k + 1), [[1.0 + 0.05 * k, 2.0], [5.0, -1.0]]))
    tracked = fake_ros.agent_array_to_snapshot(unlabelled.pub.messages[-1])
    assert len(tracked.agents) == 2 and abs(tracked.stamp - 0.2) < 1e-9
    moving = min(tracked.agents, key=lambda a: a.position[0])
    assert moving.velocity[0] > 0.3 and moving.position_covariance is not None
    assert len(unlabelled.marker_pub.messages) == 4

    labelled = _tracker({"publish_markers": False}, config, "labelled")
    assert labelled.sub.msg_class.__name__ == "AgentArray"
    for k in range(3):
        labelled.sub.callback(fake_ros.agent_array(_snapshot(0.05 * (k + 1), [41, 7], [[1.0, 2.0], [5.0, -1.0]])))
    ids = [a.id for a in labelled.pub.messages[-1].agents]
    assert ids == [7, 41]  # the labels are the ids
    assert labelled.marker_pub.messages == []


def test_tracker_node_relays_ground_truth_when_the_scenario_says_so(fake_ros):
    relay = _tracker({"publish_markers": False}, {}, "unlabelled", relay=True)
    assert relay.sub.resolved_name == "pedestrians/ground_truth"
    truth = fake_ros.agent_array(_snapshot(1.0, [3], [[4.0, 0.5]]))
    relay.sub.callback(truth)
    assert relay.pub.messages[-1] == truth


def test_predictor_node_forecasts_the_latest_snapshot_with_its_stamp(fake_ros):
    from dra_mppi_ros.prediction import PREDICTOR_SCHEMA

    node = _predictor({"rate": 5.0}, PREDICTOR_SCHEMA.validate({"horizon": 10}))
    node._tick(None)
    assert node.pub.messages == []  # nothing tracked yet
    snap = AgentSnapshot(2.5, [AgentState(4, [1.0, 0.0], [1.2, 0.0], 0.3)])
    node.sub.callback(fake_ros.agent_array(snap))
    node._tick(None)
    prediction = fake_ros.prediction_array_to_mixture(node.pub.messages[-1])
    assert prediction.stamp == 2.5 and prediction.horizon == 10 and prediction.ids.tolist() == [4]
    np.testing.assert_allclose(prediction.means[0, 0, -1], [1.0 + 1.2 * 0.2 * 10, 0.0])
    node._tick(None)  # no new snapshot: the same forecast again, still stamped with the snapshot
    assert fake_ros.to_seconds(node.pub.messages[-1].header.stamp) == 2.5
    fake_ros.clock[0] = 4.6  # 2.1 s after the snapshot was stamped and received: no longer forecast
    sent = len(node.pub.messages)
    node._tick(None)
    assert len(node.pub.messages) == sent


def test_tracker_node_rejects_future_detections_and_resets_on_a_clock_jump(fake_ros):
    """One +1000 s message must not move the tracker's time: later correct detections still track."""
    from dra_mppi_ros.tracking import TRACKER_SCHEMA

    node = _tracker({}, TRACKER_SCHEMA.validate({"confirmation_hits": 2}), "unlabelled")
    for k in range(3):
        fake_ros.clock[0] = 1.0 + 0.05 * k
        node.sub.callback(fake_ros.pose_array(1.0 + 0.05 * k, [[1.0 + 0.05 * k, 2.0]]))
    node.sub.callback(fake_ros.pose_array(1001.0, [[9.0, 9.0]]))  # +1000 s: rejected
    sent = len(node.pub.messages)
    fake_ros.clock[0] = 1.15
    node.sub.callback(fake_ros.pose_array(1.15, [[1.15, 2.0]]))
    assert len(node.pub.messages) == sent + 1
    tracked = fake_ros.agent_array_to_snapshot(node.pub.messages[-1])
    assert abs(tracked.stamp - 1.15) < 1e-9 and len(tracked.agents) == 1
    fake_ros.clock[0] = 0.5  # the clock jumps back: tracks dropped, the new time accepted
    node.sub.callback(fake_ros.pose_array(0.5, [[4.0, 0.0]]))
    tracked = fake_ros.agent_array_to_snapshot(node.pub.messages[-1])
    assert abs(tracked.stamp - 0.5) < 1e-9 and tracked.agents == []  # a new, tentative track only


def test_tracker_node_transforms_detections_into_the_tracking_frame(fake_ros):
    import rospy
    from geometry_msgs.msg import TransformStamped

    from dra_mppi_ros.tracking import TRACKER_SCHEMA

    node = _tracker({}, TRACKER_SCHEMA.validate({"confirmation_hits": 1}), "unlabelled")
    fake_ros.clock[0] = 1.0
    msg = fake_ros.pose_array(1.0, [[1.0, 0.0]], frame_id="base_link")
    node.sub.callback(msg)
    assert node.pub.messages == []  # no transform: rejected
    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id, tf.header.stamp = "odom", "base_link", rospy.Time.from_sec(1.0)
    tf.transform.translation.x, tf.transform.translation.y, tf.transform.rotation.w = 5.0, 2.0, 1.0
    node.frames.buffer.set_transform(tf, "test")
    node.sub.callback(msg)
    tracked = fake_ros.agent_array_to_snapshot(node.pub.messages[-1])
    assert tracked.frame_id == "odom"
    np.testing.assert_allclose(tracked.agents[0].position, [6.0, 2.0])


def test_core_warnings_reach_rosout(ros_env, monkeypatch):
    """The tracker core logs through Python logging; a node bridges the dra_mppi_ros loggers to rosout."""
    import logging

    import rospy

    from dra_mppi_ros.ros.guards import bridge_core_logging

    seen = []
    monkeypatch.setattr(rospy, "logwarn", lambda text, *args: seen.append(text % args if args else text))
    logger = logging.getLogger("dra_mppi_ros")
    saved = (list(logger.handlers), logger.level, logger.propagate)
    try:
        bridge_core_logging()
        bridge_core_logging()  # idempotent: one handler, one line per record
        logging.getLogger("dra_mppi_ros.tracking.tracker").warning("dropped %d detection(s)", 3)
    finally:
        logger.handlers[:] = saved[0]
        logger.setLevel(saved[1])
        logger.propagate = saved[2]
    assert len(seen) == 1 and seen[0].endswith("dropped 3 detection(s)"), seen
