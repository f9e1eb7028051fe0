"""Write a run to a ROS 1 bag with the rosbags Writer, from core types (no ROS needed).

The ROS nodes publish the same messages and ``rosbag record`` writes them; this writer is what the headless
runner and tests use. Both build their messages with the one codec, :class:`dra_mppi_ros.codec.MessageCodec`:
here with the rosbags type store's classes (:class:`MessageFactory`), on the live path with genpy's
(:mod:`dra_mppi_ros.ros.conversions`).
"""

from __future__ import annotations

import os
from typing import Any, Dict, Iterable, Mapping, Optional, Sequence

import numpy as np
from rosbags.rosbag1 import Writer

from dra_mppi_ros.codec import MessageCodec, to_nanoseconds
from dra_mppi_ros.recording.packed import PackedCodec
from dra_mppi_ros.recording.topics import EVALUATION_TOPICS, TOPICS, rosbags_type
from dra_mppi_ros.recording.typestore import project_typestore
from dra_mppi_ros.types import AgentSnapshot, MixturePrediction


def _rosbags_name(name: str) -> str:
    """``"geometry_msgs/Pose"`` -> rosbags' ``"geometry_msgs/msg/Pose"``."""
    package, _, message = name.partition("/")
    return "%s/msg/%s" % (package, message)


class MessageFactory(MessageCodec):
    """The codec with rosbags message classes (from :func:`project_typestore` or ``typestore``)."""

    def __init__(self, typestore=None) -> None:
        self.store = typestore or project_typestore()
        self.T = self.store.types
        time_class = self.T["builtin_interfaces/msg/Time"]
        super().__init__(lambda name: self.T[_rosbags_name(name)],
                         lambda sec, nanosec: time_class(sec=sec, nanosec=nanosec),
                         lambda values: values.copy())  # the message owns its array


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
        # the same codec, building ROS 1 bytes (every topic, _record); a type store without field definitions
        # (rosbags releases before the Typestore API) keeps the object path
        self._packed = PackedCodec(self.store) if hasattr(self.store, "fielddefs") else None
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

    def write_serialised(self, topic: str, t: float, data: bytes) -> None:
        """Write a message already serialised (ROS 1 bytes of the topic's type) at ``t``."""
        self._writer.write(self._connections[topic][0], to_nanoseconds(t), data)

    def _record(self, topic: str, t: float, build: str, *args: Any) -> None:
        """Write the codec's message ``build(*args)`` (a :class:`MessageCodec` method) on ``topic`` at ``t``:
        built straight as ROS 1 bytes by the packed codec (recording/packed.py; the same bytes as
        ``write(topic, t, self.msgs.<build>(*args))``, in about half the time), or as rosbags objects where
        the type store has no field definitions."""
        if self._packed is None:
            self.write(topic, t, getattr(self.msgs, build)(*args))
        else:
            self.write_serialised(topic, t, getattr(self._packed, build)(*args))

    # Convenience wrappers, one per contract topic ------------------------------------------------
    def scenario(self, t: float, yaml_text: str) -> None:
        self._record("/scenario", t, "string", yaml_text)

    def odom(self, t: float, state: Sequence[float], frame_id: str = "odom") -> None:
        self._record("/odom", t, "odometry", t, state, frame_id)

    def cmd_vel(self, t: float, v: float, omega: float) -> None:
        self._record("/cmd_vel", t, "cmd_vel", v, omega)

    def agents(self, topic: str, snapshot: AgentSnapshot) -> None:
        self._record(topic, snapshot.stamp, "agent_array", snapshot)

    def detections(self, t: float, positions: np.ndarray, frame_id: str = "odom") -> None:
        self._record("/pedestrians/detections", t, "pose_array", t, positions, frame_id)

    def predictions(self, prediction: MixturePrediction, t: Optional[float] = None) -> None:
        self._record("/pedestrians/predictions", prediction.stamp if t is None else t, "prediction_array",
                     prediction)

    def status(self, t: float, fields: Mapping[str, Any], frame_id: str = "odom") -> None:
        self._record("/planner/status", t, "planner_status", t, fields, frame_id)

    def plan(self, t: float, states: np.ndarray, frame_id: str = "odom") -> None:
        self._record("/planner/plan", t, "path", t, states, frame_id)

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
