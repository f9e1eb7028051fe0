"""Generated (genpy) messages <-> core types, field for field as the rosbags ``MessageFactory`` writes them.

Needs genpy and the generated message classes (a sourced catkin workspace), not a running master.
Times are float seconds on the core side and ``genpy.Time`` on the message side; the conversion goes
through integer nanoseconds rounded like :func:`dra_mppi_ros.recording.writer.to_nanoseconds`, so a
message built here serialises to the same bytes as the rosbags message the headless runner records.

Malformed incoming messages raise :class:`MessageError` (a ``ValueError``) naming the field.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence, Tuple

import genpy
import numpy as np
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseArray,
    PoseStamped,
    PoseWithCovariance,
    Quaternion,
    Transform,
    TransformStamped,
    Twist,
    TwistWithCovariance,
    Vector3,
)
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import Header, String
from tf2_msgs.msg import TFMessage

from dra_mppi_ros.msg import Agent, AgentArray, PlannerStatus, Prediction, PredictionArray
from dra_mppi_ros.recording.writer import planner_status_values, to_nanoseconds
from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction

_ZERO36 = (0.0,) * 36
_ZERO4 = np.zeros(4)

class MessageError(ValueError):
    """An incoming message cannot be converted; the text names the message type and the field."""


# -- primitives ---------------------------------------------------------------------------------------
def to_time(t: float) -> genpy.Time:
    """Float seconds -> ``genpy.Time`` (via rounded nanoseconds, as the rosbags writer)."""
    ns = to_nanoseconds(t)
    if ns < 0:
        raise ValueError("cannot stamp a negative time %r" % (t,))
    return genpy.Time(ns // 1_000_000_000, ns % 1_000_000_000)


def to_seconds(stamp: genpy.Time) -> float:
    """``genpy.Time`` / ``rospy.Time`` -> float seconds."""
    return stamp.secs + 1e-9 * stamp.nsecs


def header(t: float, frame_id: str, seq: int = 0) -> Header:
    return Header(seq=seq, stamp=to_time(t), frame_id=frame_id)


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def quaternion_yaw(q: Quaternion) -> float:
    """Yaw (rad) of a quaternion (rotation about z; roll and pitch ignored)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose(x: float, y: float, yaw: float = 0.0) -> Pose:
    return Pose(position=Point(float(x), float(y), 0.0), orientation=yaw_quaternion(yaw))


def twist(vx: float = 0.0, vy: float = 0.0, wz: float = 0.0) -> Twist:
    return Twist(linear=Vector3(float(vx), float(vy), 0.0), angular=Vector3(0.0, 0.0, float(wz)))


def cmd_vel(v: float, omega: float) -> Twist:
    """The velocity set-point (v m/s forward, omega rad/s) as a ``geometry_msgs/Twist``."""
    return twist(v, 0.0, omega)


def twist_to_command(msg: Twist) -> Tuple[float, float]:
    """``(v, omega)`` of a cmd_vel Twist; non-finite values raise :class:`MessageError`."""
    v, w = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise MessageError("geometry_msgs/Twist: non-finite command (linear.x=%r, angular.z=%r)" % (v, w))
    return v, w


def string(text: str) -> String:
    return String(data=text)


#: Agent ids are uint64 on the wire and int64 in the core: larger ids cannot be represented.
_MAX_ID = np.iinfo(np.int64).max
#: Prediction steps beyond this are refused before any array is allocated (20 steps is the paper's).
MAX_PREDICTION_STEPS = 10000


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


# -- robot ----------------------------------------------------------------------------------------------
def odometry(t: float, state: Sequence[float], frame_id: str = "odom", child_frame_id: str = "base_link") -> Odometry:
    """``state`` = [x, y, yaw, v, omega] -> Odometry; twist in the body frame (REP 103)."""
    x, y, yaw, v, w = (float(s) for s in state[:5])
    return Odometry(
        header=header(t, frame_id),
        child_frame_id=child_frame_id,
        pose=PoseWithCovariance(pose=pose(x, y, yaw), covariance=_ZERO36),
        twist=TwistWithCovariance(twist=twist(v, 0.0, w), covariance=_ZERO36),
    )


def odometry_to_state(msg: Odometry) -> np.ndarray:
    """Odometry -> robot state [5] ``[x, y, yaw, v, omega]`` (v: body-frame forward speed)."""
    p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
    state = np.array([p.x, p.y, quaternion_yaw(q), tw.linear.x, tw.angular.z], dtype=float)
    return _finite(state, "nav_msgs/Odometry")


def transform(t: float, state: Sequence[float], frame_id: str = "odom",
              child_frame_id: str = "base_link") -> TransformStamped:
    """The ``frame_id`` -> ``child_frame_id`` transform of a robot state [>=3] (x, y, yaw)."""
    x, y, yaw = (float(s) for s in state[:3])
    return TransformStamped(
        header=header(t, frame_id),
        child_frame_id=child_frame_id,
        transform=Transform(translation=Vector3(x, y, 0.0), rotation=yaw_quaternion(yaw)),
    )


def tf_message(
    t: float, state: Sequence[float], frame_id: str = "odom", child_frame_id: str = "base_link"
) -> TFMessage:
    return TFMessage(transforms=[transform(t, state, frame_id, child_frame_id)])


# -- pedestrians --------------------------------------------------------------------------------------
def agent(state: AgentState) -> Agent:
    vel = state.velocity
    yaw = math.atan2(vel[1], vel[0]) if float(np.hypot(vel[0], vel[1])) > 1e-6 else 0.0
    pcov = state.position_covariance if state.position_covariance is not None else _ZERO4
    vcov = state.velocity_covariance if state.velocity_covariance is not None else _ZERO4
    return Agent(
        id=int(state.id),
        type=state.type or "",
        pose=pose(state.position[0], state.position[1], yaw),
        twist=twist(vel[0], vel[1], 0.0),
        radius=float(state.radius),
        position_covariance=[float(v) for v in np.asarray(pcov, dtype=float).reshape(4)],
        velocity_covariance=[float(v) for v in np.asarray(vcov, dtype=float).reshape(4)],
    )


def agent_array(snapshot: AgentSnapshot) -> AgentArray:
    return AgentArray(header=header(snapshot.stamp, snapshot.frame_id), agents=[agent(a) for a in snapshot.agents])


def _covariance(values: Sequence[float], what: str) -> Optional[np.ndarray]:
    cov = np.asarray(values, dtype=float)
    if cov.shape != (4,):
        raise MessageError("%s: expected 4 values, got %d" % (what, cov.size))
    _finite(cov, what)
    return None if not np.any(cov) else cov.reshape(2, 2)


def agent_to_state(msg: Agent) -> AgentState:
    """Agent -> AgentState; all-zero covariances (the message's "unknown") become None."""
    where = "dra_mppi_ros/Agent id %d" % msg.id
    position = _finite(np.array([msg.pose.position.x, msg.pose.position.y]), where + " pose")
    velocity = _finite(np.array([msg.twist.linear.x, msg.twist.linear.y]), where + " twist")
    radius = float(msg.radius)
    if not (math.isfinite(radius) and radius >= 0.0):
        raise MessageError("%s: radius must be finite and >= 0, got %r" % (where, radius))
    return AgentState(
        id=agent_id(msg.id, "dra_mppi_ros/Agent"), position=position, velocity=velocity, radius=radius,
        position_covariance=_covariance(msg.position_covariance, where + " position_covariance"),
        velocity_covariance=_covariance(msg.velocity_covariance, where + " velocity_covariance"),
        type=msg.type,
    )


def agent_array_to_snapshot(msg: AgentArray) -> AgentSnapshot:
    return AgentSnapshot(stamp=to_seconds(msg.header.stamp), agents=[agent_to_state(a) for a in msg.agents],
                         frame_id=msg.header.frame_id)


def pose_array(t: float, positions: np.ndarray, frame_id: str = "odom") -> PoseArray:
    """Unlabelled detections ``positions`` [N, 2] -> PoseArray (identity orientations)."""
    points = np.asarray(positions, dtype=float).reshape(-1, 2)
    return PoseArray(header=header(t, frame_id), poses=[pose(p[0], p[1]) for p in points])


def pose_array_to_positions(msg: PoseArray) -> np.ndarray:
    """PoseArray -> positions [N, 2] (non-finite entries are kept: the tracker drops and counts them)."""
    return np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=float).reshape(-1, 2)


def labelled_detections(msg: AgentArray) -> Tuple[np.ndarray, np.ndarray]:
    """Labelled detections (AgentArray, e.g. motion capture) -> ids [N] int, positions [N, 2]."""
    ids = np.array([agent_id(a.id, "dra_mppi_ros/AgentArray") for a in msg.agents], dtype=np.int64)
    positions = np.array([[a.pose.position.x, a.pose.position.y] for a in msg.agents], dtype=float).reshape(-1, 2)
    return ids, positions


# -- predictions ------------------------------------------------------------------------------------
def prediction_array(prediction: MixturePrediction) -> PredictionArray:
    steps = prediction.horizon
    items = []
    for o in range(prediction.num_agents):
        items.append(Prediction(
            id=int(prediction.ids[o]),
            radius=float(prediction.radii[o]),
            dt=float(prediction.dt),
            steps=int(steps),
            weights=[float(w) for w in prediction.weights[o]],
            means=[float(v) for v in prediction.means[o].reshape(-1)],
            covariances=[float(v) for v in prediction.covariances[o].reshape(-1)],
        ))
    return PredictionArray(header=header(prediction.stamp, prediction.frame_id), predictions=items)


def prediction_array_to_mixture(msg: PredictionArray, horizon: Optional[int] = None,
                                dt: Optional[float] = None) -> MixturePrediction:
    """PredictionArray -> MixturePrediction (structure only), agents with fewer modes padded with zero weight.

    Every prediction must share ``steps`` and ``dt`` (those of the first one; with no predictions,
    ``horizon`` and ``dt`` give the empty mixture's shape, defaults 1 step of 0.2 s). What cannot be put
    into the arrays (no weights, arrays of the wrong length, steps or dt that differ or are not
    positive) raises :class:`MessageError` naming the agent and the field. The values themselves
    (non-finite numbers, radii, covariances, weights) are judged by the one validity rule,
    :func:`dra_mppi_ros.validity.check_prediction`, which the planner applies to every prediction.
    """
    stamp, frame = to_seconds(msg.header.stamp), msg.header.frame_id
    if not msg.predictions:
        return MixturePrediction.empty(horizon or 1, dt if dt is not None else 0.2, stamp, frame)
    steps, step_dt = int(msg.predictions[0].steps), float(msg.predictions[0].dt)
    if not 1 <= steps <= MAX_PREDICTION_STEPS or not (math.isfinite(step_dt) and step_dt > 0.0):
        raise MessageError("agent %d steps/dt: (%d, %r) must be positive (at most %d steps)"
                           % (msg.predictions[0].id, steps, step_dt, MAX_PREDICTION_STEPS))
    for p in msg.predictions:  # sizes first: nothing is allocated for a message that cannot be right
        agent_id(p.id, "dra_mppi_ros/Prediction")
        m = len(p.weights)
        if int(p.steps) != steps or not abs(float(p.dt) - step_dt) <= 1e-9:  # NaN dt differs too
            raise MessageError("agent %d steps/dt: (%d, %r) differ from the first prediction's (%d, %r)"
                               % (p.id, p.steps, p.dt, steps, step_dt))
        if m < 1:
            raise MessageError("agent %d weights: no mode weights" % p.id)
        for name, values, size in (("means", p.means, m * steps * 2), ("covariances", p.covariances, m * steps * 4)):
            if len(values) != size:
                raise MessageError("agent %d %s: %d modes x %d steps need %d values, got %d"
                                   % (p.id, name, m, steps, size, len(values)))
    modes = max(len(p.weights) for p in msg.predictions)
    n = len(msg.predictions)
    means = np.zeros((n, modes, steps, 2))
    covs = np.tile(np.eye(2), (n, modes, steps, 1, 1))
    weights = np.zeros((n, modes))
    for o, p in enumerate(msg.predictions):
        m = len(p.weights)
        weights[o, :m] = np.asarray(p.weights, dtype=float)
        means[o, :m] = np.asarray(p.means, dtype=float).reshape(m, steps, 2)
        covs[o, :m] = np.asarray(p.covariances, dtype=float).reshape(m, steps, 2, 2)
    return MixturePrediction(
        ids=[p.id for p in msg.predictions], radii=[p.radius for p in msg.predictions], means=means,
        covariances=covs, weights=weights, dt=step_dt, stamp=stamp, frame_id=frame,
    )


# -- planner ------------------------------------------------------------------------------------------
def planner_status(t: float, fields: Mapping[str, Any], frame_id: str = "odom") -> PlannerStatus:
    """``fields`` holds PlannerStatus fields by name (``status`` as a code or a name); missing ones neutral."""
    cmd = fields.get("command", (0.0, 0.0))
    return PlannerStatus(
        header=header(t, frame_id),
        **planner_status_values(fields),
        command=twist(cmd[0], 0.0, cmd[1]),
    )


def path(t: float, states: np.ndarray, frame_id: str = "odom") -> Path:
    """``states`` [N, >=3] (x, y, yaw columns) -> nav_msgs/Path (pose i has header seq i)."""
    poses = [PoseStamped(header=header(t, frame_id, seq=i), pose=pose(*s[:3]))
             for i, s in enumerate(np.asarray(states, dtype=float))]
    return Path(header=header(t, frame_id), poses=poses)


def reference_path(t: float, points: np.ndarray, frame_id: str = "odom") -> Path:
    """A reference polyline ``points`` [N, 2] -> nav_msgs/Path, each pose heading along its segment."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if points.shape[0] == 0:
        return Path(header=header(t, frame_id), poses=[])
    deltas = np.diff(points, axis=0)
    yaw = np.arctan2(deltas[:, 1], deltas[:, 0]) if len(deltas) else np.zeros(0)
    yaw = np.append(yaw, yaw[-1] if len(yaw) else 0.0)
    return path(t, np.column_stack([points, yaw]), frame_id)


def path_to_points(msg: Path) -> np.ndarray:
    """nav_msgs/Path -> polyline [N, 2] (x, y of each pose)."""
    points = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=float).reshape(-1, 2)
    return _finite(points, "nav_msgs/Path")
