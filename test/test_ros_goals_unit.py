"""Goals, the move_base action's state machine and the diagnostics levels, without a master.

A real :class:`PlannerNode` (``connect=False``, fake publishers, ROS time a variable of the test) with the
:class:`GoalManager` and :class:`PlannerDiagnostics` as its step listeners; the action server is a fake
with the ``SimpleActionServer`` semantics the manager relies on (the integration test uses the real one).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from dra_mppi_ros.types import MixturePrediction


class Sink:
    def __init__(self):
        self.messages = []

    def publish(self, message):
        self.messages.append(message)

    def get_num_connections(self):
        return 0


class FakeServer:
    """The parts of ``actionlib.SimpleActionServer`` the manager uses, with its callback order: a new goal
    while one is active sets the preempt request and calls the preempt callback, then the goal callback;
    ``accept_new_goal`` cancels a still active current goal. Terminal states only from ACTIVE."""

    def __init__(self):
        self.manager = None
        self.current = None
        self.next = None
        self.new_goal = False
        self.preempt_requested = False
        self.next_preempt_requested = False
        self.feedback = []

    # what clients do
    def send(self, x, y, frame_id="odom", stamp=0.0):
        from move_base_msgs.msg import MoveBaseGoal

        entry = {"goal": MoveBaseGoal(target_pose=pose_stamped(x, y, frame_id, stamp)), "state": "PENDING", "text": ""}
        self.next, self.new_goal, self.next_preempt_requested = entry, True, False
        if self.is_active():
            self.preempt_requested = True
            self.manager.on_preempt()
        self.manager.on_action_goal()
        return entry

    def cancel(self):
        self.preempt_requested = True
        self.manager.on_preempt()

    # the server's API
    def is_active(self):
        return self.current is not None and self.current["state"] == "ACTIVE"

    def is_new_goal_available(self):
        return self.new_goal

    def is_preempt_requested(self):
        return self.preempt_requested

    def accept_new_goal(self):
        if self.is_active():
            self.current["state"], self.current["text"] = "PREEMPTED", "canceled by the simple action server"
        self.current, self.new_goal = self.next, False
        self.preempt_requested, self.next_preempt_requested = self.next_preempt_requested, False
        self.current["state"] = "ACTIVE"
        return self.current["goal"]

    def _finish(self, state, text):
        assert self.is_active(), "terminal state %s for a goal in state %s" % (state, self.current)
        self.current["state"], self.current["text"] = state, text

    def set_succeeded(self, result=None, text=""):
        self._finish("SUCCEEDED", text)

    def set_aborted(self, result=None, text=""):
        self._finish("ABORTED", text)

    def set_preempted(self, result=None, text=""):
        self._finish("PREEMPTED", text)

    def publish_feedback(self, feedback):
        assert self.is_active()
        self.feedback.append(feedback)


def pose_stamped(x, y, frame_id="odom", stamp=0.0):
    from geometry_msgs.msg import PoseStamped

    from dra_mppi_ros.ros import conversions

    return PoseStamped(header=conversions.header(stamp, frame_id), pose=conversions.pose(x, y))


@pytest.fixture
def node(ros_env, monkeypatch):
    import rospy
    import torch

    from dra_mppi_ros.planning import make_planner, validate_planner_config
    from dra_mppi_ros.ros.goals import GoalManager
    from dra_mppi_ros.ros.planner_node import PLANNER_NODE_SCHEMA, PlannerNode

    torch.set_num_threads(1)
    clock = [100.0]
    monkeypatch.setattr(rospy.Time, "now", staticmethod(lambda: rospy.Time.from_sec(clock[0])))
    config = validate_planner_config({
        "device": "cpu", "num_samples": 32, "horizon": 10, "top_samples": 5,
        "reference": {"path": [[0.0, 0.0], [30.0, 0.0]]},
    })
    params = PLANNER_NODE_SCHEMA.validate({"goals": {"goal_timeout": 10.0, "blocked_timeout": 3.0}})
    n = PlannerNode(params, config, planner=make_planner(config), connect=False)
    n.cmd_pub, n.status_pub, n.plan_pub, n.marker_pub = Sink(), Sink(), Sink(), Sink()
    n.clock = clock
    n.server = FakeServer()
    n.progress = Sink()
    n.goals = GoalManager(n, params["goals"], n.server, n.progress, clock=lambda: clock[0])
    n.server.manager = n.goals
    n.step_listeners.append(n.goals.on_step)
    return n


def feed(node, t, x=1.0, y=0.0, v=1.0, prediction=True):
    from dra_mppi_ros.ros import conversions

    node.clock[0] = t
    node._odometry(conversions.odometry(t, [x, y, 0.0, v, 0.0]))
    if prediction:
        means = np.zeros((1, 1, 10, 2))
        means[0, 0, :, :] = [x + 12.0, 4.0]
        pred = MixturePrediction([3], [0.3], means, np.tile(np.eye(2) * 0.05, (1, 1, 10, 1, 1)), [[1.0]], 0.2, t)
        node._predictions(conversions.prediction_array(pred))


def step(node, t, **kwargs):
    feed(node, t, **kwargs)
    node._control_step(None)
    return node.status_pub.messages[-1], node.cmd_pub.messages[-1]


def progress(node):
    return json.loads(node.progress.messages[-1].data)


# ---------------------------------------------------------------------------------------------- goals
def test_a_simple_goal_becomes_a_straight_path_from_the_robot(node):
    step(node, 100.0)
    node.goals.on_simple_goal(pose_stamped(7.0, 2.0))
    status, cmd = step(node, 100.2)
    np.testing.assert_allclose(node.planner.path.points, [[1.0, 0.0], [7.0, 2.0]])
    assert status.status == 0 and cmd.linear.x > 0.0
    assert node.goals.active.source == "move_base_simple/goal" and progress(node)["state"] == "ACTIVE"
    # reached: the planner reports GOAL_REACHED, the goal ends
    status, cmd = step(node, 100.4, x=6.9, y=1.95)
    assert status.status == status.GOAL_REACHED and node.goals.active is None
    assert node.goals.last_outcome[1] == "SUCCEEDED" and progress(node)["state"] == "SUCCEEDED"


def test_a_simple_goal_without_odometry_or_transform_keeps_the_old_path(node):
    node.goals.on_simple_goal(pose_stamped(7.0, 2.0))  # no odometry yet
    assert node.goals.active is None and node._pending_path is None
    step(node, 100.0)
    node.goals.on_simple_goal(pose_stamped(7.0, 2.0, frame_id="map", stamp=100.0))  # no map -> odom
    step(node, 100.2)
    assert node.goals.active is None
    np.testing.assert_allclose(node.planner.path.points, [[0.0, 0.0], [30.0, 0.0]])


def test_a_goal_in_another_frame_is_transformed_at_its_stamp_latest_for_stamp_zero(node):
    import rospy
    from geometry_msgs.msg import TransformStamped

    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id, tf.header.stamp = "odom", "map", rospy.Time.from_sec(100.0)
    tf.transform.translation.x, tf.transform.rotation.z, tf.transform.rotation.w = 1.0, np.sin(np.pi / 4), np.cos(
        np.pi / 4)  # map: odom rotated by 90 degrees, shifted 1 m along x
    node.frames.buffer.set_transform(tf, "test")
    step(node, 100.0)
    node.goals.on_simple_goal(pose_stamped(3.0, 0.0, frame_id="map", stamp=0.0))  # stamp 0: the latest transform
    np.testing.assert_allclose(node.goals.active.goal, [1.0, 3.0], atol=1e-9)
    node.server.send(3.0, 0.0, frame_id="map", stamp=100.0)
    np.testing.assert_allclose(node.goals.active.goal, [1.0, 3.0], atol=1e-9)
    entry = node.server.send(3.0, 0.0, frame_id="map", stamp=200.0)  # extrapolation into the future: rejected
    assert entry["state"] == "ABORTED" and entry["text"].startswith("rejected: no transform map -> odom at 200.000 s")


def test_an_action_goal_gets_feedback_and_succeeds_within_the_goal_tolerance(node):
    step(node, 100.0)
    entry = node.server.send(4.0, 0.0)
    status, cmd = step(node, 100.2)
    assert entry["state"] == "ACTIVE" and cmd.linear.x > 0.0
    feedback = node.server.feedback[-1].base_position
    assert feedback.header.frame_id == "odom" and feedback.pose.position.x == pytest.approx(1.0)
    report = progress(node)
    assert report["state"] == "ACTIVE" and report["remaining"] == pytest.approx(3.0) and report["cp_max"] >= 0.0
    assert report["planner_status"] == "OK"
    # 0.45 m left: the path left is within the planner's goal tolerance (0.5 m), whatever the step reported
    node.clock[0] = 100.4
    feed(node, 100.4, x=3.55)
    node.goals.on_step(100.4, {"status": 0, "command": (1.0, 0.0)})
    assert entry["state"] == "SUCCEEDED" and entry["text"] == "goal reached (0.45 m left)"
    assert node.goals.active is None and progress(node)["state"] == "SUCCEEDED"


def test_an_action_goal_is_aborted_on_timeout_and_the_robot_held(node):
    step(node, 100.0)
    entry = node.server.send(25.0, 0.0)
    step(node, 105.0)
    assert entry["state"] == "ACTIVE"
    step(node, 110.0)  # goal_timeout 10 s
    assert entry["state"] == "ABORTED" and entry["text"] == "timeout: goal not reached within 10.0 s (24.00 m left)"
    status, cmd = step(node, 110.2)
    assert cmd.linear.x == 0.0 and status.reason == "goal aborted: " + entry["text"]


def test_an_action_goal_is_aborted_when_blocked(node):
    step(node, 100.0)
    entry = node.server.send(25.0, 0.0)
    step(node, 100.2)
    for t in (100.8, 101.8, 102.8):  # no predictions since 100.2: BRAKING
        status, _ = step(node, t, prediction=False)
        assert status.status == status.BRAKING
    assert entry["state"] == "ACTIVE"
    status, _ = step(node, 103.8, prediction=False)  # blocked since 100.8 + 3 s
    assert entry["state"] == "ABORTED" and entry["text"].startswith("blocked for 3.0 s: predictions stale")
    # moving again in between resets the blocked time
    step(node, 104.0)
    entry = node.server.send(25.0, 0.0)
    step(node, 104.2)
    step(node, 106.0, prediction=False)
    step(node, 106.2)
    step(node, 108.0, prediction=False)
    assert entry["state"] == "ACTIVE"


def test_standing_still_with_status_ok_counts_as_blocked(node):
    from dra_mppi_ros.ros.goals import _blocked

    assert _blocked({"status": 0, "command": (0.0, 0.0)}) and _blocked({"status": 1, "command": (0.5, 0.0)})
    assert _blocked({"status": 2}) and not _blocked({"status": 0, "command": (0.2, 0.0)})
    assert not _blocked({"status": 3, "command": (0.0, 0.0)})


def test_cancel_holds_the_robot_until_a_new_goal(node):
    step(node, 100.0)
    entry = node.server.send(25.0, 0.0)
    step(node, 100.2)
    node.server.cancel()
    assert entry["state"] == "PREEMPTED" and entry["text"] == "goal cancelled"
    for t in (100.4, 100.6):
        status, cmd = step(node, t)
        assert status.status == status.BRAKING and status.reason == "goal cancelled" and cmd.linear.x == 0.0
    assert progress(node)["state"] == "PREEMPTED"
    second = node.server.send(10.0, 0.0)
    status, cmd = step(node, 100.8)
    assert second["state"] == "ACTIVE" and status.status == 0 and cmd.linear.x > 0.0
    node.server.cancel()
    node.goals.on_simple_goal(pose_stamped(8.0, 0.0))  # a simple goal releases as well
    status, cmd = step(node, 101.0)
    assert status.status == 0 and cmd.linear.x > 0.0


def test_a_new_goal_preempts_the_active_one(node):
    step(node, 100.0)
    first = node.server.send(25.0, 0.0)
    step(node, 100.2)
    second = node.server.send(12.0, 3.0)
    assert first["state"] == "PREEMPTED" and first["text"] == "preempted by a new goal"
    assert second["state"] == "ACTIVE"
    step(node, 100.4)
    assert node.planner.path.points[-1].tolist() == [12.0, 3.0]
    node.goals.on_simple_goal(pose_stamped(8.0, 0.0))
    assert second["state"] == "PREEMPTED" and second["text"] == "preempted by a goal on move_base_simple/goal"
    assert node.goals.active.source == "move_base_simple/goal"


def test_a_goal_cancelled_before_it_was_accepted_is_preempted(node):
    step(node, 100.0)
    server = node.server
    original = server.accept_new_goal

    def accept():
        server.next_preempt_requested = True
        return original()

    server.accept_new_goal = accept
    entry = server.send(25.0, 0.0)
    assert entry["state"] == "PREEMPTED" and entry["text"] == "goal cancelled"
    status, cmd = step(node, 100.2)
    assert status.reason == "goal cancelled" and cmd.linear.x == 0.0


def test_goal_reached_on_the_old_path_does_not_end_a_new_goal(node):
    step(node, 100.0, x=29.8)  # at the end of the configured path
    status, _ = step(node, 100.2, x=29.8)
    assert status.status == status.GOAL_REACHED
    entry = node.server.send(40.0, 0.0)
    # a step planned on the old path reports GOAL_REACHED after the goal arrived, before the path changed
    node.goals.on_step(100.3, {"status": 3, "command": (0.0, 0.0)})
    assert entry["state"] == "ACTIVE"
    status, cmd = step(node, 100.4, x=29.8)
    assert status.status == 0 and cmd.linear.x > 0.0 and entry["state"] == "ACTIVE"


def test_an_action_goal_without_odometry_is_aborted_with_the_reason(node):
    entry = node.server.send(5.0, 0.0)
    assert entry["state"] == "ABORTED" and entry["text"] == "rejected: no odometry yet: the path starts at the robot"
    status, _ = step(node, 100.0)
    assert status.reason.startswith("goal aborted: rejected: no odometry yet")


def test_a_goal_at_the_robot_succeeds_at_once(node):
    step(node, 100.0)
    entry = node.server.send(1.0, 0.0)
    step(node, 100.2)
    assert entry["state"] == "SUCCEEDED"


def test_goal_parameters_are_validated(ros_env):
    from dra_mppi_ros.configuration import ConfigError
    from dra_mppi_ros.ros.planner_node import PLANNER_NODE_SCHEMA

    with pytest.raises(ConfigError, match="goals.goal_timout"):
        PLANNER_NODE_SCHEMA.validate({"goals": {"goal_timout": 3.0}})
    with pytest.raises(ConfigError, match="goals.blocked_timeout"):
        PLANNER_NODE_SCHEMA.validate({"goals": {"blocked_timeout": 0.0}})
    with pytest.raises(ConfigError, match="diagnostics.compute_warn"):
        PLANNER_NODE_SCHEMA.validate({"diagnostics": {"compute_warn": "fast"}})
    defaults = PLANNER_NODE_SCHEMA.validate({})
    assert defaults["goals"] == {"enable": True, "goal_timeout": 120.0, "blocked_timeout": 15.0}


# ---------------------------------------------------------------------------------------- diagnostics
def ok_fields(**changes):
    fields = dict(planner="dra_mppi", estimator="exact", status=0, reason="ok", compute_time=0.03,
                  prediction_age=0.1, num_agents=2, dropped_agents=0, cp_first=0.0, cp_max=0.001,
                  command=(1.0, 0.0))
    fields.update(changes)
    return fields


@pytest.fixture
def monitor(ros_env):
    from dra_mppi_ros.ros.diagnostics import DIAGNOSTICS_SCHEMA, PlannerDiagnostics

    clock = [50.0]
    m = PlannerDiagnostics(DIAGNOSTICS_SCHEMA.validate({}), 5.0, clock=lambda: clock[0])
    m.clock = clock
    return m


def run(monitor, seconds, rate=5.0, result=True, **changes):
    for _ in range(int(round(seconds * rate))):
        monitor.clock[0] += 1.0 / rate
        monitor.on_step(monitor.clock[0], ok_fields(**changes), object() if result else None)


def test_diagnostics_ok_while_planning_at_the_rate(monitor):
    level, message, values = monitor.evaluate()
    assert level == 1 and message == "no control step yet"
    run(monitor, 6.0)
    level, message, values = monitor.evaluate()
    values = dict(values)
    assert level == 0 and message == "OK at 5.0 Hz", message
    assert float(values["rate (Hz)"]) == pytest.approx(5.0) and values["status"] == "OK"
    assert float(values["compute time p50 (s)"]) == pytest.approx(0.03) and values["compute time steps"] == "30"


def test_diagnostics_levels_from_the_planner_status(monitor):
    run(monitor, 2.0, result=False, status=1, reason="goal cancelled")
    assert monitor.evaluate()[:2] == (1, "braking: goal cancelled")
    for reason in ("predictions stale (0.61 s old)", "odometry rejected: stamped 1000.00 s in the future",
                   "prediction invalid: agent 3 radius negative (-0.3 m)", "control loop stalled (no step for 1.00 s)"):
        run(monitor, 0.2, result=False, status=1, reason=reason)
        assert monitor.evaluate()[:2] == (2, "braking: " + reason)
    run(monitor, 0.2, result=False, status=2, reason="error: RuntimeError: boom")
    assert monitor.evaluate()[:2] == (2, "planner error: error: RuntimeError: boom")
    run(monitor, 0.2, status=3, reason="goal reached (0.40 m left)", command=(0.0, 0.0))
    assert monitor.evaluate()[0] == 0


def test_diagnostics_compute_time_percentiles_and_thresholds(monitor):
    for k in range(100):
        monitor.clock[0] += 0.2
        monitor.on_step(monitor.clock[0], ok_fields(compute_time=0.001 * (k + 1)), object())
    values = dict(monitor.evaluate()[2])
    assert float(values["compute time p50 (s)"]) == pytest.approx(0.0505, abs=1e-4)
    assert float(values["compute time p90 (s)"]) == pytest.approx(0.0901, abs=1e-4)
    assert float(values["compute time p99 (s)"]) == pytest.approx(0.0990, abs=1e-4)
    assert float(values["compute time max (s)"]) == pytest.approx(0.1)
    run(monitor, 20.0, compute_time=0.15)  # the window: the last 100 planning steps
    assert monitor.evaluate()[:2] == (1, "compute time p90 0.150 s")
    run(monitor, 20.0, compute_time=0.25)
    assert monitor.evaluate()[:2] == (2, "compute time p90 0.250 s")
    run(monitor, 20.0, result=False, compute_time=0.25, status=1, reason="waiting for predictions")
    assert dict(monitor.evaluate()[2])["compute time steps"] == "100"  # brakes are not planning steps


def test_diagnostics_rate_age_dropped_agents_and_silence(monitor):
    run(monitor, 6.0, rate=2.5)
    level, message, _ = monitor.evaluate()
    assert level == 1 and message == "rate 2.50 Hz outside 4.50..5.50 Hz"
    run(monitor, 6.0)
    assert monitor.evaluate()[0] == 0
    run(monitor, 0.2, prediction_age=0.35)
    assert monitor.evaluate()[:2] == (1, "prediction age 0.35 s")
    run(monitor, 0.2, prediction_age=0.55)
    assert monitor.evaluate()[:2] == (2, "prediction age 0.55 s")
    run(monitor, 0.2, dropped_agents=2, reason="ok; dropped 2 invalid agent(s): ...")
    assert monitor.evaluate()[:2] == (1, "2 invalid agent(s) dropped")
    run(monitor, 0.2)
    monitor.clock[0] += 2.5  # no step since
    level, message, _ = monitor.evaluate()
    assert level == 2 and message.startswith("no control step for 2.5 s")


def test_diagnostics_survive_a_backwards_clock_jump(monitor):
    run(monitor, 6.0)
    monitor.clock[0] = 5.0
    run(monitor, 1.0)
    level, message, values = monitor.evaluate()
    assert level == 0, message
    assert float(dict(values)["rate (Hz)"]) == pytest.approx(5.0)


def test_diagnostics_fill_a_status_wrapper_from_the_node_steps(node):
    from diagnostic_updater import DiagnosticStatusWrapper

    from dra_mppi_ros.ros.diagnostics import DIAGNOSTICS_SCHEMA, PlannerDiagnostics

    monitor = PlannerDiagnostics(DIAGNOSTICS_SCHEMA.validate({"compute_warn": 5.0, "compute_error": 10.0}),
                                 node.params["rate"])
    node.step_listeners.append(monitor.on_step)
    for k in range(10):
        step(node, 100.0 + 0.2 * k)
    stat = monitor.produce(DiagnosticStatusWrapper())
    values = {kv.key: kv.value for kv in stat.values}
    assert stat.level == 0, stat.message
    assert values["status"] == "OK" and values["planner"] == "dra_mppi" and values["compute time steps"] == "10"
    step(node, 102.5, prediction=False)  # predictions 0.7 s old: the node brakes, the diagnostics say ERROR
    stat = monitor.produce(DiagnosticStatusWrapper())
    assert stat.level == 2 and "predictions stale" in stat.message


def test_the_rviz_config_has_the_2d_nav_goal_tool_on_move_base_simple_goal():
    import os

    import yaml

    path = os.path.join(os.path.dirname(__file__), "..", "rviz", "dra_mppi.rviz")
    with open(path) as stream:
        tools = yaml.safe_load(stream)["Visualization Manager"]["Tools"]
    assert {"Class": "rviz/SetGoal", "Topic": "/move_base_simple/goal"} in tools
