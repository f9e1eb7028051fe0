"""A recorded ``PredictionArray`` as the planner sees it: decoded into a :class:`MixturePrediction` with the
ROS conversion's structure rules, then judged by the project's one validity rule
(:func:`dra_mppi_ros.validity.check_prediction`).

Structure (as :func:`dra_mppi_ros.ros.conversions.prediction_array_to_mixture`, which needs genpy and so
cannot be called here): every agent shares ``steps`` and ``dt`` with the first one (within 1e-9 s; a NaN
``dt`` differs), 1 <= ``steps`` <= 10000 and ``dt`` finite and > 0, ids that fit an int64, at least one mode
weight, ``means`` of N_m*T*2
and ``covariances`` of N_m*T*4 values; agents with fewer modes are padded with zero-weight modes (mean 0,
identity covariance). A message breaking one of these cannot be put into arrays:
:class:`PredictionStructureError`; the planner node rejects such a message as a whole.

Values (non-finite numbers, radii, covariances, weights) are left to :func:`check_prediction`: **dropped**
agents (a non-finite value anywhere in the horizon) are left out and counted, **repaired** ones (asymmetric
or slightly indefinite covariances, weights not summing to 1) are used repaired, and an **unsafe** agent
(negative radius, a covariance that is not PSD, negative weights) makes the whole step unusable: the
planner brakes on it, and the scorer leaves that control step out of the a-posteriori CP and counts it
(:attr:`PredictionStep.unsafe`). The ROS path, the headless planner and the scorer thus drop the same agents
(``test_prediction_validity_paths`` checks the three against each other).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, List, Sequence, Tuple

import numpy as np

from dra_mppi_ros.types import MixturePrediction
from dra_mppi_ros.validity import UNSAFE, CheckedPrediction, check_prediction

#: One agent of a prediction-array record (:mod:`.records`): id, radius, dt, steps, weights [N_m],
#: means [N_m*T*2], covariances [N_m*T*4].
AgentRecord = Tuple[Any, ...]


#: The ROS conversion's limits (``dra_mppi_ros.ros.conversions``, which cannot be imported without genpy;
#: ``test_prediction_validity_paths`` checks they are the same): forecasts of more steps are refused before any
#: array is allocated, and ids must fit the core's int64.
MAX_PREDICTION_STEPS = 10000
_MAX_ID = int(np.iinfo(np.int64).max)

#: Horizon steps (1-based: step k is the position at ``stamp + k dt``) whose forecasts a
#: :class:`PredictionStep` keeps for the calibration metrics (:mod:`.calibration`).
COVERAGE_STEPS = (1, 5, 10, 20)


class PredictionStructureError(ValueError):
    """A prediction message whose arrays do not fit together; the text names the agent and the field."""


def mixture_from_record(stamp: float, agents: Sequence[AgentRecord], frame_id: str = "") -> MixturePrediction:
    """A prediction-array record -> :class:`MixturePrediction` (structure only: the module docstring).

    An empty array gives an empty mixture of 1 step of NaN ``dt`` (the message says nothing about its step).
    """
    if not agents:
        return MixturePrediction.empty(1, float("nan"), stamp, frame_id)
    first_id, _, first_dt, first_steps = agents[0][:4]
    steps, step_dt = int(first_steps), float(first_dt)
    if not 1 <= steps <= MAX_PREDICTION_STEPS or not (math.isfinite(step_dt) and step_dt > 0.0):
        raise PredictionStructureError("agent %d steps/dt: (%d, %r) must be positive (at most %d steps)"
                                       % (first_id, steps, step_dt, MAX_PREDICTION_STEPS))
    n = len(agents)
    sizes = np.array([(int(a[3]), a[2], np.size(a[4]), np.size(a[5]), np.size(a[6]), not 0 <= int(a[0]) <= _MAX_ID)
                      for a in agents], dtype=float)
    agent_steps, dts, m = sizes[:, 0], sizes[:, 1], sizes[:, 2]
    bad = np.flatnonzero((agent_steps != steps) | ~(np.abs(dts - step_dt) <= 1e-9)  # NaN dt differs too
                         | (m < 1) | (sizes[:, 3] != m * steps * 2) | (sizes[:, 4] != m * steps * 4)
                         | (sizes[:, 5] > 0))
    if bad.size:
        _raise_structure_error(agents[int(bad[0])], steps, step_dt)
    modes = int(m.max())
    ids = np.array([a[0] for a in agents], dtype=np.int64)
    radii = np.array([a[1] for a in agents], dtype=float)
    if np.all(m == modes):  # the common case: one reshape of the concatenated arrays
        weights = np.concatenate([a[4] for a in agents]).astype(float).reshape(n, modes)
        means = np.concatenate([a[5] for a in agents]).astype(float).reshape(n, modes, steps, 2)
        covariances = np.concatenate([a[6] for a in agents]).astype(float).reshape(n, modes, steps, 2, 2)
    else:
        means = np.zeros((n, modes, steps, 2))
        covariances = np.tile(np.eye(2), (n, modes, steps, 1, 1))
        weights = np.zeros((n, modes))
        for o, agent in enumerate(agents):
            k = int(m[o])
            weights[o, :k] = agent[4]
            means[o, :k] = np.reshape(agent[5], (k, steps, 2))
            covariances[o, :k] = np.reshape(agent[6], (k, steps, 2, 2))
    return MixturePrediction(ids, radii, means, covariances, weights, step_dt, stamp, frame_id)


def _raise_structure_error(agent: AgentRecord, steps: int, step_dt: float) -> None:
    """The :class:`PredictionStructureError` of the first defect of ``agent`` (the conversion's wording)."""
    agent_id, _, dt, agent_steps, w, mu, cov = agent
    if not 0 <= int(agent_id) <= _MAX_ID:
        raise PredictionStructureError("dra_mppi_ros/Prediction: id %d does not fit the core's int64 ids" % agent_id)
    if int(agent_steps) != steps or not abs(float(dt) - step_dt) <= 1e-9:
        raise PredictionStructureError("agent %d steps/dt: (%d, %r) differ from the first prediction's (%d, %r)"
                                       % (agent_id, agent_steps, dt, steps, step_dt))
    m = int(np.size(w))
    if m < 1:
        raise PredictionStructureError("agent %d weights: no mode weights" % agent_id)
    for name, values, size in (("means", mu, m * steps * 2), ("covariances", cov, m * steps * 4)):
        if np.size(values) != size:
            raise PredictionStructureError("agent %d %s: %d modes x %d steps need %d values, got %d"
                                           % (agent_id, name, m, steps, size, np.size(values)))


@dataclass
class PredictionStep:
    """The first horizon step of one checked ``PredictionArray`` (one control step).

    The forecast is for time ``stamp + dt``. ``means`` [N_o, N_m, 2] m, ``covariances`` [N_o, N_m, 2, 2] m²,
    ``weights`` [N_o, N_m] (zero-padded where an agent has fewer modes), ``radii`` [N_o] m, ``ids`` [N_o]: the
    agents :func:`check_prediction` keeps, repaired. ``dt`` is NaN when the array holds no agent. ``dropped``
    counts the agents it drops (``dropped_ids``); ``unsafe`` is empty, or the rule's description of the unsafe
    agents (``unsafe_ids``) that make the step unusable.
    """

    stamp: float
    dt: float
    ids: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    weights: np.ndarray
    radii: np.ndarray
    dropped: int = 0
    dropped_ids: Tuple[int, ...] = ()
    unsafe: str = ""
    unsafe_ids: Tuple[int, ...] = field(default=())
    horizon_steps: Tuple[int, ...] = ()
    horizon_means: np.ndarray = field(default_factory=lambda: np.zeros((0, 1, 0, 2)))
    horizon_covariances: np.ndarray = field(default_factory=lambda: np.zeros((0, 1, 0, 2, 2)))
    origins: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def usable(self) -> bool:
        """False when an agent is unsafe: the planner brakes on this step, the scorer computes no CP for it."""
        return not self.unsafe


def step_from_checked(checked: CheckedPrediction, had_agents: bool) -> PredictionStep:
    """The :class:`PredictionStep` of a checked prediction (step 0 of every kept agent)."""
    p = checked.prediction
    unsafe_ids = tuple(sorted({int(q.agent_id) for q in checked.unsafe}))
    horizon = int(p.means.shape[2])
    kept = tuple(k for k in COVERAGE_STEPS if k <= horizon)
    index = [k - 1 for k in kept]
    mixture_mean = np.einsum("om,omtd->otd", p.weights, p.means[:, :, :2])  # [N_o, <=2, 2]
    origins = 2.0 * mixture_mean[:, 0] - mixture_mean[:, 1] if horizon >= 2 else mixture_mean[:, 0]
    return PredictionStep(
        float(p.stamp), float(p.dt) if had_agents else float("nan"), p.ids.copy(),
        p.means[:, :, 0].copy(), p.covariances[:, :, 0].copy(), p.weights.copy(), p.radii.copy(),
        dropped=checked.num_dropped, dropped_ids=tuple(sorted({int(q.agent_id) for q in checked.dropped})),
        unsafe=checked.summary(UNSAFE) if unsafe_ids else "", unsafe_ids=unsafe_ids,
        horizon_steps=kept, horizon_means=p.means[:, :, index].copy(),
        horizon_covariances=p.covariances[:, :, index].copy(), origins=np.array(origins, dtype=float),
    )


def check_record(stamp: float, agents: Sequence[AgentRecord]) -> Tuple[MixturePrediction, CheckedPrediction]:
    """Decode and check one record: ``(the decoded mixture, check_prediction's verdict)``; structure errors
    raise :class:`PredictionStructureError`."""
    mixture = mixture_from_record(stamp, agents)
    if not agents:  # nothing to judge (its NaN dt is no defect: the message gives no step)
        return mixture, CheckedPrediction(mixture)
    return mixture, check_prediction(mixture)


def prediction_step(stamp: float, agents: Sequence[AgentRecord]) -> PredictionStep:
    """One record -> :class:`PredictionStep` (decoded, checked; structure errors raise
    :class:`PredictionStructureError`)."""
    _, checked = check_record(stamp, agents)
    return step_from_checked(checked, bool(agents))


def dropped_and_unsafe(steps: Sequence[PredictionStep]) -> Tuple[List[int], List[int]]:
    """The agent ids dropped and called unsafe over ``steps`` (sorted, each once)."""
    dropped = sorted({i for s in steps for i in s.dropped_ids})
    unsafe = sorted({i for s in steps for i in s.unsafe_ids})
    return dropped, unsafe
