"""Planner node: ``/odom`` + ``/pedestrians/predictions`` + a reference path -> ``/cmd_vel`` at ``rate`` Hz.

Every control period (ROS time, default 5 Hz) the node plans from the latest odometry with the
latest predictions (:meth:`dra_mppi_ros.planning.MppiPlanner.plan`) and publishes the command on
``/cmd_vel``, the diagnostics on ``/planner/status``, the plan on ``/planner/plan`` and, when someone
listens, rviz markers on ``/planner/markers``.

Safety (every case sends zero velocity and a status BRAKING or ERROR whose reason says why):

- odometry or predictions whose age reaches ``stale_timeout`` (s, default 0.5), or none yet
  ("predictions stale (0.61 s old)"). The age is the worse of the time since the header stamp and the
  time since the message was received, so a stamp ahead of the clock never makes data look fresh;
- messages stamped more than ``future_tolerance`` (s, default 0.2) ahead of the node's clock are
  rejected (throttled warning), never adopted; once the held input goes stale the reason says why
  ("odometry rejected: stamped 1000.00 s in the future ...");
- inputs in another frame than ``frame_id`` are transformed with tf2 at their stamp; without a
  transform they are rejected with the reason ("predictions rejected: no transform map -> odom ...");
- a prediction message that cannot be decoded is rejected at once ("predictions rejected: agent 3
  means: ..."); the values of a decoded one are judged by the planner's validity rule
  (:mod:`dra_mppi_ros.validity`: NaN agents dropped and counted, repairable ones repaired, an unsafe
  agent brakes with its id and field);
- the clock moving backwards (a simulation reset, ``rosbag play -l --clock``): every input and the
  warm start are dropped, zero velocity with "clock jumped back ..."; planning resumes on fresh data.
  The timers use ``reset=True`` and catch every exception, so no clock jump or error ends them;
- a watchdog at ``watchdog_rate`` (default 20 Hz) brakes as soon as an input goes stale, and when the
  control loop has not finished a step for ``control_timeout`` s (a stuck or dead control loop); a
  plan that finishes after its inputs went stale is not sent;
- an exception in a planning step: status ERROR with the exception as the reason, the traceback
  logged; the planner is reset and the node keeps running.

Reference path: ``config/reference/path`` (a parameter), replaced by any ``nav_msgs/Path`` on
``reference_topic``; with ``use_scenario`` the latched ``/scenario`` gives path, goal, corridor walls,
robot radius, reference speed and the scenario's ``planner_overrides``, applied as the headless runner
does (:func:`dra_mppi_ros.task.planner_config_for`) over the file and ``config``.
"""

from __future__ import annotations

import threading
import traceback
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from visualization_msgs.msg import MarkerArray

from dra_mppi_ros.codec import status_fields
from dra_mppi_ros.configuration import Field, Schema
from dra_mppi_ros.msg import PlannerStatus, PredictionArray
from dra_mppi_ros.planning import make_planner, validate_planner_config
from dra_mppi_ros.planning.result import PlanResult
from dra_mppi_ros.ros import conversions, markers
from dra_mppi_ros.ros.diagnostics import DIAGNOSTICS_SCHEMA, start_diagnostics
from dra_mppi_ros.ros.goals import GOALS_SCHEMA, start_goals
from dra_mppi_ros.ros.guards import FrameResolver, safe_timer
from dra_mppi_ros.ros.params import check_recorded_run, core_config, node_parameters, run_node, wait_for_scenario
from dra_mppi_ros.ros.reconfigure import PlannerTuning
from dra_mppi_ros.task import planner_config_for
from dra_mppi_ros.timing import ClockMonitor, InputSlot, StampPolicy
from dra_mppi_ros.types import MixturePrediction

PLANNER_NODE_SCHEMA = Schema(
    {
        "config_file": Field("str", "", "planner YAML (empty: the package's config/planner.yaml)"),
        "config": Field("dict", {}, "overrides merged over config_file (e.g. planner: vanilla_mppi)"),
        "rate": Field("float", 5.0, "control rate (Hz), paper: 5", minimum=0.1),
        "stale_timeout": Field("float", 0.5, "odometry / predictions this old (s; the worse of stamp age and "
                               "time since received) -> zero velocity", minimum=0.01),
        "future_tolerance": Field("float", 0.2, "inputs stamped more than this (s) ahead of the clock are rejected",
                                  minimum=0.0),
        "control_timeout": Field("float", 1.0, "no finished control step for this long (s) -> the watchdog brakes",
                                 minimum=0.05),
        "watchdog_rate": Field("float", 20.0, "rate (Hz) of the staleness check between control steps", minimum=1.0),
        "require_predictions": Field("bool", True, "brake until predictions arrive (false: plan without agents)"),
        "reference_topic": Field("str", "/reference_path", "nav_msgs/Path topic replacing the reference path"),
        "frame_id": Field("str", "odom", "planning frame (inputs in other frames are transformed with tf2)"),
        "pose_source": Field("str", "odom", "robot pose from the odometry message, or from tf (frame_id -> "
                             "base_frame at the odometry stamp; the velocity still from odometry)",
                             choices=("odom", "tf")),
        "base_frame": Field("str", "base_link", "robot frame looked up in tf with pose_source: tf"),
        "tuning": Field("dict", {}, "live-tuned values (dynamic_reconfigure ~tuning; the node writes its "
                        "configuration's values here at start-up, replacing any left from before)"),
        "use_scenario": Field("bool", False, "take path, goal, walls and overrides from the latched /scenario"),
        "scenario_timeout": Field("float", 60.0, "wall seconds to wait for /scenario", minimum=0.0),
        "torch_threads": Field("int", 1, "torch.set_num_threads before the planner is built (0: torch's default; "
                               "the config's threads wins when set); more threads than free cores is much slower",
                               minimum=0),
        "publish_markers": Field("bool", True, "publish /planner/markers when someone listens"),
        "marker_ellipse_every": Field("int", 5, "draw prediction 3-sigma ellipses every this many steps", minimum=1),
        "goals": GOALS_SCHEMA,  # move_base_simple/goal and the move_base action (ros/goals.py)
        "diagnostics": DIAGNOSTICS_SCHEMA,  # /diagnostics (ros/diagnostics.py)
    }
)

class PlannerNode:
    """The control loop; see the module docstring for the behaviour."""

    def __init__(self, params: Dict[str, Any], config: Dict[str, Any], x_range: Optional[Tuple[float, float]] = None,
                 planner: Optional[Any] = None, connect: bool = True, frames: Optional[FrameResolver] = None,
                 scenario_run: Optional[Dict[str, Any]] = None):
        """``planner``: an already built planner (default: ``make_planner(config)``); ``connect=False``
        creates no publishers, subscribers or timers (the caller sets ``cmd_pub``, ``status_pub``,
        ``plan_pub``, ``marker_pub`` and drives the callbacks); ``frames``: the tf2 lookups (default: a
        listener with ``connect``, else a buffer the caller fills)."""
        self.params = params
        self.config = config
        if planner is None and params["torch_threads"] > 0:
            import torch

            torch.set_num_threads(params["torch_threads"])
        self.planner = planner if planner is not None else make_planner(config)
        if scenario_run is not None:
            check_recorded_run(scenario_run, self.planner.name, self.planner.estimator_name)
        self.frame_id = params["frame_id"]
        self.timeout = params["stale_timeout"]
        policy = StampPolicy(params["stale_timeout"], params["future_tolerance"])
        self._x_range = x_range
        self._data_lock = threading.Lock()
        self._plan_lock = threading.Lock()  # a planning step, or a live retune between two steps
        self._publish_lock = threading.Lock()
        self._odom: InputSlot[np.ndarray] = InputSlot("odometry", policy)
        self._prediction: InputSlot[MixturePrediction] = InputSlot("predictions", policy)
        self._clock = ClockMonitor()
        self._jump: Optional[str] = None  # why the inputs were dropped, until the next plan
        self._last_step: Optional[float] = None  # ROS time of the last finished control step
        self._braking_reason: Optional[str] = None  # set while the node itself holds the robot at zero
        self._reset_pending = False  # reset the planner (control thread only) before its next step
        self._hold: Optional[str] = None  # set by hold(): zero velocity with this reason until release()
        #: Called after every control step and watchdog brake with ``(now, status fields, PlanResult or None)``
        #: (the fields of the PlannerStatus just published): action feedback, diagnostics.
        self.step_listeners: List[Callable[[float, Dict[str, Any], Optional[PlanResult]], None]] = []
        self.frames = frames if frames is not None else FrameResolver(self.frame_id, listen=connect)
        if not connect:
            return
        self.cmd_pub = rospy.Publisher("cmd_vel", Twist, queue_size=1)
        self.status_pub = rospy.Publisher("planner/status", PlannerStatus, queue_size=10)
        self.plan_pub = rospy.Publisher("planner/plan", Path, queue_size=1)
        self.marker_pub = rospy.Publisher("planner/markers", MarkerArray, queue_size=1)
        self.subs = [
            rospy.Subscriber("odom", Odometry, self._odometry, queue_size=1),
            rospy.Subscriber("pedestrians/predictions", PredictionArray, self._predictions, queue_size=1),
        ]
        if params["reference_topic"]:
            self.subs.append(rospy.Subscriber(params["reference_topic"], Path, self._reference, queue_size=1))
        self.goals = start_goals(self, params["goals"])
        self.diagnostics = start_diagnostics(self, params["diagnostics"])
        self.tuning = PlannerTuning(self.retune, self.planner.live_values)
        rospy.on_shutdown(self._on_shutdown)
        self.timer = safe_timer(1.0 / params["rate"], self._control_step, "control step")
        self.watchdog = safe_timer(1.0 / params["watchdog_rate"], self._watch, "watchdog")
        rospy.loginfo("%s: %s (%s), %d samples x %d steps, %.1f Hz, stale timeout %.2f s, device %s",
                      rospy.get_name(), self.planner.name, self.planner.estimator_name or "-",
                      self.planner.num_samples, self.planner.horizon, params["rate"], self.timeout,
                      self.planner.device)

    @classmethod
    def from_parameters(cls) -> PlannerNode:
        params = node_parameters(PLANNER_NODE_SCHEMA)
        validate, x_range, run = validate_planner_config, None, None
        if params["use_scenario"]:
            scenario = wait_for_scenario(params["scenario_timeout"])
            x_range = (scenario.corridor.x_min, scenario.corridor.x_max)
            run = scenario.data.get("run")

            def validate(data: Dict[str, Any]) -> Dict[str, Any]:
                # as the headless runner: the task (path, goal, walls, radius, v_ref), then planner_overrides
                return planner_config_for(scenario, data)

        return cls(params, core_config(params, validate, "planner.yaml"), x_range, scenario_run=run)

    def _on_shutdown(self) -> None:
        """Best effort: a last zero velocity, so a robot whose base keeps the last command stops."""
        try:
            self.cmd_pub.publish(conversions.cmd_vel(0.0, 0.0))
        except Exception:  # noqa: BLE001 - the publisher may already be closed
            pass

    # -- time ---------------------------------------------------------------------------------------
    def _now(self) -> float:
        """ROS time (s); a backwards jump drops every input and the warm start (caller holds no lock)."""
        now = rospy.Time.now().to_sec()
        with self._data_lock:
            back = (self._clock.last - now) if self._clock.last is not None else 0.0
            if self._clock.jumped(now):
                self._odom.clear()
                self._prediction.clear()
                self._last_step = None
                self._reset_pending = True
                self._jump = "clock jumped back %.2f s: inputs dropped" % back
                rospy.logwarn("%s: %s", rospy.get_name(), self._jump)
        return now

    # -- inputs -----------------------------------------------------------------------------------
    def _refused(self, slot: InputSlot, reason: str, discard: bool) -> None:
        with self._data_lock:
            text = slot.refuse(reason, discard)
        rospy.logwarn_throttle(5.0, "%s: %s" % (rospy.get_name(), text))

    def _offer(self, slot: InputSlot, value: Any, stamp: float, now: float) -> None:
        with self._data_lock:
            rejected = slot.offer(value, stamp, now)
        if rejected is not None:
            rospy.logwarn_throttle(5.0, "%s: %s" % (rospy.get_name(), rejected))

    def _odometry(self, msg: Odometry) -> None:
        now = self._now()
        stamp = conversions.to_seconds(msg.header.stamp)
        reason = self._odom.policy.rejection(stamp, now)
        if reason is not None:  # a future stamp: refused before any tf lookup
            self._refused(self._odom, reason, discard=False)
            return
        try:
            state = conversions.odometry_to_state(msg)
            if self.params["pose_source"] == "tf":  # the pose from tf, the velocity from the odometry
                pose = self.frames.pose(self.params["base_frame"], stamp)
                state[:3] = (pose.x, pose.y, pose.yaw)
            else:
                state = self.frames.pose(msg.header.frame_id, stamp).state(state)
        except ValueError as exc:  # MessageError, FrameError
            self._refused(self._odom, str(exc), discard=False)
            return
        self._offer(self._odom, state, stamp, now)

    def _predictions(self, msg: PredictionArray) -> None:
        now = self._now()
        stamp = conversions.to_seconds(msg.header.stamp)
        reason = self._prediction.policy.rejection(stamp, now)
        if reason is not None:  # a future stamp: refused before any tf lookup, the held forecast ages
            self._refused(self._prediction, reason, discard=False)
            return
        try:
            prediction = conversions.prediction_array_to_mixture(msg, self.planner.horizon, self.planner.dt)
            pose = self.frames.pose(msg.header.frame_id, prediction.stamp)
            if not pose.is_identity:
                prediction = pose.prediction(prediction, self.frame_id)
        except ValueError as exc:  # MessageError, FrameError: the newest forecast is unusable
            self._refused(self._prediction, str(exc), discard=True)
            return
        self._offer(self._prediction, prediction, prediction.stamp, now)

    def _reference(self, msg: Path) -> None:
        try:
            points = conversions.path_to_points(msg)
            points = self.frames.pose(msg.header.frame_id, conversions.to_seconds(msg.header.stamp)).points(points)
            self.set_path(points)
            rospy.loginfo("%s: reference path of %d points from %s", rospy.get_name(), len(points),
                          self.params["reference_topic"])
        except ValueError as exc:
            rospy.logwarn("%s: ignored reference path: %s", rospy.get_name(), exc)

    # -- for extensions (goals, action server, diagnostics) ------------------------------------------
    def hold(self, reason: str) -> None:
        """Keep the robot at zero velocity with ``reason`` (e.g. "goal cancelled") until :meth:`release`."""
        with self._data_lock:
            self._hold = reason

    def release(self) -> None:
        with self._data_lock:
            self._hold = None

    def latest_state(self) -> Optional[Tuple[float, np.ndarray]]:
        """``(stamp, state [5])`` of the latest adopted odometry in the planning frame, or None."""
        with self._data_lock:
            item = self._odom.item
        return None if item is None else (item.stamp, item.value.copy())

    def retune(self, changes: Dict[str, Any]) -> Dict[str, Any]:
        """Live tuning (dynamic_reconfigure): :meth:`MppiPlanner.retune` between two control steps; raises
        ``ConfigError`` (nothing changed) when a value is rejected."""
        with self._plan_lock:
            return self.planner.retune(changes)

    def set_path(self, points: np.ndarray, goal: Optional[np.ndarray] = None) -> None:
        """Replace the reference path (planning frame) and its goal before the next step (the control thread
        applies it, so a step never sees half a change); the warm start is dropped. Bad points raise
        ``ValueError`` here, in the caller's thread."""
        from dra_mppi_ros.planning.reference import ReferencePath

        ReferencePath(points, goal)  # validate now
        with self._data_lock:
            self._pending_path = (np.array(points, dtype=float), None if goal is None else np.array(goal, dtype=float))

    _pending_path: Optional[Tuple[np.ndarray, Optional[np.ndarray]]] = None

    def _notify(self, now: float, fields: Dict[str, Any], result: Optional[PlanResult]) -> None:
        for listener in self.step_listeners:
            try:
                listener(now, fields, result)
            except Exception as exc:  # noqa: BLE001 - an extension must not stop the control loop
                rospy.logerr_throttle(5.0, "%s: step listener %r failed: %s" % (rospy.get_name(), listener, exc))

    def input_problem(self, now: float) -> Optional[str]:
        """Why the node must not plan at ``now`` (s): a hold, missing, stale or rejected inputs, a clock jump,
        a stalled control loop; None when all is fresh."""
        with self._data_lock:
            if self._hold is not None:
                return self._hold
            problem = self._odom.problem(now)
            if problem is None and (self._prediction.item is not None or self.params["require_predictions"]
                                    or self._prediction.rejected is not None):
                problem = self._prediction.problem(now)
            if problem is not None and self._jump is not None:
                problem = "%s; %s" % (self._jump, problem)
        return problem

    def _stalled(self, now: float) -> Optional[str]:
        with self._data_lock:
            last = self._last_step
        if last is not None and now - last >= self.params["control_timeout"]:
            return "control loop stalled (no step for %.2f s)" % (now - last)
        return None

    # -- outputs ------------------------------------------------------------------------------------
    def _brake(self, now: float, reason: str, status: int) -> None:
        """Zero velocity and a status saying why (caller holds the publish lock)."""
        with self._data_lock:
            age = self._prediction.age(now)
        age = -1.0 if age is None else age
        fields = dict(
            planner=self.planner.name, estimator=self.planner.estimator_name, status=status, reason=reason,
            num_samples=0, prediction_age=age, command=(0.0, 0.0), cp_first=-1.0, cp_max=-1.0,
        )
        self.cmd_pub.publish(conversions.cmd_vel(0.0, 0.0))
        self.status_pub.publish(conversions.planner_status(now, fields, self.frame_id))
        self._notify(now, fields, None)
        if self._braking_reason is None:
            rospy.logwarn("%s: zero velocity: %s", rospy.get_name(), reason)
            self._reset_pending = True  # the warm start belongs to the motion before the stop
        self._braking_reason = reason

    def _watch(self, _event) -> None:
        now = self._now()
        problem = self.input_problem(now) or self._stalled(now)
        if problem is None:
            return
        with self._publish_lock:
            if self._braking_reason is None or problem.startswith("control loop stalled"):
                self._brake(now, problem, PlannerStatus.BRAKING)

    def _control_step(self, _event) -> None:
        now = self._now()
        try:
            self._step(now)
        finally:
            with self._data_lock:
                self._last_step = now

    def _step(self, now: float) -> None:
        problem = self.input_problem(now)
        if problem is not None:
            with self._publish_lock:
                self._brake(now, problem, PlannerStatus.BRAKING)
            return
        with self._data_lock:
            stamp, state = self._odom.item.stamp, self._odom.item.value
            prediction = self._prediction.item.value if self._prediction.item is not None else None
        with self._data_lock:
            pending, self._pending_path = self._pending_path, None
        try:
            if pending is not None:
                self.planner.set_reference_path(*pending)
                self._reset_pending = True
            if self._reset_pending:
                self._reset_pending = False
                self.planner.reset()
            with self._plan_lock:
                result = self.planner.plan(state, prediction, stamp)
            command = (float(result.command[0]), float(result.command[1]))
            if not all(np.isfinite(command)):
                raise FloatingPointError("non-finite command %r" % (command,))
        except Exception as exc:  # a failing step must not stop the node: brake and go on
            rospy.logerr("%s: planning step failed, zero velocity: %s\n%s", rospy.get_name(), exc,
                         traceback.format_exc())
            with self._publish_lock:
                self._brake(now, "error: %s: %s" % (type(exc).__name__, exc), PlannerStatus.ERROR)
            return
        with self._publish_lock:
            after = self._now()
            problem = self.input_problem(after)
            if problem is not None:  # the inputs went stale (or the clock jumped) while planning
                self._brake(after, problem, PlannerStatus.BRAKING)
                return
            fields = status_fields(result, stamp)
            self.cmd_pub.publish(conversions.cmd_vel(*command))
            self.status_pub.publish(conversions.planner_status(stamp, fields, self.frame_id))
            self._notify(stamp, fields, result)
            self.plan_pub.publish(conversions.path(stamp, result.states, self.frame_id))
            if self._braking_reason is not None:
                rospy.loginfo("%s: planning again (%s)", rospy.get_name(), result.diagnostics.reason)
            self._braking_reason = None
            with self._data_lock:
                self._jump = None
        if self.params["publish_markers"] and self.marker_pub.get_num_connections() > 0:
            try:  # visualisation only: it must never disturb the control loop
                self.marker_pub.publish(self._markers(stamp, result, prediction))
            except Exception as exc:  # noqa: BLE001
                rospy.logwarn_throttle(5.0, "%s: markers not sent: %s: %s" % (rospy.get_name(), type(exc).__name__,
                                                                             exc))

    def _markers(self, t: float, result: PlanResult, prediction: Optional[MixturePrediction]) -> MarkerArray:
        frame = self.frame_id
        items = markers.plan_markers(t, frame, result.states, result.top_states, result.top_costs)
        if prediction is not None:
            items += markers.prediction_markers(t, frame, prediction, self.params["marker_ellipse_every"])
        path = self.planner.path
        items += markers.reference_markers(t, frame, path.points if path is not None else None)
        bound = self.config["boundary"]
        x_range = self._x_range
        if x_range is None:
            xs = path.points[:, 0] if path is not None else np.array([result.states[0, 0]])
            x_range = (float(xs.min()) - 5.0, float(xs.max()) + 5.0)
        items += markers.wall_markers(t, frame, bound["y_min"], bound["y_max"], x_range, bound["segments"])
        return markers.marker_array(items)


def main() -> int:
    """``rosrun dra_mppi_ros planner_node``: exit status 0 after a clean shutdown (start-up errors exit non-zero)."""
    run_node("planner", PlannerNode.from_parameters)
    return 0
