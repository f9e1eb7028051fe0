"""Planner node: ``/odom`` + ``/pedestrians/predictions`` + a reference path -> ``/cmd_vel`` at ``rate`` Hz.

Every control period (ROS time, default 5 Hz) the node plans from the latest odometry with the
latest predictions (:meth:`dra_mppi_ros.planning.MppiPlanner.plan`) and publishes the command on
``/cmd_vel``, the diagnostics on ``/planner/status``, the plan on ``/planner/plan`` and, when someone
listens, rviz markers on ``/planner/markers``.

Safety:

- odometry or predictions whose age (now - header stamp) reaches ``stale_timeout`` (s, default 0.5), or none yet:
  zero velocity and status BRAKING with the reason ("predictions stale (0.61 s old)"). A watchdog
  at ``watchdog_rate`` (default 20 Hz) brakes as soon as an input goes stale, without waiting for
  the next control period; a plan that finishes after its inputs went stale is not sent;
- an exception in a planning step: zero velocity, status ERROR with the exception as the reason, the
  traceback logged; the planner is reset and the node keeps running.

Reference path: ``config/reference/path`` (a parameter), replaced by any ``nav_msgs/Path`` on
``reference_topic``; with ``use_scenario`` the latched ``/scenario`` gives path, goal, corridor walls,
robot radius, reference speed and the scenario's ``planner_overrides``, applied as the headless runner
does (:func:`dra_mppi_ros.simulation.closed_loop.planner_config_for`) over the file and ``config``.
"""

from __future__ import annotations

import threading
import traceback
from typing import Any, Dict, Optional, Tuple

import numpy as np
import rospy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from visualization_msgs.msg import MarkerArray

from dra_mppi_ros.configuration import Field, Schema
from dra_mppi_ros.msg import PlannerStatus, PredictionArray
from dra_mppi_ros.planning import make_planner, validate_planner_config
from dra_mppi_ros.planning.result import PlanResult
from dra_mppi_ros.ros import conversions, markers
from dra_mppi_ros.ros.params import core_config, node_parameters, run_node, wait_for_scenario
from dra_mppi_ros.simulation.closed_loop import planner_config_for, status_fields
from dra_mppi_ros.types import MixturePrediction

PLANNER_NODE_SCHEMA = Schema(
    {
        "config_file": Field("str", "", "planner YAML (empty: the package's config/planner.yaml)"),
        "config": Field("dict", {}, "overrides merged over config_file (e.g. planner: vanilla_mppi)"),
        "rate": Field("float", 5.0, "control rate (Hz), paper: 5", minimum=0.1),
        "stale_timeout": Field("float", 0.5, "odometry / predictions this old (s, by header stamp) -> zero velocity",
                               minimum=0.01),
        "watchdog_rate": Field("float", 20.0, "rate (Hz) of the staleness check between control steps", minimum=1.0),
        "require_predictions": Field("bool", True, "brake until predictions arrive (false: plan without agents)"),
        "reference_topic": Field("str", "/reference_path", "nav_msgs/Path topic replacing the reference path"),
        "frame_id": Field("str", "odom", "planning frame (odometry, predictions and path must be in it)"),
        "use_scenario": Field("bool", False, "take path, goal, walls and overrides from the latched /scenario"),
        "scenario_timeout": Field("float", 60.0, "wall seconds to wait for /scenario", minimum=0.0),
        "torch_threads": Field("int", 1, "torch.set_num_threads before the planner is built (0: torch's default; "
                               "the config's threads wins when set); more threads than free cores is much slower",
                               minimum=0),
        "publish_markers": Field("bool", True, "publish /planner/markers when someone listens"),
        "marker_ellipse_every": Field("int", 5, "draw prediction 3-sigma ellipses every this many steps", minimum=1),
    }
)

class PlannerNode:
    """The control loop; see the module docstring for the behaviour."""

    def __init__(self, params: Dict[str, Any], config: Dict[str, Any], x_range: Optional[Tuple[float, float]] = None,
                 planner: Optional[Any] = None, connect: bool = True):
        """``planner``: an already built planner (default: ``make_planner(config)``); ``connect=False``
        creates no publishers, subscribers or timers (the caller sets ``cmd_pub``, ``status_pub``,
        ``plan_pub``, ``marker_pub`` and drives the callbacks)."""
        self.params = params
        self.config = config
        if planner is None and params["torch_threads"] > 0:
            import torch

            torch.set_num_threads(params["torch_threads"])
        self.planner = planner if planner is not None else make_planner(config)
        self.frame_id = params["frame_id"]
        self.timeout = params["stale_timeout"]
        self._x_range = x_range
        self._data_lock = threading.Lock()
        self._publish_lock = threading.Lock()
        self._odom: Optional[Tuple[float, np.ndarray]] = None  # (stamp, state [5])
        self._prediction: Optional[MixturePrediction] = None
        self._braking_reason: Optional[str] = None  # set while the node itself holds the robot at zero
        self._reset_pending = False  # reset the planner (control thread only) before its next step
        self._warned_frames = set()
        if not connect:
            return
        self.cmd_pub = rospy.Publisher("/cmd_vel", Twist, queue_size=1)
        self.status_pub = rospy.Publisher("/planner/status", PlannerStatus, queue_size=10)
        self.plan_pub = rospy.Publisher("/planner/plan", Path, queue_size=1)
        self.marker_pub = rospy.Publisher("/planner/markers", MarkerArray, queue_size=1)
        self.subs = [
            rospy.Subscriber("/odom", Odometry, self._odometry, queue_size=1),
            rospy.Subscriber("/pedestrians/predictions", PredictionArray, self._predictions, queue_size=1),
        ]
        if params["reference_topic"]:
            self.subs.append(rospy.Subscriber(params["reference_topic"], Path, self._reference, queue_size=1))
        self.timer = rospy.Timer(rospy.Duration(1.0 / params["rate"]), self._control_step)
        self.watchdog = rospy.Timer(rospy.Duration(1.0 / params["watchdog_rate"]), self._watch)
        rospy.loginfo("%s: %s (%s), %d samples x %d steps, %.1f Hz, stale timeout %.2f s, device %s",
                      rospy.get_name(), self.planner.name, self.planner.estimator_name or "-",
                      self.planner.num_samples, self.planner.horizon, params["rate"], self.timeout,
                      self.planner.device)

    @classmethod
    def from_parameters(cls) -> PlannerNode:
        params = node_parameters(PLANNER_NODE_SCHEMA)
        validate, x_range = validate_planner_config, None
        if params["use_scenario"]:
            scenario = wait_for_scenario(params["scenario_timeout"])
            x_range = (scenario.data["corridor"]["x_min"], scenario.data["corridor"]["x_max"])

            def validate(data: Dict[str, Any]) -> Dict[str, Any]:
                # as the headless runner: the task (path, goal, walls, radius, v_ref), then planner_overrides
                return planner_config_for(scenario, data)

        return cls(params, core_config(params, validate, "planner.yaml"), x_range)

    # -- inputs -----------------------------------------------------------------------------------
    def _check_frame(self, frame: str, what: str) -> None:
        if frame and frame != self.frame_id and what not in self._warned_frames:
            self._warned_frames.add(what)
            rospy.logwarn("%s: %s in frame %r, planning in %r (no transform applied)",
                          rospy.get_name(), what, frame, self.frame_id)

    def _odometry(self, msg: Odometry) -> None:
        try:
            state = conversions.odometry_to_state(msg)
        except ValueError as exc:
            rospy.logwarn_throttle(5.0, "%s: dropped odometry: %s" % (rospy.get_name(), exc))
            return
        self._check_frame(msg.header.frame_id, "odometry")
        with self._data_lock:
            self._odom = (conversions.to_seconds(msg.header.stamp), state)

    def _predictions(self, msg: PredictionArray) -> None:
        try:
            prediction = conversions.prediction_array_to_mixture(msg, self.planner.horizon, self.planner.dt)
        except ValueError as exc:
            rospy.logwarn_throttle(5.0, "%s: dropped predictions: %s" % (rospy.get_name(), exc))
            return
        self._check_frame(msg.header.frame_id, "predictions")
        with self._data_lock:
            self._prediction = prediction

    def _reference(self, msg: Path) -> None:
        try:
            points = conversions.path_to_points(msg)
            with self._data_lock:
                self.planner.set_reference_path(points)
            rospy.loginfo("%s: reference path of %d points from %s", rospy.get_name(), len(points),
                          self.params["reference_topic"])
        except ValueError as exc:
            rospy.logwarn("%s: ignored reference path: %s", rospy.get_name(), exc)

    def input_problem(self, now: float) -> Optional[str]:
        """Why the node must not plan at ``now`` (s): missing or stale inputs; None when all is fresh."""
        with self._data_lock:
            odom, prediction = self._odom, self._prediction
        if odom is None:
            return "waiting for odometry"
        if now - odom[0] >= self.timeout:
            return "odometry stale (%.2f s old)" % (now - odom[0])
        if prediction is None:
            return "waiting for predictions" if self.params["require_predictions"] else None
        if now - prediction.stamp >= self.timeout:
            return "predictions stale (%.2f s old)" % (now - prediction.stamp)
        return None

    # -- outputs ------------------------------------------------------------------------------------
    def _brake(self, now: float, reason: str, status: int) -> None:
        """Zero velocity and a status saying why (caller holds the publish lock)."""
        with self._data_lock:
            prediction = self._prediction
        age = now - prediction.stamp if prediction is not None else -1.0
        self.cmd_pub.publish(conversions.cmd_vel(0.0, 0.0))
        self.status_pub.publish(conversions.planner_status(now, dict(
            planner=self.planner.name, estimator=self.planner.estimator_name, status=status, reason=reason,
            num_samples=0, prediction_age=age, command=(0.0, 0.0), cp_first=-1.0, cp_max=-1.0,
        ), self.frame_id))
        if self._braking_reason is None:
            rospy.logwarn("%s: zero velocity: %s", rospy.get_name(), reason)
            self._reset_pending = True  # the warm start belongs to the motion before the stop
        self._braking_reason = reason

    def _watch(self, _event) -> None:
        now = rospy.Time.now().to_sec()
        problem = self.input_problem(now)
        if problem is None:
            return
        with self._publish_lock:
            if self._braking_reason is None:
                self._brake(now, problem, PlannerStatus.BRAKING)

    def _control_step(self, _event) -> None:
        now = rospy.Time.now().to_sec()
        problem = self.input_problem(now)
        if problem is not None:
            with self._publish_lock:
                self._brake(now, problem, PlannerStatus.BRAKING)
            return
        with self._data_lock:
            stamp, state = self._odom
            prediction = self._prediction
        try:
            if self._reset_pending:
                self._reset_pending = False
                self.planner.reset()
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
            after = rospy.Time.now().to_sec()
            problem = self.input_problem(after)
            if problem is not None:  # the inputs went stale while planning: do not send the plan
                self._brake(after, problem, PlannerStatus.BRAKING)
                return
            self.cmd_pub.publish(conversions.cmd_vel(*command))
            self.status_pub.publish(conversions.planner_status(stamp, status_fields(result, stamp), self.frame_id))
            self.plan_pub.publish(conversions.path(stamp, result.states, self.frame_id))
            if self._braking_reason is not None:
                rospy.loginfo("%s: planning again (%s)", rospy.get_name(), result.diagnostics.reason)
            self._braking_reason = None
        if self.params["publish_markers"] and self.marker_pub.get_num_connections() > 0:
            self.marker_pub.publish(self._markers(stamp, result, prediction))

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


def main() -> None:
    run_node("planner", PlannerNode.from_parameters)
