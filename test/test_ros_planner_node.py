"""The planner node's control logic without a master: staleness, the watchdog, planning errors.

The node is built with ``connect=False`` and fake publishers; ROS time is a variable of the test.
"""

from __future__ import annotations

import numpy as np
import pytest

from dra_mppi_ros.types import MixturePrediction


class Sink:
    """Stands in for a rospy.Publisher."""

    def __init__(self):
        self.messages = []

    def publish(self, message):
        self.messages.append(message)

    def get_num_connections(self):
        return 0


class FlakyPlanner:
    """A real planner whose next ``plan`` calls raise while ``fail`` is set."""

    def __init__(self, planner):
        self.inner, self.fail, self.resets = planner, False, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def plan(self, state, prediction, now):
        if self.fail:
            raise RuntimeError("synthetic failure")
        return self.inner.plan(state, prediction, now)

    def reset(self):
        self.resets += 1
        self.inner.reset()


@pytest.fixture
def node(ros_env, monkeypatch):
    import rospy
    import torch

    from dra_mppi_ros.planning import make_planner, validate_planner_config
    from dra_mppi_ros.ros.planner_node import PLANNER_NODE_SCHEMA, PlannerNode

    torch.set_num_threads(1)
    clock = [100.0]
    monkeypatch.setattr(rospy.Time, "now", staticmethod(lambda: rospy.Time.from_sec(clock[0])))
    config = validate_planner_config({
        "device": "cpu", "num_samples": 32, "horizon": 10, "top_samples": 5,
        "reference": {"path": [[0.0, 0.0], [30.0, 0.0]]}, "boundary": {"y_min": -3.0, "y_max": 3.0},
    })
    params = PLANNER_NODE_SCHEMA.validate({})
    n = PlannerNode(params, config, planner=FlakyPlanner(make_planner(config)), connect=False)
    n.cmd_pub, n.status_pub, n.plan_pub, n.marker_pub = Sink(), Sink(), Sink(), Sink()
    n.clock = clock
    return n


def feed(node, t, odom=True, prediction=True):
    from dra_mppi_ros.ros import conversions

    node.clock[0] = t
    if odom:
        node._odometry(conversions.odometry(t, [1.0, 0.0, 0.0, 1.0, 0.0]))
    if prediction:
        means = np.zeros((1, 1, 10, 2))
        means[0, 0, :, 0] = 12.0
        means[0, 0, :, 1] = 2.0
        pred = MixturePrediction([3], [0.3], means, np.tile(np.eye(2) * 0.05, (1, 1, 10, 1, 1)), [[1.0]], 0.2, t)
        node._predictions(conversions.prediction_array(pred))


def last(sink):
    return sink.messages[-1]


def test_plans_with_fresh_inputs_and_reports_compute_time(node):
    feed(node, 100.0)
    node._control_step(None)
    status = last(node.status_pub)
    assert status.status == status.OK and status.compute_time > 0.0 and status.num_samples == 32
    assert last(node.cmd_pub).linear.x > 0.0
    assert len(last(node.plan_pub).poses) == 11


def test_waiting_and_stale_inputs_give_zero_velocity_with_the_reason(node):
    node._control_step(None)
    assert last(node.cmd_pub).linear.x == 0.0 and last(node.status_pub).reason == "waiting for odometry"
    feed(node, 100.0, prediction=False)
    node._control_step(None)
    assert last(node.status_pub).reason == "waiting for predictions"
    feed(node, 100.2)
    feed(node, 100.69, prediction=False)  # predictions 0.49 s old: still fresh
    node._control_step(None)
    assert last(node.status_pub).status == 0
    feed(node, 100.7, prediction=False)  # 0.5 s: the timeout is reached
    node._control_step(None)
    status = last(node.status_pub)
    assert status.status == status.BRAKING and status.reason == "predictions stale (0.50 s old)"
    assert last(node.cmd_pub).linear.x == 0.0 and last(node.cmd_pub).angular.z == 0.0
    assert status.prediction_age == pytest.approx(0.5)
    feed(node, 101.2, odom=False)  # odometry last at 100.7
    node._control_step(None)
    assert last(node.status_pub).reason.startswith("odometry stale")


def test_the_watchdog_brakes_between_control_steps_once(node):
    feed(node, 100.0)
    node._control_step(None)
    sent = len(node.cmd_pub.messages)
    node.clock[0] = 100.3
    node._watch(None)
    assert len(node.cmd_pub.messages) == sent  # fresh: nothing to do
    feed(node, 100.5, prediction=False)
    node._watch(None)
    assert len(node.cmd_pub.messages) == sent + 1 and last(node.cmd_pub).linear.x == 0.0
    assert "predictions stale" in last(node.status_pub).reason
    node._watch(None)  # already braking: the control steps repeat the zero command, not the watchdog
    assert len(node.cmd_pub.messages) == sent + 1
    feed(node, 100.6)  # the predictor is back
    node._control_step(None)
    assert last(node.status_pub).status == 0 and last(node.cmd_pub).linear.x > 0.0
    assert node.planner.resets == 1  # the warm start of the motion before the stop was dropped


def test_an_exception_in_a_planning_step_brakes_and_the_node_goes_on(node):
    feed(node, 100.0)
    node.planner.fail = True
    node._control_step(None)
    status = last(node.status_pub)
    assert status.status == status.ERROR and "RuntimeError: synthetic failure" in status.reason
    assert last(node.cmd_pub).linear.x == 0.0 and last(node.cmd_pub).angular.z == 0.0
    node.planner.fail = False
    feed(node, 100.2)
    node._control_step(None)
    assert last(node.status_pub).status == 0 and last(node.cmd_pub).linear.x > 0.0


def test_a_plan_whose_inputs_went_stale_while_planning_is_not_sent(node, monkeypatch):
    feed(node, 100.0)
    inner = node.planner.plan

    def slow_plan(state, prediction, now):
        node.clock[0] = 100.6  # planning took 0.6 s of ROS time
        return inner(state, prediction, now)

    monkeypatch.setattr(node.planner, "plan", slow_plan)
    node._control_step(None)
    assert len(node.plan_pub.messages) == 0
    assert last(node.cmd_pub).linear.x == 0.0 and "stale" in last(node.status_pub).reason


def test_malformed_inputs_are_refused_with_the_reason(node):
    from dra_mppi_ros.ros import conversions

    bad = conversions.odometry(100.0, [np.nan, 0.0, 0.0, 0.0, 0.0])
    node._odometry(bad)
    assert node._odom.item is None
    node._control_step(None)
    assert last(node.status_pub).reason == "odometry rejected: nav_msgs/Odometry: non-finite value"
    feed(node, 100.0, prediction=False)
    pred = conversions.prediction_array(_prediction(100.0))
    pred.predictions[0].means = pred.predictions[0].means[:-1]
    node._predictions(pred)
    assert node._prediction.item is None
    node._control_step(None)
    status = last(node.status_pub)
    assert status.status == status.BRAKING and last(node.cmd_pub).linear.x == 0.0
    assert status.reason == "predictions rejected: agent 3 means: 1 modes x 10 steps need 20 values, got 19"


def _prediction(t, **changes):
    means = np.zeros((1, 1, 10, 2))
    means[0, 0, :, 0] = 3.0
    covs = np.tile(np.eye(2) * 0.05, (1, 1, 10, 1, 1))
    pred = MixturePrediction([3], [0.3], means, covs, [[1.0]], 0.2, t)
    for name, value in changes.items():
        setattr(pred, name, value)
    return pred


def _send(node, pred):
    from dra_mppi_ros.ros import conversions

    node._predictions(conversions.prediction_array(pred))


def test_future_stamps_are_rejected_and_never_make_data_fresh(node):
    """+1000 s detections/predictions/odometry: rejected, never adopted; the brake says why."""
    from dra_mppi_ros.ros import conversions

    feed(node, 100.0)
    node._control_step(None)
    assert last(node.status_pub).status == 0
    node._predictions(conversions.prediction_array(_prediction(1100.0)))  # +1000 s
    node._odometry(conversions.odometry(1100.0, [1.0, 0.0, 0.0, 1.0, 0.0]))
    assert node._prediction.item.stamp == 100.0 and node._odom.item.stamp == 100.0  # not adopted
    node.clock[0] = 100.6
    node._control_step(None)
    status = last(node.status_pub)
    assert status.status == status.BRAKING and last(node.cmd_pub).linear.x == 0.0
    assert status.reason.startswith("odometry rejected: stamped 1000.00 s in the future (tolerance 0.20 s)")
    # within the tolerance: adopted, and the age counts from reception, not from the (future) stamp
    node.clock[0] = 101.0
    node._odometry(conversions.odometry(101.15, [1.0, 0.0, 0.0, 1.0, 0.0]))
    _send(node, _prediction(101.15))
    node.clock[0] = 101.5
    node._control_step(None)
    status = last(node.status_pub)
    assert status.reason == "odometry stale (0.50 s old)"  # by stamp it would be 0.35 s: fresh


def test_constant_future_skew_does_not_delay_the_brake(node):
    """A detector 2 s ahead (within no tolerance) is rejected; one 0.15 s ahead brakes 0.5 s after the last
    message was received, not 0.65 s."""
    from dra_mppi_ros.ros import conversions

    feed(node, 100.0)
    node._control_step(None)
    _send(node, _prediction(102.0))
    assert node._prediction.item.stamp == 100.0
    node.clock[0] = 100.2
    _send(node, _prediction(100.35))
    node._odometry(conversions.odometry(100.2, [1.0, 0.0, 0.0, 1.0, 0.0]))
    node.clock[0] = 100.7  # 0.5 s after reception; by its stamp the forecast would be 0.35 s old
    node._odometry(conversions.odometry(100.7, [1.0, 0.0, 0.0, 1.0, 0.0]))
    node._control_step(None)
    assert last(node.status_pub).reason == "predictions stale (0.50 s old)"
    assert last(node.cmd_pub).linear.x == 0.0


def test_a_backwards_clock_jump_drops_inputs_and_brakes_until_fresh_data(node):
    feed(node, 100.0)
    node._control_step(None)
    assert last(node.status_pub).status == 0
    resets = node.planner.resets
    node.clock[0] = 5.0  # sim time reset
    node._watch(None)
    status = last(node.status_pub)
    assert status.status == status.BRAKING and last(node.cmd_pub).linear.x == 0.0
    assert status.reason == "clock jumped back 95.00 s: inputs dropped; waiting for odometry"
    feed(node, 5.1)  # fresh data on the new clock
    node._control_step(None)
    assert last(node.status_pub).status == 0 and last(node.cmd_pub).linear.x > 0.0
    assert node.planner.resets == resets + 1  # the warm start of before the jump was dropped


def test_the_watchdog_brakes_when_the_control_loop_stalls(node):
    feed(node, 100.0)
    node._control_step(None)
    sent = len(node.cmd_pub.messages)
    feed(node, 100.4)
    node._watch(None)
    assert len(node.cmd_pub.messages) == sent  # fresh inputs, the last step 0.4 s ago: fine
    feed(node, 101.0)  # fresh inputs, but no control step for 1.0 s (control_timeout)
    node._watch(None)
    assert len(node.cmd_pub.messages) == sent + 1 and last(node.cmd_pub).linear.x == 0.0
    assert last(node.status_pub).reason == "control loop stalled (no step for 1.00 s)"


def test_invalid_predicted_agents_are_repaired_dropped_or_brake_with_the_agent_and_field(node):
    feed(node, 100.0, prediction=False)
    pred = _prediction(100.0, radii=np.array([-0.3]))
    _send(node, pred)
    node._control_step(None)
    status = last(node.status_pub)
    assert status.status == status.BRAKING and last(node.cmd_pub).linear.x <= 1.0 - 0.0
    assert status.reason == "prediction invalid: agent 3 radius negative (-0.3 m)"
    covs = np.tile(np.array([[0.05, 0.2], [0.2, 0.05]]), (1, 1, 10, 1, 1))  # indefinite: no repair defined
    _send(node, _prediction(100.0, covariances=covs))
    node._control_step(None)
    assert last(node.status_pub).reason.startswith("prediction invalid: agent 3 covariance not positive semi-definite")
    asym = np.tile(np.array([[0.05, 0.01], [0.0, 0.05]]), (1, 1, 10, 1, 1))  # asymmetric: symmetrised
    _send(node, _prediction(100.0, covariances=asym))
    node._control_step(None)
    assert last(node.status_pub).status == 0
    nan = _prediction(100.0)
    nan.means[0, 0, 4, 0] = np.nan
    _send(node, nan)
    node._control_step(None)
    status = last(node.status_pub)
    assert status.status == 0 and status.dropped_agents == 1
    assert status.reason == "ok; dropped 1 invalid agent(s): agent 3 means not finite"


def test_inputs_in_another_frame_are_transformed_or_rejected(node):
    import rospy
    from geometry_msgs.msg import TransformStamped

    from dra_mppi_ros.ros import conversions

    feed(node, 100.0)
    msg = conversions.prediction_array(_prediction(100.0))
    msg.header.frame_id = "map"
    node._predictions(msg)
    assert node._prediction.item is None
    node._control_step(None)
    assert last(node.status_pub).reason.startswith("predictions rejected: no transform map -> odom at 100.000 s")
    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id, tf.header.stamp = "odom", "map", rospy.Time.from_sec(100.0)
    tf.transform.translation.x, tf.transform.rotation.z, tf.transform.rotation.w = 1.0, np.sin(np.pi / 4), np.cos(
        np.pi / 4)  # map is odom rotated by 90 degrees and shifted 1 m along x
    node.frames.buffer.set_transform(tf, "test")
    node._predictions(msg)
    means = node._prediction.item.value.means
    np.testing.assert_allclose(means[0, 0, 0], [1.0, 3.0], atol=1e-9)  # (3, 0) in map -> (1, 3) in odom
    assert node._prediction.item.value.frame_id == "odom"
    odom = conversions.odometry(100.0, [1.0, 0.0, 0.0, 1.0, 0.0], frame_id="")
    node._odometry(odom)
    node.clock[0] = 100.6
    node._control_step(None)
    assert "odometry rejected: frame_id is empty" in last(node.status_pub).reason


def _transform(parent, child, t, x, y, yaw):
    import rospy
    from geometry_msgs.msg import TransformStamped

    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id, tf.header.stamp = parent, child, rospy.Time.from_sec(t)
    tf.transform.translation.x, tf.transform.translation.y = x, y
    tf.transform.rotation.z, tf.transform.rotation.w = np.sin(yaw / 2), np.cos(yaw / 2)
    return tf


def test_the_same_predictions_in_another_frame_give_the_same_plan(node):
    from dra_mppi_ros.frames import Pose2D
    from dra_mppi_ros.ros import conversions

    commands = []
    for frame in ("odom", "map"):
        node.planner.reset()
        node._prediction.clear()
        pred = _prediction(100.0)
        pred.means[0, 0, :, 1] = 0.4  # close to the robot's line: it matters
        if frame == "map":  # the same forecast expressed in map, which is odom rotated by 30 deg and shifted
            pose = Pose2D(2.0, -1.0, np.pi / 6)
            inverse = Pose2D(*(-pose.rotation.T @ np.array([pose.x, pose.y])), -pose.yaw)
            pred = inverse.prediction(pred, "map")
            node.frames.buffer.set_transform(_transform("odom", "map", 100.0, 2.0, -1.0, np.pi / 6), "test")
        msg = conversions.prediction_array(pred)
        msg.header.frame_id = frame
        feed(node, 100.0, prediction=False)
        node._predictions(msg)
        node._control_step(None)
        commands.append((last(node.cmd_pub).linear.x, last(node.cmd_pub).angular.z, last(node.status_pub).cp_max))
    assert commands[0][2] > 1e-4  # the agent mattered (CP of the plan)
    np.testing.assert_allclose(commands[0], commands[1], atol=1e-5)


def test_the_robot_pose_can_come_from_tf(ros_env, monkeypatch):
    import rospy

    from dra_mppi_ros.planning import make_planner, validate_planner_config
    from dra_mppi_ros.ros import conversions
    from dra_mppi_ros.ros.planner_node import PLANNER_NODE_SCHEMA, PlannerNode

    monkeypatch.setattr(rospy.Time, "now", staticmethod(lambda: rospy.Time.from_sec(50.0)))
    config = validate_planner_config({"device": "cpu", "num_samples": 16, "horizon": 5, "top_samples": 4,
                                      "reference": {"path": [[0.0, 0.0], [30.0, 0.0]]}})
    params = PLANNER_NODE_SCHEMA.validate({"pose_source": "tf", "base_frame": "base_footprint"})
    n = PlannerNode(params, config, planner=make_planner(config), connect=False)
    msg = conversions.odometry(50.0, [0.0, 0.0, 0.0, 1.2, 0.1])  # a wheel odometry that drifted to (0, 0)
    n._odometry(msg)
    assert n.latest_state() is None and "no transform base_footprint -> odom" in n._odom.rejected
    n.frames.buffer.set_transform(_transform("odom", "base_footprint", 50.0, 5.0, 1.0, 0.3), "test")
    n._odometry(msg)
    stamp, state = n.latest_state()
    np.testing.assert_allclose(state, [5.0, 1.0, 0.3, 1.2, 0.1], atol=1e-9)
