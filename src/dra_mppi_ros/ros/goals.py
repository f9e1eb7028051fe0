"""Goals as ROS users give them: rviz's "2D Nav Goal" on ``move_base_simple/goal`` and the ``move_base`` action.

Both give a ``geometry_msgs/PoseStamped``; it is transformed into the planning frame with tf2 at its stamp
(stamp 0: the latest transform) and becomes a straight reference path from the robot's current position to
the goal (:meth:`PlannerNode.set_path`). The goal's orientation is ignored (the planner has no final
heading). A new goal replaces the previous one and releases a hold.

- ``move_base_simple/goal``: without odometry or a transform the goal is ignored with a warning and the old
  path is kept. A simple goal is not supervised (no timeout); reaching it is logged.
- ``move_base`` (``move_base_msgs/MoveBaseAction``, an ``actionlib.SimpleActionServer``): feedback at every
  control step (``base_position``: the robot's pose in the planning frame). The goal **succeeds** when the
  planner reports GOAL_REACHED on this goal's path or the path left is within the planner's
  ``goal_tolerance``; it is **aborted** when it cannot be transformed (or there is no odometry yet), after
  ``goal_timeout`` s of ROS time, and when the robot has been blocked (BRAKING, ERROR, or zero velocity) for
  ``blocked_timeout`` s; a **cancel** holds the robot at zero velocity ("goal cancelled") and sets the goal
  PREEMPTED; a **new goal** (action or simple) pre-empts the active one (PREEMPTED) and takes over. After an
  abort or a cancel the robot stays held at zero velocity until the next goal.
- ``planner/goal_progress`` (``std_msgs/String``, latched): one JSON object per control step while a goal is
  active and one when it ends: source, goal, state (ACTIVE, SUCCEEDED, ABORTED, PREEMPTED), path left (m),
  elapsed (s), the CP of the applied plan, the planner status and reason, and the outcome text.
  ``MoveBaseFeedback`` has only ``base_position``; distance and CP travel here (and in the throttled log).

:class:`GoalManager` holds the logic with the rospy objects injected (server, publisher, clock), so it is
tested without a master; :func:`start_goals` wires it into a running node.
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped

from dra_mppi_ros.configuration import Field, Schema
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.ros import conversions
from dra_mppi_ros.ros.guards import safe_timer
from dra_mppi_ros.types import StatusCode

GOALS_SCHEMA = Schema(
    {
        "enable": Field("bool", True, "subscribe move_base_simple/goal and serve the move_base action"),
        "goal_timeout": Field("float", 120.0, "an action goal not reached within this (s of ROS time) is aborted",
                              minimum=0.0, exclusive_minimum=True),
        "blocked_timeout": Field("float", 15.0, "an action goal is aborted when the robot was blocked (BRAKING, "
                                 "ERROR or zero velocity) this long (s)", minimum=0.0, exclusive_minimum=True),
    },
    doc="goals from move_base_simple/goal and the move_base action",
)

OK, BRAKING, ERROR, GOAL_REACHED = StatusCode.OK, StatusCode.BRAKING, StatusCode.ERROR, StatusCode.GOAL_REACHED
STATUS_NAMES = {int(code): code.name for code in StatusCode}
#: Below these a command counts as zero velocity (m/s, rad/s).
STANDSTILL_V, STANDSTILL_OMEGA = 0.01, 0.01

SIMPLE, ACTION = "move_base_simple/goal", "move_base"
CANCELLED = "goal cancelled"


@dataclass
class ActiveGoal:
    """The goal being pursued (planning frame)."""

    source: str  # SIMPLE or ACTION
    goal: np.ndarray  # [2]
    path: ReferencePath
    started: float  # ROS time (s) it was accepted
    blocked_since: Optional[float] = None
    blocked_reason: str = ""


def _blocked(fields: Dict[str, Any]) -> bool:
    status = int(fields.get("status", OK))
    if status in (BRAKING, ERROR):
        return True
    v, omega = fields.get("command", (0.0, 0.0))
    return status == OK and abs(v) < STANDSTILL_V and abs(omega) < STANDSTILL_OMEGA


class GoalManager:
    """Goal handling and the action's state machine.

    ``node``: the :class:`~dra_mppi_ros.ros.planner_node.PlannerNode` (``set_path``, ``hold``, ``release``,
    ``latest_state``, ``frames``, ``planner``, ``frame_id``); ``server``: an ``actionlib.SimpleActionServer``
    (or an object with its methods) or None for simple goals only; ``progress_pub``: publisher of
    ``planner/goal_progress`` (None: not published); ``clock``: ROS time (s); ``lock``: the lock every
    transition runs under: with a server it must be the server's ``action_server.lock``, which actionlib
    holds while it calls the goal and preempt callbacks (one lock, so no lock-order inversion between
    actionlib's threads and the control thread).
    """

    def __init__(self, node: Any, params: Dict[str, Any], server: Optional[Any] = None,
                 progress_pub: Optional[Any] = None, clock: Optional[Callable[[], float]] = None,
                 lock: Optional[Any] = None, result_type: Optional[Callable[[], Any]] = None,
                 feedback_type: Optional[Callable[..., Any]] = None):
        self.node = node
        self.params = params
        self.server = server
        self.progress_pub = progress_pub
        self._clock = clock if clock is not None else (lambda: rospy.Time.now().to_sec())
        self._lock = lock if lock is not None else threading.RLock()
        if result_type is None or feedback_type is None:
            from move_base_msgs.msg import MoveBaseFeedback, MoveBaseResult

            result_type, feedback_type = MoveBaseResult, MoveBaseFeedback
        self._result, self._feedback = result_type, feedback_type
        self.active: Optional[ActiveGoal] = None
        #: ``(source, state, text)`` of the last goal that ended.
        self.last_outcome: Optional[tuple] = None

    # -- goal -> path ----------------------------------------------------------------------------
    def goal_in_planning_frame(self, msg: PoseStamped) -> np.ndarray:
        """The goal's (x, y) in the planning frame; raises ValueError with the reason."""
        p = msg.pose.position
        xy = np.array([p.x, p.y], dtype=float)
        if not np.all(np.isfinite(xy)):
            raise ValueError("goal position is not finite (%r, %r)" % (p.x, p.y))
        pose = self.node.frames.pose(msg.header.frame_id, conversions.to_seconds(msg.header.stamp))
        return pose.points(xy)

    def _path_to(self, goal: np.ndarray) -> np.ndarray:
        latest = self.node.latest_state()
        if latest is None:
            raise ValueError("no odometry yet: the path starts at the robot")
        state = latest[1]
        start = np.array(state[:2], dtype=float)
        if np.linalg.norm(goal - start) < 1e-3:  # at the goal already: a short path ending there
            start = goal - 0.01 * np.array([math.cos(state[2]), math.sin(state[2])])
        return np.array([start, goal])

    def _start(self, msg: PoseStamped, source: str) -> ActiveGoal:
        """Transform, build the path, hand it to the node; raises ValueError (nothing changed then)."""
        goal = self.goal_in_planning_frame(msg)
        points = self._path_to(goal)
        path = ReferencePath(points)
        self.node.set_path(points)
        self.node.release()
        return ActiveGoal(source, goal, path, self._clock())

    # -- inputs (actionlib / subscriber threads) ----------------------------------------------------
    def on_simple_goal(self, msg: PoseStamped) -> None:
        with self._lock:
            try:
                goal = self._start(msg, SIMPLE)
            except ValueError as exc:
                rospy.logwarn("%s: ignored goal on %s: %s (the old path is kept)", rospy.get_name(), SIMPLE, exc)
                return
            self._replace(goal, "preempted by a goal on %s" % SIMPLE)
            rospy.loginfo("%s: goal (%.2f, %.2f) from %s", rospy.get_name(), goal.goal[0], goal.goal[1], SIMPLE)

    def on_action_goal(self) -> None:
        """The SimpleActionServer's goal callback: accept, pre-empting the active goal."""
        with self._lock:
            if self.active is not None and self.active.source == ACTION and self.server.is_active():
                self._end("PREEMPTED", "preempted by a new goal")
            msg = self.server.accept_new_goal()
            if msg is None:
                return
            if self.server.is_preempt_requested():  # cancelled before it was accepted
                self.active = None  # a simple goal it replaces ends too
                self._cancel()
                return
            try:
                goal = self._start(msg.target_pose, ACTION)
            except ValueError as exc:
                self.active = None
                text = "rejected: %s" % exc
                self.server.set_aborted(self._result(), text)
                self.node.hold("goal aborted: %s" % text)
                self._outcome(ACTION, "ABORTED", text)
                rospy.logwarn("%s: %s goal aborted: %s", rospy.get_name(), ACTION, text)
                return
            self._replace(goal, "preempted by a new goal")
            rospy.loginfo("%s: goal (%.2f, %.2f) from the %s action", rospy.get_name(), goal.goal[0], goal.goal[1],
                          ACTION)

    def on_preempt(self) -> None:
        """The SimpleActionServer's preempt callback: a cancel (a new goal is handled by :meth:`on_action_goal`)."""
        with self._lock:
            if self.server.is_new_goal_available():
                return
            if self.active is None or self.active.source != ACTION or not self.server.is_active():
                return
            self._cancel()

    def _cancel(self) -> None:
        """Hold the robot and set the server's current goal PREEMPTED (the active one, or one accepted with
        its cancel already requested)."""
        self.node.hold(CANCELLED)
        if self.active is not None:
            self._end("PREEMPTED", CANCELLED)
        else:
            self.server.set_preempted(self._result(), CANCELLED)
            self._outcome(ACTION, "PREEMPTED", CANCELLED)
        rospy.loginfo("%s: %s: zero velocity until the next goal", rospy.get_name(), CANCELLED)

    def _replace(self, goal: ActiveGoal, why: str) -> None:
        if self.active is not None and self.active.source == ACTION and self.server is not None \
                and self.server.is_active():
            self._end("PREEMPTED", why)
        self.active = goal
        self._progress(goal, "ACTIVE", "", None, {})

    # -- every control step (control thread) --------------------------------------------------------
    def on_step(self, now: float, fields: Dict[str, Any], result: Any = None) -> None:
        """A step listener of the node: feedback, progress, success, timeout, blocked."""
        with self._lock:
            goal = self.active
            if goal is None:
                return
            t = self._clock()
            if t < goal.started:  # the clock jumped back: time the goal from now
                goal.started, goal.blocked_since = t, None
            latest = self.node.latest_state()
            remaining = None if latest is None else goal.path.remaining(latest[1][:2])
            if goal.source == ACTION and latest is not None:
                self._publish_feedback(latest)
            status = int(fields.get("status", OK))
            elapsed = t - goal.started
            if (remaining is not None and remaining <= self.node.planner.goal_tolerance) or \
                    (status == GOAL_REACHED and self._planning_on(goal)):
                left = remaining if remaining is not None else 0.0
                self._end("SUCCEEDED", "goal reached (%.2f m left)" % left, remaining, fields)
                rospy.loginfo("%s: goal (%.2f, %.2f) reached (%.2f m left, %.1f s)", rospy.get_name(),
                              goal.goal[0], goal.goal[1], left, elapsed)
                return
            if goal.source != ACTION:
                self._progress(goal, "ACTIVE", "", remaining, fields)
                return
            if elapsed >= self.params["goal_timeout"]:
                self._abort("timeout: goal not reached within %.1f s (%s left)"
                            % (self.params["goal_timeout"], _metres(remaining)), remaining, fields)
                return
            if _blocked(fields):
                if goal.blocked_since is None or t < goal.blocked_since:
                    goal.blocked_since = t
                goal.blocked_reason = str(fields.get("reason", "")) or STATUS_NAMES.get(status, str(status))
                if status == OK:
                    goal.blocked_reason = "zero velocity (%s)" % goal.blocked_reason
                if t - goal.blocked_since >= self.params["blocked_timeout"]:
                    self._abort("blocked for %.1f s: %s" % (t - goal.blocked_since, goal.blocked_reason),
                                remaining, fields)
                    return
            else:
                goal.blocked_since = None
            self._progress(goal, "ACTIVE", "", remaining, fields)
            rospy.loginfo_throttle(5.0, "%s: goal (%.2f, %.2f): %s left, CP %.4f, %.1f s" % (
                rospy.get_name(), goal.goal[0], goal.goal[1], _metres(remaining),
                float(fields.get("cp_max", -1.0)), elapsed))

    def _planning_on(self, goal: ActiveGoal) -> bool:
        """The planner's path is this goal's (the step that reported GOAL_REACHED planned on it)."""
        path = getattr(self.node.planner, "path", None)
        return path is not None and bool(np.allclose(path.goal, goal.goal, atol=1e-6))

    def _publish_feedback(self, latest: tuple) -> None:
        stamp, state = latest
        position = PoseStamped(header=conversions.header(max(stamp, 0.0), self.node.frame_id),
                               pose=conversions.pose(state[0], state[1], state[2]))
        self.server.publish_feedback(self._feedback(base_position=position))

    def _abort(self, text: str, remaining: Optional[float], fields: Dict[str, Any]) -> None:
        self.node.hold("goal aborted: %s" % text)
        self._end("ABORTED", text, remaining, fields)
        rospy.logwarn("%s: %s goal aborted: %s", rospy.get_name(), ACTION, text)

    def _end(self, state: str, text: str, remaining: Optional[float] = None,
             fields: Optional[Dict[str, Any]] = None) -> None:
        """Finish the active goal (the server's current goal for an action goal) in ``state``."""
        goal, self.active = self.active, None
        if goal is None:
            return
        if goal.source == ACTION and self.server is not None:
            setter = {"SUCCEEDED": self.server.set_succeeded, "ABORTED": self.server.set_aborted,
                      "PREEMPTED": self.server.set_preempted}[state]
            setter(self._result(), text)
        self._progress(goal, state, text, remaining, fields or {})
        self.last_outcome = (goal.source, state, text)

    def _outcome(self, source: str, state: str, text: str) -> None:
        """The end of a goal that never became active."""
        self.last_outcome = (source, state, text)
        if self.progress_pub is not None:
            self.progress_pub.publish(conversions.string(json.dumps({"source": source, "state": state,
                                                                     "text": text})))

    def _progress(self, goal: ActiveGoal, state: str, text: str, remaining: Optional[float],
                  fields: Dict[str, Any]) -> None:
        if self.progress_pub is None:
            return
        status = fields.get("status")
        report = {
            "source": goal.source, "goal": [round(float(goal.goal[0]), 3), round(float(goal.goal[1]), 3)],
            "state": state, "remaining": None if remaining is None else round(float(remaining), 3),
            "elapsed": round(self._clock() - goal.started, 3),
            "cp_first": fields.get("cp_first"), "cp_max": fields.get("cp_max"),
            "planner_status": None if status is None else STATUS_NAMES.get(int(status), str(status)),
            "reason": fields.get("reason"), "text": text,
        }
        self.progress_pub.publish(conversions.string(json.dumps(report)))


def _metres(value: Optional[float]) -> str:
    return "?" if value is None else "%.2f m" % value


def start_goals(node: Any, params: Dict[str, Any]) -> Optional[GoalManager]:
    """Subscribe ``move_base_simple/goal``, start the ``move_base`` action server and listen to the node's
    steps (``params``: the validated ``~goals``); None when ``enable`` is false."""
    if not params["enable"]:
        return None
    import actionlib
    from move_base_msgs.msg import MoveBaseAction
    from std_msgs.msg import String

    server = actionlib.SimpleActionServer(ACTION, MoveBaseAction, auto_start=False)
    progress = rospy.Publisher("planner/goal_progress", String, queue_size=10, latch=True)
    manager = GoalManager(node, params, server, progress, lock=server.action_server.lock)
    server.register_goal_callback(manager.on_action_goal)
    server.register_preempt_callback(manager.on_preempt)
    node.step_listeners.append(manager.on_step)
    manager.subscriber = rospy.Subscriber(SIMPLE, PoseStamped, manager.on_simple_goal, queue_size=1)
    server.start()
    _survive_clock_jumps(server.action_server)
    return manager


def _survive_clock_jumps(action_server: Any) -> None:
    """actionlib publishes the goals' status from a ``rospy.Timer`` without ``reset``, whose thread dies at a
    backwards clock jump (``rosbag play -l --clock``, a simulation reset): from then on clients see no status.
    Replace it by a :func:`~dra_mppi_ros.ros.guards.safe_timer` of the same period."""
    old = getattr(action_server, "status_timer", None)
    if old is None:
        return
    old.shutdown()
    action_server.status_timer = safe_timer(old._period.to_sec(), action_server.publish_status_async,
                                            "action status")
