"""MPPI planning: cost terms, the MPPI update, the DRA-MPPI and vanilla MPPI planners, their config.

Entry points: :func:`make_planner` (from a config mapping), :meth:`MppiPlanner.from_yaml`, and
:meth:`MppiPlanner.plan` once per control period (``set_reference_path``, ``set_boundary``, ``reset``,
``brake_command`` around it).

Choices beyond the paper (each a config switch; see ``config/planner.yaml``):

- ``sampling.shift_each_step``: the Halton set gets a seeded random shift every step. With one fixed set
  (the paper) the closed loop is a deterministic map whose fixed point depends on the seed: cruise speed
  1.8-2.1 m/s and a steady lateral offset up to 0.8 m across seeds in an empty corridor.
- ``cost.overspeed``: the samples may exceed ``v_max`` at a cost; the applied plan is always clamped.
  Clamping the samples makes those that speed up cheap (their excursion is cut off) and biased the cruise
  speed 0.15-0.3 m/s above ``v_ref``.
- the progress term is a shortfall ``max(s_ref - s_T, 0)`` against the arc length reached at ``v_ref``,
  and the speed term uses the speed along the path: a linear progress reward biases MPPI's softmin
  average above ``v_ref``, and plain ``|v|`` lets a boxed-in robot turn round instead of braking.
- ``mppi.fallback_to_best``: when the averaged plan crosses the CP threshold but the lowest-cost sample
  does not (samples passing an agent on both sides average through it, the paper's Remark), that sample
  is applied. ``mppi.beta_updates_per_step``: up to 5 temperature updates per step on the current costs.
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
