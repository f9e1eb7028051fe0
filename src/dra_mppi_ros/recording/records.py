"""The read side of the bag format: the few fields the scorer needs from the high-rate messages, as plain
tuples ("records"); the write side is :mod:`.writer` (both over :mod:`dra_mppi_ros.codec`'s messages).

Two ways to a record, with identical results:

- from a message object deserialized by rosbags (any definition the bag declares): ``*_record(message)``;
- straight from the ROS 1 serialized bytes, for connections whose definition digest (MD5) is the one
  these decoders were written for: ``RAW_DECODERS[(msgtype, md5)](raw)``. This skips building tens of
  thousands of message objects per bag (the scorer's main cost); any other definition takes the first way.

Records (times in seconds from the header stamp):

- odometry: ``(stamp, x, y, qx, qy, qz, qw, vx)``
- agent array: ``(stamp, [(id, x, y, radius), ...])``
- prediction array: ``(stamp, [(id, radius, dt, steps, weights [N_m], means [N_m*T*2], covariances [N_m*T*4]),
  ...])`` with numpy float64 arrays.
"""

from __future__ import annotations

import struct
from typing import Any, Callable, Dict, List, Tuple

import numpy as np

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<II")
_F64X2 = struct.Struct("<2d")
_POSE_TWIST_X = struct.Struct("<7d")
_ID_LEN = struct.Struct("<QI")
_PRED_HEAD = struct.Struct("<QddII")  # id, radius, dt, steps, len(weights)

#: ROS 1 MD5 digests of the definitions the raw decoders follow (Noetic nav_msgs/Odometry; this package's
#: msg/AgentArray.msg and msg/PredictionArray.msg). ``test_evaluation_records`` checks them against the type
#: store and the two paths against each other.
ODOMETRY_MD5 = "cd5e73d190d741a2f92e81eda573aca7"
AGENT_ARRAY_MD5 = "8ac81d51a1ae60582d504228c4d8a1bc"
PREDICTION_ARRAY_MD5 = "69211cd1f81e9dbea4f19c0379daf335"


class RecordSizeError(ValueError):
    """The serialized message is shorter or longer than its definition implies."""


def _stamp(sec: int, nanosec: int) -> float:
    return float(sec) + 1e-9 * float(nanosec)


def header_stamp(header) -> float:
    """A deserialized std_msgs/Header's stamp in seconds."""
    return _stamp(header.stamp.sec, header.stamp.nanosec)


# ---- from deserialized messages ---------------------------------------------------------------------------

def odometry_record(m) -> Tuple[float, ...]:
    p = m.pose.pose
    q = p.orientation
    return (header_stamp(m.header), p.position.x, p.position.y, q.x, q.y, q.z, q.w, m.twist.twist.linear.x)


def agent_array_record(m) -> Tuple[float, List[Tuple[int, float, float, float]]]:
    return (header_stamp(m.header),
            [(int(a.id), a.pose.position.x, a.pose.position.y, a.radius) for a in m.agents])


def prediction_array_record(m) -> Tuple[float, List[Tuple[Any, ...]]]:
    return (header_stamp(m.header),
            [(int(p.id), p.radius, p.dt, int(p.steps), np.asarray(p.weights, dtype=float),
              np.asarray(p.means, dtype=float), np.asarray(p.covariances, dtype=float)) for p in m.predictions])


# ---- from ROS 1 serialized bytes ---------------------------------------------------------------------------

def _after_header(raw, offset: int = 0) -> Tuple[float, int]:
    """(stamp, offset after a std_msgs/Header: seq u32, stamp (u32, u32), frame_id string)."""
    sec, nanosec = _STAMP.unpack_from(raw, offset + 4)
    (length,) = _U32.unpack_from(raw, offset + 12)
    return _stamp(sec, nanosec), offset + 16 + length


def _check_end(raw, offset: int, what: str) -> None:
    if offset != len(raw):
        raise RecordSizeError("%s: %d bytes, the definition implies %d" % (what, len(raw), offset))


def odometry_raw(raw) -> Tuple[float, ...]:
    """nav_msgs/Odometry: header, child_frame_id, pose (7 f64) + covariance (36), twist (6) + covariance (36)."""
    stamp, offset = _after_header(raw)
    (length,) = _U32.unpack_from(raw, offset)
    offset += 4 + length
    x, y, _, qx, qy, qz, qw = _POSE_TWIST_X.unpack_from(raw, offset)
    (vx,) = struct.unpack_from("<d", raw, offset + 56 + 288)
    _check_end(raw, offset + 56 + 288 + 48 + 288, "nav_msgs/Odometry")
    return (stamp, x, y, qx, qy, qz, qw, vx)


def agent_array_raw(raw) -> Tuple[float, List[Tuple[int, float, float, float]]]:
    """dra_mppi_ros/AgentArray: header, Agent[] (id u64, type string, pose 7 f64, twist 6 f64, radius f64,
    position_covariance 4 f64, velocity_covariance 4 f64)."""
    stamp, offset = _after_header(raw)
    (count,) = _U32.unpack_from(raw, offset)
    offset += 4
    agents = []
    for _ in range(count):
        agent_id, length = _ID_LEN.unpack_from(raw, offset)
        offset += 12 + length
        x, y = _F64X2.unpack_from(raw, offset)
        (radius,) = struct.unpack_from("<d", raw, offset + 104)
        agents.append((agent_id, x, y, radius))
        offset += 176
    _check_end(raw, offset, "dra_mppi_ros/AgentArray")
    return stamp, agents


def prediction_array_raw(raw) -> Tuple[float, List[Tuple[Any, ...]]]:
    """dra_mppi_ros/PredictionArray: header, Prediction[] (id u64, radius f64, dt f64, steps u32,
    weights f64[], means f64[], covariances f64[])."""
    stamp, offset = _after_header(raw)
    (count,) = _U32.unpack_from(raw, offset)
    offset += 4
    predictions = []
    for _ in range(count):
        agent_id, radius, dt, steps, n_weights = _PRED_HEAD.unpack_from(raw, offset)
        offset += _PRED_HEAD.size
        weights = np.frombuffer(raw, dtype="<f8", count=n_weights, offset=offset)
        offset += 8 * n_weights
        (n_means,) = _U32.unpack_from(raw, offset)
        means = np.frombuffer(raw, dtype="<f8", count=n_means, offset=offset + 4)
        offset += 4 + 8 * n_means
        (n_covariances,) = _U32.unpack_from(raw, offset)
        covariances = np.frombuffer(raw, dtype="<f8", count=n_covariances, offset=offset + 4)
        offset += 4 + 8 * n_covariances
        predictions.append((agent_id, radius, dt, steps, weights.astype(float), means.astype(float),
                            covariances.astype(float)))
    _check_end(raw, offset, "dra_mppi_ros/PredictionArray")
    return stamp, predictions


#: (rosbags message type, definition MD5) -> decoder of the serialized bytes.
RAW_DECODERS: Dict[Tuple[str, str], Callable[[Any], Any]] = {
    ("nav_msgs/msg/Odometry", ODOMETRY_MD5): odometry_raw,
    ("dra_mppi_ros/msg/AgentArray", AGENT_ARRAY_MD5): agent_array_raw,
    ("dra_mppi_ros/msg/PredictionArray", PREDICTION_ARRAY_MD5): prediction_array_raw,
}

#: scorer role -> record of a deserialized message.
MESSAGE_RECORDS: Dict[str, Callable[[Any], Any]] = {
    "odom": odometry_record,
    "ground_truth": agent_array_record,
    "pedestrians": agent_array_record,
    "predictions": prediction_array_record,
}
