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
    from dra_mppi_ros.ros import conversions

    return conversions


def _snapshot(t, ids, positions):
    return AgentSnapshot(t, [AgentState(i, p, [0.0, 0.0], 0.3) for i, p in zip(ids, positions)])


def test_tracker_node_tracks_unlabelled_and_labelled_detections(fake_ros):
    from dra_mppi_ros.ros.tracker_node import TrackerNode
    from dra_mppi_ros.tracking import TRACKER_SCHEMA

    config = TRACKER_SCHEMA.validate({"confirmation_hits": 2})
    unlabelled = TrackerNode({"publish_markers": True}, config, "unlabelled")
    assert unlabelled.sub.msg_class.__name__ == "PoseArray"
    for k in range(4):
        unlabelled.sub.callback(fake_ros.pose_array(0.05 * (k + 1), [[1.0 + 0.05 * k, 2.0], [5.0, -1.0]]))
    tracked = fake_ros.agent_array_to_snapshot(unlabelled.pub.messages[-1])
    assert len(tracked.agents) == 2 and abs(tracked.stamp - 0.2) < 1e-9
    moving = min(tracked.agents, key=lambda a: a.position[0])
    assert moving.velocity[0] > 0.3 and moving.position_covariance is not None
    assert len(unlabelled.marker_pub.messages) == 4

    labelled = TrackerNode({"publish_markers": False}, config, "labelled")
    assert labelled.sub.msg_class.__name__ == "AgentArray"
    for k in range(3):
        labelled.sub.callback(fake_ros.agent_array(_snapshot(0.05 * (k + 1), [41, 7], [[1.0, 2.0], [5.0, -1.0]])))
    ids = [a.id for a in labelled.pub.messages[-1].agents]
    assert ids == [7, 41]  # the labels are the ids
    assert labelled.marker_pub.messages == []


def test_tracker_node_relays_ground_truth_when_the_scenario_says_so(fake_ros):
    from dra_mppi_ros.ros.tracker_node import TrackerNode

    relay = TrackerNode({"publish_markers": False}, {}, "unlabelled", relay=True)
    assert relay.sub.resolved_name == "/pedestrians/ground_truth"
    truth = fake_ros.agent_array(_snapshot(1.0, [3], [[4.0, 0.5]]))
    relay.sub.callback(truth)
    assert relay.pub.messages[-1] == truth


def test_predictor_node_forecasts_the_latest_snapshot_with_its_stamp(fake_ros):
    from dra_mppi_ros.prediction import PREDICTOR_SCHEMA
    from dra_mppi_ros.ros.predictor_node import PredictorNode

    node = PredictorNode({"rate": 5.0}, PREDICTOR_SCHEMA.validate({"horizon": 10}))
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
