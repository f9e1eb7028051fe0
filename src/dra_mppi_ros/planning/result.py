"""What one planner step returns: the command, the plan, the best samples and diagnostics."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Dict, Optional

import numpy as np

from dra_mppi_ros.types import StatusCode

#: Status values of the diagnostics (:class:`~dra_mppi_ros.types.StatusCode` labels).
STATUS_OK = StatusCode.OK.label
STATUS_BRAKING = StatusCode.BRAKING.label
STATUS_ERROR = StatusCode.ERROR.label
STATUS_GOAL_REACHED = StatusCode.GOAL_REACHED.label


@dataclass
class PlanDiagnostics:
    """Diagnostics of one step (mirrors ``PlannerStatus.msg``).

    ``cp_first`` / ``cp_max``: joint CP of the applied plan at its first step / over the horizon; -1 when
    not computed (``vanilla_mppi``, or no plan). ``steps_over_threshold``: plan steps with CP > sigma.
    ``samples_over_threshold``: rollouts with CP > sigma at any step (``vanilla_mppi``: rollouts that
    overlap a mean predicted agent). ``prediction_age`` [s]: negative when no prediction was used.
    """

    planner: str
    estimator: str
    status: str = STATUS_OK
    reason: str = "ok"
    compute_time: float = 0.0
    beta: float = 0.0
    eta: float = 0.0
    min_cost: float = 0.0
    cp_first: float = -1.0
    cp_max: float = -1.0
    steps_over_threshold: int = 0
    samples_over_threshold: int = 0
    num_samples: int = 0
    num_agents: int = 0
    dropped_agents: int = 0
    ignored_agents: int = 0
    prediction_age: float = -1.0
    stamp: float = 0.0
    #: planner-specific diagnostics (e.g. sh_mpc: solver status, iterations, slack, fallback); not in the message
    extra: Dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> Dict[str, Any]:
        return asdict(self)


@dataclass
class PlanResult:
    """One planner step.

    - ``command`` [2]: velocity set-point (v m/s, omega rad/s) reached after one step of the plan
    - ``controls`` [T, 2]: the plan U* (accelerations a, alpha)
    - ``states`` [T+1, 5]: the plan rolled out from the current state (row 0 is that state)
    - ``cp`` [T]: joint CP of the plan per step (None when not computed)
    - ``top_states`` [n, T+1, 5], ``top_costs`` [n]: the lowest-cost rollouts, best first
    """

    command: np.ndarray
    controls: np.ndarray
    states: np.ndarray
    top_states: np.ndarray
    top_costs: np.ndarray
    diagnostics: PlanDiagnostics
    cp: Optional[np.ndarray] = None

    @property
    def status(self) -> str:
        return self.diagnostics.status


def braking_result(model, state: np.ndarray, horizon: int, dt: float, brake: bool,
                   diagnostics: PlanDiagnostics) -> PlanResult:
    """A result that stops the robot: the braking plan of ``model`` (a ``UnicycleModel``) from ``state``;
    command zero (``brake=False``) or the set-point after one braking step."""
    controls = model.brake_controls(state, horizon, dt)
    states = [state]
    for control in controls:
        states.append(model.step(states[-1], control, dt))
    states_np = np.stack(states)
    command = states_np[1, [3, 4]].copy() if brake else np.zeros(2)  # (v, omega) columns of the state
    return PlanResult(command=command, controls=controls, states=states_np, top_states=np.zeros((0, horizon + 1, 5)),
                      top_costs=np.zeros(0), diagnostics=diagnostics)
