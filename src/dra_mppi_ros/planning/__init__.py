"""MPPI planning: cost terms, the MPPI update, the DRA-MPPI and vanilla MPPI planners, their config.

Entry points: :func:`make_planner` (from a config mapping), :meth:`MppiPlanner.from_yaml`, and
:meth:`MppiPlanner.plan` once per control period.
"""

from __future__ import annotations

from dra_mppi_ros.planning.config import PLANNER_SCHEMA, merge_config, validate_planner_config
from dra_mppi_ros.planning.planner import (
    PLANNERS,
    DraMppiPlanner,
    MppiPlanner,
    VanillaMppiPlanner,
    make_planner,
    resolve_device,
)
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.planning.result import (
    STATUS_BRAKING,
    STATUS_ERROR,
    STATUS_GOAL_REACHED,
    STATUS_OK,
    PlanDiagnostics,
    PlanResult,
)

__all__ = [
    "PLANNER_SCHEMA",
    "PLANNERS",
    "DraMppiPlanner",
    "MppiPlanner",
    "PlanDiagnostics",
    "PlanResult",
    "ReferencePath",
    "STATUS_BRAKING",
    "STATUS_ERROR",
    "STATUS_GOAL_REACHED",
    "STATUS_OK",
    "VanillaMppiPlanner",
    "make_planner",
    "merge_config",
    "resolve_device",
    "validate_planner_config",
]
