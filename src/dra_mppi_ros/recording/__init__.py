"""One record format: every run (ROS or headless) ends as a ROS 1 bag with the same topics and types.

- :mod:`.topics`: the topic contract (names, message types, rates).
- :mod:`.typestore`: a rosbags type store holding ROS Noetic's types plus this package's ``msg/``.
- :mod:`.writer`: :class:`RunRecorder`, writing core types to a bag with the rosbags Writer (no ROS);
- :mod:`.records`: the read side, the few fields the scorer needs as plain tuples (raw decoders for speed).
"""

from dra_mppi_ros.recording.topics import EVALUATION_TOPICS, TOPICS, TopicSpec
from dra_mppi_ros.recording.typestore import msg_directory, project_typestore
from dra_mppi_ros.recording.writer import RunRecorder

__all__ = ["EVALUATION_TOPICS", "TOPICS", "TopicSpec", "msg_directory", "project_typestore", "RunRecorder"]
