"""Simulator node: the social-force crowd and the robot at the scenario's rate (20 Hz) through ROS.

The world is the headless runner's (:mod:`dra_mppi_ros.simulation.closed_loop`): the crowd of
:meth:`Crowd.from_scenario` with the effective simulator parameters, the :class:`SimulatedDetector`,
the planner's second-order unicycle following the last ``/cmd_vel`` within its acceleration limits,
and the same seeding, step order, collision and goal checks. Only the planner loop is replaced by
the ROS graph.

Every step ``k`` (``t = k / sim_rate``, ROS time ``origin + t``): ``/clock`` (with ``use_sim_time``),
``/odom`` + the ``odom -> base_link`` transform on ``/tf``, ``/pedestrians/ground_truth``,
``/pedestrians/detections`` (PoseArray; AgentArray with ids for labelled scenarios), then the
collision and goal checks, then the crowd and the robot step. ``/scenario`` (latched) holds the
scenario with the effective simulator parameters and the run fields.

Time: with ``/use_sim_time`` the node owns the clock, starting at ``origin = time_offset`` and paced
at ``real_time_factor`` simulated seconds per wall second; otherwise ``origin`` is the wall time of
the first step and the node paces at real time. Before the first step the node publishes
``/scenario`` and the initial clock and waits (``start_timeout`` wall seconds at most) until every
topic in ``wait_for`` has its connections (``"/cmd_vel"``: the planner is up; ``"/odom=2"``: two).

End: at the goal, at the scenario's ``timeout`` or (``stop_on_collision``) at the first collision the
outcome is logged; with ``shutdown_on_finish`` the node then exits (status 0), which ends a launch
where it is ``required``.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import rospy
from geometry_msgs.msg import PoseArray, Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from dra_mppi_ros.configuration import ConfigError, Field, Schema, config_path
from dra_mppi_ros.msg import AgentArray
from dra_mppi_ros.ros import conversions, markers
from dra_mppi_ros.ros.params import node_parameters, run_node, use_sim_time
from dra_mppi_ros.simulation.checks import load_scenario
from dra_mppi_ros.simulation.closed_loop import simulator_config_for
from dra_mppi_ros.simulation.world import SimulatedWorld
from dra_mppi_ros.task import planner_config_for, predictor_config_for, recorded_scenario, tracker_config_for
from dra_mppi_ros.tracking import TRACKER_SCHEMA
from dra_mppi_ros.types import AgentSnapshot, AgentState

SIMULATOR_NODE_SCHEMA = Schema(
    {
        "scenario_file": Field("str", "", "scenario YAML (empty: config/scenarios/corridor_4_unimodal.yaml)"),
        "config_file": Field("str", "", "social-force parameters (empty: config/simulator.yaml)"),
        "planner_config": Field("str", "", "planner YAML giving the robot's limits (empty: config/planner.yaml)"),
        "tracker_config": Field("str", "", "tracker YAML recorded in /scenario (empty: config/tracker.yaml)"),
        "predictor_config": Field("str", "", "predictor YAML recorded in /scenario (empty: config/predictor.yaml)"),
        "seed": Field("int", -1, "world seed (-1: the scenario's)", minimum=-1),
        "planner": Field("str", "", "planner variant recorded in /scenario (empty: the planner config's)"),
        "estimator": Field("str", "", "risk estimator recorded in /scenario (empty: the planner config's)"),
        "real_time_factor": Field("float", 1.0, "simulated seconds per wall second (use_sim_time only)",
                                  minimum=1e-3),
        "time_offset": Field("float", 1.0, "ROS time of the first step with use_sim_time (s; 0 is 'unset' in ROS)",
                             minimum=0.0),
        "shutdown_on_finish": Field("bool", True, "exit when the run ends (ends a launch where required=true)"),
        "wait_for": Field("list", [], "topics (\"topic\" or \"topic=N\", relative: in the node's namespace) "
                          "that need N >= 1 connections to start", item="str"),
        "start_timeout": Field("float", 60.0, "wall seconds to wait for wait_for before starting anyway",
                               minimum=0.0),
        "publish_tf": Field("bool", True, "publish odom -> base_link on /tf"),
        "base_frame": Field("str", "base_link", "robot frame of /odom and /tf"),
        "publish_markers": Field("bool", True, "publish /simulator/markers (robot, pedestrians) when someone listens"),
    }
)


def parse_wait_for(entries: List[str]) -> List[Tuple[str, int]]:
    """``["/cmd_vel", "/odom=2"]`` -> ``[("/cmd_vel", 1), ("/odom", 2)]``; bad entries raise ConfigError."""
    out = []
    for entry in entries:
        topic, _, count = entry.partition("=")
        try:
            n = int(count) if count else 1
        except ValueError:
            n = 0
        if not topic or n < 1:
            raise ConfigError("wait_for: %r is not 'topic' or 'topic=N' with N >= 1" % entry)
        out.append((topic, n))
    return out


class SimulatorNode:
    """Publishes the world; :meth:`run` steps it until the run ends."""

    def __init__(self, params: Dict[str, Any]):
        self.params = params
        scenario_file = params["scenario_file"] or config_path("scenarios/corridor_4_unimodal.yaml")
        scenario = load_scenario(scenario_file)
        self.seed = int(scenario.seed if params["seed"] < 0 else params["seed"])
        sim_config = simulator_config_for(scenario, params["config_file"] or None)
        plan_config = planner_config_for(scenario, params["planner_config"] or None, params["planner"] or None,
                                         params["estimator"] or None)
        self.wait_for = parse_wait_for(params["wait_for"])
        self.world = SimulatedWorld.from_planner_config(scenario, sim_config, plan_config, self.seed)
        self.scenario = scenario
        # what the headless runner records for the same run (task.recorded_scenario), marked as a ROS run
        tracked = scenario.perception.use_tracker
        tracker_config = tracker_config_for(scenario, _load(params["tracker_config"]))
        TRACKER_SCHEMA.validate(tracker_config, where="tracker")  # a bad tracker layer fails here, as headless
        self.recorded = recorded_scenario(
            scenario, planner_config=plan_config, seed=self.seed, index=0, simulator_config=sim_config,
            tracker_config=tracker_config if tracked else None,
            predictor_config=predictor_config_for(scenario, _load(params["predictor_config"])), source="ros",
        )
        self.frame = scenario.frame_id
        self.base_frame = params["base_frame"]
        self.sim_time = use_sim_time()
        self._command = (0.0, 0.0)
        self._lock = threading.Lock()

        self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=10) if self.sim_time else None
        self.scenario_pub = rospy.Publisher("scenario", String, queue_size=1, latch=True)
        self.odom_pub = rospy.Publisher("odom", Odometry, queue_size=10)
        self.tf_pub = rospy.Publisher("/tf", TFMessage, queue_size=10) if params["publish_tf"] else None
        self.truth_pub = rospy.Publisher("pedestrians/ground_truth", AgentArray, queue_size=10)
        detection_type = AgentArray if self.world.labelled else PoseArray
        self.detection_pub = rospy.Publisher("pedestrians/detections", detection_type, queue_size=10)
        self.marker_pub = rospy.Publisher("simulator/markers", MarkerArray, queue_size=1)
        self.cmd_sub = rospy.Subscriber("cmd_vel", Twist, self._cmd_vel, queue_size=1)
        for topic, _ in self.wait_for:
            self._connections(topic)  # an unknown topic is a configuration error, before any waiting
        self.scenario_pub.publish(conversions.string(self.recorded.to_yaml()))
        rospy.loginfo("%s: scenario %s (%d pedestrians, %s), seed %d, %s clock%s", rospy.get_name(),
                      scenario.name, scenario.pedestrians.count,
                      scenario.pedestrians.model, self.seed, "simulated" if self.sim_time else "wall",
                      " x%.2f" % params["real_time_factor"] if self.sim_time else "")

    @classmethod
    def from_parameters(cls) -> SimulatorNode:
        return cls(node_parameters(SIMULATOR_NODE_SCHEMA))

    def _cmd_vel(self, msg: Twist) -> None:
        try:
            command = conversions.twist_to_command(msg)
        except ValueError as exc:
            rospy.logwarn_throttle(5.0, "%s: ignored cmd_vel: %s" % (rospy.get_name(), exc))
            return
        with self._lock:
            self._command = command

    # -- start ----------------------------------------------------------------------------------------
    def _connections(self, topic: str) -> int:
        topic = rospy.resolve_name(topic)  # relative names: in the node's namespace
        if topic == self.cmd_sub.resolved_name:
            return self.cmd_sub.get_num_connections()
        for pub in (self.odom_pub, self.truth_pub, self.detection_pub, self.tf_pub, self.scenario_pub,
                    self.clock_pub, self.marker_pub):
            if pub is not None and pub.resolved_name == topic:
                return pub.get_num_connections()
        raise ConfigError("wait_for: %s is not a topic of the simulator" % topic)

    def wait_until_connected(self) -> None:
        """Publish the initial clock until every ``wait_for`` topic has its connections (or the timeout)."""
        deadline = time.monotonic() + self.params["start_timeout"]
        while not rospy.is_shutdown():
            if self.clock_pub is not None:
                self.clock_pub.publish(Clock(clock=conversions.to_time(self.params["time_offset"])))
            missing = [(t, n) for t, n in self.wait_for if self._connections(t) < n]
            if not missing:
                return
            if time.monotonic() > deadline:
                rospy.logwarn("%s: starting without %s", rospy.get_name(),
                              ", ".join("%s (%d of %d connections)" % (t, self._connections(t), n)
                                        for t, n in missing))
                return
            time.sleep(0.05)

    # -- run --------------------------------------------------------------------------------------------
    def run(self) -> None:
        self.wait_until_connected()
        world, scenario = self.world, self.scenario
        dt = world.dt
        last_step = int(math.ceil(scenario.timeout / dt - 1e-9))
        rate = self.params["real_time_factor"] if self.sim_time else 1.0
        origin = self.params["time_offset"] if self.sim_time else rospy.Time.now().to_sec()
        wall_start = time.monotonic()
        behind_warned = False
        outcome, when = "timeout", 0.0
        rospy.loginfo("%s: run started", rospy.get_name())
        for k in range(last_step + 1):
            if rospy.is_shutdown():
                outcome = "interrupted"
                break
            t = k * dt
            stamp = origin + t
            self._publish(stamp, *world.observe(stamp))
            when = t
            for pid in world.check(t):
                rospy.logwarn("%s: collision with pedestrian %d at t = %.2f s", rospy.get_name(), pid, t)
            if world.first_collision is not None and scenario.stop_on_collision:
                outcome = "collision"
                break
            if world.goal_reached():
                outcome = "goal reached"
                break
            if k == last_step:
                break
            with self._lock:
                command = self._command
            world.advance(command)
            # pace: step k + 1 is due (k + 1) dt / rate wall seconds after the start
            lag = time.monotonic() - (wall_start + (k + 1) * dt / rate)
            if lag < 0.0:
                time.sleep(-lag)
            elif lag > 0.5:
                if not behind_warned:
                    rospy.logwarn("%s: %.2f s behind %.2fx real time; not catching up",
                                  rospy.get_name(), lag, rate)
                    behind_warned = True
                wall_start += lag
        self._log_outcome(outcome, when)

    def _publish(self, stamp: float, truth: AgentSnapshot, detections) -> None:
        state = self.world.state
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=conversions.to_time(stamp)))
        self.odom_pub.publish(conversions.odometry(stamp, state, self.frame, self.base_frame))
        if self.tf_pub is not None:
            self.tf_pub.publish(conversions.tf_message(stamp, state, self.frame, self.base_frame))
        self.truth_pub.publish(conversions.agent_array(truth))
        if self.world.labelled:
            labelled = AgentSnapshot(stamp, [AgentState(int(i), p, np.zeros(2), self.world.crowd.radius)
                                             for i, p in zip(detections.ids, detections.positions)], self.frame)
            self.detection_pub.publish(conversions.agent_array(labelled))
        else:
            self.detection_pub.publish(conversions.pose_array(stamp, detections.positions, self.frame))
        if self.params["publish_markers"] and self.marker_pub.get_num_connections() > 0:
            items = markers.agent_markers(truth, "pedestrians")
            items.append(markers.robot_marker(stamp, self.frame, state, self.scenario.robot.radius))
            self.marker_pub.publish(markers.marker_array(items))

    def _log_outcome(self, outcome: str, t: float) -> None:
        world = self.world
        collisions = ("%d collision(s), first with pedestrian %d at %.2f s"
                      % (len(world.collided_ids), world.first_collision[1], world.first_collision[0])
                      if world.first_collision else "no collision")
        rospy.loginfo("%s: run ended: %s at t = %.2f s, %s, min clearance %.2f m", rospy.get_name(), outcome, t,
                      collisions, world.min_clearance)


def _load(path: str) -> Optional[Dict[str, Any]]:
    from dra_mppi_ros.configuration import load_yaml

    return load_yaml(path) if path else None


def _spin(node: SimulatorNode) -> None:
    node.run()
    if node.params["shutdown_on_finish"]:
        time.sleep(1.0)  # wall time for the last messages (the goal-reaching /odom) to reach subscribers
        rospy.signal_shutdown("run finished")
    else:
        rospy.spin()


def main() -> int:
    """``rosrun dra_mppi_ros simulator_node``: exit status 0 after a clean shutdown (start-up errors exit non-zero)."""
    run_node("simulator", SimulatorNode.from_parameters, _spin)
    return 0
