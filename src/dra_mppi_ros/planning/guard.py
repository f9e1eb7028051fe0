"""The part of a planning step every planner shares: inputs checked, the cases that stop the robot, the agents.

:meth:`GuardedPlanner.plan` checks the state and ``now`` (:func:`dra_mppi_ros.types.check_plan_inputs`),
then: no reference path -> brake; goal reached -> stop; predictions older than
``agents.max_prediction_age`` -> brake; a prediction the one validity rule
(:func:`dra_mppi_ros.validity.check_prediction`) finds unsafe -> brake with the reason; otherwise the
repaired prediction's agents are aligned to the plan's steps (:func:`~.agents.prepare_agents`) and the
planner's own step runs (:meth:`GuardedPlanner._planned`); dropped agents are named in the reason of an
``ok`` result. The MPPI core (:mod:`.planner`) and the baselines (:mod:`.baseline`) are both this.
"""

from __future__ import annotations

import abc
import time
from typing import Optional, Sequence

import numpy as np

from dra_mppi_ros.planning.agents import PlanningAgents, empty_agents, prepare_agents
from dra_mppi_ros.planning.reference import ReferencePath
from dra_mppi_ros.planning.result import STATUS_BRAKING, STATUS_GOAL_REACHED, STATUS_OK, PlanResult
from dra_mppi_ros.planning.tuning import LiveTuning
from dra_mppi_ros.types import MixturePrediction, check_plan_inputs, check_state
from dra_mppi_ros.validity import DROPPED, UNSAFE, check_prediction, report_repairs


class GuardedPlanner(LiveTuning, abc.ABC):
    """A planner whose :meth:`plan` is the shared guard around its own :meth:`_planned` (module docstring).

    Subclasses set ``config``, ``horizon``, ``dt``, ``device``, ``dtype``, ``model``, ``robot_radius``,
    ``goal_tolerance``, ``path`` and ``_reach`` (the relevance radius of agents) before planning.
    """

    path: Optional[ReferencePath]
    #: The time of the step being planned (:meth:`plan`'s ``now``), for planners that keep a history of their steps
    #: (MppiPlanner's stall detection).
    now: float = 0.0

    def plan(self, state: Sequence[float], prediction: Optional[MixturePrediction] = None,
             now: float = 0.0) -> PlanResult:
        """Plan from ``state`` [5] = [x, y, psi, v, omega] given the agents' ``prediction`` at time ``now`` [s]."""
        start = time.perf_counter()
        state, now = check_plan_inputs(state, prediction, now)
        self.now = now
        result = self._guarded(state, prediction, now, start)
        result.diagnostics.stamp = now
        return result

    def _guarded(self, state: np.ndarray, prediction: Optional[MixturePrediction], now: float,
                 start: float) -> PlanResult:
        if self.path is None:
            return self._stopped(state, STATUS_BRAKING, "no reference path", start, True)
        remaining = self.path.remaining(state[:2])
        if remaining <= self.goal_tolerance:
            return self._stopped(state, STATUS_GOAL_REACHED, "goal reached (%.2f m left)" % remaining, start, False)
        max_age, checked = self.config["agents"]["max_prediction_age"], None
        if prediction is not None:
            age = now - float(prediction.stamp)
            if max_age is not None and age > max_age:
                return self._stopped(state, STATUS_BRAKING, "predictions stale (%.2f s old)" % age, start, True,
                                     empty_agents(self.horizon, self.device, self.dtype, age=age))
            checked = check_prediction(prediction)  # the one validity rule (dra_mppi_ros.validity)
            if not checked.safe:
                return self._stopped(state, STATUS_BRAKING, "prediction invalid: " + checked.summary(UNSAFE), start,
                                     True, empty_agents(self.horizon, self.device, self.dtype,
                                                        dropped=checked.num_dropped, age=age))
            report_repairs(checked)
            prediction = checked.prediction
        agents = prepare_agents(prediction, now, self.dt, self.horizon, state[:2], self.robot_radius, self._reach,
                                self.config["agents"]["covariance_floor"], self.device, self.dtype,
                                dropped=checked.num_dropped if checked is not None else 0)
        result = self._planned(state, agents, start)
        if checked is not None and checked.dropped and result.diagnostics.status == STATUS_OK:
            result.diagnostics.reason += "; dropped %d invalid agent(s): %s" % (checked.num_dropped,
                                                                                  checked.summary(DROPPED))
        return result

    @abc.abstractmethod
    def _planned(self, state: np.ndarray, agents: PlanningAgents, start: float) -> PlanResult:
        """The planner's own step from a checked state [5] and the prepared agents; ``start``: the step's
        ``time.perf_counter()`` (for ``compute_time``)."""

    @abc.abstractmethod
    def _stopped(self, state: np.ndarray, status: str, reason: str, start: float, brake: bool,
                 agents: Optional[PlanningAgents] = None) -> PlanResult:
        """A result that stops the robot: command zero (``brake=False``) or one braking step."""

    def set_reference_path(self, points: Sequence[Sequence[float]], goal: Optional[Sequence[float]] = None) -> None:
        """Reference polyline ``[P, 2]`` (P >= 2) and the goal ``[2]`` on it (default: its last point)."""
        self.path = ReferencePath(points, goal, device=self.device, dtype=self.dtype)

    def brake_command(self, state: Sequence[float]) -> np.ndarray:
        """Velocity set-point [2] after one step of braking towards zero at the largest deceleration."""
        return self.model.brake_command(check_state(state), self.dt)
