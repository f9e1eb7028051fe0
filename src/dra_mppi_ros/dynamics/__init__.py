"""Robot models: the second-order unicycle used by the planner and by the simulator."""

from __future__ import annotations

from dra_mppi_ros.dynamics.unicycle import UNICYCLE_SCHEMA, Trajectories, UnicycleLimits, UnicycleModel

__all__ = ["UNICYCLE_SCHEMA", "Trajectories", "UnicycleLimits", "UnicycleModel"]
