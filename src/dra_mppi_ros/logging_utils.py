"""Logging helpers for the core: a throttle so that bad input at sensor rate cannot flood the log.

The core logs through Python :mod:`logging` (loggers under ``dra_mppi_ros``); the ROS nodes forward
those records to rosout. A :class:`LogThrottle` lets through at most one record per *kind* (a short
key such as ``"nonfinite_detections"``) per ``period`` seconds and counts the repeats it holds back;
the next record of that kind that gets through says how many were suppressed::

    throttle = LogThrottle(logging.getLogger(__name__), period=5.0)
    throttle.warning("nonfinite", "dropped %d detection(s) with a non-finite position", n)
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Dict, Optional


class LogThrottle:
    """At most one record per kind per ``period`` s (of ``clock``, monotonic wall time by default).

    Each instance keeps its own state, so two trackers throttle independently. ``clock`` is a public
    attribute (a callable returning seconds) so that tests can drive time.
    """

    def __init__(self, logger: logging.Logger, period: float = 5.0,
                 clock: Optional[Callable[[], float]] = None) -> None:
        if not period >= 0.0:
            raise ValueError("LogThrottle: period must be >= 0 s, got %r" % (period,))
        self.logger = logger
        self.period = float(period)
        self.clock: Callable[[], float] = clock if clock is not None else time.monotonic
        self._last: Dict[str, float] = {}
        self._suppressed: Dict[str, int] = {}

    def log(self, level: int, kind: str, msg: str, *args: Any) -> bool:
        """Log ``msg % args`` at ``level`` unless a record of ``kind`` went out less than ``period`` ago
        (then count it as suppressed). Returns whether the record went out."""
        if not self.logger.isEnabledFor(level):
            return False
        now = self.clock()
        last = self._last.get(kind)
        if last is not None and now - last < self.period:
            self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
            return False
        self._last[kind] = now
        suppressed = self._suppressed.pop(kind, 0)
        if suppressed:
            msg = "%s (%d similar message(s) suppressed in the last %.3g s)" % (msg, suppressed, now - last)
        self.logger.log(level, msg, *args)
        return True

    def warning(self, kind: str, msg: str, *args: Any) -> bool:
        return self.log(logging.WARNING, kind, msg, *args)

    def suppressed(self, kind: Optional[str] = None) -> int:
        """Repeats held back since the last record of ``kind`` that went out (all kinds when None)."""
        if kind is None:
            return sum(self._suppressed.values())
        return self._suppressed.get(kind, 0)
