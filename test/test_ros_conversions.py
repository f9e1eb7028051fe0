"""msg <-> core conversions of the ROS layer: round trips, and byte equality with the rosbags writer.

No master needed; genpy and the generated messages are (the ``ros_env`` fixture skips without them).
"""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction


@pytest.fixture(scope="module")
def conv(ros_env):
    from dra_mppi_ros.ros import conversions

    return conversions


@pytest.fixture(scope="module")
def factory():
    from dra_mppi_ros.recording.writer import MessageFactory

    return MessageFactory()


def _bytes(message):
    buffer = io.BytesIO()
    message.serialize(buffer)
    return buffer.getvalue()


def _rosbags_bytes(factory, message, msgtype):
    return bytes(factory.store.serialize_ros1(message, msgtype))


def _snapshot():
    return AgentSnapshot(
        stamp=12.345678901,
        agents=[
            AgentState(3, [1.5, -2.25], [-1.2, 0.3], 0.3, [[0.01, 0.002], [0.002, 0.02]], [[0.2, 0.0], [0.0, 0.3]]),
            AgentState(11, [7.0, 1.0], [0.0, 0.0], 0.25),  # standing, covariances unknown
        ],
        frame_id="odom",
    )


def _mixture(modes=3, steps=20):
    rng = np.random.default_rng(4)
    means = rng.normal(size=(2, modes, steps, 2))
    a = rng.normal(size=(2, modes, steps, 2, 2)) * 0.1
    covs = a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(2)
    weights = np.array([[0.7, 0.2, 0.1], [1.0, 0.0, 0.0]])[:, :modes]
    return MixturePrediction([3, 11], [0.3, 0.25], means, covs, weights, 0.2, stamp=4.2, frame_id="odom")


def test_time_round_trip_uses_the_writers_rounding(conv):
    for t in (0.0, 0.05, 12.345678901, 1e6 + 0.2):
        stamp = conv.to_time(t)
        assert stamp.secs * 1_000_000_000 + stamp.nsecs == int(round(t * 1e9))
        assert abs(conv.to_seconds(stamp) - t) < 1e-9
    with pytest.raises(ValueError, match="negative"):
        conv.to_time(-1.0)


def test_odometry_bytes_match_the_rosbags_writer_and_round_trip(conv, factory):
    state = [3.0, -1.25, 2.9, 1.4, -0.35]
    msg = conv.odometry(7.05, state)
    assert _bytes(msg) == _rosbags_bytes(factory, factory.odometry(7.05, state), "nav_msgs/msg/Odometry")
    np.testing.assert_allclose(conv.odometry_to_state(msg), state, atol=1e-12)
    # a heading beyond pi comes back wrapped
    np.testing.assert_allclose(conv.odometry_to_state(conv.odometry(0.0, [0, 0, 3.5, 0, 0]))[2], 3.5 - 2 * math.pi)


def test_agent_array_bytes_match_and_round_trip(conv, factory):
    snapshot = _snapshot()
    msg = conv.agent_array(snapshot)
    assert _bytes(msg) == _rosbags_bytes(factory, factory.agent_array(snapshot), "dra_mppi_ros/msg/AgentArray")
    back = conv.agent_array_to_snapshot(msg)
    assert back.frame_id == "odom" and abs(back.stamp - snapshot.stamp) < 1e-9
    assert [a.id for a in back.agents] == [3, 11]
    for got, want in zip(back.agents, snapshot.agents):
        np.testing.assert_allclose(got.position, want.position)
        np.testing.assert_allclose(got.velocity, want.velocity)
        assert got.radius == want.radius and got.type == want.type
    np.testing.assert_allclose(back.agents[0].position_covariance, snapshot.agents[0].position_covariance)
    np.testing.assert_allclose(back.agents[0].velocity_covariance, snapshot.agents[0].velocity_covariance)
    assert back.agents[1].position_covariance is None and back.agents[1].velocity_covariance is None
    # the heading of a walking agent follows its velocity
    assert abs(conv.quaternion_yaw(msg.agents[0].pose.orientation) - math.atan2(0.3, -1.2)) < 1e-12


def test_detections_bytes_match_and_round_trip(conv, factory):
    positions = np.array([[1.0, 2.0], [-3.5, 0.25], [np.nan, 1.0]])
    msg = conv.pose_array(1.5, positions)
    assert _bytes(msg) == _rosbags_bytes(factory, factory.pose_array(1.5, positions), "geometry_msgs/msg/PoseArray")
    np.testing.assert_array_equal(conv.pose_array_to_positions(msg), positions)  # NaN kept for the tracker
    assert conv.pose_array_to_positions(conv.pose_array(0.0, np.zeros((0, 2)))).shape == (0, 2)
    ids, pos = conv.labelled_detections(conv.agent_array(_snapshot()))
    assert ids.tolist() == [3, 11] and pos.tolist() == [[1.5, -2.25], [7.0, 1.0]]


def test_prediction_bytes_match_and_round_trip(conv, factory):
    mixture = _mixture()
    msg = conv.prediction_array(mixture)
    assert _bytes(msg) == _rosbags_bytes(
        factory, factory.prediction_array(mixture), "dra_mppi_ros/msg/PredictionArray"
    )
    back = conv.prediction_array_to_mixture(msg)
    np.testing.assert_array_equal(back.ids, mixture.ids)
    np.testing.assert_allclose(back.radii, mixture.radii)
    np.testing.assert_allclose(back.means, mixture.means)
    np.testing.assert_allclose(back.covariances, mixture.covariances)
    np.testing.assert_allclose(back.weights, mixture.weights)
    assert (back.dt, back.stamp, back.frame_id) == (0.2, 4.2, "odom")


def test_prediction_agents_with_fewer_modes_are_padded(conv):
    msg = conv.prediction_array(_mixture())
    single = conv.prediction_array(_mixture(modes=1))
    msg.predictions[1] = single.predictions[1]  # one agent with 1 mode next to one with 3
    back = conv.prediction_array_to_mixture(msg)
    assert back.means.shape == (2, 3, 20, 2)
    np.testing.assert_allclose(back.weights[1], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(back.means[1, 0], _mixture(modes=1).means[1, 0])
    np.testing.assert_allclose(back.covariances[1, 1:], np.broadcast_to(np.eye(2), (2, 20, 2, 2)))


def test_empty_prediction_and_bad_predictions(conv):
    empty = conv.prediction_array(MixturePrediction.empty(20, 0.2, stamp=3.0))
    back = conv.prediction_array_to_mixture(empty, horizon=20, dt=0.2)
    assert back.num_agents == 0 and back.horizon == 20 and back.stamp == 3.0

    msg = conv.prediction_array(_mixture())
    msg.predictions[0].means = msg.predictions[0].means[:-2]
    with pytest.raises(conv.MessageError, match="agent 3 means: 3 modes x 20 steps need 120 values, got 118"):
        conv.prediction_array_to_mixture(msg)
    msg = conv.prediction_array(_mixture())
    msg.predictions[1].dt = 0.1
    with pytest.raises(conv.MessageError, match="agent 11 steps/dt.*differ from the first"):
        conv.prediction_array_to_mixture(msg)
    msg = conv.prediction_array(_mixture())
    msg.predictions[1].dt = float("nan")
    with pytest.raises(conv.MessageError, match="agent 11 steps/dt"):
        conv.prediction_array_to_mixture(msg)


def test_prediction_values_are_left_to_the_validity_rule(conv):
    """Weights and non-finite numbers pass the decoder unchanged; check_prediction judges them."""
    from dra_mppi_ros.validity import check_prediction

    msg = conv.prediction_array(_mixture())
    msg.predictions[1].weights = [0.5, 0.2, 0.1]
    msg.predictions[0].covariances = [float("nan")] + list(msg.predictions[0].covariances[1:])
    back = conv.prediction_array_to_mixture(msg)
    assert np.isnan(back.covariances[0, 0, 0, 0, 0])
    np.testing.assert_allclose(back.weights[1], [0.5, 0.2, 0.1])
    checked = check_prediction(back)
    assert checked.safe and checked.prediction.ids.tolist() == [11]
    assert checked.summary("dropped") == "agent 3 covariance not finite"
    np.testing.assert_allclose(checked.prediction.weights[0], np.array([0.5, 0.2, 0.1]) / 0.8)


def test_planner_status_and_path_bytes_match(conv, factory):
    fields = {
        "planner": "dra_mppi", "estimator": "exact", "status": "BRAKING", "reason": "braking: predictions stale",
        "compute_time": 0.031, "temperature": 2.5, "eta": 7.0, "min_cost": 11.0, "cp_first": 0.001, "cp_max": 0.02,
        "steps_over_threshold": 1, "samples_over_threshold": 40, "num_samples": 400, "num_agents": 4,
        "dropped_agents": 0, "prediction_age": 0.12, "command": (1.25, -0.2),
    }
    msg = conv.planner_status(9.8, fields)
    want = dict(fields, status=1)
    assert _bytes(msg) == _rosbags_bytes(factory, factory.planner_status(9.8, want), "dra_mppi_ros/msg/PlannerStatus")
    assert msg.status == msg.BRAKING and msg.command.linear.x == 1.25 and msg.command.angular.z == -0.2
    states = np.column_stack([np.linspace(0, 4, 21), np.linspace(0, 1, 21), np.full(21, 0.2), np.ones((21, 2))])
    plan = conv.path(9.8, states)
    assert _bytes(plan) == _rosbags_bytes(factory, factory.path(9.8, states), "nav_msgs/msg/Path")
    np.testing.assert_allclose(conv.path_to_points(plan), states[:, :2])


def test_reference_path_and_commands(conv):
    points = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0]])
    msg = conv.reference_path(0.0, points)
    np.testing.assert_allclose(conv.path_to_points(msg), points)
    yaws = [conv.quaternion_yaw(p.pose.orientation) for p in msg.poses]
    np.testing.assert_allclose(yaws, [0.0, math.pi / 2, math.pi / 2], atol=1e-12)
    assert conv.twist_to_command(conv.cmd_vel(0.8, -0.1)) == (0.8, -0.1)
    with pytest.raises(conv.MessageError, match="non-finite command"):
        conv.twist_to_command(conv.cmd_vel(float("inf"), 0.0))
    tf = conv.tf_message(2.0, [1.0, 2.0, 0.5, 0.0, 0.0])
    assert tf.transforms[0].header.frame_id == "odom" and tf.transforms[0].child_frame_id == "base_link"
    assert abs(conv.quaternion_yaw(tf.transforms[0].transform.rotation) - 0.5) < 1e-12
