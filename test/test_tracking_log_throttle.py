"""The tracker's warnings go through Python logging, throttled: a bad detector at 20 Hz cannot flood the log."""

from __future__ import annotations

import logging

import numpy as np

from dra_mppi_ros.logging_utils import LogThrottle
from dra_mppi_ros.tracking import MultiTargetTracker

LOGGER_NAME = "dra_mppi_ros.tracking.tracker"


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def tracker_records(caplog):
    return [r for r in caplog.records if r.name == LOGGER_NAME]


def test_100_bad_detection_messages_give_two_lines_with_a_suppressed_count(caplog):
    tracker = MultiTargetTracker()
    clock = FakeClock()
    tracker.warnings.clock = clock
    with caplog.at_level(logging.WARNING, logger="dra_mppi_ros"):
        for k in range(100):  # 20 Hz for 5 s, each message with one NaN detection
            clock.now = 1000.0 + 0.05 * k
            tracker.update_unlabelled(0.05 * k, [[1.0, float("nan")], [2.0, 0.0]])
        clock.now = 1005.0  # 5 s after the first line: the next one goes out with the count
        tracker.update_unlabelled(5.0, [[np.inf, 0.0]])
    records = tracker_records(caplog)
    assert tracker.diagnostics["dropped_nonfinite"] == 101
    assert len(records) == 2
    assert all(r.levelno == logging.WARNING and "non-finite position" in r.getMessage() for r in records)
    assert "suppressed" not in records[0].getMessage()
    assert "(99 similar message(s) suppressed in the last 5 s)" in records[1].getMessage()


def test_real_clock_100_bad_messages_at_most_one_line_per_kind(caplog):
    tracker = MultiTargetTracker({"confirmation_hits": 1})
    with caplog.at_level(logging.WARNING, logger="dra_mppi_ros.tracking"):
        for k in range(100):
            tracker.update_unlabelled(0.05 * k, [[float("nan"), 0.0]])
            tracker.update_unlabelled(0.05 * k, [[0.0, 0.0]])  # same stamp again: out of order
    records = tracker_records(caplog)
    assert tracker.diagnostics["out_of_order"] == 100 and tracker.diagnostics["dropped_nonfinite"] == 100
    messages = sorted(r.getMessage() for r in records)
    assert len(messages) == 2
    assert "non-finite position" in messages[0] and "not newer" in messages[1]
    assert tracker.warnings.suppressed() == 198


def test_throttle_is_per_kind_and_per_instance(caplog):
    logger = logging.getLogger("dra_mppi_ros.test_throttle")
    clock = FakeClock()
    first, second = LogThrottle(logger, period=5.0, clock=clock), LogThrottle(logger, period=5.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="dra_mppi_ros.test_throttle"):
        assert first.warning("a", "a %d", 1) and first.log(logging.INFO, "b", "b %d", 1)
        assert not first.warning("a", "a %d", 2) and not first.warning("a", "a %d", 3)
        assert second.warning("a", "a %d", 4)  # another instance: its own state
        clock.now += 4.9
        assert not first.warning("a", "a %d", 5)
        assert first.suppressed("a") == 3 and first.suppressed("b") == 0
        clock.now += 0.1
        assert first.warning("a", "a %d", 6)
    assert [r.getMessage() for r in caplog.records if r.name == "dra_mppi_ros.test_throttle"] == [
        "a 1", "b 1", "a 4", "a 6 (3 similar message(s) suppressed in the last 5 s)",
    ]
    assert first.suppressed() == 0
