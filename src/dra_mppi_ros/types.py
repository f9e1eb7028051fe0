"""Core data types shared by tracking, prediction, planning, simulation and evaluation.

Plain numpy containers, no ROS. Shapes use N_o agents, N_m modes per agent, T horizon steps.
Positions are metres in the planning frame (``odom`` in simulation), velocities m/s, times s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import List, Optional, Sequence

import numpy as np


class StatusCode(IntEnum):
    """What a planner step did: the ``status`` of ``PlannerStatus.msg`` (its constants carry these values) and,
    lower case (:attr:`label`), the ``status`` of a step's diagnostics. The one home of the status contract."""

    OK = 0            # planned normally
    BRAKING = 1       # commanded zero velocity (stale or missing inputs, the braking sample won, a hold ...)
    ERROR = 2         # the step raised; zero velocity commanded
    GOAL_REACHED = 3  # at the end of the reference path; zero velocity commanded

    @property
    def label(self) -> str:
        """``"ok"``, ``"braking"``, ``"error"``, ``"goal_reached"``."""
        return self.name.lower()

    @classmethod
    def of(cls, value) -> StatusCode:
        """A code from a code or a label/name (``2``, ``"error"``, ``"ERROR"``); ValueError otherwise."""
        if isinstance(value, str):
            try:
                return cls[value.upper()]
            except KeyError:
                raise ValueError("unknown planner status %r (one of %s)"
                                 % (value, ", ".join(c.label for c in cls))) from None
        return cls(int(value))


@dataclass
class AgentState:
    """One pedestrian at one instant.

    ``position`` [2] m, ``velocity`` [2] m/s, ``radius`` m; covariances [2, 2] (m², m²/s²) or None
    when unknown (ground truth, labelled detections without a filter).
    """

    id: int
    position: np.ndarray
    velocity: np.ndarray
    radius: float = 0.3
    position_covariance: Optional[np.ndarray] = None
    velocity_covariance: Optional[np.ndarray] = None
    type: str = "pedestrian"

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=float).reshape(2)
        self.velocity = np.asarray(self.velocity, dtype=float).reshape(2)
        if self.position_covariance is not None:
            self.position_covariance = np.asarray(self.position_covariance, dtype=float).reshape(2, 2)
        if self.velocity_covariance is not None:
            self.velocity_covariance = np.asarray(self.velocity_covariance, dtype=float).reshape(2, 2)


@dataclass
class AgentSnapshot:
    """All agents observed at ``stamp`` (s) in ``frame_id``."""

    stamp: float
    agents: List[AgentState] = field(default_factory=list)
    frame_id: str = "odom"


@dataclass
class MixturePrediction:
    """Mixture-of-Gaussians forecast of N_o agents over T steps of ``dt`` seconds, made at ``stamp``.

    Step i (0-based) is the position at ``stamp + (i + 1) * dt``.

    - ``ids`` [N_o] int, ``radii`` [N_o] m
    - ``means`` [N_o, N_m, T, 2] m
    - ``covariances`` [N_o, N_m, T, 2, 2] m²
    - ``weights`` [N_o, N_m], each row sums to 1 (agents with fewer modes pad with zero weight)
    """

    ids: np.ndarray
    radii: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    weights: np.ndarray
    dt: float
    stamp: float = 0.0
    frame_id: str = "odom"

    def __post_init__(self) -> None:
        self.ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        self.radii = np.asarray(self.radii, dtype=float).reshape(-1)
        self.means = np.asarray(self.means, dtype=float)
        self.covariances = np.asarray(self.covariances, dtype=float)
        self.weights = np.asarray(self.weights, dtype=float)
        n = self.ids.shape[0]
        if self.means.ndim != 4 or self.means.shape[0] != n or self.means.shape[-1] != 2:
            raise ValueError("means must be [N_o, N_m, T, 2] with N_o=%d, got %s" % (n, self.means.shape))
        n_m, steps = self.means.shape[1], self.means.shape[2]
        if self.covariances.shape != (n, n_m, steps, 2, 2):
            raise ValueError(
                "covariances must be %s, got %s" % ((n, n_m, steps, 2, 2), self.covariances.shape)
            )
        if self.weights.shape != (n, n_m):
            raise ValueError("weights must be %s, got %s" % ((n, n_m), self.weights.shape))
        if self.radii.shape != (n,):
            raise ValueError("radii must be [%d], got %s" % (n, self.radii.shape))

    @property
    def num_agents(self) -> int:
        return int(self.ids.shape[0])

    @property
    def num_modes(self) -> int:
        return int(self.means.shape[1])

    @property
    def horizon(self) -> int:
        return int(self.means.shape[2])

    @classmethod
    def empty(cls, horizon: int, dt: float, stamp: float = 0.0, frame_id: str = "odom") -> MixturePrediction:
        return cls(
            ids=np.zeros(0, dtype=np.int64),
            radii=np.zeros(0),
            means=np.zeros((0, 1, horizon, 2)),
            covariances=np.zeros((0, 1, horizon, 2, 2)),
            weights=np.zeros((0, 1)),
            dt=dt,
            stamp=stamp,
            frame_id=frame_id,
        )

    def select(self, keep: Sequence[bool]) -> MixturePrediction:
        """The prediction restricted to the agents where ``keep`` is true."""
        keep = np.asarray(keep, dtype=bool)
        return MixturePrediction(
            self.ids[keep], self.radii[keep], self.means[keep], self.covariances[keep],
            self.weights[keep], self.dt, self.stamp, self.frame_id,
        )


#: Index names of the robot state vector ``[x, y, psi, v, omega]`` (m, m, rad, m/s, rad/s).
STATE_X, STATE_Y, STATE_PSI, STATE_V, STATE_OMEGA = range(5)
#: Index names of the control vector ``[a, alpha]`` (m/s², rad/s²).
CONTROL_A, CONTROL_ALPHA = range(2)


def check_state(state: Sequence[float]) -> np.ndarray:
    """A robot state as a float array [5] ``[x, y, psi, v, omega]``; ``ValueError`` when it is not 5 finite numbers."""
    try:
        arr = np.asarray(state, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError("robot state must be 5 numbers [x, y, psi, v, omega], got %r" % (state,)) from None
    if arr.shape != (5,):
        raise ValueError("robot state must be [x, y, psi, v, omega] (5 values), got %d values" % arr.size)
    if not np.all(np.isfinite(arr)):
        raise ValueError("robot state must be finite, got %s" % (arr.tolist(),))
    return arr


def check_plan_inputs(state: Sequence[float], prediction, now: float):
    """``(state [5], now)`` checked as every planner's ``plan`` takes them: ``ValueError`` for a bad state or a
    non-finite time, ``TypeError`` for a prediction that is neither a :class:`MixturePrediction` nor None."""
    state, now = check_state(state), float(now)
    if not np.isfinite(now):
        raise ValueError("plan: now must be a finite time [s], got %r" % (now,))
    if prediction is not None and not isinstance(prediction, MixturePrediction):
        raise TypeError("plan: prediction must be a MixturePrediction or None, got %s" % type(prediction).__name__)
    return state, now
