"""Scorer parameters (``config/scoring.yaml``) and their schema."""

from __future__ import annotations

import os
from typing import Any, Dict, Optional

from dra_mppi_ros.configuration import Field, Schema, load_validated

TOPICS_SCHEMA = Schema(
    {
        "scenario": Field("str", "/scenario", "std_msgs/String: the run's scenario YAML"),
        "odom": Field("str", "/odom", "nav_msgs/Odometry: the robot's actual pose"),
        "ground_truth": Field("str", "/pedestrians/ground_truth", "dra_mppi_ros/AgentArray: true pedestrians"),
        "predictions": Field("str", "/pedestrians/predictions", "dra_mppi_ros/PredictionArray, per control step"),
        "status": Field("str", "/planner/status", "dra_mppi_ros/PlannerStatus: compute time per step"),
    }
)

SCORING_SCHEMA = Schema(
    {
        "topics": TOPICS_SCHEMA,
        "personal_space": Field("float", 1.2, "time within this robot-pedestrian centre distance is reported (m)",
                                minimum=0.0),
        "cp_method": Field("str", "exact", "risk estimator of the a-posteriori CP (dra_mppi_ros.risk.METHODS)"),
        "cp_threshold": Field("float", 0.05, "risk level drawn on the CP box plots", minimum=0.0, maximum=1.0),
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
