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


def test_malformed_inputs_are_dropped_not_raised(node):
    from dra_mppi_ros.ros import conversions

    bad = conversions.odometry(100.0, [np.nan, 0.0, 0.0, 0.0, 0.0])
    node._odometry(bad)
    assert node._odom is None
    pred = conversions.prediction_array(MixturePrediction([1], [0.3], np.zeros((1, 1, 10, 2)),
                                                          np.tile(np.eye(2), (1, 1, 10, 1, 1)), [[1.0]], 0.2, 100.0))
    pred.predictions[0].weights = [0.5]
    node._predictions(pred)
    assert node._prediction is None
