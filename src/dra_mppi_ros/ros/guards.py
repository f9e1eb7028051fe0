"""What keeps a node alive and honest: timers that survive clock jumps and exceptions, core log lines on
rosout, and tf2 lookups that bring inputs into the planning frame or say why they cannot.

- :func:`safe_timer`: a ``rospy.Timer`` with ``reset=True`` (Noetic's default raises
  ``ROSTimeMovedBackwardsException`` on a backwards ``/clock`` jump and its thread dies silently)
  whose callback can never end the thread: an exception is logged (throttled) and the next period
  runs as usual.
- :func:`bridge_core_logging`: the core's Python loggers (``dra_mppi_ros.*``, which know nothing of
  ROS) reach rosout at their level.
- :class:`FrameResolver`: the :class:`~dra_mppi_ros.frames.Pose2D` of a message's frame in the planning
  frame at the message's stamp, from a tf2 buffer; :class:`FrameError` names what is missing.
"""

from __future__ import annotations

import logging
import math
import traceback
from typing import Any, Callable, Optional

import rospy

from dra_mppi_ros.frames import Pose2D


def safe_timer(period: float, callback: Callable[[Any], None], what: str) -> rospy.Timer:
    """``rospy.Timer(period s, callback, reset=True)``; exceptions of ``callback`` are logged, not fatal."""

    def guarded(event: Any) -> None:
        try:
            callback(event)
        except Exception as exc:  # noqa: BLE001 - the timer thread must outlive any one callback
            rospy.logerr_throttle(5.0, "%s: %s failed: %s: %s\n%s" % (
                rospy.get_name(), what, type(exc).__name__, exc, traceback.format_exc()))

    return rospy.Timer(rospy.Duration(period), guarded, reset=True)


class _RosoutHandler(logging.Handler):
    """Forwards records of the core's loggers to rospy's log functions (and so to rosout)."""

    _LEVELS = ((logging.ERROR, "logerr"), (logging.WARNING, "logwarn"), (logging.INFO, "loginfo"),
               (logging.NOTSET, "logdebug"))

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = "%s: %s" % (rospy.get_name(), record.getMessage())
            for level, name in self._LEVELS:
                if record.levelno >= level:
                    getattr(rospy, name)(text)
                    return
        except Exception:  # noqa: BLE001 - logging must never raise into the caller
            self.handleError(record)


def bridge_core_logging(level: int = logging.INFO) -> None:
    """Send the ``dra_mppi_ros`` loggers' records at ``level`` and above to rosout (idempotent)."""
    logger = logging.getLogger("dra_mppi_ros")
    if not any(isinstance(h, _RosoutHandler) for h in logger.handlers):
        logger.addHandler(_RosoutHandler())
    logger.setLevel(level)
    logger.propagate = False


#: tf2's C++ core (tf2_py 0.7.6) aborts the process, not raises, on stamps from 2^31 s (2038) on.
_MAX_STAMP = 2147483647.0


class FrameError(ValueError):
    """A frame cannot be brought into the planning frame; the text says which and why."""


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class FrameResolver:
    """Poses of message frames in ``target_frame`` from a tf2 buffer.

    ``buffer``: a ``tf2_ros.Buffer`` or ``BufferCore`` (default: with ``listen`` a ``Buffer`` fed by a
    ``TransformListener``, which needs a running node; without, an empty ``BufferCore`` that the caller
    fills with ``set_transform``). Messages already in ``target_frame`` need no transform. An empty
    ``frame_id`` is refused: data whose frame is unknown is never planned with.
    """

    def __init__(self, target_frame: str, buffer: Optional[Any] = None, listen: bool = True):
        import tf2_ros

        self.target_frame = target_frame
        self._listener = None
        if buffer is None and listen:
            buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
            self._listener = tf2_ros.TransformListener(buffer)
        elif buffer is None:
            buffer = tf2_ros.BufferCore(rospy.Duration(10.0))
        self.buffer = buffer
        self._errors = (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException,
                        tf2_ros.InvalidArgumentException)

    def pose(self, frame_id: str, stamp: float) -> Pose2D:
        """Pose of ``frame_id`` in the target frame at ``stamp`` (s); raises :class:`FrameError`."""
        if frame_id == self.target_frame:
            return Pose2D()
        if not frame_id:
            raise FrameError("frame_id is empty (planning frame %r)" % self.target_frame)
        if "\x00" in frame_id:
            raise FrameError("frame_id %r holds a NUL character" % frame_id)
        if not (math.isfinite(stamp) and 0.0 <= stamp < _MAX_STAMP):  # tf2 would abort the process
            raise FrameError("stamp %r s is outside ROS time's range" % (stamp,))
        try:
            time = rospy.Time.from_sec(max(float(stamp), 0.0))
            lookup = getattr(self.buffer, "lookup_transform_core", None) or self.buffer.lookup_transform
            tf = lookup(self.target_frame, frame_id, time)
        except self._errors as exc:
            raise FrameError("no transform %s -> %s at %.3f s: %s" % (frame_id, self.target_frame, stamp,
                                                                        str(exc).strip())) from None
        t, q = tf.transform.translation, tf.transform.rotation
        return Pose2D(float(t.x), float(t.y), _yaw(q))
