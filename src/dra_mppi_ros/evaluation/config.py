"""Scorer parameters: :data:`SCORING_SCHEMA` (``config/scoring.yaml``: its rendering, scripts/write_configs)."""

from __future__ import annotations

import os
from typing import Any, Dict, Optional

from dra_mppi_ros.configuration import Field, Schema, load_validated

TOPICS_SCHEMA = Schema(
    {
        "scenario": Field("str", "/scenario", "std_msgs/String: the run's scenario YAML"),
        "odom": Field("str", "/odom", "nav_msgs/Odometry: the robot's actual pose (ground truth in simulation)"),
        "ground_truth": Field("str", "/pedestrians/ground_truth",
                              "dra_mppi_ros/AgentArray: the pedestrians' true positions"),
        "predictions": Field("str", "/pedestrians/predictions", "dra_mppi_ros/PredictionArray, per control step"),
        "status": Field("str", "/planner/status", "dra_mppi_ros/PlannerStatus: compute time per step"),
        "tracked": Field("str", "/pedestrians/tracked", "dra_mppi_ros/AgentArray: robot bags' pedestrians (tracker)"),
        "reference_path": Field("str", "/reference_path",
                                "nav_msgs/Path: robot bags' goal (its last point; optional)"),
        "goal": Field("str", "/move_base_simple/goal",
                      "geometry_msgs/PoseStamped: robot bags' goal without a path (optional)"),
        "plan": Field("str", "/planner/plan",
                      "nav_msgs/Path: the planned trajectory per step (compare_replays: its CP)"),
    },
    doc="Topic names in the bag (the topic contract's defaults; remappable).",
)

ROBOT_SCHEMA = Schema(
    {
        "pedestrians": Field("str", "", "dra_mppi_ros/AgentArray topic of the pedestrians (e.g. motion capture); "
                                        "empty: topics.tracked"),
        "robot_radius": Field("float", 0.3, "robot radius (m) of bags without /scenario (a /scenario in the bag "
                                            "wins)", minimum=0.0),
        "pedestrian_radius": Field("float", 0.3, "pedestrian radius (m) where the bag has none (radius 0)",
                                   minimum=0.0),
        "goal_tolerance": Field("float", 0.5, "the goal is reached within this distance of it (m)", minimum=0.0),
        "stop_reasons": Field("int", 3, "most frequent braking/error reasons reported per bag", minimum=0),
    },
    doc="Bags without /scenario (recorded on a robot): score_bags --robot.",
)

SCORING_SCHEMA = Schema(
    {
        "topics": TOPICS_SCHEMA,
        "personal_space": Field("float", 1.2, "time within this robot-pedestrian centre distance is reported (m), "
                                "proxemics' personal zone",
                                minimum=0.0),
        "cp_method": Field("str", "exact", "risk estimator of the a-posteriori CP (dra_mppi_ros.risk.METHODS)"),
        "cp_threshold": Field("float", 0.05, "risk level sigma: CP box plots, robot bags' time above it (paper: 0.05)",
                              minimum=0.0, maximum=1.0),
        "robot": ROBOT_SCHEMA,
    }
)


def default_config_path() -> str:
    """``config/scoring.yaml`` of the source tree (may not exist in an install)."""
    here = os.path.dirname(os.path.realpath(__file__))
    return os.path.normpath(os.path.join(here, "..", "..", "..", "config", "scoring.yaml"))


def load_scoring_config(path: Optional[str] = None) -> Dict[str, Any]:
    """The validated scorer configuration: ``path``, else ``config/scoring.yaml`` if present, else defaults."""
    if path is None:
        path = default_config_path()
        if not os.path.isfile(path):
            return SCORING_SCHEMA.defaults()
    return load_validated(path, SCORING_SCHEMA)
