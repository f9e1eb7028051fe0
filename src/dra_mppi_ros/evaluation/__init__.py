"""Offline evaluation of run bags with rosbags alone (no rospy, no genpy): read, score, aggregate, plot.

- :mod:`.bag_reader`: :func:`read_run` -> :class:`RunRecording` (numpy arrays, header stamps), :func:`read_robot_run`
  -> :class:`RobotRecording` (no ``/scenario``, no ground truth); the high-rate topics are decoded by :mod:`.records`
  (straight from the bytes for the known definitions), predictions checked by :mod:`.predictions` (the planner's
  validity rule).
- :mod:`.metrics`: :func:`score_recording` -> :class:`RunScore` (definitions in its docstring); :mod:`.robot`:
  :func:`score_robot_recording` -> :class:`RobotScore`, the metrics of a robot bag.
- :mod:`.collision_probability`: the a-posteriori joint CP per control step.
- :mod:`.scoring`: :func:`score_bags` over many bags in worker processes, failures as error rows.
- :mod:`.aggregate`, :mod:`.tables`, :mod:`.plots`: Tables I/II (markdown, CSV) and box plots; :mod:`.targets`:
  the project's targets (thresholds in one table) checked per scenario (the campaign report's Targets).
- :mod:`.compare` (``scripts/compare_replays``): two planners' commands and CPs on the same recording.
- :mod:`.synthetic` writes bags with known content (``scripts/benchmark_scoring``: :mod:`dra_mppi_ros.bench.scoring`);
  :mod:`.paper_reference` holds the paper's figures, :mod:`.provenance` the commit and machine.

The command lines above it live in :mod:`dra_mppi_ros.experiments`: ``scripts/score_bags``
(:mod:`~dra_mppi_ros.experiments.score_bags`) and ``scripts/run_paper_experiments``
(:mod:`~dra_mppi_ros.experiments.campaign`).
"""

from __future__ import annotations

from dra_mppi_ros.evaluation.aggregate import GroupSummary, Statistic, summarize
from dra_mppi_ros.evaluation.bag_reader import RobotRecording, RunRecording, read_recording, read_robot_run, read_run
from dra_mppi_ros.evaluation.config import SCORING_SCHEMA, load_scoring_config
from dra_mppi_ros.evaluation.errors import (
    BagError,
    BagNotFoundError,
    CorruptBagError,
    InvalidMessageError,
    InvalidScenarioError,
    MissingScenarioError,
    MissingTopicError,
    ScoringFailure,
    TimeResetError,
    UnfinishedRecordingError,
    UnstampedError,
)
from dra_mppi_ros.evaluation.metrics import RunScore, score_recording
from dra_mppi_ros.evaluation.robot import RobotScore, score_robot_recording
from dra_mppi_ros.evaluation.scoring import find_bags, score_bag, score_bags

__all__ = [
    "BagError", "BagNotFoundError", "CorruptBagError", "InvalidMessageError", "InvalidScenarioError",
    "MissingScenarioError", "MissingTopicError", "ScoringFailure", "TimeResetError", "UnfinishedRecordingError",
    "UnstampedError", "GroupSummary", "RobotRecording", "RobotScore", "RunRecording", "RunScore",
    "SCORING_SCHEMA", "Statistic", "find_bags", "load_scoring_config", "read_recording", "read_robot_run", "read_run",
    "score_bag", "score_bags", "score_recording", "score_robot_recording", "summarize",
]
