"""Planning: the planner protocol and registry, the MPPI core with its critics, DRA-MPPI and vanilla MPPI.

Entry points: :func:`make_planner` (from a config mapping; the planner named by ``planner``),
:func:`planner_from_yaml`, and ``plan(state, prediction, now)`` once per control period
(``set_reference_path``, ``set_boundary``, ``reset``, ``brake_command`` around it). A new planner is one
module plus one :func:`register_planner` line (:mod:`.registry`); DRA-MPPI and vanilla MPPI are the MPPI
core (:mod:`.planner`) with two critic lists (:mod:`.critics`, :data:`MPPI_VARIANTS`).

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
- ``mppi.iterations`` (default 1, the paper): more MPPI iterations per control step, each sampling around the
  previous one's weighted average. 2 at K = 1000 plans 0.4-1.1 s faster runs at 1.6 x the compute, and
  2 x K = 500 is less safe than 1 x K = 1000 (docs/results/sweep.md, round 7).
"""

from __future__ import annotations

from dra_mppi_ros.planning.config import PLANNER_SCHEMA, merge_config, validate_planner_config
from dra_mppi_ros.planning.device import resolve_device
from dra_mppi_ros.planning.planner import MppiPlanner
from dra_mppi_ros.planning.protocol import Planner
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.planning.registry import (
    MPPI_VARIANTS,
    PLANNERS,
    estimator_name_for,
    make_planner,
    planner_from_yaml,
    planner_names,
    register_planner,
)
from dra_mppi_ros.planning.result import (
    STATUS_BRAKING,
    STATUS_ERROR,
    STATUS_GOAL_REACHED,
    STATUS_OK,
    PlanDiagnostics,
    PlanResult,
)

__all__ = [
    "MPPI_VARIANTS",
    "PLANNER_SCHEMA",
    "PLANNERS",
    "MppiPlanner",
    "Planner",
    "PlanDiagnostics",
    "PlanResult",
    "ReferencePath",
    "STATUS_BRAKING",
    "STATUS_ERROR",
    "STATUS_GOAL_REACHED",
    "STATUS_OK",
    "estimator_name_for",
    "make_planner",
    "merge_config",
    "planner_from_yaml",
    "planner_names",
    "register_planner",
    "resolve_device",
    "validate_planner_config",
]
