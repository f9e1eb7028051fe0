"""What every planner offers the runner, the nodes and the scorer (:func:`~.registry.register_planner`)."""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np

try:  # Python 3.8 has typing.Protocol
    from typing import Protocol
except ImportError:  # pragma: no cover - older interpreters
    Protocol = object  # type: ignore[assignment,misc]

from dra_mppi_ros.planning.result import PlanResult
from dra_mppi_ros.types import MixturePrediction


class Planner(Protocol):
    """A planner for the robot: one :meth:`plan` per control period.

    Attributes: ``name`` (its registry name), ``estimator_name`` (risk estimator, "" if none), ``horizon`` (T),
    ``dt`` [s], ``num_samples`` (0 if it samples nothing), ``device``, ``config`` (the validated planner
    config), ``path`` (the reference path or None), ``goal_tolerance`` [m], ``robot_radius`` [m].
    """

    name: str
    estimator_name: str
    horizon: int
    dt: float
    num_samples: int
    config: Dict[str, Any]
    goal_tolerance: float
    robot_radius: float

    def plan(self, state: Sequence[float], prediction: Optional[MixturePrediction] = None,
             now: float = 0.0) -> PlanResult:
        """Plan from ``state`` [5] = [x, y, psi, v, omega] given ``prediction`` made at or before ``now`` [s].
        Must apply :func:`dra_mppi_ros.validity.check_prediction` and never raise on bad predictions."""

    def set_reference_path(self, points: Sequence[Sequence[float]], goal: Optional[Sequence[float]] = None) -> None:
        """Reference polyline [P, 2] and goal [2] in the planning frame."""

    def set_boundary(self, y_min: Optional[float] = None, y_max: Optional[float] = None,
                     segments: Sequence[Sequence[float]] = (), margin: Optional[float] = None) -> None:
        """Static walls."""

    def reset(self) -> None:
        """Forget the warm start and per-run state."""

    def brake_command(self, state: Sequence[float]) -> np.ndarray:
        """Velocity set-point [2] after one step of braking."""

    def live_values(self) -> Dict[str, Any]:
        """Live-tunable values (see :class:`~.tuning.LiveTuning`)."""

    def retune(self, changes: Mapping[str, Any]) -> Dict[str, Any]:
        """Apply live changes (raising ``ConfigError`` when rejected)."""
