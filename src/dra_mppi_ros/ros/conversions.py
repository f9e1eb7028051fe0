"""Generated (genpy) messages <-> core types.

Building messages is the one codec's (:class:`dra_mppi_ros.codec.MessageCodec`, here bound to genpy's classes:
``odometry``, ``agent_array``, ``prediction_array``, ``planner_status``, ``path`` ... are its methods), so a
message built here serialises to the same bytes as the rosbags message the headless runner records. This
module adds the read side: messages -> core types, with the checks a message from the network needs.

Needs genpy and the generated message classes (a sourced catkin workspace), not a running master.
Times are float seconds on the core side and ``genpy.Time`` on the message side.

Malformed incoming messages raise :class:`MessageError` (a ``ValueError``) naming the field.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Optional, Tuple

import genpy
import numpy as np
from geometry_msgs.msg import PoseArray, Quaternion, Twist
from nav_msgs.msg import Odometry, Path

from dra_mppi_ros.codec import (  # noqa: F401 - the read side of the codec, re-exported for the nodes
    MessageCodec,
    MessageError,
    _finite,
    agent_id,
    decode_agent_array,
)
from dra_mppi_ros.codec import decode_agent as agent_to_state  # noqa: F401
from dra_mppi_ros.msg import AgentArray, PredictionArray
from dra_mppi_ros.types import AgentSnapshot, MixturePrediction


def _genpy_class(name: str) -> Any:
    """``"geometry_msgs/Pose"`` -> the generated class ``geometry_msgs.msg.Pose``."""
    package, _, message = name.partition("/")
    return getattr(importlib.import_module(package + ".msg"), message)


#: The codec with genpy's classes; the module-level builders below are its methods.
CODEC = MessageCodec(_genpy_class, genpy.Time, lambda values: values.tolist())

# -- primitives ---------------------------------------------------------------------------------------
to_time = CODEC.time  # float seconds -> genpy.Time (rounded nanoseconds; negative times raise ValueError)
header = CODEC.header
yaw_quaternion = CODEC.yaw_quaternion
pose = CODEC.pose
twist = CODEC.twist
cmd_vel = CODEC.cmd_vel
string = CODEC.string
odometry = CODEC.odometry
transform = CODEC.transform
tf_message = CODEC.tf_message
agent = CODEC.agent
agent_array = CODEC.agent_array
pose_array = CODEC.pose_array
prediction_array = CODEC.prediction_array
planner_status = CODEC.planner_status
path = CODEC.path
reference_path = CODEC.reference_path


def to_seconds(stamp: genpy.Time) -> float:
    """``genpy.Time`` / ``rospy.Time`` -> float seconds."""
    return stamp.secs + 1e-9 * stamp.nsecs


def quaternion_yaw(q: Quaternion) -> float:
    """Yaw (rad) of a quaternion (rotation about z; roll and pitch ignored)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def twist_to_command(msg: Twist) -> Tuple[float, float]:
    """``(v, omega)`` of a cmd_vel Twist; non-finite values raise :class:`MessageError`."""
    v, w = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise MessageError("geometry_msgs/Twist: non-finite command (linear.x=%r, angular.z=%r)" % (v, w))
    return v, w


#: Prediction steps beyond this are refused before any array is allocated (20 steps is the paper's).
MAX_PREDICTION_STEPS = 10000


# -- robot ----------------------------------------------------------------------------------------------
def odometry_to_state(msg: Odometry) -> np.ndarray:
    """Odometry -> robot state [5] ``[x, y, yaw, v, omega]`` (v: body-frame forward speed)."""
    p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
    state = np.array([p.x, p.y, quaternion_yaw(q), tw.linear.x, tw.angular.z], dtype=float)
    return _finite(state, "nav_msgs/Odometry")


# -- pedestrians --------------------------------------------------------------------------------------
def agent_array_to_snapshot(msg: AgentArray) -> AgentSnapshot:
    """AgentArray -> AgentSnapshot (:func:`dra_mppi_ros.codec.decode_agent_array`, genpy's stamps)."""
    return decode_agent_array(msg, to_seconds(msg.header.stamp))


def pose_array_to_positions(msg: PoseArray) -> np.ndarray:
    """PoseArray -> positions [N, 2] (non-finite entries are kept: the tracker drops and counts them)."""
    return np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=float).reshape(-1, 2)


def labelled_detections(msg: AgentArray) -> Tuple[np.ndarray, np.ndarray]:
    """Labelled detections (AgentArray, e.g. motion capture) -> ids [N] int, positions [N, 2]."""
    ids = np.array([agent_id(a.id, "dra_mppi_ros/AgentArray") for a in msg.agents], dtype=np.int64)
    positions = np.array([[a.pose.position.x, a.pose.position.y] for a in msg.agents], dtype=float).reshape(-1, 2)
    return ids, positions


# -- predictions ------------------------------------------------------------------------------------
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
def path_to_points(msg: Path) -> np.ndarray:
    """nav_msgs/Path -> polyline [N, 2] (x, y of each pose)."""
    points = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=float).reshape(-1, 2)
    return _finite(points, "nav_msgs/Path")
