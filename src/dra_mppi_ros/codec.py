"""The message codec: core types -> the contract's messages, field for field, written once.

Two message-class backends use it: the generated genpy classes on the live ROS path
(:mod:`dra_mppi_ros.ros.conversions`) and the rosbags type store in the headless recorder
(:class:`dra_mppi_ros.recording.writer.MessageFactory`). A backend supplies three things: the class of a
message type by its ROS name (``"geometry_msgs/Pose"``), a time value from whole seconds and nanoseconds,
and a ``float64[]`` array value; everything else (which fields, their order, units, the yaw of an agent's
velocity, neutral values for missing status fields, rounding of stamps) is decided here, so a message
built on the ROS path serialises to the same bytes as the one the headless runner records.

The read side of the pedestrians' messages (:func:`decode_agent`, :func:`decode_agent_array`) is here too, read by
field name, so the nodes (genpy messages, :mod:`dra_mppi_ros.ros.conversions`) and the bag tools (rosbags
messages, ``scripts/calibrate_predictor``) decode an agent by one rule.

Core only: no rospy, no genpy, no rosbags imports (the backends bring those).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction, StatusCode

#: PlannerStatus.status codes by the diagnostics' status labels (:class:`~dra_mppi_ros.types.StatusCode`).
STATUS_CODES = {code.label: int(code) for code in StatusCode}

_UNKNOWN_COVARIANCE = np.zeros(4)  # an agent's unknown 2x2 covariance, row-major (copied into each message)
_ZERO_COVARIANCE_6D = np.zeros(36)  # odometry's pose and twist covariances (copied into each message)


def to_nanoseconds(t: float) -> int:
    """Float seconds -> integer nanoseconds (rounded): the one conversion of every stamp and receive time."""
    return int(round(float(t) * 1e9))


def velocity_yaw(velocity: Sequence[float]) -> float:
    """Heading (rad) of a velocity [2]; 0 when it is (nearly) zero. An agent's pose carries it."""
    vx, vy = float(velocity[0]), float(velocity[1])
    return math.atan2(vy, vx) if math.hypot(vx, vy) > 1e-6 else 0.0


def planner_status_values(fields: Mapping[str, Any]) -> Dict[str, Any]:
    """PlannerStatus field values (all but ``header`` and ``command``) from ``fields`` by name; missing ones get
    neutral values, ``status`` may be a code or a name."""
    return dict(
        planner=str(fields.get("planner", "")),
        estimator=str(fields.get("estimator", "")),
        status=int(StatusCode.of(fields.get("status", StatusCode.OK))),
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


def status_fields(result: Any, stamp: float, record_compute_time: bool = True) -> Dict[str, Any]:
    """``/planner/status`` fields of a plan result (``result.diagnostics``, ``result.command``): what the
    planner node publishes and the headless loop records. ``record_compute_time=False`` writes 0 as the
    compute time (the one wall-clock value of a bag)."""
    d = result.diagnostics
    return dict(
        planner=d.planner, estimator=d.estimator, status=STATUS_CODES.get(d.status, STATUS_CODES["error"]),
        reason=d.reason, compute_time=d.compute_time if record_compute_time else 0.0, temperature=d.beta,
        eta=d.eta, min_cost=d.min_cost, cp_first=d.cp_first, cp_max=d.cp_max,
        steps_over_threshold=d.steps_over_threshold, samples_over_threshold=d.samples_over_threshold,
        num_samples=d.num_samples, num_agents=d.num_agents, dropped_agents=d.dropped_agents,
        prediction_age=d.prediction_age, command=(float(result.command[0]), float(result.command[1])),
    )


class MessageCodec:
    """Builds the contract's messages from plain values and core types with a backend's message classes.

    ``message_class(name)``: the class of ROS type ``name`` ("pkg/Type"), called with keyword fields;
    ``time(sec, nanosec)``: a time value; ``array(values)``: a ``float64[]`` field value from a float64 array,
    which may be the caller's own (a backend whose value is a mutable array copies it).
    """

    def __init__(self, message_class: Callable[[str], Any], time: Callable[[int, int], Any],
                 array: Callable[[np.ndarray], Any]) -> None:
        self._class = message_class
        self._time = time
        self._array = array
        self._classes: Dict[str, Any] = {}  # ROS name -> class, resolved once (tens of thousands of messages a run)

    def _type(self, name: str) -> Any:
        """The backend's class of ROS type ``name`` (looked up once per codec)."""
        try:
            return self._classes[name]
        except KeyError:
            cls = self._classes[name] = self._class(name)
            return cls

    def _floats(self, values: Any, size: int = -1) -> Any:
        return self._array(np.asarray(values, dtype=np.float64).reshape(size))

    # -- primitives -------------------------------------------------------------------------------
    @staticmethod
    def _stamp(t: float) -> Tuple[int, int]:
        """Float seconds -> (whole seconds, nanoseconds), through rounded nanoseconds; negative times raise
        ValueError."""
        ns = to_nanoseconds(t)
        if ns < 0:
            raise ValueError("cannot stamp a negative time %r" % (t,))
        return divmod(ns, 1_000_000_000)

    def time(self, t: float) -> Any:
        """A stamp from float seconds, through rounded nanoseconds; negative times raise ValueError."""
        return self._time(*self._stamp(t))

    def header(self, t: float, frame_id: str, seq: int = 0) -> Any:
        return self._type("std_msgs/Header")(seq=seq, stamp=self.time(t), frame_id=frame_id)

    def _headers(self, t: float, frame_id: str, count: int) -> list:
        """``header(t, frame_id, seq=i)`` for i < ``count`` (the stamp's nanoseconds computed once; each header
        has its own time value)."""
        header = self._type("std_msgs/Header")
        sec, nanosec = self._stamp(t)
        return [header(seq=i, stamp=self._time(sec, nanosec), frame_id=frame_id) for i in range(count)]

    def vector3(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return self._type("geometry_msgs/Vector3")(x=float(x), y=float(y), z=float(z))

    def yaw_quaternion(self, yaw: float) -> Any:
        return self._type("geometry_msgs/Quaternion")(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))

    def pose(self, x: float, y: float, yaw: float = 0.0) -> Any:
        point = self._type("geometry_msgs/Point")(x=float(x), y=float(y), z=0.0)
        return self._type("geometry_msgs/Pose")(position=point, orientation=self.yaw_quaternion(yaw))

    def twist(self, vx: float = 0.0, vy: float = 0.0, wz: float = 0.0) -> Any:
        return self._type("geometry_msgs/Twist")(linear=self.vector3(vx, vy), angular=self.vector3(0.0, 0.0, wz))

    def cmd_vel(self, v: float, omega: float) -> Any:
        """The velocity set-point (v m/s forward, omega rad/s) as a ``geometry_msgs/Twist``."""
        return self.twist(v, 0.0, omega)

    def string(self, text: str) -> Any:
        return self._type("std_msgs/String")(data=text)

    # -- robot ------------------------------------------------------------------------------------
    def odometry(self, t: float, state: Sequence[float], frame_id: str = "odom",
                 child_frame_id: str = "base_link") -> Any:
        """``state`` = [x, y, yaw, v, omega] -> Odometry; twist in the body frame (REP 103), zero covariances."""
        x, y, yaw, v, w = (float(s) for s in state[:5])
        return self._type("nav_msgs/Odometry")(
            header=self.header(t, frame_id),
            child_frame_id=child_frame_id,
            pose=self._type("geometry_msgs/PoseWithCovariance")(pose=self.pose(x, y, yaw),
                                                                covariance=self._floats(_ZERO_COVARIANCE_6D)),
            twist=self._type("geometry_msgs/TwistWithCovariance")(twist=self.twist(v, 0.0, w),
                                                                  covariance=self._floats(_ZERO_COVARIANCE_6D)),
        )

    def transform(self, t: float, state: Sequence[float], frame_id: str = "odom",
                  child_frame_id: str = "base_link") -> Any:
        """The ``frame_id`` -> ``child_frame_id`` transform of a robot state [>=3] (x, y, yaw)."""
        x, y, yaw = (float(s) for s in state[:3])
        return self._type("geometry_msgs/TransformStamped")(
            header=self.header(t, frame_id),
            child_frame_id=child_frame_id,
            transform=self._type("geometry_msgs/Transform")(translation=self.vector3(x, y, 0.0),
                                                            rotation=self.yaw_quaternion(yaw)),
        )

    def tf_message(self, t: float, state: Sequence[float], frame_id: str = "odom",
                   child_frame_id: str = "base_link") -> Any:
        return self._type("tf2_msgs/TFMessage")(transforms=[self.transform(t, state, frame_id, child_frame_id)])

    # -- pedestrians ------------------------------------------------------------------------------
    def agent(self, state: Any) -> Any:
        """An :class:`~dra_mppi_ros.types.AgentState` -> ``dra_mppi_ros/Agent`` (unknown covariances: zeros)."""
        vx, vy = state.velocity.tolist()  # AgentState holds float arrays [2]: Python floats in one call
        x, y = state.position.tolist()
        pcov = state.position_covariance if state.position_covariance is not None else _UNKNOWN_COVARIANCE
        vcov = state.velocity_covariance if state.velocity_covariance is not None else _UNKNOWN_COVARIANCE
        return self._type("dra_mppi_ros/Agent")(
            id=int(state.id),
            type=state.type or "",
            pose=self.pose(x, y, velocity_yaw((vx, vy))),
            twist=self.twist(vx, vy, 0.0),
            radius=float(state.radius),
            position_covariance=self._floats(pcov, 4),
            velocity_covariance=self._floats(vcov, 4),
        )

    def agent_array(self, snapshot: AgentSnapshot) -> Any:
        return self._type("dra_mppi_ros/AgentArray")(header=self.header(snapshot.stamp, snapshot.frame_id),
                                                     agents=[self.agent(a) for a in snapshot.agents])

    def pose_array(self, t: float, positions: np.ndarray, frame_id: str = "odom") -> Any:
        """Unlabelled detections ``positions`` [N, 2] -> PoseArray (identity orientations)."""
        poses = [self.pose(p[0], p[1]) for p in np.asarray(positions, dtype=float).reshape(-1, 2)]
        return self._type("geometry_msgs/PoseArray")(header=self.header(t, frame_id), poses=poses)

    # -- predictions ------------------------------------------------------------------------------
    def prediction_array(self, prediction: MixturePrediction) -> Any:
        steps = prediction.horizon
        items = [
            self._type("dra_mppi_ros/Prediction")(
                id=int(prediction.ids[o]),
                radius=float(prediction.radii[o]),
                dt=float(prediction.dt),
                steps=int(steps),
                weights=self._floats(prediction.weights[o]),
                means=self._floats(prediction.means[o]),
                covariances=self._floats(prediction.covariances[o]),
            )
            for o in range(prediction.num_agents)
        ]
        return self._type("dra_mppi_ros/PredictionArray")(
            header=self.header(prediction.stamp, prediction.frame_id), predictions=items)

    # -- planner ----------------------------------------------------------------------------------
    def planner_status(self, t: float, fields: Mapping[str, Any], frame_id: str = "odom") -> Any:
        """``fields`` holds PlannerStatus fields by name (``status`` as a code or a name); missing ones neutral."""
        cmd = fields.get("command", (0.0, 0.0))
        return self._type("dra_mppi_ros/PlannerStatus")(header=self.header(t, frame_id),
                                                        command=self.twist(cmd[0], 0.0, cmd[1]),
                                                        **planner_status_values(fields))

    def path(self, t: float, states: np.ndarray, frame_id: str = "odom") -> Any:
        """``states`` [N, >=3] (x, y, yaw columns) -> nav_msgs/Path (pose i has header seq i)."""
        pose_stamped = self._type("geometry_msgs/PoseStamped")
        states = np.asarray(states, dtype=float)
        rows = states[:, :3].tolist() if states.size else []
        poses = [pose_stamped(header=header, pose=self.pose(*row))
                 for header, row in zip(self._headers(t, frame_id, len(rows)), rows)]
        return self._type("nav_msgs/Path")(header=self.header(t, frame_id), poses=poses)

    def reference_path(self, t: float, points: np.ndarray, frame_id: str = "odom") -> Any:
        """A reference polyline ``points`` [N, 2] -> nav_msgs/Path, each pose heading along its segment."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if points.shape[0] == 0:
            return self._type("nav_msgs/Path")(header=self.header(t, frame_id), poses=[])
        deltas = np.diff(points, axis=0)
        yaw = np.arctan2(deltas[:, 1], deltas[:, 0]) if len(deltas) else np.zeros(0)
        yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)
        return self.path(t, np.column_stack([points, yaw]), frame_id)


# ---------------------------------------------------------------------------------------------------- read side
class MessageError(ValueError):
    """An incoming message cannot be converted; the text names the message type and the field."""


#: Agent ids are uint64 on the wire and int64 in the core: larger ids cannot be represented.
_MAX_ID = np.iinfo(np.int64).max


def agent_id(value: int, what: str) -> int:
    """A message's agent id as a core id (int64); ids above 2^63 - 1 raise :class:`MessageError`."""
    value = int(value)
    if not 0 <= value <= _MAX_ID:
        raise MessageError("%s: id %d does not fit the core's int64 ids" % (what, value))
    return value


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise MessageError("%s: non-finite value" % what)
    return values


def _covariance(values: Sequence[float], what: str) -> Optional[np.ndarray]:
    cov = np.asarray(values, dtype=float)
    if cov.shape != (4,):
        raise MessageError("%s: expected 4 values, got %d" % (what, cov.size))
    _finite(cov, what)
    return None if not np.any(cov) else cov.reshape(2, 2)


def decode_agent(msg: Any) -> AgentState:
    """``dra_mppi_ros/Agent`` (a genpy or a rosbags message: the fields are read by name) -> AgentState; all-zero
    covariances (the message's "unknown") become None. Malformed values raise :class:`MessageError`."""
    where = "dra_mppi_ros/Agent id %d" % msg.id
    position = _finite(np.array([msg.pose.position.x, msg.pose.position.y], dtype=float), where + " pose")
    velocity = _finite(np.array([msg.twist.linear.x, msg.twist.linear.y], dtype=float), where + " twist")
    radius = float(msg.radius)
    if not (math.isfinite(radius) and radius >= 0.0):
        raise MessageError("%s: radius must be finite and >= 0, got %r" % (where, radius))
    return AgentState(
        id=agent_id(msg.id, "dra_mppi_ros/Agent"), position=position, velocity=velocity, radius=radius,
        position_covariance=_covariance(msg.position_covariance, where + " position_covariance"),
        velocity_covariance=_covariance(msg.velocity_covariance, where + " velocity_covariance"),
        type=msg.type,
    )


def decode_agent_array(msg: Any, stamp: float) -> AgentSnapshot:
    """``dra_mppi_ros/AgentArray`` -> AgentSnapshot at ``stamp``, the header's stamp in float seconds (the backend
    converts it: genpy's ``secs``/``nsecs``, rosbags' ``sec``/``nanosec``)."""
    return AgentSnapshot(stamp=stamp, agents=[decode_agent(a) for a in msg.agents], frame_id=msg.header.frame_id)
