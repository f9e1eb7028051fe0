"""Write a run to a ROS 1 bag with the rosbags Writer, from core types (no ROS needed).

The ROS nodes publish the same messages (``dra_mppi_ros.ros.conversions``) and ``rosbag record``
writes them; this writer is what the headless runner and tests use. Message content is built by the
``*_message`` functions below so both paths agree field for field.
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence

import numpy as np
from rosbags.rosbag1 import Writer

from dra_mppi_ros.recording.topics import EVALUATION_TOPICS, TOPICS, rosbags_type
from dra_mppi_ros.recording.typestore import project_typestore
from dra_mppi_ros.types import AgentSnapshot, MixturePrediction

_ZERO36 = np.zeros(36, dtype=np.float64)


def to_nanoseconds(t: float) -> int:
    return int(round(float(t) * 1e9))


#: PlannerStatus.status codes of the planner's status names.
STATUS_CODES = {"ok": 0, "braking": 1, "error": 2, "goal_reached": 3}


def planner_status_values(fields: Mapping[str, Any]) -> Dict[str, Any]:
    """PlannerStatus field values (all but ``header`` and ``command``) from ``fields`` by name; missing ones get
    neutral values, ``status`` may be a code or a name. Shared by the rosbags writer and the rospy node."""
    status = fields.get("status", 0)
    if isinstance(status, str):
        status = STATUS_CODES[status.lower()]
    return dict(
        planner=str(fields.get("planner", "")),
        estimator=str(fields.get("estimator", "")),
        status=int(status),
        reason=str(fields.get("reason", "ok")),
        compute_time=float(fields.get("compute_time", 0.0)),
        temperature=float(fields.get("temperature", 0.0)),
        eta=float(fields.get("eta", 0.0)),
        min_cost=float(fields.get("min_cost", 0.0)),
        cp_first=float(fields.get("cp_first", 0.0)),
        cp_max=float(fields.get("cp_max", 0.0)),
        steps_over_threshold=int(fields.get("steps_over_threshold", 0)),
        samples_over_threshold=int(fields.get("samples_over_threshold", 0)),
        num_samples=int(fields.get("num_samples", 0)),
        num_agents=int(fields.get("num_agents", 0)),
        dropped_agents=int(fields.get("dropped_agents", 0)),
        prediction_age=float(fields.get("prediction_age", -1.0)),
    )


class MessageFactory:
    """Builds rosbags message objects for the contract's types from plain values."""

    def __init__(self, typestore=None) -> None:
        self.store = typestore or project_typestore()
        self.T = self.store.types

    # -- primitives -------------------------------------------------------------------------------
    def time(self, t: float):
        ns = to_nanoseconds(t)
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, t: float, frame_id: str, seq: int = 0):
        return self.T["std_msgs/msg/Header"](seq=seq, stamp=self.time(t), frame_id=frame_id)

    def vector3(self, x: float = 0.0, y: float = 0.0, z: float = 0.0):
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def twist(self, vx: float = 0.0, vy: float = 0.0, wz: float = 0.0):
        return self.T["geometry_msgs/msg/Twist"](linear=self.vector3(vx, vy), angular=self.vector3(0.0, 0.0, wz))

    def pose(self, x: float, y: float, yaw: float = 0.0):
        quat = self.T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw)
        )
        point = self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
        return self.T["geometry_msgs/msg/Pose"](position=point, orientation=quat)

    # -- contract messages --------------------------------------------------------------------------
    def odometry(self, t: float, state: Sequence[float], frame_id: str = "odom", child_frame_id: str = "base_link"):
        """``state`` = [x, y, yaw, v, omega]; twist in the body frame (REP 103)."""
        x, y, yaw, v, w = (float(s) for s in state[:5])
        return self.T["nav_msgs/msg/Odometry"](
            header=self.header(t, frame_id),
            child_frame_id=child_frame_id,
            pose=self.T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(x, y, yaw), covariance=_ZERO36.copy()),
            twist=self.T["geometry_msgs/msg/TwistWithCovariance"](
                twist=self.twist(v, 0.0, w), covariance=_ZERO36.copy()
            ),
        )

    def agent_array(self, snapshot: AgentSnapshot):
        agents = []
        for agent in snapshot.agents:
            vel = agent.velocity
            yaw = math.atan2(vel[1], vel[0]) if float(np.hypot(vel[0], vel[1])) > 1e-6 else 0.0
            pcov = agent.position_covariance if agent.position_covariance is not None else np.zeros((2, 2))
            vcov = agent.velocity_covariance if agent.velocity_covariance is not None else np.zeros((2, 2))
            agents.append(
                self.T["dra_mppi_ros/msg/Agent"](
                    id=int(agent.id),
                    type=agent.type or "",
                    pose=self.pose(agent.position[0], agent.position[1], yaw),
                    twist=self.twist(vel[0], vel[1], 0.0),
                    radius=float(agent.radius),
                    position_covariance=np.asarray(pcov, dtype=np.float64).reshape(4).copy(),
                    velocity_covariance=np.asarray(vcov, dtype=np.float64).reshape(4).copy(),
                )
            )
        return self.T["dra_mppi_ros/msg/AgentArray"](
            header=self.header(snapshot.stamp, snapshot.frame_id), agents=agents
        )

    def pose_array(self, t: float, positions: np.ndarray, frame_id: str = "odom"):
        poses = [self.pose(p[0], p[1]) for p in np.asarray(positions, dtype=float).reshape(-1, 2)]
        return self.T["geometry_msgs/msg/PoseArray"](header=self.header(t, frame_id), poses=poses)

    def prediction_array(self, prediction: MixturePrediction):
        preds = []
        steps = prediction.horizon
        for o in range(prediction.num_agents):
            preds.append(
                self.T["dra_mppi_ros/msg/Prediction"](
                    id=int(prediction.ids[o]),
                    radius=float(prediction.radii[o]),
                    dt=float(prediction.dt),
                    steps=int(steps),
                    weights=np.asarray(prediction.weights[o], dtype=np.float64).copy(),
                    means=np.asarray(prediction.means[o], dtype=np.float64).reshape(-1).copy(),
                    covariances=np.asarray(prediction.covariances[o], dtype=np.float64).reshape(-1).copy(),
                )
            )
        return self.T["dra_mppi_ros/msg/PredictionArray"](
            header=self.header(prediction.stamp, prediction.frame_id), predictions=preds
        )

    def planner_status(self, t: float, fields: Mapping[str, Any], frame_id: str = "odom"):
        """``fields`` holds PlannerStatus fields by name; missing ones get neutral values."""
        cmd = fields.get("command", (0.0, 0.0))
        values = planner_status_values(fields)
        return self.T["dra_mppi_ros/msg/PlannerStatus"](
            header=self.header(t, frame_id), command=self.twist(cmd[0], 0.0, cmd[1]), **values
        )

    def path(self, t: float, states: np.ndarray, frame_id: str = "odom"):
        """``states`` [N, >=3] with x, y, yaw columns."""
        stamped = []
        for i, s in enumerate(np.asarray(states, dtype=float)):
            stamped.append(
                self.T["geometry_msgs/msg/PoseStamped"](header=self.header(t, frame_id, seq=i), pose=self.pose(*s[:3]))
            )
        return self.T["nav_msgs/msg/Path"](header=self.header(t, frame_id), poses=stamped)

    def string(self, text: str):
        return self.T["std_msgs/msg/String"](data=text)


#: Suffix of a bag while it is written (as ``rosbag record`` names it); the final name comes with :meth:`close`.
ACTIVE_SUFFIX = ".active"


class RunRecorder:
    """Records one run to ``path`` (a ``.bag``) with the contract's topics.

    Times ``t`` are seconds of the run's clock (simulated time); message header stamps and bag
    receive times are both ``t``. Use as a context manager, or call :meth:`close`.

    Until it is closed the bag is ``path + ".active"`` (:attr:`active_path`), so a partial bag (a crash, a
    killed process) never carries the final name; ``close()`` renames it to ``path`` (replacing an earlier
    bag there), ``close(complete=False)`` (and leaving the ``with`` block by an exception) keeps the
    ``.active`` name.
    """

    def __init__(self, path: str, topics: Iterable[str] = EVALUATION_TOPICS, typestore=None) -> None:
        self.path = os.fspath(path)
        self.active_path = self.path + ACTIVE_SUFFIX
        if os.path.exists(self.active_path):
            os.remove(self.active_path)  # a stale partial bag; rosbags refuses to overwrite
        self.msgs = MessageFactory(typestore)
        self.store = self.msgs.store
        self._writer = Writer(self.active_path)
        self._writer.open()
        self._connections: Dict[str, Any] = {}  # topic -> (connection, rosbags type name)
        for topic in topics:
            spec = TOPICS[topic]
            latched = spec.rate is None
            typename = rosbags_type(spec.msgtype)
            conn = self._writer.add_connection(topic, typename, typestore=self.store, latching=1 if latched else 0)
            self._connections[topic] = (conn, typename)

    def write(self, topic: str, t: float, message) -> None:
        # Serialise by our own type name: rosbags < 0.10 (Noetic's Python 3.8) names ROS 1 connections
        # "pkg/Name", which its type store does not know.
        conn, typename = self._connections[topic]
        self._writer.write(conn, to_nanoseconds(t), self.store.serialize_ros1(message, typename))

    # Convenience wrappers, one per contract topic ------------------------------------------------
    def scenario(self, t: float, yaml_text: str) -> None:
        self.write("/scenario", t, self.msgs.string(yaml_text))

    def odom(self, t: float, state: Sequence[float], frame_id: str = "odom") -> None:
        self.write("/odom", t, self.msgs.odometry(t, state, frame_id))

    def cmd_vel(self, t: float, v: float, omega: float) -> None:
        self.write("/cmd_vel", t, self.msgs.twist(v, 0.0, omega))

    def agents(self, topic: str, snapshot: AgentSnapshot) -> None:
        self.write(topic, snapshot.stamp, self.msgs.agent_array(snapshot))

    def detections(self, t: float, positions: np.ndarray, frame_id: str = "odom") -> None:
        self.write("/pedestrians/detections", t, self.msgs.pose_array(t, positions, frame_id))

    def predictions(self, prediction: MixturePrediction, t: Optional[float] = None) -> None:
        self.write("/pedestrians/predictions", prediction.stamp if t is None else t,
                   self.msgs.prediction_array(prediction))

    def status(self, t: float, fields: Mapping[str, Any], frame_id: str = "odom") -> None:
        self.write("/planner/status", t, self.msgs.planner_status(t, fields, frame_id))

    def plan(self, t: float, states: np.ndarray, frame_id: str = "odom") -> None:
        self.write("/planner/plan", t, self.msgs.path(t, states, frame_id))

    def close(self, complete: bool = True) -> None:
        """Close the bag (writes its index); ``complete``: rename it to :attr:`path`, else it stays
        :attr:`active_path`."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()
            if complete:
                os.replace(self.active_path, self.path)

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(complete=exc_type is None)
