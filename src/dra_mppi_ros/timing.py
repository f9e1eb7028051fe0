"""Time rules for inputs: future stamps, staleness, clock jumps. One mechanism for every node.

ROS-free (times are float seconds of whichever clock the caller runs on, ROS time in the nodes) so
that the rules are tested without a master.

- :class:`StampPolicy` decides whether a message stamped ``stamp`` and received at ``now`` may be
  adopted (not stamped more than ``future_tolerance`` ahead of the clock) and how old a held input
  is: the worse of its stamp's age and the time since it was received, so a stamp slightly ahead of
  the clock never makes an input look fresh for longer than it really is.
- :class:`ClockMonitor` notices the clock moving backwards (a simulation reset, ``rosbag play -l
  --clock``), so that a node can drop every time-dependent state and start afresh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Generic, Optional, TypeVar

T = TypeVar("T")

#: Default tolerance (s) of a stamp ahead of the receiving node's clock.
FUTURE_TOLERANCE = 0.2


@dataclass(frozen=True)
class Stamped(Generic[T]):
    """An adopted input: ``value`` stamped ``stamp`` (s), received at ``received`` (s, the node's clock)."""

    value: T
    stamp: float
    received: float


@dataclass(frozen=True)
class StampPolicy:
    """``stale_timeout`` (s): an input this old is stale; ``future_tolerance`` (s): how far a stamp may lead."""

    stale_timeout: float
    future_tolerance: float = FUTURE_TOLERANCE

    def rejection(self, stamp: float, now: float) -> Optional[str]:
        """Why a message stamped ``stamp`` must not be adopted at ``now`` (``"stamped 2.00 s in the
        future ..."``); None when it may."""
        if not math.isfinite(stamp):
            return "stamp not finite (%r)" % (stamp,)
        if stamp > now + self.future_tolerance:
            return "stamped %.2f s in the future (tolerance %.2f s)" % (stamp - now, self.future_tolerance)
        return None

    @staticmethod
    def age(item: Stamped, now: float) -> float:
        """The worse of ``now - stamp`` and ``now - received`` (never negative for a just-received input)."""
        return max(now - item.stamp, now - item.received)

    def staleness(self, what: str, item: Optional[Stamped], now: float) -> Optional[str]:
        """``"odometry stale (0.61 s old)"`` when ``item`` is ``stale_timeout`` old; None when fresh."""
        if item is None:
            return None
        age = self.age(item, now)
        if age >= self.stale_timeout:
            return "%s stale (%.2f s old)" % (what, age)
        return None


class ClockMonitor:
    """Detects the clock moving backwards by more than ``tolerance`` seconds between two readings."""

    def __init__(self, tolerance: float = 1e-3):
        self.tolerance = float(tolerance)
        self.last: Optional[float] = None
        self.jumps = 0

    def jumped(self, now: float) -> bool:
        """Record ``now``; True when it is earlier than the previous reading (a backwards jump)."""
        last, self.last = self.last, now
        if last is not None and now < last - self.tolerance:
            self.jumps += 1
            return True
        return False


class InputSlot(Generic[T]):
    """The latest adopted value of one input (``what``: "odometry", "predictions") and why the last
    message was refused, if it was; :meth:`problem` says why a node must not act on it now.

    Not thread-safe: the node holds its lock around every call.
    """

    def __init__(self, what: str, policy: StampPolicy):
        self.what = what
        self.policy = policy
        self.item: Optional[Stamped[T]] = None
        self.rejected: Optional[str] = None

    def offer(self, value: T, stamp: float, now: float) -> Optional[str]:
        """Adopt ``value`` stamped ``stamp``, received at ``now``; returns the rejection reason instead
        (the held value is kept and ages) when the stamp is not acceptable."""
        reason = self.policy.rejection(stamp, now)
        if reason is not None:
            self.rejected = "%s rejected: %s" % (self.what, reason)
            return self.rejected
        self.item, self.rejected = Stamped(value, float(stamp), float(now)), None
        return None

    def refuse(self, reason: str, discard: bool = True) -> str:
        """Record a message refused for its content; ``discard``: drop the held value as well (the newest
        message says the input is broken, so the older one must not be used either)."""
        self.rejected = "%s rejected: %s" % (self.what, reason)
        if discard:
            self.item = None
        return self.rejected

    def clear(self) -> None:
        self.item, self.rejected = None, None

    def age(self, now: float) -> Optional[float]:
        return None if self.item is None else self.policy.age(self.item, now)

    def problem(self, now: float) -> Optional[str]:
        """None when a fresh value is held; else the reason (waiting, stale, or why it was rejected)."""
        if self.item is None:
            return self.rejected or "waiting for %s" % self.what
        stale = self.policy.staleness(self.what, self.item, now)
        if stale is not None and self.rejected is not None:
            return "%s; %s" % (self.rejected, stale)
        return stale
