"""Why a bag could not be scored: one error class per failure kind, each naming the file and the cause.

The scorer turns every :class:`BagError` into an error row (file, kind, message) and goes on with the
other bags; anything else raised while scoring is a bug and is reported as :class:`ScoringFailure`.
"""

from __future__ import annotations


class BagError(Exception):
    """A bag that cannot be scored. ``str(error)`` is ``"<path>: <cause>"``."""

    kind = "bag_error"

    def __init__(self, path: str, cause: str) -> None:
        super().__init__("%s: %s" % (path, cause))
        self.path = path
        self.cause = cause

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.path, self.cause))


class BagNotFoundError(BagError):
    """The path does not exist or is not a readable file."""

    kind = "not_found"


class CorruptBagError(BagError):
    """rosbags cannot read the file: truncated (e.g. a killed ``rosbag record``), not a bag, or damaged."""

    kind = "corrupt"


class MissingScenarioError(BagError):
    """The bag has no ``/scenario`` message, so it is not self-describing."""

    kind = "no_scenario"


class InvalidScenarioError(BagError):
    """``/scenario`` holds YAML that does not validate against the scenario schema."""

    kind = "invalid_scenario"


class MissingTopicError(BagError):
    """A topic the scorer needs is absent or holds no messages."""

    kind = "missing_topic"


class InvalidMessageError(BagError):
    """A message holds values the scorer cannot use (non-finite positions, inconsistent array sizes)."""

    kind = "invalid_message"


class UnfinishedRecordingError(BagError):
    """A ``*.bag.active`` file: a recording still being written, or one whose recorder was killed (``rosbag
    record`` and :class:`~dra_mppi_ros.recording.RunRecorder` rename it to ``*.bag`` when they close it)."""

    kind = "unfinished"


class UnstampedError(BagError):
    """Every header stamp of a needed topic is zero: its publisher never stamped the messages, so the run has
    no time axis."""

    kind = "unstamped"


class TimeResetError(BagError):
    """The header stamps of a needed topic go backwards in recording order (a mid-bag clock reset, e.g. the
    simulator restarted while ``rosbag record`` kept recording): two runs' data would be mixed."""

    kind = "time_reset"


class ScoringFailure(BagError):
    """An unexpected exception while scoring (a scorer bug); the message holds its type and text."""

    kind = "scoring_failure"


ERROR_KINDS = tuple(
    cls.kind
    for cls in (
        BagNotFoundError, CorruptBagError, MissingScenarioError, InvalidScenarioError,
        MissingTopicError, InvalidMessageError, UnfinishedRecordingError, UnstampedError, TimeResetError,
        ScoringFailure,
    )
)
